"""Passive joint properties: elastic limit moments (a potential) and damping (a force).

What is checked, each against an independent truth: the limit moment is minus the
derivative of its potential (closed form against central differences) and takes its
stated value at the limits; the spherical chart recovers the angles a rotation was built
from; the passive generalised force is minus the manifold gradient of the potential
(finite differences with ``pin.integrate``); the variational integrator with the elastic
potential keeps its energy error bounded and second order, and its angular-momentum balance
about the MCP (which the MCP's elastic moment changes) at round-off; with damping, the
energy lost equals the work of the damping forces computed independently from the nodes
(up to the integrator's O(h^2) energy error, measured to shrink fourfold when h halves),
in both integrator families; the forward experiment of the paper (flexors on) keeps every
joint inside its range with the bundled passive set, and leaves it without; the optimal
control problem's DEL rows contain the passive terms; bad input gives typed errors.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
from manifold import tangent_differences

import musclefinger as mf
from musclefinger.dynamics.variational import VariationalIntegrator
from musclefinger.errors import MuscleFileError, ParameterError, UnknownNameError
from musclefinger.passive import (
    PassiveDof,
    PassiveJoints,
    limit_moment,
    limit_potential,
    spherical_angles,
)


@pytest.fixture(scope="module")
def passive(finger):
    """The bundled passive set of the paper's finger (off by default, on here)."""
    return mf.load_passive(finger, "finger")


def _elastic_only(pj: PassiveJoints) -> PassiveJoints:
    return PassiveJoints(pj.pin, [dataclasses.replace(d, damping_nm_s_rad=0.0)
                                  for d in pj.dofs])


def _damping_only(pj: PassiveJoints) -> PassiveJoints:
    return PassiveJoints(pj.pin, [dataclasses.replace(d, limit_moment_nm=0.0,
                                                      upper_limit_moment_nm=0.0)
                                  for d in pj.dofs])


#: A start that swings the finger into its limits: MCP flexion/abduction, PIP, DIP [rad/s].
V_INTO_LIMITS = np.array([0.5, -6.0, 4.0, -5.0, -8.0])


# ----------------------------------------------------------------------------- the curves
def test_limit_moment_is_minus_the_potential_derivative():
    dof = PassiveDof("pip", "flexion", -0.1, 1.9, 0.2, 0.08, 0.0)
    theta = np.linspace(-0.4, 2.2, 27)
    eps = 1e-6
    fd = -(limit_potential(theta + eps, dof) - limit_potential(theta - eps, dof)) / (2 * eps)
    np.testing.assert_allclose(limit_moment(theta, dof), fd, rtol=1e-7, atol=1e-9)
    # at the limits the moment is A, less the other limit's (tiny) share, with its sign
    tail = np.exp(-(dof.upper_rad - dof.lower_rad) / dof.width_rad)
    assert limit_moment(dof.lower_rad, dof) == pytest.approx(0.2 * (1 - tail), rel=1e-14)
    assert limit_moment(dof.upper_rad, dof) == pytest.approx(-0.2 * (1 - tail), rel=1e-14)
    # it grows by e per width beyond a limit, and vanishes mid-range
    ratio = limit_moment(dof.lower_rad - dof.width_rad, dof) / limit_moment(dof.lower_rad, dof)
    assert ratio == pytest.approx(np.e, rel=1e-8)
    assert abs(limit_moment(0.9, dof)) < 1e-5 * 0.2
    # the upper limit with its own moment and width: the closed form against differences,
    # and its own e-folding beyond the upper limit
    two = dataclasses.replace(dof, upper_limit_moment_nm=0.05, upper_width_rad=0.3)
    fd = -(limit_potential(theta + eps, two) - limit_potential(theta - eps, two)) / (2 * eps)
    np.testing.assert_allclose(limit_moment(theta, two), fd, rtol=1e-7, atol=1e-9)
    lower_part = 0.2 * np.exp((two.lower_rad - theta) / two.width_rad)
    upper_part = lower_part - limit_moment(theta, two)
    np.testing.assert_allclose(upper_part, 0.05 * np.exp((theta - two.upper_rad) / 0.3),
                               rtol=1e-12, atol=1e-14)  # atol: cancellation below the limit


def test_spherical_chart_recovers_its_angles():
    rng = np.random.default_rng(7)
    ey, ez, ex = np.eye(3)[1], np.eye(3)[2], np.eye(3)[0]
    for _ in range(20):
        f, a, x = rng.uniform(-1.4, 1.4), rng.uniform(-1.2, 1.2), rng.uniform(-1.4, 1.4)
        rot = pin.exp3(f * ey) @ pin.exp3(a * ez) @ pin.exp3(x * ex)
        got = spherical_angles(rot)
        np.testing.assert_allclose([got["flexion"], got["abduction"], got["axial"]],
                                   [f, a, x], atol=1e-12)


def test_passive_force_is_minus_the_manifold_gradient(finger, passive):
    """tau_p = -dV/du against central differences with pin.integrate, seeded postures."""
    energy, tau = passive.functions()
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = pin.integrate(finger.pin, finger.neutral(), rng.uniform(-0.8, 0.8, finger.nv))
        fd = -tangent_differences(finger, passive.potential, q)
        got = np.asarray(tau(q)).ravel()
        np.testing.assert_allclose(got, fd, rtol=1e-6, atol=1e-9 * np.abs(fd).max())
        assert float(energy(q)) == pytest.approx(passive.potential(q), rel=1e-14)


# -------------------------------------------------------------------- the integrators
def _free_run(finger, pj, h, t_end=0.2):
    vi = VariationalIntegrator(finger, mf.MuscleSet(finger, [], passive=pj), h, compile=False)
    return vi.run(None, t_end, v0=V_INTO_LIMITS)


def test_variational_energy_with_the_potential(finger, passive):
    """Elastic potential only: joints driven into their limits; the energy error is bounded,
    O(h^2) (quarters when h halves), and the momentum balance about the MCP holds to
    round-off with the MCP's elastic moment in it."""
    pj = _elastic_only(passive)
    errs = []
    for h in (2e-4, 1e-4):
        tr = _free_run(finger, pj, h)
        b = mf.balance(tr)
        v_el = np.array([pj.potential(q) for q in tr.q])
        assert v_el.max() > v_el[0] + 0.2 * b.energy_scale_j  # the limits were reached
        assert b.momentum_max_rel < 1e-13
        errs.append(np.abs(tr.energy_j - tr.energy_j[0]).max())
    assert errs[1] < 0.1 * b.energy_scale_j
    assert 3.3 < errs[0] / errs[1] < 4.7, errs


def test_damping_dissipation_equals_the_damping_work(finger, passive):
    """Damping only (and gravity): E_N - E_0 equals the work of the discrete damping
    forces, recomputed here from the nodes as sum -u^T C u / h (u = pin.difference), up to
    the O(h^2) energy error of the integrator."""
    pj = _damping_only(passive)
    c = pj.damping_matrix()
    gaps = []
    for h in (2e-4, 1e-4):
        tr = _free_run(finger, pj, h)
        u = np.array([pin.difference(finger.pin, tr.q[n], tr.q[n + 1])
                      for n in range(tr.steps)])
        work = -np.einsum("ni,ij,nj->", u, c, u) / h
        np.testing.assert_allclose(tr.work_j[-1], work, rtol=1e-12)  # what W reports
        de = tr.energy_j[-1] - tr.energy_j[0]
        assert work < -0.3 * tr.energy_j[0]  # a real loss
        gaps.append(abs(de - work))
        assert mf.balance(tr).momentum_max_rel < 1e-13
    assert gaps[1] < 1e-3 * abs(work)
    assert 3.3 < gaps[0] / gaps[1] < 4.7, gaps


def test_classic_integrator_energy_balance_with_passive(finger, passive):
    """rk8 at a fine fixed step: E(T) - E(0) = W(T) (damping work; the elastic part in E)."""
    tr = mf.simulate_classic(finger, mf.MuscleSet(finger, [], passive=passive),
                             method="rk8", t_end_s=0.2, dt_s=2e-4, v0=V_INTO_LIMITS)
    v_el = np.array([passive.potential(q) for q in tr.q])
    assert v_el.max() > 0.0 and tr.work_j[-1] < 0
    b = mf.balance(tr)
    assert abs(b.energy_total_j) < 1e-8 * b.energy_scale_j
    # the same motion as the variational integrator, to the latter's O(h^2) error
    vi = _free_run(finger, passive, 2e-4)
    assert np.abs(vi.q[-1] - tr.q[-1]).max() < 2e-3


def test_forward_experiment_stays_in_range_with_passive(finger, passive):
    from musclefinger.experiments import prepare_experiment, simulate

    exp = prepare_experiment("finger")
    angles = {}
    for on in (False, True):
        e = dataclasses.replace(exp, muscles=exp.muscles.with_passive(passive if on else None))
        tr = simulate(e, "variational", compile=False)
        assert tr.converged
        angles[on] = np.array([passive.angles(q) for q in tr.q])
        if on:
            assert mf.balance(tr).momentum_max_rel < 1e-13
    lo = np.array([d.lower_rad for d in passive.dofs])
    hi = np.array([d.upper_rad for d in passive.dofs])
    inside = (angles[True] >= lo) & (angles[True] <= hi)
    assert inside.all(), np.degrees(angles[True][~inside.all(axis=1)][:3])
    # without them the DIP hyperextends beyond its range (the observation)
    dip = [d.joint for d in passive.dofs].index("dip")
    assert angles[False][-1, dip] < lo[dip]


def test_ocp_del_rows_contain_the_passive_terms(finger, finger_muscles, passive):
    """The transcription's DEL block on a trajectory of the integrator with passive
    properties vanishes; without them (the same trajectory) it does not."""
    from musclefinger.experiments import prepare_experiment, simulate
    from musclefinger.ocp.transcription import Transcription

    h = 5e-4
    exp = prepare_experiment("finger")
    with_p = finger_muscles.with_passive(passive)
    problem = mf.grasp_problem(nodes=21, dt_s=h)
    tr = simulate(dataclasses.replace(exp, muscles=with_p), "variational", compile=False,
                  dt_s=h, t_end_s=0.01, smooth=problem.muscle.smooth)  # the OCP's curves
    res = {}
    for key, mus in (("on", with_p), ("off", finger_muscles)):
        t = Transcription(problem, finger, mus)
        r = np.asarray(t.dm.del_residual.map(tr.steps - 1)(
            tr.q[:-2].T, tr.q[1:-1].T, tr.q[2:].T, tr.dl_cc_m[1:-1].T, h))
        res[key] = np.abs(r).max() / (h * t.tau_scale)
    assert res["on"] < 1e-9 < 1e-3 < res["off"], res


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("kw, field", [
    ({"lower_rad": 1.0, "upper_rad": 0.5}, "lower_rad, upper_rad"),
    ({"damping_nm_s_rad": -1.0}, "damping_nm_s_rad"),
    ({"width_rad": 0.0}, "width_rad"),
    ({"limit_moment_nm": float("nan")}, "limit_moment_nm"),
    ({"dof": "twist"}, "dof"),
    ({"upper_width_rad": 0.0}, "upper_width_rad"),
    ({"upper_limit_moment_nm": -0.1}, "upper_limit_moment_nm"),
])
def test_bad_passive_dof(kw, field):
    base = {"joint": "pip", "lower_rad": -0.1, "upper_rad": 1.9}
    with pytest.raises(ParameterError) as exc:
        PassiveDof(**{**base, **kw})
    assert exc.value.field == field


def test_passive_dofs_checked_against_the_model(finger):
    with pytest.raises(UnknownNameError):
        PassiveJoints(finger, [PassiveDof("pipp", "flexion", 0.0, 1.0)])
    with pytest.raises(ParameterError, match="one dof"):
        PassiveJoints(finger, [PassiveDof("pip", "abduction", 0.0, 1.0)])
    with pytest.raises(ParameterError, match="twice"):
        PassiveJoints(finger, [PassiveDof("pip", "flexion", 0.0, 1.0)] * 2)
    cart = mf.load_model("cartpole")
    with pytest.raises(ParameterError, match="revolute"):
        PassiveJoints(cart, [PassiveDof("slider", "flexion", -1.0, 1.0)])


def test_bad_passive_table_in_a_muscle_file(finger, tmp_path):
    src = mf.model.bundled_path("finger", "_muscles.toml").read_text()
    bad = tmp_path / "m.toml"
    bad.write_text(src + '\n[[passive]]\njoint = "pip"\nlower_rad = -0.1\nupper_rad = 1.9\n'
                   'dampin_nm_s_rad = 1e-4\n')
    with pytest.raises(MuscleFileError) as exc:
        mf.load_muscles(finger, bad)
    assert exc.value.field == "passive[0].dampin_nm_s_rad" and "damping_nm_s_rad" in str(exc.value)
    bad.write_text(src + '\n[[passive]]\njoint = "pip"\nlower_rad = 2.0\nupper_rad = 1.9\n')
    with pytest.raises(MuscleFileError) as exc:
        mf.load_muscles(finger, bad)
    assert str(bad) in str(exc.value) and exc.value.field == "passive[0].lower_rad, upper_rad"


def test_passive_round_trip_and_defaults(finger, finger_muscles, passive, tmp_path):
    assert finger_muscles.passive is None  # off for the paper's finger
    path = mf.muscles.save_muscles(finger_muscles.with_passive(passive), tmp_path / "m.toml")
    back = mf.load_muscles(finger, path)
    assert back.passive is not None and back.passive.dofs == passive.dofs
    assert mf.load_passive(finger, path).dofs == passive.dofs
    index7 = mf.load_model("index7")
    assert mf.load_muscles(index7, "index7").passive is not None  # on for index7


def test_passive_set_rechecked_for_another_model(passive):
    index7 = mf.load_model("index7")  # the same joints: accepted, rebound
    assert mf.MuscleSet(index7, [], passive=passive).passive.pin is index7.pin
    cart = mf.load_model("cartpole")  # other joints: a typed error naming the joint
    with pytest.raises(UnknownNameError):
        mf.MuscleSet(cart, [], passive=passive)
