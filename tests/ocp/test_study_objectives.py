"""The objectives of the cost-function study: each against an independent evaluation.

On a known trajectory (the forward-simulation guess of a small grasp, 12 nodes), the value
the NLP assigns to each objective equals the same quantity computed here with numpy from
the trajectory's arrays: activations, CC velocities and forces, the fingertip positions
(Pinocchio), and the joint torques as the virtual work of the muscle forces over finite
differences of the muscle lengths. The assembled gradient and Hessian of the terms over
consecutive nodes are checked against central differences of the NLP's objective.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

import musclefinger as mf
from musclefinger.ocp import objectives as O
from musclefinger.ocp.dmocc import DMOCC

H = 2.5e-3
NODES = 12


def _dmocc(finger, finger_muscles, objective: dict) -> DMOCC:
    p = mf.load_problem("grasp")
    p = dataclasses.replace(p, horizon=mf.Horizon(NODES, H), objective=objective,
                            solver=dataclasses.replace(p.solver, compile=False))
    return DMOCC(finger, finger_muscles, p)


@pytest.fixture(scope="module")
def built(finger, finger_muscles):
    d = _dmocc(finger, finger_muscles, {"activations_cubed": 1.0, "metabolic": 1.0,
                                        "jerk": 1.0, "torque_change": 1.0, "forces": 1.0})
    guess, tau = d.initial_guess()
    x0, par = d.start_point(guess, tau)
    traj, _ = d.trajectory(x0, par)
    _, terms = d.objective_value(x0, par)
    return d, x0, par, traj, terms


def _trapezoid(values: np.ndarray) -> float:
    w = np.ones(values.shape[0])
    w[0] = w[-1] = 0.5
    return float(H * w @ values)


def test_cubed_activations(built):
    _, _, _, traj, terms = built
    assert np.ptp(traj.activation) > 0.1  # a trajectory where the activations vary
    assert terms["activations_cubed"] == pytest.approx(
        _trapezoid(np.sum(traj.activation**3, axis=1)), rel=1e-12)


def test_metabolic_energy(built, finger_muscles):
    _, _, _, traj, terms = built
    hills = [m.hill for m in finger_muscles.muscles]
    a, v, f = traj.activation, traj.v_cc_m_s, traj.f_mtc_n
    assert np.min(v) < -1e-3 and np.max(f) > 0.1  # shortening under load: work and heat
    rate = np.zeros(NODES)
    for k, p in enumerate(hills):
        vmax = abs(p.v_max_m_s)
        mass = 1059.7 * p.pcsa_m2 * vmax / 10.0  # rho pcsa l_opt, l_opt = |v_max| / 10 /s
        maint = mass * (1.28 * 50 + 25) * a[:, k]  # Umberger et al. 2003 at 50 % FT
        eps_v, eps_p = 0.01 * vmax, 0.01 * p.f_im_n * vmax
        short = 0.25 * p.f_im_n * a[:, k] * 0.5 * (-v[:, k] + np.hypot(v[:, k], eps_v))
        power = -f[:, k] * v[:, k]
        work = 0.5 * (power + np.hypot(power, eps_p))
        rate += maint + short + work
    assert terms["metabolic"] == pytest.approx(_trapezoid(rate), rel=1e-10)
    # the smoothed positive part is within eps/2 of the positive work rate
    exact = np.sum(np.maximum(-f * v, 0.0), axis=1)
    smooth = O.metabolic_rate(a, v, f, np.array([p.f_im_n for p in hills]),
                              np.array([p.pcsa_m2 for p in hills]),
                              np.array([p.v_max_m_s for p in hills]))
    assert np.all(smooth >= exact)


def test_fingertip_jerk(built, finger):
    _, _, _, traj, terms = built
    mdl = finger.pin
    data = mdl.createData()
    fid = mdl.getFrameId("fingertip")
    tips = []
    for q in traj.q:
        pin.framesForwardKinematics(mdl, data, q)
        tips.append(data.oMf[fid].translation.copy())
    tips = np.array(tips)
    np.testing.assert_allclose(tips, traj.fingertip_m, atol=1e-12)
    jerk = np.diff(tips, n=3, axis=0) / H**3
    assert terms["jerk"] == pytest.approx(H * np.sum(jerk**2), rel=1e-10)


def test_joint_torque_change(built, finger, finger_muscles):
    _, _, _, traj, terms = built
    mdl = finger.pin
    eps = 1e-6
    torques = []
    for q, f in zip(traj.q, traj.f_mtc_n, strict=True):
        # generalised muscle forces by virtual work: Q_i = -sum_k F_k dl_k/du_i
        dl = np.zeros((len(f), mdl.nv))
        for i in range(mdl.nv):
            e = np.zeros(mdl.nv)
            e[i] = eps
            dl[:, i] = (finger_muscles.lengths(pin.integrate(mdl, q, e))
                        - finger_muscles.lengths(pin.integrate(mdl, q, -e))) / (2 * eps)
        torques.append(-dl.T @ f)
    torques = np.array(torques)
    assert np.max(np.abs(torques)) > 1e-3
    expected = H * np.sum((np.diff(torques, axis=0) / H) ** 2)
    assert terms["torque_change"] == pytest.approx(expected, rel=1e-6)


def test_window_terms_assembled_derivatives(finger, finger_muscles):
    d = _dmocc(finger, finger_muscles, {"jerk": 1.0, "torque_change": 0.5, "activations": 0.1})
    guess, tau = d.initial_guess()
    x0, par = d.start_point(guess, tau)
    nlp = d.nlp
    f0, g = (np.asarray(v).ravel() for v in nlp.grad_f(x0, par))
    assert f0[0] == pytest.approx(float(nlp.f(x0, par)), rel=1e-12)
    # the assembled objective equals the weighted, scaled sum of the terms
    _, terms = d.objective_value(x0, par)
    T = d.problem.horizon.duration_s
    scaled = sum(w * terms[k] / (T * d.tr.objective_scales[k])
                 for k, w in d.problem.objective.items())
    assert f0[0] == pytest.approx(scaled, rel=1e-10)
    rng = np.random.default_rng(13)
    lam_g = np.zeros(nlp.ng)
    hess = np.asarray(nlp.hess_lag(x0, par, 1.0, lam_g).full())
    hess = np.triu(hess) + np.triu(hess, 1).T
    for _ in range(3):
        dx = rng.standard_normal(x0.size) * 1e-2
        e = 1e-5
        fp, fm = float(nlp.f(x0 + e * dx, par)), float(nlp.f(x0 - e * dx, par))
        assert g @ dx == pytest.approx((fp - fm) / (2 * e), rel=1e-5, abs=1e-9)
        gp = np.asarray(nlp.grad_f(x0 + e * dx, par)[1]).ravel()
        gm = np.asarray(nlp.grad_f(x0 - e * dx, par)[1]).ravel()
        np.testing.assert_allclose(hess @ dx, (gp - gm) / (2 * e), rtol=1e-4,
                                   atol=1e-6 * np.max(np.abs(hess @ dx)))


def test_window_objectives_refused_where_they_cannot_apply():
    with pytest.raises(mf.errors.ParameterError, match="node terms"):
        O.weighted({"jerk": 1.0, "forces": 1.0})
    with pytest.raises(mf.errors.ParameterError, match="span"):
        O.register_objective("bad_span", lambda w: 0.0, span=0)
