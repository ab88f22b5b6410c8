"""The DMOCC with the discrete momenta as variables (``TranscriptionOptions(momenta=True)``).

Checked against the positions-only transcription (the same discrete problem, so the same
optimum), against the discrete Legendre transforms recomputed from the optimum's
configurations, and against the conditioning argument that motivates the form: the
equality-constraint Jacobian's condition number grows as N^2 with the configurations
alone (a second difference) and as N with the momenta (first differences).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

import musclefinger as mf
from musclefinger.ocp.dmocc import DMOCC
from musclefinger.ocp.grasp import grasp_problem
from musclefinger.ocp.problem import (
    AUTO_MOMENTA_NODES,
    FinalConfiguration,
    FinalRest,
    Guess,
    Horizon,
    JointBounds,
    Problem,
    Start,
    TorqueActuator,
    TranscriptionOptions,
)

GA = (0.3, 0.3, 0.05)
T_GRASP_S = 0.01


def _condition(oc: DMOCC) -> float:
    """Condition number of the equality rows' Jacobian on the free variables, at the guess."""
    x0, par = oc.start_point(*oc.initial_guess())
    jac = np.asarray(ca.densify(oc.nlp.jac_g(x0, par)[1]))
    rows = oc.lbg == oc.ubg
    cols = oc.lbx < oc.ubx
    s = np.linalg.svd(jac[np.ix_(rows, cols)], compute_uv=False)
    return float(s[0] / s[-1])


@pytest.mark.slow
def test_condition_grows_as_n_with_momenta_and_as_n_squared_without(finger, finger_muscles):
    growth = {}
    for momenta in (False, True):
        cond = [_condition(DMOCC(finger, finger_muscles, grasp_problem(
            nodes=n, dt_s=0.05 / (n - 1), compile=False, momenta=momenta)))
            for n in (26, 101)]
        growth[momenta] = cond[1] / cond[0]
    # four times the intervals: 16 for a second difference, 4 for a first (measured 15.3
    # and 3.5)
    assert growth[False] > 10.0, growth
    assert growth[True] < 6.0, growth


@pytest.fixture(scope="module")
def grasp_pair(finger, finger_muscles):
    """The same small grasp solved in both forms."""
    nodes, dt = 11, T_GRASP_S / 10
    probe = DMOCC(finger, finger_muscles, grasp_problem(nodes=nodes, dt_s=dt, guess_activation=GA,
                                                        compile=False))
    tip = probe.initial_guess()[0].fingertip_m[-1]
    box = (tip[0] - 3e-3, tip[0] - 1e-3, tip[2] - 4e-3, tip[2] - 2e-3)  # beyond the guess
    out = {}
    for momenta in (False, True):
        oc = DMOCC(finger, finger_muscles, grasp_problem(
            nodes=nodes, dt_s=dt, guess_activation=GA, target_box_m=box, compile=False,
            momenta=momenta))
        out[momenta] = (oc, oc.solve())
    return out


def test_both_forms_reach_the_same_optimum(grasp_pair):
    (_, a), (oc, b) = grasp_pair[False], grasp_pair[True]
    assert a.success and b.success, (a.status, b.status)
    assert b.summary()["momenta_variables"] and not a.summary()["momenta_variables"]
    assert b.objective == pytest.approx(a.objective, rel=1e-7)
    assert np.max(np.abs(b.trajectory.q - a.trajectory.q)) < 1e-6
    assert b.verification.del_residual_max < 1e-9
    # nv more variables per node, the start's and final rest's rows replaced by bounds
    assert oc.nlp.nx == (oc.tr.nw) * (oc.tr.N + 1)
    assert oc.tr.nw == grasp_pair[False][0].tr.nw + oc.tr.nv


def test_momentum_variables_are_the_discrete_legendre_transforms(grasp_pair):
    """The optimum's momentum variables equal p-_n = -D1 L_d - h/2 Q_n (and p+_N at the
    end), recomputed from its configurations (``Trajectory.p``) by the integrator's own
    functions."""
    oc, sol = grasp_pair[True]
    tr = oc.tr
    W = np.asarray(sol.report.x).reshape(tr.nw, tr.N + 1, order="F")
    p_nlp = tr.momentum_unit * W[tr.layout["p"]].T
    p_traj = sol.trajectory.p
    scale = np.max(np.abs(p_traj))
    assert scale > 0
    np.testing.assert_allclose(p_nlp, p_traj, rtol=0, atol=1e-8 * scale)
    assert np.all(p_nlp[0] == 0.0)  # the start at rest: a bound, held exactly


def _pendulum(momenta: bool | str, nodes: int = 51) -> Problem:
    return Problem(model="double_pendulum",
                   torques=(TorqueActuator("shoulder", -20.0, 20.0),
                            TorqueActuator("elbow", -20.0, 20.0)),
                   horizon=Horizon(nodes, 1.0 / (nodes - 1)),
                   start=Start(velocity=(0.5, -0.5)),
                   terms=(FinalConfiguration((math.pi, 0.0)), FinalRest(),
                          JointBounds("model")),
                   objective={"torques": 1.0}, guess=Guess("interpolate"),
                   transcription=TranscriptionOptions(momenta=momenta),
                   solver=mf.SolverOptions(compile=False), name=f"pendulum_{momenta}")


def test_torque_driven_with_start_velocity_and_final_rest():
    """A torque-driven swing-up from a moving start to rest: the start momentum M(q_0) v(0)
    and the final rest are bounds on p_0 and p_N in the momentum form; both forms give the
    same optimum, and the verification (from the configurations alone) holds."""
    a, b = mf.solve_problem(_pendulum(False)), mf.solve_problem(_pendulum(True))
    assert a.success and b.success, (a.status, b.status)
    assert b.objective == pytest.approx(a.objective, rel=1e-6)
    assert np.max(np.abs(b.torques - a.torques)) < 1e-4 * np.max(np.abs(a.torques))
    s = b.summary()
    # IPOPT's tolerance holds on the scaled rows: the Legendre rows' residual is that of
    # the momentum unit, the DEL's (absolute, N m s) a small fraction of the verification's
    # momentum scale h tau_scale
    assert b.verification.ok
    assert s["final_momentum_max_rel"] < 1e-8
    assert s["del_residual_max"] < 1e-7 * b.verification.momentum_scale
    # the start's momentum is the moving start's, not zero
    model = mf.load_model("double_pendulum")
    import pinocchio as pin

    mass = pin.crba(model.pin, model.pin.createData(), b.trajectory.q[0])
    mass = np.triu(mass) + np.triu(mass, 1).T
    np.testing.assert_allclose(b.trajectory.p[0], mass @ np.array([0.5, -0.5]), rtol=1e-9,
                               atol=1e-12)


def test_guess_momenta_are_the_guess_legendre_transforms(finger, finger_muscles):
    """At the forward guess the Legendre rows vanish (the momenta are the guess's p-_n),
    and the momentum balance rows are the positions form's DEL rows with the opposite sign
    (``p-_{n+1} - p+_{n+1} = -(eq. 8)``, both scaled by ``h tau_scale``): the guess's
    momenta computed one way, its DEL residual the other."""
    rows = {}
    for momenta in (False, True):
        oc = DMOCC(finger, finger_muscles, grasp_problem(
            nodes=11, dt_s=T_GRASP_S / 10, guess_activation=GA, compile=False,
            momenta=momenta))
        x0, par = oc.start_point(*oc.initial_guess())
        g = np.asarray(oc.nlp.g(x0, par)).ravel()
        rows[momenta] = {b.name: g[b.row0:b.row0 + b.m * b.count].reshape(b.count, b.m)
                         for b in oc.tr.blocks}
    leg, bal = rows[True]["legendre"], rows[True]["momentum_balance"]
    dels = rows[False]["del"]
    assert np.max(np.abs(dels)) > 0  # the guess is not exact: the check has content
    assert np.max(np.abs(leg[1:])) < 1e-12
    # (p_0 is the start's momentum, a bound, not the guess's p-_0: the first step's rows
    # differ from the guess's by that difference)
    np.testing.assert_allclose(bal[1:-1], -dels[1:], rtol=0,
                               atol=1e-12 + 1e-9 * np.max(np.abs(dels)))
    assert np.max(np.abs(bal[-1])) < 1e-12  # p_N is the guess's p+_N


def test_auto_chooses_momenta_above_the_threshold_only(finger, finger_muscles):
    """``momenta = "auto"`` (the default) is the positions-only form up to
    AUTO_MOMENTA_NODES nodes and the momentum form above; True and False are kept at any
    size. Checked on the built transcriptions' variables, not on the flag."""
    from musclefinger.ocp.transcription import Transcription

    assert TranscriptionOptions().momenta == "auto"
    assert grasp_problem().transcription.momenta == "auto"
    assert AUTO_MOMENTA_NODES == 501  # the number the docs and the problem-file schema say
    for nodes in (AUTO_MOMENTA_NODES, AUTO_MOMENTA_NODES + 1):
        base = grasp_problem(nodes=nodes, dt_s=0.05 / (nodes - 1), compile=False)
        for choice, expect in (("auto", nodes > AUTO_MOMENTA_NODES), (True, True),
                               (False, False)):
            prob = base.replace(transcription=TranscriptionOptions(momenta=choice))
            tr = Transcription(prob, finger, finger_muscles)
            p_vars = tr.layout["p"].stop - tr.layout["p"].start
            assert tr.momenta is expect and p_vars == (finger.nv if expect else 0)
            assert {b.name for b in tr.blocks} >= ({"legendre", "momentum_balance"} if expect
                                                   else {"del"})
            assert prob.transcription.uses_momenta(nodes) is expect


def test_summary_records_the_form_used_not_the_option():
    """``summary.json``'s ``momenta_variables`` is the resolved form (a bool), also where
    the option is "auto"; and it matches the NLP the solve had."""
    sol = mf.solve_problem(_pendulum("auto", nodes=21))
    s = sol.summary()
    assert sol.success and s["momenta_variables"] is False
    assert sol.problem.transcription.momenta == "auto"


@pytest.mark.parametrize("value, fragments", [
    (None, ["transcription.momenta", "true, false or 'auto'"]),
    (1, ["transcription.momenta", "value: 1", "true, false or 'auto'"]),
    ("yes", ["'yes'", "true, false or 'auto'"]),
    ("AUTO", ["did you mean 'auto'"]),
    ("true", ["did you mean the boolean true"]),
])
def test_bad_momenta_option_is_a_typed_error(value, fragments):
    with pytest.raises(mf.errors.OCPError) as err:
        TranscriptionOptions(momenta=value)
    for f in fragments:
        assert f in str(err.value)
    assert TranscriptionOptions(momenta=np.bool_(True)).momenta is True
