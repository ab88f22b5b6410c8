"""The DMOCC with the muscles' springs in the discrete Lagrangian (``elastic = "potential"``).

* options and problem files: the default is the paper's form, ``elastic`` round-trips
  through ``dump_problem`` and a problem in the default form is written as before; a
  misspelt form is a typed error naming the field;
* the transcription: the potential form's rows (a node balance at the start, a midpoint
  balance per interval; their Hessians against CasADi's are checked with the other forms'
  in ``test_ocp.py``);
* a small grasp (11 nodes over the bundled grasp's 0.05 s, h = 5 ms, ten times the
  paper's step) solved in the potential form: the optimum satisfies the forward
  integrator's equations (the re-simulation at its own step within 1e-8 m), its
  midpoint balances and DEL residuals at round-off, its step spectral radii those of the
  continuous motion (no numerical amplification: the largest ln(rho)/h matches the finer
  grid's to 20 %), and its energy balance (springs' energy, CC work) bounded.
"""

from __future__ import annotations

import numpy as np
import pytest

import musclefinger as mf
from musclefinger.dynamics.balance import balance
from musclefinger.errors import OCPError
from musclefinger.ocp.dmocc import DMOCC
from musclefinger.ocp.grasp import grasp_problem
from musclefinger.ocp.problem import FrameTarget, MuscleOptions
from musclefinger.ocp.problem_file import dump_problem, loads_problem
from musclefinger.ocp.verify import forward_step_stability


def _grasp(nodes: int, **kw):
    grasp = mf.load_problem("grasp")
    (x0, z0), (x1, z1) = grasp.terms_of(FrameTarget)[0].lower_m, \
        grasp.terms_of(FrameTarget)[0].upper_m
    return grasp_problem(nodes=nodes, dt_s=grasp.horizon.duration_s / (nodes - 1),
                         target_box_m=(x0, x1, z0, z1), compile=False, print_level=0, **kw)


def test_default_is_the_papers_form_and_files_round_trip():
    assert MuscleOptions().elastic == "forcing"
    plain = grasp_problem()
    assert "elastic" not in dump_problem(plain)  # the default form: the file as before
    p = grasp_problem(elastic="potential")
    text = dump_problem(p)
    assert 'elastic = "potential"' in text
    assert loads_problem(text).muscle.elastic == "potential"


def test_misspelt_form_names_the_field():
    with pytest.raises(OCPError) as exc:
        grasp_problem(elastic="potentials")
    assert "elastic" in str(exc.value.field)
    assert "potential" in str(exc.value)


@pytest.fixture(scope="module")
def solved(finger, finger_muscles):
    dm = DMOCC(finger, finger_muscles, _grasp(11, elastic="potential"))
    return dm, dm.solve()


def test_potential_rows(solved):
    dm, _ = solved
    names = {b.name: b for b in dm.tr.blocks}
    assert names["force_balance"].count == 1  # the isometric start only
    assert names["midpoint_balance"].count == dm.tr.N
    assert names["midpoint_balance"].span == 2


def test_potential_grasp_solves_and_replays(solved):
    dm, sol = solved
    s = sol.summary()
    assert s["status"] == "Solve_Succeeded" and s["verification_ok"]
    assert s["del_residual_max"] < 1e-8
    assert s["force_balance_residual_max"] < 1e-8  # node 0 and every interval's midpoint
    assert s["resim_converged"] and s["resim_gap_m"] < 1e-8


def test_potential_grasp_energy_balance_bounded(solved):
    _, sol = solved
    b = balance(sol.trajectory)
    # T + V + springs' energy against the CCs' work: bounded (midpoint rule, 5 ms steps)
    assert b.energy_max_rel < 0.05
    assert b.momentum_max_rel < 1e-7


def test_no_numerical_amplification(solved, finger, finger_muscles):
    """At 5 ms (omega h about 15 for the SEC mode) the step's spectral radius is the
    continuous motion's own growth exp(lambda h), lambda as on a grid twice as fine."""
    dm, sol = solved
    coarse = forward_step_stability(dm.tr, sol.trajectory)
    fine_dm = DMOCC(finger, finger_muscles, _grasp(21, elastic="potential"))
    fine_sol = fine_dm.solve()
    fine = forward_step_stability(fine_dm.tr, fine_sol.trajectory)
    assert coarse["step_spectral_radius_max"] < 1.2  # the forcing form's blow up
    rate_c, rate_f = coarse["step_growth_rate_max_1_s"], fine["step_growth_rate_max_1_s"]
    assert rate_c == pytest.approx(rate_f, rel=0.2)
    assert np.isfinite(coarse["horizon_amplification_log10"])



def test_a_failed_replay_is_not_verified(solved):
    """Numerical honesty: the same verification with its re-simulation failed is not ok."""
    import dataclasses

    _, sol = solved
    ver = sol.verification
    assert ver.ok
    failed = dataclasses.replace(ver, resim={**ver.resim, "resim_converged": False,
                                             "resim_gap_m": None})
    assert not failed.ok and failed.summary()["verification_ok"] is False
