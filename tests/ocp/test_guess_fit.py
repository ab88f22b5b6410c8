"""The fitted forward guess (``Guess.fit``), checked against Pinocchio and the model's ranges.

The paper's guess (flexors fully active) overshoots the grasp's box and drives the DIP
past its URDF bound, so a test that the fitted guess meets both can fail. The fitted
levels are re-run as a plain forward guess (the same trajectory), the fingertip is placed
by Pinocchio's own kinematics and the joint angles are compared with the URDF's limits;
the coordinate search's claim (no single-muscle move on its ladder does better) is
re-checked by running those moves; the solve from it is verified and its count bounded;
``solve --fit-guess`` sets it, ``--no-fit-guess`` unsets it, and a problem file's fit
survives ``--guess forward`` only. The grasp (grasp.toml) fits by default.
"""

from __future__ import annotations

import argparse
import math

import numpy as np
import pinocchio as pin
import pytest

import musclefinger as mf
from musclefinger.commands.solve import apply_overrides
from musclefinger.errors import OCPError
from musclefinger.ocp import guess as guess_mod
from musclefinger.ocp.dmocc import DMOCC, load_problem_models
from musclefinger.ocp.grasp import grasp_problem
from musclefinger.ocp.problem import (
    FIT_LEVELS,
    FinalConfiguration,
    FinalRest,
    FrameTarget,
    Guess,
    Horizon,
    JointBounds,
    Problem,
    TorqueActuator,
)

#: The grasp at 26 nodes (h = 2 ms), the paper's guess as the search's start.
NODES, DT = 26, 0.002
#: IPOPT iterations of the grasp at 26 nodes from the fitted guess with grasp.toml's
#: objective scaling (the benchmark battery's grasp_N26), measured 41; below the
#: 53 from the paper's guess with the objective unscaled (the defaults before the fit),
#: so the bound tells the two apart (iterations are deterministic; the margin is for
#: other libraries' round-off).
FIT_ITERATION_BOUND = 48


def _problem(fit: bool, activation=(1.0, 1.0, 0.01)) -> Problem:
    # the virtual machine: the compiled stage functions of this grasp (0.05 s, the key of
    # any horizon of that duration) give the same numbers, checked and compiled once by
    # tests/ocp/test_ocp.py's compiled-function tests
    p = grasp_problem(nodes=NODES, dt_s=DT, compile=False)
    return p.replace(guess=Guess("forward", activation, fit=fit))


@pytest.fixture(scope="module")
def fitted():
    p = _problem(True)
    model, muscles = load_problem_models(p)
    oc = DMOCC(model, muscles, p)
    guess = oc.initial_guess()
    return model, muscles, oc, guess


def _tip_and_angles(model, traj):
    """The final fingertip position by Pinocchio [m], and (PIP, DIP) angles at every node."""
    mdl = model.pin
    data = mdl.createData()
    pin.framesForwardKinematics(mdl, data, traj.q[-1])
    tip = data.oMf[mdl.getFrameId("fingertip")].translation.copy()
    idx = [mdl.joints[mdl.getJointId(j)].idx_q for j in ("pip", "dip")]
    return tip, traj.q[:, idx], [(mdl.lowerPositionLimit[i], mdl.upperPositionLimit[i])
                                 for i in idx]


def _violation(model, traj, box) -> float:
    """Target box [m] and PIP/DIP range [rad] violations, summed (the test's own measure)."""
    tip, ang, lim = _tip_and_angles(model, traj)
    x0, x1, z0, z1 = box
    v = max(x0 - tip[0], 0.0) + max(tip[0] - x1, 0.0) + max(z0 - tip[2], 0.0) \
        + max(tip[2] - z1, 0.0)
    for k, (lo, hi) in enumerate(lim):
        v += float(np.sum(np.maximum(lo - ang[1:, k], 0.0) + np.maximum(ang[1:, k] - hi, 0.0)))
    return v


_TARGET = grasp_problem().terms_of(FrameTarget)[0]
#: The grasp's box (x_min, x_max, z_min, z_max) [m].
BOX = (_TARGET.lower_m[0], _TARGET.upper_m[0], _TARGET.lower_m[1], _TARGET.upper_m[1])


def test_paper_guess_misses_what_the_fit_meets(fitted):
    model, muscles, oc, (traj, _) = fitted
    paper = DMOCC(model, muscles, _problem(False)).initial_guess()[0]
    assert _violation(model, paper, BOX) > 0.1  # DIP past its bound, the box overshot
    tip, ang, lim = _tip_and_angles(model, traj)
    assert BOX[0] <= tip[0] <= BOX[1] and BOX[2] <= tip[2] <= BOX[3]
    for k, (lo, hi) in enumerate(lim):
        assert np.all(ang[1:, k] >= lo) and np.all(ang[1:, k] <= hi)
    # the MCP too (a spherical joint, bounded by its flexion angle: the transcription's
    # angle map, the same as the NLP's rows), every bounded joint at every node after the first
    tr = oc.tr
    bounds = [b for b in tr.blocks if b.name == "joint_bounds"][0]
    assert tr.bounded_joints == ["pip", "dip", "mcp"]
    for q in traj.q[1:]:
        a = np.asarray(tr.angle_function(q)).ravel()
        assert np.all(a >= bounds.lower) and np.all(a <= bounds.upper)
    assert oc.guess_fit["term_violation"] == 0.0


def test_fitted_levels_rerun_as_a_plain_guess(fitted):
    model, muscles, oc, (traj, _) = fitted
    levels = oc.guess_fit["activation"]
    assert np.allclose(traj.activation, levels, rtol=0, atol=0)  # constant, as recorded
    plain = DMOCC(model, muscles, _problem(False, tuple(levels))).initial_guess()[0]
    assert np.array_equal(plain.q, traj.q)
    assert levels != [1.0, 1.0, 0.01]


@pytest.mark.slow  # a forward run per move, in the virtual machine (about 5 s)
def test_no_single_move_on_the_ladder_does_better(fitted):
    """The search stopped at a point no one-muscle change of level improves (first the
    violation, then the final fingertip's distance from the box centre), by the test's
    own kinematics."""
    model, muscles, oc, (traj, _) = fitted
    levels = oc.guess_fit["activation"]
    centre = np.array([(BOX[0] + BOX[1]) / 2, (BOX[2] + BOX[3]) / 2])

    def key(tr):
        tip, _, _ = _tip_and_angles(model, tr)
        return round(_violation(model, tr, BOX), 9), float(np.abs(tip[[0, 2]] - centre).sum())

    best = key(traj)
    tried = 0
    for j in range(len(levels)):
        for a in FIT_LEVELS[::3]:  # every third level: the test's run time
            trial = list(levels)
            trial[j] = max(a, float(oc.tr.a0[j]))
            if trial == levels:
                continue
            other = DMOCC(model, muscles, _problem(False, tuple(trial))).initial_guess()[0]
            assert key(other) >= best, (trial, key(other), best)
            tried += 1
    assert tried >= 6


def test_solve_from_the_fit(fitted):
    _, _, oc, guess = fitted
    sol = oc.solve(guess)
    assert sol.status == "Solve_Succeeded" and sol.success
    assert sol.iterations <= FIT_ITERATION_BOUND
    s = sol.summary()
    assert s["guess_fit"]["activation"] == oc.guess_fit["activation"]
    assert s["guess_fit"]["forward_runs"] >= 10 and s["verification_ok"]
    # another guess solved by the same DMOCC does not inherit the fit's record
    other = DMOCC(oc.model, oc.muscles, _problem(False)).initial_guess()
    assert "guess_fit" not in oc.solve(other).summary()


def test_no_record_without_fit(fitted):
    model, muscles, _, _ = fitted
    oc = DMOCC(model, muscles, _problem(False))
    oc.initial_guess()
    assert oc.guess_fit is None


def test_failed_forward_runs_are_skipped(fitted, monkeypatch):
    """A level whose forward run fails is no candidate; when every run fails the fit is a
    typed error naming guess.fit."""
    model, muscles, _, _ = fitted
    oc = DMOCC(model, muscles, _problem(True))
    real = guess_mod.forward_run

    def flaky(model, tr, levels, tau, dl=None):
        if levels[0] > 0.5:  # MFDP above 0.5: "fails"
            raise OCPError("forward run failed (test)", field="guess.kind", value="forward")
        return real(model, tr, levels, tau, dl)

    monkeypatch.setattr(guess_mod, "forward_run", flaky)
    oc.initial_guess()
    assert oc.guess_fit["activation"][0] <= 0.5  # from (1, 1, 0.01), which failed

    def broken(model, tr, levels, tau, dl=None):
        raise OCPError("forward run failed (test)", field="guess.kind", value="forward")

    monkeypatch.setattr(guess_mod, "forward_run", broken)
    with pytest.raises(OCPError, match=r"no forward simulation.*guess\.fit"):
        oc.initial_guess()


def test_guess_fit_bad_values():
    with pytest.raises(OCPError, match=r"guess\.fit.*true or false"):
        Guess(fit="yes")
    with pytest.raises(OCPError, match=r"guess\.fit.*'interpolate'"):
        Guess("interpolate", fit=True)


def test_fit_needs_muscles_and_a_forward_guess():
    torques = (TorqueActuator("shoulder", -20.0, 20.0), TorqueActuator("elbow", -20.0, 20.0))
    base = Problem(model="double_pendulum", torques=torques, horizon=Horizon(11, 0.01),
                   terms=(JointBounds("model"),), objective={"torques": 1.0},
                   guess=Guess("forward", fit=True), solver=mf.SolverOptions(compile=False))
    model, muscles = load_problem_models(base)
    with pytest.raises(OCPError, match=r"no muscles.*guess\.fit"):
        DMOCC(model, muscles, base).initial_guess()
    auto = base.replace(terms=(FinalConfiguration((math.pi, 0.0)), FinalRest()),
                        guess=Guess("auto", fit=True))
    with pytest.raises(OCPError, match=r"'interpolate'.*guess\.fit"):
        DMOCC(model, muscles, auto).initial_guess()


def test_grasp_defaults_fit_the_guess_and_scale_the_objective():
    """The grasp (grasp.toml) fits its forward guess from the paper's
    activations and scales the objective to 2 at the guess; guess_fit=False gives the
    paper's guess itself, and a solution.npz guess is never fitted."""
    p = grasp_problem()
    assert p.guess == Guess("forward", (1.0, 1.0, 0.01), fit=True)
    assert (p.solver.objective_scaling, p.solver.objective_scaling_target) == ("guess", 2.0)
    assert not grasp_problem(guess_fit=False).guess.fit
    assert not grasp_problem(guess="previous/solution.npz").guess.fit
    with pytest.raises(OCPError, match=r"guess_fit.*true or false"):
        grasp_problem(guess_fit="yes")


def _cli_args(**kw) -> argparse.Namespace:
    base = {"nodes": None, "dt": None, "target": None, "rest_to_rest": False,
            "no_joint_bounds": False, "objective": None, "passive": None, "guess": None,
            "fit_guess": None, "max_iter": None, "quiet": True}
    return argparse.Namespace(**{**base, **kw})


def test_command_line_fit_guess():
    plain = grasp_problem(nodes=11, guess_fit=False)
    assert apply_overrides(plain, _cli_args(fit_guess=True)).guess.fit
    assert not apply_overrides(plain, _cli_args()).guess.fit
    fitted = grasp_problem(nodes=11)  # the default: fitted
    assert apply_overrides(fitted, _cli_args()).guess.fit
    assert not apply_overrides(fitted, _cli_args(fit_guess=False)).guess.fit
    assert apply_overrides(fitted, _cli_args(guess="forward")).guess.fit
    assert not apply_overrides(fitted, _cli_args(guess="interpolate")).guess.fit
    # the parser's --fit-guess / --no-fit-guess, absent: the problem's own
    from musclefinger.cli import build_parser

    parser, _ = build_parser()
    assert parser.parse_args(["solve", "grasp", "--no-fit-guess"]).fit_guess is False
    assert parser.parse_args(["solve", "grasp", "--fit-guess"]).fit_guess is True
    assert parser.parse_args(["solve", "grasp"]).fit_guess is None
    with pytest.raises(OCPError, match=r"guess\.fit.*'interpolate'"):
        apply_overrides(plain, _cli_args(guess="interpolate", fit_guess=True))
