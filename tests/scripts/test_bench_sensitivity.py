"""The start-sensitivity benchmark (scripts/bench/bench_sensitivity.py), run small.

Truths: IPOPT is deterministic, so a perturbation of size zero reproduces the
unperturbed solve's iterations exactly, and one of 1e-12 moves the start by about that
much; a perturbation stays within the variable bounds and within its relative size of the
start; the target's boundaries (80 iterations, no restoration, success) and the
summary's counts, on records made up here. Also the helpers it shares with
scripts/bench/bench_ocp.py (``--momenta``) and that script's growth exponent per form.
"""

from __future__ import annotations

import numpy as np
import pytest
from scripts_loader import load_script


@pytest.fixture(scope="module")
def sens():
    return load_script("bench_sensitivity")


def test_perturbation_is_seeded_relative_and_within_bounds(sens):
    x0 = np.array([0.0, 1.0, -2.0, 0.5, 1.0])
    lb = np.array([-1.0, 1.0, -3.0, 0.0, 0.0])
    ub = np.array([1.0, 2.0, 3.0, 1.0, 1.0])
    a = sens.perturbed(x0, lb, ub, 1e-3, seed=7)
    assert np.array_equal(a, sens.perturbed(x0, lb, ub, 1e-3, seed=7))
    assert not np.array_equal(a, sens.perturbed(x0, lb, ub, 1e-3, seed=8))
    assert np.all(a >= lb) and np.all(a <= ub)
    assert a[0] == 0.0  # relative: a zero entry stays zero
    assert np.all(np.abs(a - x0) <= 6e-3 * np.abs(x0))  # 6 sigma of a 1e-3 normal
    assert np.array_equal(sens.perturbed(x0, lb, ub, 0.0, seed=3), x0)


def test_bound_violation_and_objective_spread(sens):
    lb, ub = np.zeros(3), np.ones(3)
    assert sens.outside_bounds(np.array([0.2, 0.5, 1.0]), lb, ub) == 0.0
    assert sens.outside_bounds(np.array([-0.25, 0.5, 1.5]), lb, ub) == 0.5
    assert sens.objective_spread([2.0]) == 0.0
    assert sens.objective_spread([0.0, 0.0]) == 0.0
    assert sens.objective_spread([1.0, 1.02, 0.98]) == pytest.approx(0.04 / 1.02)
    assert sens.objective_spread([0.0, 1e-3]) == 1.0  # a zero optimum is not hidden


def _start(its, resto=0, status="Solve_Succeeded"):
    return {"status": status, "iterations": its, "restoration_iterations": resto}


def test_target_boundaries_and_summary_counts(sens):
    assert sens.within_target(_start(80))
    assert not sens.within_target(_start(81))
    assert not sens.within_target(_start(40, resto=1))
    assert not sens.within_target(_start(40, status="Infeasible_Problem_Detected"))

    def row(*starts):
        n = [sens.within_target(s) for s in starts]
        its = [s["iterations"] for s in starts]
        return {"problem": "made_up", "starts": list(starts),
                "within_target_unperturbed": n[0],
                "within_target_all": all(n), "within_target_count": sum(n),
                "iterations_min": min(its), "iterations_max": max(its),
                "objective_spread_rel": 0.0}

    rows = [row(_start(50), _start(50), _start(50)),      # every start
            row(_start(90), _start(60), _start(70)),      # two of three, not unperturbed
            row(_start(60), _start(95), _start(99)),      # unperturbed only
            row(_start(70), _start(75), _start(30, 2))]   # two of three
    s = sens.summary(rows)
    assert s["problems"] == 4 and s["starts"] == 12
    assert s["within_target_unperturbed"] == 3
    assert s["within_target_every_start"] == 1
    assert s["within_target_median_start"] == 3
    assert s["iterations_spread_max"] == pytest.approx(75 / 30)


def test_grid_neighbour_ratio(sens):
    rows = [{"problem": name, "iterations_median": m} for name, m in
            (("grid_00", 50), ("grid_01", 60), ("grid_10", 110), ("grid_11", 55),
             ("grid_22", 500), ("grasp_N26", 900))]
    worst = sens.grid_neighbour_ratio(rows)
    # grid_22 has no neighbour here, grasp_N26 is not a grid target
    assert worst["pair"] == ["grid_00", "grid_10"]
    assert worst["ratio"] == pytest.approx(110 / 50)
    assert sens.grid_neighbour_ratio(rows[:1]) == {}


@pytest.mark.slow
def test_zero_perturbation_reproduces_the_solve(sens):
    problem = sens.bench_ocp.grasp(26)
    row = sens.run(problem, seeds=[0], eps=0.0, compile=False)
    its = {s["iterations"] for s in row["starts"]}
    assert len(its) == 1, row["starts"]  # IPOPT is deterministic
    assert all(s["start_change_max"] == 0.0 for s in row["starts"])
    assert all(s["status"] == "Solve_Succeeded" for s in row["starts"])
    assert row["objective_spread_rel"] == 0.0  # the same solve twice
    assert row["start_outside_bounds_max"] >= 0.0
    small = sens.run(problem, seeds=[0], eps=1e-12, compile=False)
    assert 0.0 < small["starts"][1]["start_change_max"] <= 1e-10


def test_momenta_argument_keeps_each_problems_own_choice_unless_given():
    """``--momenta`` (bench_ocp's helpers, which both benchmarks call): absent leaves each
    problem's own choice, alone means true, false forces the positions-only form and auto
    sets "auto". The problem's own choice here is True, so that absent and auto differ."""
    import argparse

    from musclefinger.ocp.grasp import grasp_problem

    ocp = load_script("bench_ocp")
    ap = argparse.ArgumentParser()
    ocp.add_momenta_argument(ap)
    base = grasp_problem(nodes=11, compile=False, momenta=True)
    for argv, expect in (([], True), (["--momenta"], True), (["--momenta", "false"], False),
                         (["--momenta", "auto"], "auto")):
        choice = ap.parse_args(argv).momenta
        assert ocp.with_overrides(base, momenta=choice).transcription.momenta == expect
    with pytest.raises(SystemExit):
        ap.parse_args(["--momenta", "yes"])


def test_paper_guess_and_guess_fit_overrides():
    """``--paper-guess`` undoes the grasp's fitted guess and scaled objective on a muscle
    problem with a forward guess and leaves a swing-up's interpolated guess alone;
    ``--guess-fit`` fits only where a forward guess of muscles is (``auto`` with a final
    configuration is an interpolation)."""
    import argparse

    from musclefinger.ocp.grasp import grasp_problem
    from musclefinger.ocp.problem import Guess

    ocp = load_script("bench_ocp")
    ap = argparse.ArgumentParser()
    ocp.add_guess_arguments(ap)
    args = ap.parse_args(["--paper-guess"])
    assert args.paper_guess and not args.guess_fit
    grasp = grasp_problem(nodes=11, compile=False)
    assert grasp.guess.fit and grasp.solver.objective_scaling == "guess"
    paper = ocp.with_overrides(grasp, paper_guess=True)
    assert not paper.guess.fit
    assert (paper.solver.objective_scaling, paper.solver.objective_scaling_target) == (1.0, 1.0)
    assert paper.guess.activation == grasp.guess.activation
    # SolverOptions fields given beside it still apply over it
    scaled = ocp.with_overrides(grasp, solver={"objective_scaling": "guess"}, paper_guess=True)
    assert scaled.solver.objective_scaling == "guess" and not scaled.guess.fit
    assert ocp.with_overrides(paper, guess_fit=True).guess.fit
    swing = ocp.swingup("double_pendulum", 11)
    assert swing.guess_kind == "interpolate" and not ocp.fittable(swing)
    assert ocp.with_overrides(swing, paper_guess=True, guess_fit=True) == swing
    auto = swing.replace(guess=Guess("auto"))
    assert auto.guess_kind == "interpolate"
    assert grasp.replace(guess=Guess("auto")).guess_kind == "forward"


def test_growth_exponent_fits_one_form_at_a_time():
    """Made-up rows whose time per iteration grows as N^2 in one form and as N in the
    other: each form's fit finds its own exponent, the variants' rows are left out."""
    ocp = load_script("bench_ocp")
    rows = [{"problem": f"grasp_N{n}", "nodes": n, "momenta_variables": n > 501,
             "time_per_iteration_s": 1e-6 * n**2 if n <= 501 else 1e-3 * n}
            for n in (26, 101, 501, 1001, 2001)]
    rows.append({"problem": "grasp_N51_trapezoid", "nodes": 51, "momenta_variables": False,
                 "time_per_iteration_s": 1.0})
    assert ocp.growth_exponent(rows, False) == pytest.approx(2.0)
    assert ocp.growth_exponent(rows, True) == pytest.approx(1.0)
    assert ocp.growth_exponent(rows[:1], False) is None
