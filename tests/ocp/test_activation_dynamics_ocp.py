"""Excitations as the controls of the DMOCC (``MuscleOptions.activation_dynamics``).

* the options in Python and in problem files: defaults, the round trip of
  ``dump_problem``, typed errors naming the field for bad values, and a problem without
  activation dynamics written exactly as before;
* the transcription: no excitation variables or rows without it; with it, the excitation
  variables and bounds, the node terms of the new rows adding up to them, the stage
  Hessian equal to CasADi's, and a start point that satisfies the rows;
* a small grasp (11 nodes over the bundled grasp's 0.05 s) solved with each rule: the
  activations obey ``step_residual`` to 1e-8 at the optimum, start at rest, and are
  reproduced by :func:`~musclefinger.muscles.activation_dynamics.integrate_activation`
  and by ``ActivationSchedule.from_excitation`` on the solved excitations, the trajectory
  by the re-simulation driven by them; the excitation objective's value recomputed;
  ``solution.npz`` keeps the excitations.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import musclefinger as mf
from musclefinger.dynamics.trajectory import Trajectory
from musclefinger.errors import OCPError, ProblemFileError
from musclefinger.muscles.activation_dynamics import (
    ActivationDynamics,
    integrate_activation,
    step_residual,
)
from musclefinger.ocp.dmocc import DMOCC
from musclefinger.ocp.grasp import grasp_problem
from musclefinger.ocp.objectives import Node, get_objective
from musclefinger.ocp.problem import FrameTarget, MuscleOptions
from musclefinger.ocp.problem_file import dump_problem, loads_problem

#: IPOPT keeps iterates inside bounds relaxed by about its bound_relax_factor (1e-8).
BOUND_TOL = 1e-8


def _grasp_kw() -> dict:
    """The bundled grasp at 11 nodes over its 0.05 s, to its own target box."""
    grasp = mf.load_problem("grasp")
    (x0, z0), (x1, z1) = grasp.terms_of(FrameTarget)[0].lower_m, \
        grasp.terms_of(FrameTarget)[0].upper_m
    return dict(nodes=11, dt_s=grasp.horizon.duration_s / 10, target_box_m=(x0, x1, z0, z1),
                compile=False, print_level=0)


# --------------------------------------------------------------------------------------
# options and problem files
# --------------------------------------------------------------------------------------
def test_defaults_are_off_and_the_published_constants():
    m = MuscleOptions()
    assert m.activation_dynamics is False and m.activation_rule == "backward_euler"
    assert m.activation_constants() == ActivationDynamics()


def test_problem_file_round_trip():
    p = grasp_problem(activation_dynamics=True, activation_rule="trapezoid")
    p = p.replace(muscle=MuscleOptions(**{**vars(p.muscle), "tau_activation_s": 0.01,
                                          "tau_deactivation_s": 0.04,
                                          "activation_smoothing": 0.1}),
                  objective={"forces": 1.0, "excitations": 0.01})
    text = dump_problem(p)
    assert "activation_dynamics = true" in text and 'activation_rule = "trapezoid"' in text
    back = loads_problem(text)
    assert back.muscle == p.muscle and back.objective == p.objective
    assert back.muscle.activation_constants() == ActivationDynamics(0.01, 0.04, 0.1)
    assert dump_problem(back) == text


def test_problem_without_activation_dynamics_is_written_as_before():
    text = dump_problem(mf.load_problem("grasp"))
    for key in ("activation_dynamics", "activation_rule", "tau_activation_s",
                "tau_deactivation_s", "activation_smoothing"):
        assert key not in text
    assert loads_problem(text).muscle == MuscleOptions()


def _file(muscle_lines: str, objective: str = "forces = 1.0") -> str:
    return ('[model]\nname = "finger"\nmuscles = "finger"\n[horizon]\nnodes = 11\n'
            f'dt_s = 0.005\n[objective]\n{objective}\n[muscle]\n{muscle_lines}\n')


@pytest.mark.parametrize("line, field", [
    ('activation_dynamics = "yes"', "muscle.activation_dynamics"),
    ('activation_rule = "trapezium"', "muscle.activation_rule"),
    ("activation_rule = 1", "muscle.activation_rule"),
    ("tau_activation_s = -0.015", "muscle.tau_activation_s"),
    ("tau_deactivation_s = 0.0", "muscle.tau_deactivation_s"),
    ('activation_smoothing = "ten"', "muscle.activation_smoothing"),
    ("activation_smoothing = inf", "muscle.activation_smoothing"),
    ("activation_dynamic = true", "muscle.activation_dynamic"),
])
def test_bad_fields_are_typed_errors(line, field):
    with pytest.raises(ProblemFileError) as err:
        loads_problem(_file(line), source="bad.toml")
    assert err.value.field == field
    assert "bad.toml" in str(err.value)


def test_suggestions_for_misspelt_names():
    with pytest.raises(ProblemFileError) as err:
        loads_problem(_file("activation_dynamic = true"))
    assert "activation_dynamics" in (err.value.hint or "")
    with pytest.raises(ProblemFileError) as err:
        loads_problem(_file('activation_rule = "trapezoids"'))
    assert "trapezoid" in (err.value.hint or "")


def test_excitation_objective_needs_activation_dynamics():
    with pytest.raises(ProblemFileError) as err:
        loads_problem(_file("rate_limit = true", "forces = 1.0\nexcitations = 0.1"))
    assert err.value.field == "objective.excitations"
    with pytest.raises(OCPError):
        grasp_problem(objective="excitations")
    ok = loads_problem(_file("activation_dynamics = true", "excitations = 1.0"))
    assert ok.objective == {"excitations": 1.0}
    # the integrand on a node without excitations says what is missing
    node = Node(*(ca.SX.sym(n, 2) for n in ("q", "dl", "v", "a", "f", "fim", "pcsa")))
    with pytest.raises(OCPError, match="activation_dynamics"):
        get_objective("excitations").integrand(node)


def test_python_api_errors():
    with pytest.raises(OCPError) as err:
        MuscleOptions(activation_rule="forward_euler")
    assert err.value.field == "muscle.activation_rule"
    with pytest.raises(OCPError):
        MuscleOptions(activation_dynamics=1)
    with pytest.raises(OCPError):
        MuscleOptions(tau_activation_s=float("nan"))


# --------------------------------------------------------------------------------------
# the transcription
# --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def built(finger, finger_muscles):
    """(off, on): the small grasp's DMOCC without and with activation dynamics."""
    kw = _grasp_kw()
    return (DMOCC(finger, finger_muscles, grasp_problem(**kw)),
            DMOCC(finger, finger_muscles, grasp_problem(activation_dynamics=True, **kw)))


def test_off_has_no_excitations(built):
    off, on = built
    assert off.tr.ne == 0 and off.tr.layout["exc"] == slice(off.tr.nw, off.tr.nw)
    assert not any(b.name.startswith("activation_dynamics") or b.name == "activation_start"
                   for b in off.tr.blocks)
    assert on.tr.ne == on.tr.nm == 3 and on.tr.nw == off.tr.nw + 3
    names = [b.name for b in on.tr.blocks]
    assert names[names.index("activation_rate") + 1:][:2] == ["activation_dynamics",
                                                             "activation_start"]
    assert on.nlp.ng == off.nlp.ng + on.tr.N * 3 + 3
    guess = off.initial_guess()
    x, _ = off.start_point(*guess)
    assert guess[0].excitation is None and x.size == off.tr.nw * 11


def test_excitation_bounds(built):
    _, on = built
    tr = on.tr
    lbx, ubx = (b.reshape(tr.nw, tr.N + 1, order="F") for b in (on.lbx, on.ubx))
    np.testing.assert_array_equal(lbx[tr.layout["exc"]], np.tile(tr.a0[:, None], tr.N + 1))
    np.testing.assert_array_equal(ubx[tr.layout["exc"]], 1.0)


@pytest.mark.parametrize("rule", ["backward_euler", "trapezoid"])
def test_node_terms_and_hessian(finger, finger_muscles, rule):
    """The rows' node terms add up to the rows, and the assembled Hessian of the
    Lagrangian equals CasADi's of the literal rows."""
    oc = DMOCC(finger, finger_muscles, grasp_problem(nodes=6, activation_dynamics=True,
                                                     activation_rule=rule, compile=False,
                                                     print_level=0))
    x0, par = oc.start_point(*oc.initial_guess())
    rng = np.random.default_rng(2026)
    nw, nq = oc.tr.nw, oc.tr.nq
    refs = par[:-1].reshape(-1, nq)
    (b,) = [b for b in oc.tr.blocks if b.name == "activation_dynamics"]
    h = oc.tr.h
    for _ in range(3):
        w = [x0[k * nw:(k + 1) * nw] + 1e-2 * rng.standard_normal(nw) for k in range(2)]
        rows = np.asarray(b.fn(*w, *refs[:2], h)).ravel()
        total = sum(np.asarray(p.fn(*w[p.offset:p.offset + 1], *refs[p.offset:p.offset + 1],
                                    h)).ravel() for p in b.parts)
        np.testing.assert_allclose(total, rows, rtol=0, atol=1e-14)
        lay = oc.tr.layout
        ref = step_residual(w[0][lay["act"]], w[1][lay["act"]], w[0][lay["exc"]],
                            w[1][lay["exc"]], h, ActivationDynamics(), rule)
        np.testing.assert_allclose(rows, ref, rtol=0, atol=1e-15)
    fns = oc.nlp
    x, p = fns.x, fns.p
    lf, lg = ca.MX.sym("lf"), ca.MX.sym("lg", fns.ng)
    lag = lf * fns.f(x, p) + ca.dot(lg, fns.g(x, p))
    auto_h = ca.Function("Ha", [x, p, lf, lg], [ca.triu(ca.hessian(lag, x)[0])])
    xp = x0 + 1e-3 * rng.standard_normal(x0.size)
    lam_g = rng.standard_normal(fns.ng)
    ours = np.asarray(ca.densify(fns.hess_lag(xp, par, 0.7, lam_g)))
    ref = np.asarray(ca.densify(auto_h(xp, par, 0.7, lam_g)))
    assert np.max(np.abs(ours - ref)) < 1e-12 * np.max(np.abs(ref))


def test_start_point_satisfies_the_rows(finger, finger_muscles):
    """A guess whose activation varies (a previous solution's) is made consistent: the
    excitation is its activation, the activation integrated from it."""
    oc = DMOCC(finger, finger_muscles, grasp_problem(activation_dynamics=True,
                                                     **_grasp_kw()))
    guess, tau = oc.initial_guess()
    rng = np.random.default_rng(7)
    varied = np.clip(guess.activation + 0.3 * rng.random(guess.activation.shape),
                     oc.tr.a0, 1.0)
    guess = Trajectory(**{**vars(guess), "activation": varied})
    x0, par = oc.start_point(guess, tau)
    g = np.asarray(oc.nlp.g(x0, par)).ravel()
    for name in ("activation_dynamics", "activation_start"):
        (b,) = [b for b in oc.tr.blocks if b.name == name]
        assert np.max(np.abs(g[b.row0:b.row0 + b.m * b.count])) < 1e-13
    W = x0.reshape(oc.tr.nw, -1, order="F")
    np.testing.assert_array_equal(W[oc.tr.layout["exc"]].T, varied)


# --------------------------------------------------------------------------------------
# solved
# --------------------------------------------------------------------------------------
@pytest.fixture(scope="module", params=["backward_euler", "trapezoid"])
def solved(finger, finger_muscles, request):
    problem = grasp_problem(activation_dynamics=True, activation_rule=request.param,
                            **_grasp_kw())
    oc = DMOCC(finger, finger_muscles, problem)
    return oc, oc.solve()


def test_solves_and_verifies(solved):
    oc, sol = solved
    s = sol.summary()
    assert sol.status == "Solve_Succeeded" and sol.success, s
    assert s["verification_ok"] is True and s["in_target"] is True
    assert s["del_residual_max"] < 1e-8
    assert s["activation_dynamics"] is True
    assert s["activation_constants"]["activation_rule"] == oc.problem.muscle.activation_rule
    assert s["activation_dynamics_residual_max"] < 1e-8
    assert s["excitation_bound_violation_max"] < BOUND_TOL
    assert s["resim_activation_gap"] < 1e-8
    assert s["resim_converged"] is True and s["resim_gap_m"] < 1e-6


def test_activations_obey_the_rule(solved):
    """Recomputed here from the solution's arrays alone."""
    oc, sol = solved
    traj, m = sol.trajectory, oc.problem.muscle
    a, e = traj.activation, traj.excitation
    assert e.shape == a.shape == (11, 3)
    res = step_residual(a[:-1], a[1:], e[:-1], e[1:], traj.t_s[1] - traj.t_s[0],
                        ActivationDynamics(), m.activation_rule)
    assert np.max(np.abs(res)) < 1e-8
    np.testing.assert_allclose(a[0], e[0], rtol=0, atol=1e-8)  # the start at rest
    assert np.all(e >= oc.tr.a0 - BOUND_TOL) and np.all(e <= 1 + BOUND_TOL)
    # the rate limit of eq. (14) still bounds the activations
    tau = np.array([mu.hill.tau_s for mu in oc.muscles.muscles])
    assert np.all(np.abs(np.diff(a, axis=0)) * tau / oc.tr.h <= 1 + 1e-6)
    # the excitations are used: the activation is not constant
    assert np.ptp(a[:, 0]) > 0.05


def test_independent_integration_reproduces_the_activations(solved):
    oc, sol = solved
    traj, m = sol.trajectory, oc.problem.muscle
    e = traj.excitation
    # unclipped: the rule's own root on the solved excitations (within [0, 1])
    a = integrate_activation(traj.t_s, e, e[0], ActivationDynamics(), m.activation_rule)
    np.testing.assert_allclose(a, traj.activation, rtol=0, atol=1e-10)
    # as a forward simulation takes them: clipped to [A0, 1] (IPOPT's relaxed bounds)
    sched = mf.ActivationSchedule.from_excitation(
        traj.t_s, np.clip(e, oc.tr.a0, 1.0), oc.muscles.hill, rule=m.activation_rule)
    np.testing.assert_allclose(sched(traj.t_s), traj.activation, rtol=0, atol=1e-8)


def test_solution_file_keeps_the_excitations(solved, tmp_path):
    _, sol = solved
    back = Trajectory.load(sol.trajectory.save(tmp_path / "solution.npz"))
    np.testing.assert_array_equal(back.excitation, sol.trajectory.excitation)
    np.testing.assert_array_equal(back.take([0, 5]).excitation,
                                  sol.trajectory.excitation[[0, 5]])


def test_excitation_objective(finger, finger_muscles):
    """Effort on the excitations: the term's value is the trapezoidal integral of the
    squared solved excitations."""
    p = grasp_problem(activation_dynamics=True, **_grasp_kw())
    p = p.replace(objective={"forces": 1.0, "excitations": 0.01})
    oc = DMOCC(finger, finger_muscles, p)
    sol = oc.solve()
    assert sol.status == "Solve_Succeeded" and sol.success
    e = sol.trajectory.excitation
    sq = np.sum(e * e, axis=1)
    expect = oc.tr.h * (np.sum(sq) - 0.5 * (sq[0] + sq[-1]))
    assert sol.objective_terms["excitations"] == pytest.approx(expect, rel=1e-12)
    assert sol.summary()["activation_dynamics_residual_max"] < 1e-8
