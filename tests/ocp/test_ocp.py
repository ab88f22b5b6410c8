"""DMOCC grasp optimal control (musclefinger.ocp): solves, verified from scratch.

Small instances (6 to 21 nodes at h = 0.2 ms) solve in seconds; each is solved once per
module and checked for many things:

* a default-like instance (guess A = (0.3, 0.3, 0.05), target a few mm beyond the guess) and
  the paper's (guess = forward simulation with the flexors fully active, MED at A0) end
  with ``Solve_Succeeded``, the fingertip in the target, the DEL residual and the unit-norm
  error at round-off, the re-simulation at the same step on the optimum, and an objective
  below the guess's;
* every solution is re-checked here without the summary: the discrete Euler-Lagrange
  equations (eq. 8) and the rest start by the discrete Legendre transform, the muscle force
  balance (13) and the CC rule (backward Euler by default), the activation bounds [A0, 1]
  and rate limit ``|dA| <= h / tau``, the start, the unit quaternion, the target
  (Pinocchio kinematics), the joint bounds, and the objective (trapezoidal sum of squared
  forces + the regularisation term);
* joint bounds given as a mapping are active and respected at every node; rest-to-rest
  ends with zero discrete momentum (on a finger with a second extensor: with the bundled
  three muscles it is infeasible, see the test's docstring);
* the stage-assembled Jacobian and Lagrangian Hessian handed to IPOPT agree with central
  finite differences and with CasADi's own derivatives of the NLP graph;
* reproducibility; an unreachable target ends without success; an interrupted solve keeps
  its last iterate; bad input raises OCPError / UnknownNameError; the objectives registry;
  the ``solve grasp`` command end to end;
* torque-driven swing-ups (cart-pole, double pendulum) against an independent direct
  collocation of the same continuous problem (``tests/reference_ocp.py``): the DMOCC
  objective converges to the reference's under refinement of the step;
* the iteration count of small fixed problems stays under a bound (iterations are
  deterministic; times are not, and are measured by ``scripts/bench/bench_ocp.py``).
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

import musclefinger as mf
from musclefinger.codegen import has_compiler
from musclefinger.dynamics import tendon_frequency
from musclefinger.dynamics.discrete import DiscreteMechanics
from musclefinger.dynamics.trajectory import Trajectory
from musclefinger.errors import OCPError, ParameterError, UnknownNameError
from musclefinger.muscles import MuscleSet
from musclefinger.muscles.cc_state import regularization_active
from musclefinger.ocp import assembly
from musclefinger.ocp import objectives as obj_mod
from musclefinger.ocp import problem as P
from musclefinger.ocp import solver as solver_mod
from musclefinger.ocp.compile import stage_key
from musclefinger.ocp.dmocc import DMOCC
from musclefinger.ocp.grasp import grasp_problem
from musclefinger.ocp.objectives import (
    Node,
    Objective,
    get_objective,
    objective_names,
    register_objective,
    weighted,
)
from musclefinger.ocp.problem import (
    FinalConfiguration,
    FinalRest,
    FrameTarget,
    Guess,
    Horizon,
    JointBounds,
    Problem,
    TorqueActuator,
)
from musclefinger.ocp.solver import objective_scaling_factor
from musclefinger.symbolic import SymbolicModel

REPO = Path(__file__).resolve().parents[2]
DT = 2e-4
#: Guess activations (MFDP, MFDS, MED) of the quick instances.
GA = (0.3, 0.3, 0.05)
#: The paper's guess, as the bundled grasp states it: flexors fully on, the extensor at A0.
PAPER_GUESS_ACTIVATION = mf.load_problem("grasp").guess.activation
#: IPOPT keeps iterates inside bounds relaxed by about its bound_relax_factor (1e-8).
BOUND_TOL = 1e-8
SUMMARY_KEYS = {"status", "success", "objective", "objective_weights", "objective_terms",
                "iterations", "restoration_iterations", "wall_time_s", "build_time_s",
                "initial_objective", "nodes", "dt", "fingertip_final", "in_target",
                "del_residual_max", "resim_gap_m", "spiral_rms_mm", "spiral_fit_rms_mm",
                "verification_ok"}


# --------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------
def _guess(model, muscles, nodes, ga=PAPER_GUESS_ACTIVATION, **kw):
    """The plain forward run at activations ``ga`` (no fit), on the quick instances' step."""
    kw.setdefault("guess_fit", False)
    return DMOCC(model, muscles, grasp_problem(nodes=nodes, dt_s=DT, guess_activation=ga,
                                               compile=False, print_level=0, **kw)
                 ).initial_guess()[0]


def _box(tip, shift=(0.0, 0.0), half=2e-3):
    """A 4 mm box in x-z about the point ``tip + shift`` [m]."""
    cx, cz = tip[0] + shift[0], tip[2] + shift[1]
    return (float(cx - half), float(cx + half), float(cz - half), float(cz + half))


def _solve(model, muscles, **kw):
    kw.setdefault("dt_s", DT)
    kw.setdefault("print_level", 0)
    # the quick instances start from their own guesses as given, the objective unscaled
    # (grasp.toml fits the guess and scale the objective: tested in
    # tests/ocp/test_guess_fit.py), so that their boxes, made from those guesses' runs, and their
    # pinned counts keep their meaning
    kw.setdefault("guess_fit", False)
    kw.setdefault("objective_scaling", 1.0)
    kw.setdefault("objective_scaling_target", 1.0)
    # the same derivative code on every machine, whatever the compiled-function cache holds
    kw.setdefault("compile", False)
    oc = DMOCC(model, muscles, grasp_problem(**kw))
    return oc, oc.solve()


def _two_extensor_muscles(model) -> MuscleSet:
    """The bundled finger muscles and a second extensor inserting on the middle phalanx
    (the first part of MED's path), at its slack length in the start posture: the
    benchmark battery's four-muscle finger."""
    from scripts_loader import load_script

    return MuscleSet(model, load_script("bench_ocp").four_muscles(model))


def _mcp_flexion(model, q: np.ndarray) -> float:
    """Flexion angle about y of the fused MCP ball joint (numerically, with Pinocchio)."""
    mdl = model.pin
    data = mdl.createData()
    pin.forwardKinematics(mdl, data, q)
    jid = mdl.getJointId("mcp")
    rel = mdl.jointPlacements[jid].rotation.T @ data.oMi[jid].rotation
    return math.atan2(rel[0, 2], rel[0, 0])


def _joint_bounds(model, problem) -> dict[str, tuple[float, float]]:
    (jb,) = problem.terms_of(JointBounds)
    if jb.source is None:
        return dict(jb.ranges)
    out = {}
    for name in ("pip", "dip"):
        j = model.pin.joints[model.pin.getJointId(name)]
        out[name] = (model.pin.lowerPositionLimit[j.idx_q], model.pin.upperPositionLimit[j.idx_q])
    rev = model.unfused
    ball = next(b for b in model.fused if b.name == "mcp")
    iq = rev.joints[rev.getJointId(ball.revolute_joints[1])].idx_q
    out["mcp"] = (rev.lowerPositionLimit[iq], rev.upperPositionLimit[iq])
    return out


def _joint_angle(model, name: str, q: np.ndarray) -> float:
    if name == "mcp":
        return _mcp_flexion(model, q)
    return float(q[model.pin.joints[model.pin.getJointId(name)].idx_q])


# --------------------------------------------------------------------------------------
# fixtures: each instance solved once
# --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def muscles(finger_muscles):
    return finger_muscles


@pytest.fixture(scope="module")
def default_box(finger, muscles):
    # a few mm beyond (in flexion: -x, -z) the final fingertip of the guess
    return _box(_guess(finger, muscles, 21, GA).fingertip_m[-1], (-1e-3, -2e-3))


@pytest.fixture(scope="module")
def default_case(finger, muscles, default_box):
    return _solve(finger, muscles, nodes=21, guess_activation=GA, target_box_m=default_box)


@pytest.fixture(scope="module")
def paper_case(finger, muscles):
    box = _box(_guess(finger, muscles, 21).fingertip_m[-1])
    return _solve(finger, muscles, nodes=21, target_box_m=box)


#: A tight bound on the DIP angle that the default-like optimum exceeds.
DIP_BOUND = (0.0, 0.15)


@pytest.fixture(scope="module")
def bounded_case(finger, muscles, default_box):
    return _solve(finger, muscles, nodes=21, guess_activation=GA, target_box_m=default_box,
                  joint_bounds={"dip": DIP_BOUND})


@pytest.fixture(scope="module")
def rest_muscles(finger):
    return _two_extensor_muscles(finger)


@pytest.fixture(scope="module")
def rest_case(finger, rest_muscles):
    # extensors at 0.2 in the guess: IPOPT converges robustly from there (from 0.05 the
    # outcome flips between success and a locally infeasible point on changes of 1e-8 m
    # in the muscle's tendon length)
    # 8 ms: in 4 ms (21 nodes) the finger cannot stop within the box unless its CCs
    # shorten past v_max with the force balance's regularised branch pushing (the branch
    # once scaled with the activation; IPOPT now reports 4 ms and 6 ms infeasible)
    ga = (0.3, 0.3, 0.2, 0.2)
    box = _box(_guess(finger, rest_muscles, 41, ga).fingertip_m[20])
    return _solve(finger, rest_muscles, nodes=41, guess_activation=ga, target_box_m=box,
                  rest_to_rest=True)


@pytest.fixture(scope="module")
def tiny_box(finger, muscles):
    return _box(_guess(finger, muscles, 6, GA).fingertip_m[-1])


@pytest.fixture(scope="module")
def cli_grasp():
    """The bundled grasp at 11 nodes over its 0.05 s, to its own target box (given as
    ``--target``): the problem the CLI test solves and the compiled-function tests build.

    The key of the compiled stage functions follows the objective, normalised by the
    duration, and not the nodes, box or guess: every grasp of 0.05 s (the one
    ``tests/scripts/test_diagnose_curvature.py`` diagnoses too) loads what the first of
    them compiled, once per run. Tests of such a grasp that need no compiled functions
    build it with ``compile=False``: the quick subset (``-m "not slow"``) compiles none.
    """
    grasp = mf.load_problem("grasp")
    target = grasp.terms_of(FrameTarget)[0]  # an x-z box
    (x0, z0), (x1, z1) = target.lower_m, target.upper_m
    return dict(nodes=11, dt_s=grasp.horizon.duration_s / 10, target_box_m=(x0, x1, z0, z1))


@pytest.fixture(scope="module")
def tiny_case(finger, muscles, tiny_box):
    return _solve(finger, muscles, nodes=6, guess_activation=GA, target_box_m=tiny_box)


CASES = ("default_case", "paper_case", "bounded_case", "rest_case")


# the rest-to-rest case solves 41 nodes (5-7 s): its tests are slow
@pytest.fixture(params=[pytest.param(c, marks=pytest.mark.slow) if c == "rest_case" else c
                        for c in CASES])
def case(request):
    return request.getfixturevalue(request.param)


# --------------------------------------------------------------------------------------
# solves and their verification
# --------------------------------------------------------------------------------------
def test_solved_and_verified(case):
    oc, sol = case
    s = sol.summary()
    assert sol.status == "Solve_Succeeded", s
    assert sol.success is True and s["success"] is True
    assert s["in_target"] is True
    assert s["del_residual_max"] < 1e-8
    assert s["unit_norm_error"] < 1e-12
    assert s["resim_converged"] is True
    assert s["resim_gap_m"] < 1e-6
    # the model error (ten times finer, published curves) is reported, finite
    assert s["resim_fine_converged"] is True and math.isfinite(s["resim_fine_gap_m"])
    assert s["joint_bounds_ok"] is True
    assert 0 < sol.iterations < sol.problem.solver.max_iter
    assert s["verification_ok"] is True
    assert math.isfinite(sol.objective) and sol.objective > 0
    assert SUMMARY_KEYS <= set(s)
    json.dumps(s)  # JSON-ready as it is


@pytest.mark.parametrize("name", ["default_case", "paper_case"])
def test_objective_below_guess(request, name):
    _, sol = request.getfixturevalue(name)
    assert sol.objective < sol.initial_objective


def test_paper_guess_is_flexors_fully_active(paper_case, muscles):
    _, sol = paper_case
    assert muscles.names == ("MFDP", "MFDS", "MED")
    expect = [1.0, 1.0, muscles.muscles[2].hill.a0]
    np.testing.assert_allclose(sol.guess.activation, np.tile(expect, (21, 1)))
    assert sol.objective < 0.5 * sol.initial_objective


def test_independent_recheck(case):
    """Recompute the constraints from the returned trajectory with a fresh
    DiscreteMechanics (no use of the solver's verification)."""
    oc, sol = case
    traj, p = sol.trajectory, sol.problem
    model, mus = oc.model, oc.muscles
    dm = DiscreteMechanics(SymbolicModel(model.pin), mus, smooth=p.muscle.smooth)
    h, n = p.horizon.dt_s, p.horizon.nodes
    Q, L, V, A = traj.q.T, traj.dl_cc_m.T, traj.v_cc_m_s.T, traj.activation.T
    assert Q.shape == (model.nq, n) and A.shape == (len(mus), n)
    assert np.allclose(traj.t_s, h * np.arange(n))
    # momentum scale: h times the largest gravity + muscle torque at the start
    data = model.pin.createData()
    g0 = pin.computeGeneralizedGravity(model.pin, data, model.neutral())
    tau = np.max(np.abs(g0)) + sum(m.hill.f_im_n * np.max(np.abs(a)) for m, a in
                                   zip(mus.muscles, mus.moment_arms(model.neutral()),
                                       strict=True))
    p_scale = h * tau
    # start: the neutral posture, at rest (discrete Legendre transform), isometric muscles
    np.testing.assert_allclose(Q[:, 0], model.neutral(), atol=1e-14)
    p0 = np.asarray(dm.momentum_left(Q[:, 0], Q[:, 1], L[:, 0], h)).ravel()
    assert np.max(np.abs(p0)) < 1e-8 * p_scale
    assert np.max(np.abs(V[:, 0])) < 1e-12
    # forced DEL (eq. 8) at every interior node
    r = np.asarray(dm.del_residual.map(n - 2)(Q[:, :-2], Q[:, 1:-1], Q[:, 2:], L[:, 1:-1], h))
    assert np.max(np.abs(r)) < 1e-8 * p_scale
    # muscle force balance (13) at every node, the CC rule on every interval
    fb = np.asarray(dm.force_balance.map(n)(Q, L, V, A))
    assert np.max(np.abs(fb)) < 1e-8
    vmax = np.array([abs(m.hill.v_max_m_s) for m in mus.muscles])[:, None]
    if p.muscle.rule == "trapezoid":
        tr = np.asarray(dm.trapezoid.map(n - 1)(L[:, :-1], L[:, 1:], V[:, :-1], V[:, 1:], h))
    else:  # backward Euler
        tr = ((L[:, 1:] - L[:, :-1]) / h - V[:, 1:]) / vmax
    assert np.max(np.abs(tr)) < 1e-8
    # activations in [A0, 1] (IPOPT's bound relaxation) and at most h / tau per step
    a0 = np.array([m.hill.a0 for m in mus.muscles])[:, None]
    assert np.all(A >= a0 - BOUND_TOL) and np.all(A <= 1.0 + BOUND_TOL)
    if p.muscle.rate_limit:
        lim = h / np.array([m.hill.tau_s for m in mus.muscles])[:, None]
        assert np.all(np.abs(np.diff(A, axis=1)) <= lim + BOUND_TOL)
    # the MCP quaternion stays unit (the variables live on the group)
    assert np.max(np.abs(np.linalg.norm(Q[:4], axis=0) - 1.0)) < 1e-12
    # the target, from Pinocchio's kinematics of the final configuration
    fid = model.frame_id(model.fingertip_frame)
    pin.framesForwardKinematics(model.pin, data, Q[:, -1])
    tip = data.oMf[fid].translation
    np.testing.assert_allclose(tip, traj.fingertip_m[-1], atol=1e-12)
    (target,) = p.terms_of(FrameTarget)
    assert target.components == "xz"
    (x0, z0), (x1, z1) = target.lower_m, target.upper_m
    assert x0 - BOUND_TOL <= tip[0] <= x1 + BOUND_TOL
    assert z0 - BOUND_TOL <= tip[2] <= z1 + BOUND_TOL
    # joint bounds at every node after the start
    for name, (lo, hi) in _joint_bounds(model, p).items():
        ang = np.array([_joint_angle(model, name, q) for q in traj.q[1:]])
        assert np.all(ang >= lo - BOUND_TOL) and np.all(ang <= hi + BOUND_TOL), name
    # objective: trapezoidal integral of sum F_MTC^2, plus the 1 % activation term
    f = np.asarray(dm.tension.map(n)(Q, L))
    np.testing.assert_allclose(f.T, traj.f_mtc_n, rtol=1e-12, atol=1e-14)
    w = np.ones(n)
    w[0] = w[-1] = 0.5
    j_forces = h * np.sum(w * np.sum(f**2, axis=0))
    j_act = h * np.sum(w * np.sum(A**2, axis=0))
    s = sol.summary()
    assert s["objective_weights"] == {"forces": 1.0, "activations": 0.01}
    assert s["objective_terms"]["forces"] == pytest.approx(j_forces, rel=1e-10)
    assert s["objective_terms"]["activations"] == pytest.approx(j_act, rel=1e-10)
    assert sol.objective == pytest.approx(j_forces + 0.01 * j_act, rel=1e-10)


def test_joint_bound_is_active(bounded_case, default_case, finger):
    _, sol = bounded_case
    _, free = default_case
    dip_free = free.trajectory.q[:, finger.pin.joints[finger.pin.getJointId("dip")].idx_q]
    dip = sol.trajectory.q[:, finger.pin.joints[finger.pin.getJointId("dip")].idx_q]
    assert dip_free.max() > DIP_BOUND[1] + 0.01  # without the bound the optimum goes beyond
    assert dip.max() == pytest.approx(DIP_BOUND[1], abs=1e-7)  # with it, it is active
    assert np.all(dip[1:] <= DIP_BOUND[1] + BOUND_TOL)
    assert np.all(dip[1:] >= DIP_BOUND[0] - BOUND_TOL)
    assert sol.summary()["joint_bounds_violation_max"] <= BOUND_TOL
    assert sol.objective > free.objective  # the bound costs something


@pytest.mark.slow
def test_rest_to_rest_final_momentum_zero(rest_case, default_case):
    """Rest-to-rest: zero discrete momentum p+_N at the last node.

    On a finger with a second extensor (inserting on the middle phalanx). With the bundled
    three muscles the rest-to-rest grasp is infeasible, whatever the horizon: the moment
    arms are constant (pulleys), MED's PIP/DIP ratio is 3.5/2.5 = 1.4 while MFDP's is
    9.8/6.5 > 1.4 and MFDS has no DIP arm, so the generalised force combination
    ``Q_pip - 1.4 Q_dip`` of the muscles is never negative and gravity's is positive: the
    momentum combination ``p_pip - 1.4 p_dip`` grows from rest (up to the small
    velocity-dependent terms) and does not return to zero (IPOPT reports
    Infeasible_Problem_Detected on every instance tried, 2 to 50 ms horizons).
    """
    oc, sol = rest_case
    p = sol.problem
    traj = sol.trajectory
    dm = DiscreteMechanics(SymbolicModel(oc.model.pin), oc.muscles, smooth=p.muscle.smooth)
    pn = np.asarray(dm.momentum_right(traj.q[-2], traj.q[-1], traj.dl_cc_m[-1],
                                      p.horizon.dt_s)).ravel()
    p_scale = sol.verification.momentum_scale
    assert np.max(np.abs(pn)) < 1e-8 * p_scale
    assert sol.summary()["final_momentum_max_rel"] < 1e-8
    np.testing.assert_allclose(traj.p[-1], pn, atol=1e-18)
    # it moved in between, and a free final momentum is not zero
    assert np.max(np.abs(traj.p)) > 0.1 * p_scale
    assert default_case[1].summary()["final_momentum_max_rel"] > 0.1


# --------------------------------------------------------------------------------------
# derivatives handed to IPOPT
# --------------------------------------------------------------------------------------
@pytest.fixture(scope="module", params=[False, True], ids=["positions", "momenta"])
def nlp_parts(finger, muscles, request):
    # every kind of constraint present: rest at both ends, joint bounds, target, rate limit;
    # the skeleton's constraints as eq. (8) or as the two Legendre transforms per step
    problem = grasp_problem(nodes=6, dt_s=DT, guess_activation=GA, rest_to_rest=True,
                            joint_bounds="model", print_level=0, compile=False,
                            momenta=request.param)
    oc = DMOCC(finger, muscles, problem)
    x0, par = oc.start_point(*oc.initial_guess())
    rng = np.random.default_rng(20240611)
    xp = x0 + 1e-3 * rng.standard_normal(x0.size)  # off the guess and off the x-z plane
    lam_f = 0.7
    lam_g = rng.standard_normal(oc.nlp.ng)
    return oc, xp, par, lam_f, lam_g


def test_every_constraint_family_present(nlp_parts):
    oc = nlp_parts[0]
    names = [b.name for b in oc.tr.blocks]
    if oc.tr.momenta:  # the start and final rest are bounds on p_0 and p_N
        assert names == ["legendre", "momentum_balance", "trapezoid", "force_balance",
                         "activation_rate", "target_0_fingertip", "joint_bounds"]
    else:
        assert names == ["start_momentum", "del", "trapezoid", "force_balance",
                         "activation_rate", "final_rest", "target_0_fingertip",
                         "joint_bounds"]
    assert oc.nlp.ng == sum(b.m * b.count for b in oc.tr.blocks)


def test_jacobian_matches_finite_differences(nlp_parts):
    oc, xp, par, _, _ = nlp_parts
    fns = oc.nlp
    g_val, J = fns.jac_g(xp, par)
    J = np.asarray(ca.densify(J))
    G = fns.g
    np.testing.assert_allclose(np.asarray(g_val), np.asarray(G(xp, par)), rtol=0, atol=1e-13)
    eps = 1e-6
    fd = np.empty_like(J)
    for k in range(xp.size):
        e = np.zeros(xp.size)
        e[k] = eps
        fd[:, k] = (np.asarray(G(xp + e, par)) - np.asarray(G(xp - e, par))).ravel() / (2 * eps)
    scale = np.max(np.abs(J))
    assert np.max(np.abs(J - fd)) < 1e-8 * scale
    x, p = fns.x, fns.p
    auto = np.asarray(ca.densify(ca.Function("Ja", [x, p], [ca.jacobian(G(x, p), x)])(xp, par)))
    assert np.max(np.abs(J - auto)) < 1e-12 * scale
    # no densified blocks: the Jacobian's pattern is CasADi's structural one
    sp_auto = ca.Function("Js", [x, p], [ca.jacobian(G(x, p), x)]).sparsity_out(0)
    assert fns.nnz_jac == sp_auto.nnz()
    # the objective gradient handed to IPOPT
    f_val, grad = fns.grad_f(xp, par)
    grad = np.asarray(grad).ravel()
    fdf = np.array([(float(fns.f(xp + e, par)) - float(fns.f(xp - e, par))) / (2 * eps)
                    for e in np.eye(xp.size) * eps])
    assert float(f_val) == pytest.approx(float(fns.f(xp, par)), rel=1e-14)
    assert np.max(np.abs(grad - fdf)) < 1e-7 * max(1.0, np.max(np.abs(grad)))


def test_hessian_matches_finite_differences(nlp_parts):
    oc, xp, par, lam_f, lam_g = nlp_parts
    fns = oc.nlp
    x, p = fns.x, fns.p
    ng = fns.ng
    lf, lg = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", ng)
    lag = lf * fns.f(x, p) + ca.dot(lg, fns.g(x, p))
    grad_l = ca.Function("gL", [x, p, lf, lg], [ca.gradient(lag, x)])  # CasADi's reverse mode
    auto_h = ca.Function("Ha", [x, p, lf, lg], [ca.hessian(lag, x)[0]])

    def stage_h(lam_f_, lam_g_):
        upper = np.asarray(ca.densify(fns.hess_lag(xp, par, lam_f_, lam_g_)))
        assert np.max(np.abs(np.tril(upper, -1))) == 0.0  # upper triangle, as IPOPT wants
        return upper + np.triu(upper, 1).T

    H = stage_h(lam_f, lam_g)
    eps = 1e-6
    fd = np.empty_like(H)
    for k in range(xp.size):
        e = np.zeros(xp.size)
        e[k] = eps
        fd[:, k] = (np.asarray(grad_l(xp + e, par, lam_f, lam_g))
                    - np.asarray(grad_l(xp - e, par, lam_f, lam_g))).ravel() / (2 * eps)
    fd = 0.5 * (fd + fd.T)
    auto = np.asarray(ca.densify(auto_h(xp, par, lam_f, lam_g)))
    scale = np.max(np.abs(auto))
    assert np.max(np.abs(auto - fd)) < 1e-6 * scale  # the reference itself is consistent
    # which constraint family (or the objective) is off, for the message
    wrong = []
    for b in oc.tr.blocks:
        r0, r1 = b.row0, b.row0 + b.m * b.count
        lg_b = np.zeros(ng)
        lg_b[r0:r1] = lam_g[r0:r1]
        d = np.max(np.abs(stage_h(0.0, lg_b)
                          - np.asarray(ca.densify(auto_h(xp, par, 0.0, lg_b)))))
        if d > 1e-8 * scale:
            wrong.append(f"{b.name}: {d:.3g}")
    d = np.max(np.abs(stage_h(lam_f, np.zeros(ng))
                      - np.asarray(ca.densify(auto_h(xp, par, lam_f, np.zeros(ng))))))
    if d > 1e-8 * scale:
        wrong.append(f"objective: {d:.3g}")
    err_fd, err_auto = np.max(np.abs(H - fd)), np.max(np.abs(H - auto))
    assert err_fd < 1e-6 * scale and err_auto < 1e-8 * scale, (
        f"stage Hessian off by {err_fd:.3g} (finite differences) / {err_auto:.3g} (CasADi) "
        f"of {scale:.3g}; families: {', '.join(wrong)}")
    # the objective-only (Gauss-Newton) Hessian is the lam_g = 0 part
    go = np.asarray(ca.densify(fns.hess_objective(xp, par, lam_f, lam_g)))
    np.testing.assert_allclose(go + np.triu(go, 1).T, stage_h(lam_f, np.zeros(ng)), rtol=0,
                               atol=1e-12 * scale)


@pytest.mark.parametrize("rule, passive, momenta, elastic", [
    ("backward_euler", False, False, "forcing"), ("trapezoid", True, False, "forcing"),
    ("backward_euler", True, True, "forcing"), ("backward_euler", False, False, "potential"),
    ("backward_euler", True, True, "potential")])
def test_hessian_terms_add_up_to_their_families(finger, muscles, rule, passive, momenta,
                                                elastic):
    """The terms a family's second derivatives are taken of (``Block.parts``: the DEL's
    slot derivatives of one step in the increment form and the muscles' generalised force
    at its node, the CC rule's node terms) add up to its rows, and the Hessian assembled
    from them window by window equals CasADi's automatic Hessian of the Lagrangian of the
    literal rows to round-off; with the paper's rule (22) and passive joints (whose damping
    forces are inside the slot derivatives), and with the muscles' springs in L_d (the
    slot derivatives then carry them and the balance sits at each interval's midpoint)."""
    if passive:
        muscles = muscles.with_passive(mf.load_passive(finger, "finger"))
        assert muscles.passive.damped
    problem = grasp_problem(nodes=6, dt_s=DT, guess_activation=GA, rest_to_rest=True,
                            joint_bounds="model", muscle_rule=rule, print_level=0,
                            compile=False, momenta=momenta, elastic=elastic)
    oc = DMOCC(finger, muscles, problem)
    x0, par = oc.start_point(*oc.initial_guess())
    rng = np.random.default_rng(314)
    nw, nq = oc.tr.nw, oc.tr.nq
    refs = par[:-1].reshape(-1, nq)
    with_parts = [b for b in oc.tr.blocks if b.parts]
    assert [b.name for b in with_parts] == (["legendre", "momentum_balance", "trapezoid"]
                                            if momenta else ["del", "trapezoid"])
    for b in with_parts:
        for _ in range(3):
            w = [x0[k * nw:(k + 1) * nw] + 1e-2 * rng.standard_normal(nw)
                 for k in range(b.span)]
            r = [refs[k] for k in range(b.span)]
            rows = np.asarray(b.fn(*w, *r, DT)).ravel()
            total = sum(np.asarray(p.fn(*w[p.offset:p.offset + p.span],
                                        *r[p.offset:p.offset + p.span], DT)).ravel()
                        for p in b.parts)
            np.testing.assert_allclose(total, rows, rtol=0,
                                       atol=1e-13 * max(1.0, np.max(np.abs(rows))))
    fns = oc.nlp
    x, p = fns.x, fns.p
    lf, lg = ca.MX.sym("lf"), ca.MX.sym("lg", fns.ng)
    lag = lf * fns.f(x, p) + ca.dot(lg, fns.g(x, p))
    auto_h = ca.Function("Ha", [x, p, lf, lg], [ca.triu(ca.hessian(lag, x)[0])])
    for _ in range(2):
        xp = x0 + 1e-3 * rng.standard_normal(x0.size)
        lam_g = rng.standard_normal(fns.ng)
        ours = np.asarray(ca.densify(fns.hess_lag(xp, par, 0.7, lam_g)))
        ref = np.asarray(ca.densify(auto_h(xp, par, 0.7, lam_g)))
        assert np.max(np.abs(ours - ref)) < 1e-12 * np.max(np.abs(ref))


# the grasp of cli_grasp: compiled by whichever of the tests using it runs first (40-90 s
# cold), loaded by the others and by tests/scripts/test_diagnose_curvature.py
@pytest.mark.slow
def test_compiled_functions_match_the_virtual_machine(finger, muscles, cli_grasp):
    """The compiled stage functions give bit for bit what CasADi's virtual machine gives
    (the default grasp's options: the same libraries the main job and the CLI test load)."""
    if not has_compiler():
        pytest.skip("no C compiler")
    kw = cli_grasp
    vm = DMOCC(finger, muscles, grasp_problem(compile=False, **kw))
    comp = DMOCC(finger, muscles, grasp_problem(compile=True, **kw))
    assert comp.compiled is True and vm.compiled is False
    x0, par = vm.start_point(*vm.initial_guess())
    rng = np.random.default_rng(7)
    xp = x0 + 1e-3 * rng.standard_normal(x0.size)
    lam_g = rng.standard_normal(vm.nlp.ng)
    for name, args in (("jac_g", (xp, par)), ("grad_f", (xp, par)),
                       ("hess_lag", (xp, par, 0.7, lam_g))):
        a = getattr(vm.nlp, name)(*args)
        b = getattr(comp.nlp, name)(*args)
        for u, v in zip(a if isinstance(a, (list, tuple)) else [a],
                        b if isinstance(b, (list, tuple)) else [b], strict=True):
            assert np.array_equal(np.asarray(ca.densify(u)), np.asarray(ca.densify(v))), name
    # and the same solve: identical iterates, so identical iteration counts and optimum
    s_vm, s_comp = vm.solve(), comp.solve()
    assert s_vm.iterations == s_comp.iterations
    assert np.array_equal(s_vm.trajectory.q, s_comp.trajectory.q)


@pytest.mark.slow
def test_warm_build_loads_the_stage_functions_without_differentiating(finger, muscles,
                                                                       cli_grasp, monkeypatch):
    """A second build of the same problem finds its compiled stage functions by their
    definition key: nothing is differentiated, and the functions are those of the VM."""
    if not has_compiler():
        pytest.skip("no C compiler")
    kw = cli_grasp
    DMOCC(finger, muscles, grasp_problem(compile=True, **kw))  # cached (cold: compiled)
    vm = DMOCC(finger, muscles, grasp_problem(compile=False, **kw))
    other = DMOCC(finger, muscles, grasp_problem(compile=False, activation_regularization=0.02,
                                                 **kw))

    def refuse(tr):
        raise AssertionError("a warm build differentiated the stage functions")

    monkeypatch.setattr(assembly, "stage_derivatives", refuse)
    warm = DMOCC(finger, muscles, grasp_problem(compile=True, **kw))
    assert warm.compiled is True
    x0, par = vm.start_point(*vm.initial_guess())
    for name in ("jac_g", "grad_f"):
        for u, v in zip(getattr(vm.nlp, name)(x0, par), getattr(warm.nlp, name)(x0, par),
                        strict=True):
            assert np.array_equal(np.asarray(ca.densify(u)), np.asarray(ca.densify(v))), name
    # the key follows what defines the functions: another objective weight, another key
    assert stage_key(other.tr) != stage_key(vm.tr) and stage_key(vm.tr) == stage_key(warm.tr)


# --------------------------------------------------------------------------------------
# reproducibility, failures, interruption
# --------------------------------------------------------------------------------------
def test_reproducible(tiny_case, finger, muscles, tiny_box):
    _, first = tiny_case
    assert first.success
    _, again = _solve(finger, muscles, nodes=6, guess_activation=GA, target_box_m=tiny_box)
    assert again.objective == first.objective
    assert again.iterations == first.iterations
    for name in ("q", "dl_cc_m", "v_cc_m_s", "activation"):
        assert np.array_equal(getattr(again.trajectory, name), getattr(first.trajectory, name))


def test_previous_solution_as_guess(finger, muscles, tiny_box, tmp_path):
    """A solution.npz as the guess returns the same optimum (the objective's weights and
    scales do not depend on the guess)."""
    kw = dict(nodes=6, guess_activation=GA, target_box_m=tiny_box)
    _, first = _solve(finger, muscles, **kw)
    assert first.success
    path = first.trajectory.save(tmp_path / "solution.npz")
    _, warm = _solve(finger, muscles, guess=path, **kw)
    assert warm.success, warm.summary()
    np.testing.assert_allclose(warm.guess.q, first.trajectory.q, atol=1e-12)
    assert warm.objective == pytest.approx(first.objective, rel=1e-6)
    np.testing.assert_allclose(warm.trajectory.fingertip_m[-1], first.trajectory.fingertip_m[-1],
                               atol=1e-7)
    with pytest.raises(mf.errors.MuscleFingerError):
        DMOCC(finger, muscles, grasp_problem(nodes=6, dt_s=DT, target_box_m=tiny_box,
                                             compile=False, guess=tmp_path / "missing.npz")
              ).initial_guess()


def test_unreachable_target_is_no_success(finger, muscles):
    _, sol = _solve(finger, muscles, nodes=6, guess_activation=GA,
                    target_box_m=(0.2, 0.21, -0.01, 0.0), max_iter=150)
    s = sol.summary()
    assert sol.success is False and s["success"] is False
    assert sol.status != "Solve_Succeeded"
    assert s["in_target"] is False
    assert sol.trajectory.q.shape == (6, finger.nq)  # the last iterate is still returned
    json.dumps(s)


def test_interrupt_keeps_last_iterate(finger, muscles, tiny_box, monkeypatch):
    class StopAfterThree(solver_mod._IterationCallback):
        def eval(self, arg):
            super().eval(arg)  # records the iterate
            if self.iterations >= 3:
                self.stop = True
            return [1 if self.stop else 0]

    monkeypatch.setattr(solver_mod, "_IterationCallback", StopAfterThree)
    oc, sol = _solve(finger, muscles, nodes=6, guess_activation=GA, target_box_m=tiny_box)
    assert sol.status == "Interrupted_By_User"
    assert sol.success is False
    assert sol.iterations <= 3
    traj = sol.trajectory
    assert traj.q.shape == (6, finger.nq) and np.all(np.isfinite(traj.q))
    assert np.max(np.abs(traj.q - sol.guess.q)) > 0  # an iterate, not the guess
    np.testing.assert_allclose(traj.q[0], finger.neutral(), atol=1e-14)
    assert np.max(np.abs(np.linalg.norm(traj.q[:, :4], axis=1) - 1.0)) < 1e-12
    json.dumps(sol.summary())


# --------------------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("nodes", [1, 2])
def test_too_few_nodes(nodes):
    with pytest.raises(OCPError, match="nodes") as exc:
        grasp_problem(nodes=nodes)
    assert exc.value.field == "horizon.nodes" and exc.value.value == nodes


@pytest.mark.parametrize("box", [(0.05, 0.05, -0.06, -0.05), (0.06, 0.05, -0.06, -0.05),
                                 (0.045, 0.055, -0.05, -0.06)])
def test_empty_box(box):
    with pytest.raises(OCPError, match="empty") as exc:
        grasp_problem(target_box_m=box)
    assert exc.value.field.startswith("target")


def test_bad_box_values():
    with pytest.raises(OCPError):
        grasp_problem(target_box_m=(0.0, float("nan"), 0.0, 1.0))
    with pytest.raises(OCPError):
        grasp_problem(target_box_m=(0.0, 1.0, 0.0))
    with pytest.raises(OCPError, match="dt"):
        grasp_problem(dt_s=0.0)
    with pytest.raises(OCPError, match="compile"):
        grasp_problem(compile="no")
    with pytest.raises(OCPError, match="max_iter"):
        grasp_problem(max_iter="100")
    with pytest.raises(OCPError, match="activation_regularization"):
        grasp_problem(activation_regularization=float("nan"))
    with pytest.raises(OCPError, match="did you mean 'mu_strategy'"):
        grasp_problem(ipopt_options={"mu_stratgy": "adaptive"})


def test_unknown_objective_suggests():
    with pytest.raises(UnknownNameError) as exc:
        grasp_problem(objective="forcse")
    assert exc.value.suggestion == "forces"
    assert "did you mean 'forces'" in str(exc.value)


def test_cli_bad_nodes(tmp_path):
    out = subprocess.run([sys.executable, "-m", "musclefinger.cli", "solve", "grasp",
                          "--nodes", "1", "--out", str(tmp_path / "x"), "--quiet"],
                         capture_output=True, text=True, cwd=tmp_path, timeout=300, check=False)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "nodes" in lines[0]
    assert "Traceback" not in out.stderr
    assert not (tmp_path / "x").exists()


# --------------------------------------------------------------------------------------
# objectives
# --------------------------------------------------------------------------------------
def _node():
    return Node(q=ca.DM([0.0, 0.0, 0.0, 1.0, 0.2, 0.1]), dl_cc_m=ca.DM([1e-3, -2e-3, 0.5e-3]),
                v_cc_m_s=ca.DM([-0.01, 0.02, 0.0]), act=ca.DM([0.2, 0.5, 0.05]),
                f_mtc_n=ca.DM([1.2, 0.4, 2.0]), f_im_n=ca.DM([2.4, 2.4, 2.0]),
                pcsa_m2=ca.DM([1e-5, 2e-5, 4e-5]))


@pytest.mark.parametrize("name, expect", [
    ("forces", 1.2**2 + 0.4**2 + 2.0**2),
    ("activations", 0.2**2 + 0.5**2 + 0.05**2),
    ("stress", (1.2 / 1e-5)**2 + (0.4 / 2e-5)**2 + (2.0 / 4e-5)**2),
    ("weighted", (1.2 / 2.4)**2 + (0.4 / 2.4)**2 + (2.0 / 2.0)**2 + 0.2**2 + 0.5**2 + 0.05**2),
])
def test_builtin_objectives_closed_form(name, expect):
    assert name in objective_names()
    obj = get_objective(name)
    assert obj.name == name and obj.description
    assert float(obj.integrand(_node())) == pytest.approx(expect, rel=1e-14)


def test_weighted_builder():
    obj = weighted({"forces": 0.5, "activations": 2.0})
    expect = 0.5 * (1.2**2 + 0.4**2 + 2.0**2) + 2.0 * (0.2**2 + 0.5**2 + 0.05**2)
    assert float(obj.integrand(_node())) == pytest.approx(expect, rel=1e-14)
    assert "forces" in obj.name and "activations" in obj.name
    with pytest.raises(ParameterError):
        weighted({})
    with pytest.raises(UnknownNameError):
        weighted({"forcse": 1.0})


def test_register_existing_name_raises():
    with pytest.raises(ParameterError, match="exists"):
        register_objective("forces", lambda n: 0 * ca.sumsqr(n.act))
    assert float(get_objective("forces").integrand(_node())) == pytest.approx(5.6)
    with pytest.raises(ParameterError):
        register_objective("", lambda n: n.act[0])
    with pytest.raises(ParameterError):
        register_objective("not_callable", 3.0)
    assert "not_callable" not in objective_names()


@pytest.fixture
def extensor_objective():
    name = "test_extensor_force"
    obj = register_objective(name, lambda n: n.f_mtc_n[2] ** 2, "MED force squared [N^2]")
    try:
        yield obj
        with pytest.raises(ParameterError):
            register_objective(name, lambda n: n.f_mtc_n[2] ** 2)
        register_objective(name, lambda n: n.f_mtc_n[2] ** 2, replace=True)
    finally:
        if name in objective_names():
            obj_mod.unregister_objective(name)
    assert name not in objective_names()
    with pytest.raises(ParameterError, match="built in"):
        obj_mod.unregister_objective("forces")


def test_user_objective_by_name(extensor_objective, tiny_case, finger, muscles, tiny_box):
    _, base = tiny_case
    oc, sol = _solve(finger, muscles, nodes=6, guess_activation=GA, target_box_m=tiny_box,
                     objective="test_extensor_force")
    s = sol.summary()
    assert sol.success, s
    assert s["objective_weights"] == {"test_extensor_force": 1.0, "activations": 0.01}
    h = DT
    w = np.array([0.5, 1, 1, 1, 1, 0.5])

    def med(t):
        return h * np.sum(w * t.f_mtc_n[:, 2] ** 2)

    def flexors(t):
        return h * np.sum(w * np.sum(t.f_mtc_n[:, :2] ** 2, axis=1))

    assert s["objective_terms"]["test_extensor_force"] == pytest.approx(med(sol.trajectory),
                                                                       rel=1e-10)
    # a different optimum: less extensor force, paid for by the flexors it no longer counts
    assert med(sol.trajectory) < med(base.trajectory) * (1 - 1e-3)
    assert flexors(sol.trajectory) > flexors(base.trajectory)


def test_vector_objective_rejected(finger, muscles, tiny_box):
    register_objective("test_vector", lambda n: n.act)
    try:
        problem = grasp_problem(nodes=6, dt_s=DT, guess_activation=GA, target_box_m=tiny_box,
                                objective="test_vector", print_level=0)
        with pytest.raises(OCPError, match="scalar"):
            DMOCC(finger, muscles, problem)
    finally:
        obj_mod.unregister_objective("test_vector")


def test_grasp_objective_is_a_registered_name():
    """grasp_problem registers nothing: a Python objective is registered by its user."""
    before = objective_names()
    with pytest.raises(OCPError, match="registered objective"):
        grasp_problem(objective=Objective("vector", lambda n: n.act))
    assert objective_names() == before


# --------------------------------------------------------------------------------------
# the command line end to end
# --------------------------------------------------------------------------------------
@pytest.mark.slow
def test_cli_solve_grasp(tmp_path, finger, cli_grasp):
    box = cli_grasp["target_box_m"]
    out_dir = tmp_path / "grasp"
    out = subprocess.run(
        [sys.executable, "-m", "musclefinger.cli", "solve", "grasp", "--nodes",
         str(cli_grasp["nodes"]), "--dt", repr(cli_grasp["dt_s"]), "--target",
         *(repr(v) for v in box), "--out", str(out_dir), "--quiet",
         "--no-html"], capture_output=True, text=True, cwd=tmp_path, timeout=600, check=False)
    assert "Traceback" not in out.stderr, out.stderr
    summary = json.loads((out_dir / "summary.json").read_text())
    assert out.returncode == (0 if summary["success"] else 1), out.stdout + out.stderr
    assert summary["success"] is True and summary["status"] == "Solve_Succeeded"
    assert SUMMARY_KEYS <= set(summary)
    assert summary["nodes"] == 11 and summary["dt"] == cli_grasp["dt_s"]
    assert summary["objective_weights"] == {"forces": 1.0, "activations": 0.01}
    assert summary["in_target"] is True and summary["del_residual_max"] < 1e-8
    for name in ("solution.npz", "summary.json", "fingertip.png", "muscles.png"):
        assert (out_dir / name).stat().st_size > 0, name
        assert name in summary["files"]
    assert not (out_dir / "animation.html").exists()
    traj = Trajectory.load(out_dir / "solution.npz")
    assert traj.q.shape == (11, finger.nq)
    np.testing.assert_allclose(traj.fingertip_m[-1], summary["fingertip_final"], rtol=0,
                               atol=1e-15)
    x0, x1, z0, z1 = box
    tip = summary["fingertip_final"]
    assert x0 - BOUND_TOL <= tip[0] <= x1 + BOUND_TOL and z0 - BOUND_TOL <= tip[2] <= z1 + BOUND_TOL


# --------------------------------------------------------------------------------------
# torque-driven problems against an independent direct collocation
# --------------------------------------------------------------------------------------
def _swingup(which: str, nodes: int):
    if which == "cartpole":
        T, torques, qT = 2.0, (TorqueActuator("slider", -20.0, 20.0),), (0.0, math.pi)
    else:
        T, qT = 1.0, (math.pi, 0.0)
        torques = (TorqueActuator("shoulder", -20.0, 20.0), TorqueActuator("elbow", -20.0, 20.0))
    return Problem(model=which, torques=torques, horizon=Horizon(nodes, T / (nodes - 1)),
                   terms=(FinalConfiguration(qT), FinalRest(), JointBounds("model")),
                   objective={"torques": 1.0}, guess=Guess("interpolate"),
                   solver=mf.SolverOptions(compile=False), name=f"{which}_{nodes}")


@pytest.fixture(scope="module")
def swingups():
    out = {}
    for which, nodes in (("double_pendulum", 51), ("double_pendulum", 101),
                         ("double_pendulum", 201), ("cartpole", 201), ("cartpole", 401)):
        out[which, nodes] = mf.solve_problem(_swingup(which, nodes))
    return out


@pytest.mark.parametrize("key", [("double_pendulum", 51), ("double_pendulum", 101),
                                 ("double_pendulum", 201), ("cartpole", 201),
                                 ("cartpole", 401)])
def test_swingup_solved_and_verified(swingups, key):
    sol = swingups[key]
    s = sol.summary()
    assert sol.status == "Solve_Succeeded" and sol.success, s
    assert s["del_residual_max"] < 1e-8
    assert s["final_momentum_max_rel"] < 1e-8  # rest at the end
    assert s["final_configuration_error"] < 1e-8
    assert s["restoration_iterations"] == 0
    # the torques respect their bounds; the cart-pole's hinge carries none
    lo, hi = -20.0 - 1e-6, 20.0 + 1e-6
    assert np.all(sol.torques >= lo) and np.all(sol.torques <= hi)
    assert sol.torques.shape == (key[1], 1 if key[0] == "cartpole" else 2)
    json.dumps(s)


def test_swingup_objective_converges_to_the_collocation_reference(swingups):
    """DMOCC is second order in h: the objective's error against the converged direct
    collocation (Hermite-Simpson, refined to 640 intervals) falls about fourfold per halving
    of the step, and the Richardson extrapolation of the DMOCC values agrees with the
    reference to 1e-4."""
    import reference_ocp as ref

    for which, nodes in (("double_pendulum", (51, 101, 201)), ("cartpole", (201, 401))):
        j_ref = ref.REFERENCE_OBJECTIVES[which]["converged"]
        js = [swingups[which, n].objective for n in nodes]
        errs = [abs(j - j_ref) for j in js]
        for a, b in zip(errs, errs[1:], strict=False):
            assert 2.5 < a / b < 6.0, (which, js, j_ref)
        rich = js[-1] + (js[-1] - js[-2]) / 3.0
        assert abs(rich - j_ref) < 1e-4 * j_ref, (which, js, rich, j_ref)
        assert errs[-1] < 2e-3 * j_ref


def test_swingup_motion_matches_the_reference(swingups):
    """The same optimum as the collocation's: the double pendulum's shoulder overshoots pi
    to about 3.43 rad, its elbow folds back to about -3.18 rad (reference_ocp's docstring),
    and the configurations agree along the whole motion."""
    import reference_ocp as ref

    sol = swingups["double_pendulum", 201]
    r = ref.solve_reference("double_pendulum", n_intervals=160)
    q_ref = np.array([ref.state_at(r, t)[0] for t in sol.trajectory.t_s])
    assert np.max(np.abs(sol.trajectory.q - q_ref)) < 2e-2
    assert sol.trajectory.q[:, 0].max() == pytest.approx(r["q"][:, 0].max(), abs=5e-3)
    assert sol.trajectory.q[:, 1].min() == pytest.approx(r["q"][:, 1].min(), abs=5e-3)


def test_iteration_counts_stay_bounded(swingups, tiny_case):
    """Pinned: IPOPT's iterations are deterministic for a fixed problem and build, so a
    change that slows convergence shows here (the limits leave about 30 % headroom over
    the counts measured when they were set: 35, 21 and 24)."""
    assert swingups["double_pendulum", 101].iterations <= 45
    assert swingups["cartpole", 201].iterations <= 28
    _, sol = tiny_case
    assert sol.iterations <= 31


def test_normalized_objective_is_what_the_solver_minimises(tiny_case):
    """``objective_normalized`` is the NLP's objective (IPOPT's, before its scaling) at the
    optimum; recomputed here from the reported term integrals, their nominal scales and
    the duration, sum_k w_k J_k / (T scale_k), at the optimum and at the guess. The
    reported ``objective`` (sum_k w_k J_k in the terms' units) is another number."""
    oc, sol = tiny_case
    T = sol.problem.horizon.duration_s
    weights, scales = dict(sol.problem.objective), oc.tr.objective_scales

    def normalized(terms):
        return sum(w * terms[k] / (T * scales[k]) for k, w in weights.items())

    assert sol.objective_normalized == pytest.approx(normalized(sol.objective_terms),
                                                     rel=1e-10)
    x0, par = oc.start_point(sol.guess, sol.guess_torques)
    j0, terms0 = oc.objective_value(x0, par)
    assert j0 == pytest.approx(sol.initial_objective, rel=1e-12)
    assert sol.initial_objective_normalized == pytest.approx(normalized(terms0), rel=1e-10)
    assert sol.objective_normalized < sol.initial_objective_normalized
    s = sol.summary()
    assert s["objective_normalized"] == sol.objective_normalized
    assert s["initial_objective_normalized"] == sol.initial_objective_normalized
    assert abs(sol.objective_normalized / sol.objective - 1.0) > 1e-3  # not the same number


def test_objective_scaling_changes_the_path_not_the_optimum(finger, muscles, tiny_box,
                                                           tiny_case):
    """IPOPT's objective scaling ("guess": the scaled objective has magnitude 1 at the
    guess) changes the iterates only: the tiny grasp's optimum is the one found with the
    objective as it is, to the solver's tolerance. The factor is 1 / |J(x0)| of the
    assembled objective at the start point, evaluated here on its own; an objective that
    vanishes at the guess (zero torques) leaves the factor at 1."""
    oc, sol = _solve(finger, muscles, nodes=6, guess_activation=GA, target_box_m=tiny_box,
                     ipopt_options={}, objective_scaling="guess", objective_scaling_target=1.0)
    x0, par = oc.start_point(*oc.initial_guess())
    f0 = float(oc.nlp.f(x0, par))
    assert f0 > 0
    assert objective_scaling_factor(oc.nlp, x0, par, oc.problem.solver) == \
        pytest.approx(1.0 / f0)
    _, ref = tiny_case
    assert sol.success and sol.report.objective_scaling_factor == pytest.approx(1.0 / f0)
    assert ref.report.objective_scaling_factor == 1.0
    assert sol.objective == pytest.approx(ref.objective, rel=1e-6)
    # IPOPT is deterministic: had the factor not reached it, the final iterate would be
    # bit for bit the unscaled solve's
    assert not np.array_equal(sol.report.x, ref.report.x)
    assert np.max(np.abs(sol.trajectory.q - ref.trajectory.q)) < 1e-5
    fixed = dataclasses.replace(oc.problem.solver, objective_scaling=7.0)
    assert objective_scaling_factor(oc.nlp, x0, par, fixed) == 7.0
    over = dataclasses.replace(oc.problem.solver, ipopt={"obj_scaling_factor": 5.0})
    assert objective_scaling_factor(oc.nlp, x0, par, over) == 5.0  # IPOPT's own key wins
    zero = np.zeros_like(x0)
    torque_free = dataclasses.replace(oc.problem.solver, objective_scaling="guess")
    assert objective_scaling_factor(_ZeroObjective(oc.nlp), zero, par, torque_free) == 1.0


class _ZeroObjective:
    """An NLP whose objective is zero everywhere (as a torque objective at a zero-torque
    guess)."""

    def __init__(self, nlp):
        self.nlp = nlp

    def f(self, x, p):
        return 0.0


def test_torques_beside_muscles_as_reserve_actuators(finger, muscles, tiny_box, tiny_case):
    """Reserve actuators at the PIP and DIP beside the muscles. Expensive (weight 10), the
    optimum hardly uses them and is no worse than without them (zero torque is feasible);
    cheap (weight 0.01), they take over part of the work and the muscle forces drop."""
    _, base = tiny_case
    prob = base.problem.replace(torques=(TorqueActuator("pip", -0.05, 0.05),
                                         TorqueActuator("dip", -0.05, 0.05)))
    used = {}
    for w in (10.0, 0.01):
        p = prob.replace(objective={"forces": 1.0, "activations": 0.01, "torques": w})
        sol = DMOCC(finger, muscles, p).solve()
        s = sol.summary()
        assert sol.status == "Solve_Succeeded", s
        assert s["in_target"] and s["del_residual_max"] < 1e-8 and s["resim_gap_m"] < 1e-9
        assert s["actuated_dofs"] == ["pip", "dip"]
        assert np.max(np.abs(sol.torques)) <= 0.05 + 1e-6
        used[w] = (sol, np.max(np.abs(sol.torques)))
    expensive, tau_e = used[10.0]
    cheap, tau_c = used[0.01]
    assert expensive.objective <= base.objective * (1 + 1e-9)
    assert tau_e < 0.01 * 0.05
    assert tau_c > 10 * tau_e
    assert cheap.objective_terms["forces"] < 0.8 * base.objective_terms["forces"]


# --------------------------------------------------------------------------------------
# problems declared in Python: bad input
# --------------------------------------------------------------------------------------
def _bad(**kw):

    return Problem(**kw)


@pytest.mark.parametrize("kw, culprit", [
    (dict(muscles=None), "actuators"),
    (dict(muscles="finger", objective={}), "objective"),
    (dict(muscles="finger", objective={"forcse": 1.0}), "forces"),
    (dict(muscles="finger", objective={"forces": -1.0}), "objective.forces"),
    (dict(muscles="finger", objective={"forces": 0.0}), "weight is zero"),
    (dict(muscles="finger", model=""), "model"),
    (dict(muscles="finger", terms=("fingertip",)), "terms"),
    (dict(muscles="finger", horizon=(10, 1e-3)), "horizon"),
])
def test_bad_problem_fields(kw, culprit):
    with pytest.raises(mf.errors.MuscleFingerError) as exc:
        _bad(**kw)
    assert culprit in str(exc.value)


@pytest.mark.parametrize("make, culprit", [
    (lambda P: P.FrameTarget("fingertip", (0.1, 0.0), (0.0, 0.1), "xz"), "lower_m/upper_m"),
    (lambda P: P.FrameTarget("fingertip", (0.1,), (0.2,), "xw"), "components"),
    (lambda P: P.FrameTarget.box("fingertip", {}), "box_m"),
    (lambda P: P.FrameTarget.point("fingertip", (0.1, None, 0.0)), "point_m[1]"),
    (lambda P: P.TorqueActuator("pip", 1.0, -1.0).bounds(1), "torques.pip"),
    (lambda P: P.TorqueActuator("pip", float("nan"), 1.0), "torques.pip.lower"),
    (lambda P: P.Horizon(10, -1e-3), "horizon.dt_s"),
    (lambda P: P.Horizon("10", 1e-3), "horizon.nodes"),
    (lambda P: P.JointBounds("model", {"pip": (1.0, 0.5)}), "joint_bounds.ranges.pip"),
    (lambda P: P.MuscleOptions(rule="midpoint"), "muscle.rule"),
    (lambda P: P.SolverOptions(hessian="exct"), "did you mean 'exact'"),
    (lambda P: P.SolverOptions(print_level=13), "print_level"),
    (lambda P: P.SolverOptions(ipopt={"tol": "small"}), "solver.ipopt.tol"),
    (lambda P: P.SolverOptions(objective_scaling="gues"), "solver.objective_scaling"),
    (lambda P: P.SolverOptions(objective_scaling=-2.0), "objective_scaling"),
    (lambda P: P.SolverOptions(objective_scaling_target=0.0), "objective_scaling_target"),
    (lambda P: P.Guess("forwrd"), "did you mean 'forward'"),
    (lambda P: P.Guess(activation=(0.5, 2.0)), "guess.activation"),
])
def test_bad_terms_and_options(make, culprit):

    with pytest.raises(OCPError) as exc:
        make(P)
    assert culprit in str(exc.value)


@pytest.mark.parametrize("change, culprit", [
    (lambda P, p: p.replace(torques=(P.TorqueActuator("wrist"),)), "wrist"),
    (lambda P, p: p.replace(terms=(P.FrameTarget.point("nail", (0.1, 0.0, 0.0)),)), "nail"),
    (lambda P, p: p.replace(terms=(P.FinalConfiguration((0.0, 1.0)),)), "final.configuration"),
    (lambda P, p: p.replace(start=P.Start(velocity=(0.0,))), "start.velocity"),
    (lambda P, p: p.replace(start=P.Start(configuration=(0.0, 0.0, 0.0, 2.0, 0.0, 0.0))),
     "start.configuration"),
    (lambda P, p: p.replace(guess=P.Guess(activation={"MFDX": 1.0})), "MFDX"),
    (lambda P, p: p.replace(nodes=5), "nodes"),
])
def test_problem_checked_against_its_model(finger, muscles, change, culprit):

    base = grasp_problem(nodes=6, dt_s=DT)
    with pytest.raises(OCPError) as exc:
        DMOCC(finger, muscles, change(P, base))
    assert culprit in str(exc.value)


def test_hybrid_hessian_runs_two_phases(finger, muscles, tiny_box, tiny_case):
    """Gauss-Newton to a loose tolerance, then the exact Hessian warm-started: the same
    optimum as the exact Hessian alone, both phases reported."""
    _, exact = tiny_case
    _, sol = _solve(finger, muscles, nodes=6, guess_activation=GA, target_box_m=tiny_box,
                    hessian="hybrid")
    assert sol.success, sol.summary()
    phases = sol.report.phases
    assert [p["hessian"] for p in phases] == ["gauss-newton", "exact"]
    assert sol.iterations == sum(p["iterations"] for p in phases)
    assert sol.objective == pytest.approx(exact.objective, rel=1e-6)


@pytest.mark.slow
def test_cli_problem_file_round_trip(tmp_path):
    """``musclefinger problem NAME`` prints a bundled file; ``solve FILE`` solves it."""
    cli = [sys.executable, "-m", "musclefinger.cli"]
    out = subprocess.run([*cli, "problem", "--list"], capture_output=True, text=True,
                         timeout=120, check=True)
    names = out.stdout.split()
    assert {"grasp", "cartpole_swingup", "double_pendulum_swingup"} <= set(names)
    text = subprocess.run([*cli, "problem", "double_pendulum_swingup"], capture_output=True,
                          text=True, timeout=120, check=True).stdout
    path = tmp_path / "dp.toml"
    path.write_text(text.replace("nodes = 101", "nodes = 41").replace("dt_s = 0.01",
                                                                       "dt_s = 0.025"))
    res = subprocess.run([*cli, "solve", str(path), "--out", str(tmp_path / "dp"), "--quiet",
                          "--no-html"], capture_output=True, text=True, timeout=600,
                         check=False)
    assert "Traceback" not in res.stderr, res.stderr
    summary = json.loads((tmp_path / "dp" / "summary.json").read_text())
    assert res.returncode == 0 and summary["success"] is True, res.stdout + res.stderr
    assert summary["nodes"] == 41 and summary["actuated_dofs"] == ["shoulder", "elbow"]
    for name in ("solution.npz", "controls.npz", "problem.toml", "joints.png"):
        assert (tmp_path / "dp" / name).stat().st_size > 0, name
    # the problem written beside the result solves to the same optimum
    again = mf.solve_problem(mf.load_problem(tmp_path / "dp" / "problem.toml"))
    assert again.objective == pytest.approx(summary["objective"], rel=1e-9)
    bad = subprocess.run([*cli, "problem", "grsap"], capture_output=True, text=True,
                         timeout=120, check=False)
    assert bad.returncode == 2 and "did you mean 'grasp'" in bad.stderr


# -- the forward guess at a stable step -------------------------------------------------
def test_tendon_frequency_against_finite_differences(finger, muscles):
    """omega^2 = lambda_max(K, M) with the moment arms from central differences of l_MTC."""
    import scipy.linalg
    from manifold import tangent_differences

    rng = np.random.default_rng(7)
    q = pin.integrate(finger.pin, finger.neutral(), 0.3 * rng.standard_normal(finger.nv))
    arms = -tangent_differences(finger, muscles.lengths, q, eps=1e-6).T
    k = np.array([m.hill.sec_stiffness_n_per_m for m in muscles.muscles])
    mass = pin.crba(finger.pin, finger.pin.createData(), q)
    mass = np.triu(mass) + np.triu(mass, 1).T
    lam = scipy.linalg.eigh(arms.T @ np.diag(k) @ arms, mass, eigvals_only=True)
    assert tendon_frequency(finger, muscles, q) == pytest.approx(math.sqrt(lam.max()), rel=1e-6)
    assert tendon_frequency(finger, None) == 0.0


def test_forward_guess_runs_within_the_stability_limit(finger, muscles):
    """At h = 2 ms (h omega / 2 = 3.1) the paper's forward run leaves the finger's range;
    the guess does not.

    The guess is run at h / k with k = ceil(h omega / 2) and sampled on the nodes: it stays
    a finger movement (every joint within a quarter turn of its range), where the run at
    the problem's own step throws the DIP past its range.
    """
    p = grasp_problem(nodes=26, dt_s=0.002, compile=False)  # the guess alone: no NLP needed
    omega = tendon_frequency(finger, muscles)
    assert 0.002 * omega / 2 > 2  # the step is beyond the undamped limit
    oc = DMOCC(finger, muscles, p)
    guess, _ = oc.initial_guess()
    assert guess.q.shape[0] == 26
    lo, hi = finger.pin.lowerPositionLimit[-2:], finger.pin.upperPositionLimit[-2:]
    assert np.all(guess.q[:, -2:] > lo - math.pi / 2) and np.all(guess.q[:, -2:] < hi + math.pi / 2)
    direct = mf.VariationalIntegrator(finger, muscles, 0.002, smooth=True, compile=False,
                                      muscle_rule="backward_euler").run(
        mf.ActivationSchedule.constant(list(PAPER_GUESS_ACTIVATION), muscles.hill), 0.05)
    # the run at the problem's own step throws the DIP past its range (1.5 rad) and far
    # from the sub-stepped run on the same nodes
    assert np.max(direct.q[:, -1]) > hi[-1]
    assert np.max(np.abs(direct.q[:, -1] - guess.q[:, -1])) > 0.5


def test_shortening_speed_reported_and_bounded(finger, muscles, paper_case):
    """The verification's v_CC / v_max against the trajectory; the optional bound holds.

    The paper's instance is solved without the bound; the same problem with
    ``max_shortening = 2`` keeps every CC velocity after the first node at or above
    2 v_max, and the regularised branch's use is counted from the trajectory.
    """
    from dataclasses import replace

    oc, sol = paper_case
    v_max = np.array([m.hill.v_max_m_s for m in muscles.muscles])
    traj = sol.trajectory
    ratio = np.max(traj.v_cc_m_s[1:] / v_max)
    assert sol.verification.shortening_speed_ratio_max == pytest.approx(ratio, rel=1e-12)
    reg = sum(int(np.count_nonzero(regularization_active(traj.dl_cc_m[1:, k],
                                                         traj.v_cc_m_s[1:, k], m.hill)))
              for k, m in enumerate(muscles.muscles))
    assert sol.verification.regularized_nodes == reg
    # the unbounded optimum shortens a CC at just over 2 v_max (in these 4 ms the finger
    # cannot reach the box at 1.5 v_max: IPOPT reports that bound infeasible)
    assert ratio > 2.0
    bounded = replace(oc.problem, muscle=replace(oc.problem.muscle, max_shortening=2.0))
    sol_b = DMOCC(finger, muscles, bounded).solve()
    assert sol_b.status == "Solve_Succeeded" and sol_b.verification.in_target
    assert np.all(sol_b.trajectory.v_cc_m_s[1:] >= 2.0 * v_max[None, :] - 1e-9)
    assert sol_b.verification.shortening_speed_ratio_max <= 2.0 + 1e-8
    assert sol_b.summary()["shortening_speed_ratio_max"] <= 2.0 + 1e-8
