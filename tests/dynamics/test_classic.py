"""Tests of the classic Runge-Kutta comparators (musclefinger.dynamics.classic)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

import musclefinger
from musclefinger.dynamics import classic
from musclefinger.dynamics.balance import balance, balance_joint
from musclefinger.dynamics.classic import ClassicODE, ConfigurationRate, simulate_classic
from musclefinger.dynamics.momentum import angular_momentum_about
from musclefinger.dynamics.trajectory import ActivationSchedule
from musclefinger.errors import (
    ConvergenceError,
    ParameterError,
    UnknownNameError,
    UnsupportedJointError,
)
from musclefinger.muscles import MuscleSet

EPS = np.finfo(float).eps


# --------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def unforced_arm():
    model = musclefinger.load_model("arm")
    return model, MuscleSet(model, []), ActivationSchedule.constant([], ())


def _paper_schedule(muscles: MuscleSet) -> ActivationSchedule:
    """Section 4.2: flexors fully activated, the extensor MED at A0."""
    levels = [1.0 if m.role == "flexor" else m.hill.a0 for m in muscles.muscles]
    return ActivationSchedule.constant(levels, muscles.hill)


@pytest.fixture(scope="module")
def finger_rk45(finger, finger_muscles):
    model, muscles = finger, finger_muscles
    return simulate_classic(model, muscles, _paper_schedule(muscles), method="rk45",
                            t_end_s=0.01, dt_s=1e-4)


def _random_states(model, muscles, rng, n):
    """Configurations near the straight finger, velocities, CC states around isometric."""
    out = []
    for _ in range(n):
        q = pin.integrate(model.pin, model.neutral(), rng.uniform(-0.6, 0.6, model.nv))
        v = rng.normal(0.0, 3.0, model.nv)
        act = rng.uniform(0.01, 1.0, len(muscles))
        dl = muscles.isometric_states(q, act) + rng.normal(0.0, 1e-3, len(muscles))
        out.append((q, v, dl, act))
    return out


# ------------------------------------------------------------------ kinematic helpers
@pytest.mark.parametrize("name", ["finger", "arm"])
def test_configuration_rate_is_the_derivative_of_integrate(name):
    model = musclefinger.load_model(name)
    rate = ConfigurationRate(model.pin)
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = pin.integrate(model.pin, model.neutral(), rng.normal(size=model.nv))
        v = rng.normal(size=model.nv)
        h = 1e-6
        fd = (pin.integrate(model.pin, q, h * v) - pin.integrate(model.pin, q, -h * v)) / (2 * h)
        np.testing.assert_allclose(rate(q, v), fd, atol=1e-9)
        np.testing.assert_allclose(classic.configuration_rate(model.pin, q, v), fd, atol=1e-9)


def test_configuration_rate_handles_prismatic_and_unaligned_joints():
    m = pin.Model()
    j1 = m.addJoint(0, pin.JointModelPX(), pin.SE3.Identity(), "px")
    j2 = m.addJoint(j1, pin.JointModelRevoluteUnaligned(np.array([0.0, 0.6, 0.8])),
                    pin.SE3.Identity(), "ru")
    m.addJoint(j2, pin.JointModelPrismaticUnaligned(np.array([1.0, 0.0, 0.0])),
               pin.SE3.Identity(), "pu")
    q, v = np.array([0.1, 0.2, 0.3]), np.array([1.0, -2.0, 3.0])
    np.testing.assert_array_equal(ConfigurationRate(m)(q, v), v)


def test_free_flyer_rate_is_pinocchios_integrate():
    """``q_dot`` of a free flyer against the central difference of ``pin.integrate``."""
    m = pin.Model()
    m.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "free")
    rng = np.random.default_rng(11)
    rate = ConfigurationRate(m)
    for _ in range(5):
        q = pin.randomConfiguration(m, -np.ones(7), np.ones(7))
        v = rng.normal(size=6)
        eps = 1e-6
        fd = (pin.integrate(m, q, eps * v) - pin.integrate(m, q, -eps * v)) / (2 * eps)
        np.testing.assert_allclose(rate(q, v), fd, rtol=0, atol=1e-9)


@pytest.mark.parametrize("joint", [pin.JointModelPlanar(), pin.JointModelRUBX()])
def test_unsupported_joint_raises(joint):
    m = pin.Model()
    m.addJoint(0, joint, pin.SE3.Identity(), "odd")
    with pytest.raises(UnsupportedJointError) as exc:
        ConfigurationRate(m)
    assert exc.value.element == "odd"


def test_angular_momentum_matches_centroidal_momentum(finger):
    model = finger
    rng = np.random.default_rng(2)
    point = np.array([0.01, -0.02, 0.03])  # any point: checks the shift as well
    for _ in range(5):
        q = pin.integrate(model.pin, model.neutral(), rng.normal(size=model.nv))
        v = rng.normal(size=model.nv)
        L = angular_momentum_about(model.pin, q, v, point)[0]
        hg = pin.computeCentroidalMomentum(model.pin, model.pin.createData(), q, v)
        com = pin.centerOfMass(model.pin, model.pin.createData(), q)
        expected = hg.angular + np.cross(com - point, hg.linear)
        np.testing.assert_allclose(L, expected, atol=1e-15)


# ---------------------------------------------------------------- the right-hand side
@pytest.mark.parametrize("smooth", [False, True])
def test_compiled_rhs_equals_the_muscleset_api(finger, finger_muscles, smooth):
    model, muscles = finger, finger_muscles
    sched = _paper_schedule(muscles)
    fast = ClassicODE(model, muscles, sched, smooth=smooth)
    ref = ClassicODE(model, muscles, sched, smooth=smooth, muscle_eval="reference")
    rng = np.random.default_rng(3)
    for q, v, dl, _ in _random_states(model, muscles, rng, 8):
        y = fast.initial_state(q, dl)
        y[model.nq:model.nq + model.nv] = v
        a, b = fast(0.0, y), ref(0.0, y)
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-13)
    # also the out-of-domain flags agree (the random states include clipped f_v)
    assert fast.out_of_domain_calls == ref.out_of_domain_calls > 0
    np.testing.assert_array_equal(fast.out_of_domain_by_muscle, ref.out_of_domain_by_muscle)


def test_rhs_parts_are_the_paper_quantities(finger, finger_muscles):
    """tau = generalized_force(tensions), v_CC from evaluate(), W_dot = tau.v, and I_dot
    is the moment about the MCP centre of gravity and of the muscle forces, computed here
    independently from body centres of mass and path points."""
    model, muscles = finger, finger_muscles
    sched = _paper_schedule(muscles)
    ode = ClassicODE(model, muscles, sched)
    mdl = model.pin
    data = mdl.createData()
    j = balance_joint(model)
    g_vec = mdl.gravity.linear
    rng = np.random.default_rng(4)
    nq, nv, n = model.nq, model.nv, len(muscles)
    for q, v, dl, _ in _random_states(model, muscles, rng, 5):
        act = sched(0.0)
        y = ode.initial_state(q, dl)
        y[nq:nq + nv] = v
        dy = ode(0.0, y)
        f = muscles.tensions(q, dl)
        tau = muscles.generalized_force(q, f)
        nodes = muscles.evaluate(q, dl, act)
        np.testing.assert_allclose(dy[nq + nv:nq + nv + n], [nd.v_cc_m_s for nd in nodes],
                                   rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(dy[nq:nq + nv], pin.aba(mdl, data, q, v, tau), rtol=1e-10)
        np.testing.assert_allclose(dy[nq + nv + n], tau @ v, rtol=1e-10, atol=1e-14)
        # independent moment about the balance point
        pin.forwardKinematics(mdl, data, q)
        c = data.oMi[j].translation
        moment = np.zeros(3)
        for i in range(1, mdl.njoints):
            com = data.oMi[i].act(mdl.inertias[i].lever)
            moment += np.cross(com - c, mdl.inertias[i].mass * g_vec)
        # the tendon pulls each vertex of its path (points, and the tangent/arc points of
        # wrapping cylinders, which move with the cylinder's frame) by F (e_next - e_prev)
        for (pts, frames), fk in zip(muscles.path_polylines(q, frames=True), f, strict=True):
            for a in range(len(pts)):
                force = np.zeros(3)
                if a + 1 < len(pts):
                    force += fk * (pts[a + 1] - pts[a]) / np.linalg.norm(pts[a + 1] - pts[a])
                if a > 0:
                    force -= fk * (pts[a] - pts[a - 1]) / np.linalg.norm(pts[a] - pts[a - 1])
                if mdl.frames[mdl.getFrameId(frames[a])].parentJoint != 0:
                    moment += np.cross(pts[a] - c, force)
        np.testing.assert_allclose(dy[nq + nv + n + 1:], moment, rtol=1e-10, atol=1e-15)


def test_activation_kernels_equal_the_schedule(finger_muscles):
    muscles = finger_muscles
    t = np.linspace(-0.01, 0.3, 37)
    for sched in (
        _paper_schedule(muscles),
        ActivationSchedule.step_response([True, False, True], muscles.hill),
        ActivationSchedule.sampled([0.0, 0.1, 0.2], [[0.01, 1, 0.5], [1, 0.02, 0.5],
                                                     [0.3, 0.3, 0.3]], muscles.hill),
    ):
        fn = classic.activation_function(sched)
        got = np.array([fn(float(ti)).copy() for ti in t])
        np.testing.assert_allclose(got, sched(t), rtol=1e-15, atol=1e-15)


# ------------------------------------------------------------------- the integrators
def test_rk8_takes_fixed_steps(arm, arm_muscles):
    model, muscles = arm, arm_muscles
    sched = ActivationSchedule.step_response([True], muscles.hill)
    tr = simulate_classic(model, muscles, sched, method="rk8", t_end_s=0.01, dt_s=1e-4)
    assert tr.converged and tr.integrator == "rk8"
    assert tr.info["n_steps"] == 100 and tr.info["n_rejected"] == 0
    assert tr.info["n_rhs"] == 12 * 100 + 1  # DOP853: 12 stages a step, + the first f
    assert abs(tr.info["h_min_s"] - 1e-4) < 1e-15 and abs(tr.info["h_max_s"] - 1e-4) < 1e-15
    np.testing.assert_allclose(tr.t_s, 1e-4 * np.arange(101), rtol=0, atol=1e-17)


def test_rk45_is_solve_ivp_with_t_eval(arm, arm_muscles):
    model, muscles = arm, arm_muscles
    sched = ActivationSchedule.step_response([True], muscles.hill)
    tr = simulate_classic(model, muscles, sched, method="rk45", t_end_s=0.02, dt_s=1e-3)
    ode = ClassicODE(model, muscles, sched)
    y0 = ode.initial_state(model.neutral(), muscles.isometric_states(model.neutral(), sched(0)))
    sol = solve_ivp(ode, (0.0, 0.02), y0, method="RK45", t_eval=tr.t_s, rtol=1e-3, atol=1e-6)
    lay = ode.layout
    np.testing.assert_allclose(sol.y.T[:, lay.v], tr.v, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(sol.y.T[:, lay.dl_cc], tr.dl_cc_m, rtol=1e-13, atol=1e-18)
    np.testing.assert_allclose(sol.y.T[:, lay.impulse], tr.angular_impulse, atol=1e-18)
    steps = solve_ivp(ode, (0.0, 0.02), y0, method="RK45", rtol=1e-3, atol=1e-6)
    assert tr.info["n_steps"] == steps.t.size - 1
    assert tr.info["n_rhs"] == steps.nfev


def test_unforced_pendulum_energy_balance(unforced_arm):
    """No muscles: E must be constant. RK45 at ode45's tolerances shows a clearly visible
    balance error; fixed-step rk8 at a small step is at round-off."""
    model, muscles, sched = unforced_arm
    rk45 = balance(simulate_classic(model, muscles, sched, method="rk45", t_end_s=0.4,
                                    dt_s=1e-3))
    rk8 = balance(simulate_classic(model, muscles, sched, method="rk8", t_end_s=0.4,
                                   dt_s=1e-3))
    roundoff = EPS * rk45.energy_scale_j
    print(f"\nunforced arm: energy balance per step, rk45 max {rk45.energy_max_abs:.3e} J "
          f"(rel {rk45.energy_max_rel:.3e}), rk8 max {rk8.energy_max_abs:.3e} J "
          f"(rel {rk8.energy_max_rel:.3e}), round-off {roundoff:.1e} J")
    assert rk45.energy_max_abs > 1e3 * roundoff
    assert rk8.energy_max_rel < 1e-12


def test_rk8_convergence_order(unforced_arm):
    model, muscles, sched = unforced_arm
    ref = simulate_classic(model, muscles, sched, method="rk8", t_end_s=0.2, dt_s=1e-3)
    y_ref = np.r_[ref.q[-1], ref.v[-1]]
    errs = []
    for dt in (0.05, 0.025, 0.0125):
        tr = simulate_classic(model, muscles, sched, method="rk8", t_end_s=0.2, dt_s=dt)
        errs.append(float(np.abs(np.r_[tr.q[-1], tr.v[-1]] - y_ref).max()))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    print(f"\nrk8 final-state errors {errs}, observed orders {orders}")
    assert np.all(orders >= 6.0)


def test_finger_angular_momentum_balance_rk45(finger_rk45):
    tr = finger_rk45
    b = balance(tr)
    assert tr.converged and tr.angular_momentum is not None
    roundoff = EPS * b.momentum_scale
    print(f"\nfinger rk45: momentum balance per step max {b.momentum_max_abs:.3e} N m s "
          f"(rel {b.momentum_max_rel:.3e}); energy max {b.energy_max_abs:.3e} J "
          f"(rel {b.energy_max_rel:.3e})")
    assert 1e3 * roundoff < b.momentum_max_abs
    assert b.momentum_max_rel < 1e-2
    np.testing.assert_allclose(tr.balance_point_m, np.zeros(3), atol=1e-15)


def test_rk45_quaternion_norm_drifts(finger_rk45, unforced_arm):
    model, muscles, sched = unforced_arm
    arm = simulate_classic(model, muscles, sched, method="rk45", t_end_s=0.4, dt_s=1e-3)
    for tr in (finger_rk45, arm):
        err = tr.info["quaternion_norm_error_max"]
        print(f"\n{tr.model} rk45: max | |quat| - 1 | = {err:.3e}, "
              f"final {tr.info['quaternion_norm_error_final']:.3e}")
        assert 1e3 * EPS < err < 1e-2
        # the stored configurations are normalised
        np.testing.assert_allclose(np.linalg.norm(tr.q[:, :4], axis=1), 1.0, atol=1e-15)


def test_tight_rk45_and_fine_rk8_agree_on_the_fingertip(finger, finger_muscles):
    """Both converge to the same solution. rk8 needs dt = 1e-5 here, not 1e-4: the extensor
    at A0 makes the ODE stiff (eigenvalues down to about -3e5 1/s where its f_v nears the
    eccentric asymptote), and h = 1e-4 is outside DOP853's stability region."""
    model, muscles = finger, finger_muscles
    sched = _paper_schedule(muscles)
    tight = simulate_classic(model, muscles, sched, method="rk45", t_end_s=0.01, dt_s=1e-4,
                             rtol=1e-10, atol=1e-12)
    rk8 = simulate_classic(model, muscles, sched, method="rk8", t_end_s=0.01, dt_s=1e-5)
    d = np.linalg.norm(tight.fingertip_m[-1] - rk8.fingertip_m[-1])
    print(f"\nfinger 0.01 s: |tip(rk45 tight) - tip(rk8, 1e-5)| = {d:.3e} m")
    assert d < 1e-6


def test_trajectory_is_complete_and_starts_isometric(finger_rk45, finger, finger_muscles):
    model, muscles = finger, finger_muscles
    tr = finger_rk45
    n = tr.t_s.size
    assert n == 101 and tr.t_s[-1] == pytest.approx(0.01, abs=1e-15)
    for name, shape in (("q", (n, model.nq)), ("v", (n, model.nv)), ("activation", (n, 3)),
                        ("dl_cc_m", (n, 3)), ("v_cc_m_s", (n, 3)), ("l_mtc_m", (n, 3)),
                        ("f_mtc_n", (n, 3)), ("kinetic_j", (n,)), ("potential_j", (n,)),
                        ("work_j", (n,)), ("fingertip_m", (n, 3)),
                        ("angular_momentum", (n, 3)), ("angular_impulse", (n, 3))):
        arr = getattr(tr, name)
        assert arr.shape == shape, name
        assert np.all(np.isfinite(arr)), name
    assert tr.muscle_names == muscles.names and tr.residual is None
    assert tr.kinetic_j[0] == 0.0 and tr.work_j[0] == 0.0
    np.testing.assert_allclose(tr.v_cc_m_s[0], 0.0, atol=1e-12)  # isometric start
    np.testing.assert_allclose(tr.l_mtc_m[0], muscles.lengths(model.neutral()), rtol=1e-14)
    np.testing.assert_allclose(tr.f_mtc_n, [muscles.tensions(q, d) for q, d in
                                            zip(tr.q, tr.dl_cc_m, strict=True)], rtol=1e-10,
                               atol=1e-13)
    data = model.pin.createData()
    fid = model.frame_id("fingertip")
    pin.framesForwardKinematics(model.pin, data, tr.q[-1])
    np.testing.assert_allclose(tr.fingertip_m[-1], data.oMf[fid].translation, atol=1e-15)


def test_out_of_domain_fv_is_counted_not_nan(finger, finger_muscles):
    model, muscles = finger, finger_muscles
    sched = _paper_schedule(muscles)
    tr = simulate_classic(model, muscles, sched, method="rk8", t_end_s=0.005, dt_s=1e-4)
    assert tr.converged
    assert tr.info["fv_out_of_domain_rhs_calls"] > 0
    assert sum(tr.info["fv_out_of_domain_nodes"].values()) > 0
    assert tr.info["fv_out_of_domain_first_t_s"] >= 0.0
    assert "outside the invertible range" in tr.message
    assert np.all(np.isfinite(tr.v_cc_m_s)) and np.all(np.isfinite(tr.q))


def test_reference_muscle_evaluation_gives_the_same_trajectory(finger, finger_muscles):
    model, muscles = finger, finger_muscles
    sched = _paper_schedule(muscles)
    kw = dict(method="rk8", t_end_s=0.001, dt_s=1e-4)
    a = simulate_classic(model, muscles, sched, **kw)
    b = simulate_classic(model, muscles, sched, muscle_eval="reference", **kw)
    np.testing.assert_allclose(a.fingertip_m, b.fingertip_m, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.f_mtc_n, b.f_mtc_n, rtol=1e-9, atol=1e-12)


def test_progress_is_reported(arm, arm_muscles):
    model, muscles = arm, arm_muscles
    sched = ActivationSchedule.step_response([True], muscles.hill)
    calls = []
    simulate_classic(model, muscles, sched, method="rk8", t_end_s=0.01, dt_s=1e-4,
                     progress=lambda t, te: calls.append((t, te)))
    assert 10 <= len(calls) <= 102
    ts = [c[0] for c in calls]
    assert ts == sorted(ts) and calls[-1] == (pytest.approx(0.01), 0.01)


def test_solver_failure_raises_with_the_partial_trajectory(arm, arm_muscles, monkeypatch):
    """The failure contract shared with the variational integrator: ConvergenceError
    carrying the trajectory up to the last node reached."""
    model, muscles = arm, arm_muscles
    sched = ActivationSchedule.step_response([True], muscles.hill)
    real = ClassicODE.__call__

    def poisoned(self, t, y):
        dy = real(self, t, y)
        if t > 0.005:
            dy[0] = np.nan
            if not np.isfinite(dy).all():
                raise classic._NonFiniteRate(float(t))
        return dy

    monkeypatch.setattr(ClassicODE, "__call__", poisoned)
    for method in ("rk45", "rk8"):
        with pytest.raises(ConvergenceError) as exc:
            simulate_classic(model, muscles, sched, method=method, t_end_s=0.01, dt_s=1e-4)
        tr = exc.value.trajectory
        assert exc.value.step == tr.t_s.size and method in str(exc.value)
        assert exc.value.time == pytest.approx(tr.t_s[-1] + 1e-4)
        assert not tr.converged
        assert "non-finite" in tr.message
        assert 0.0 < tr.t_s[-1] <= 0.005 + 1e-12  # the nodes before the failed step
        assert tr.q.shape[0] == tr.t_s.size == tr.f_mtc_n.shape[0] == tr.work_j.size
        assert np.all(np.isfinite(tr.q))


@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")
def test_nonfinite_rate_is_detected(arm, arm_muscles):
    model, muscles = arm, arm_muscles
    ode = ClassicODE(model, muscles, ActivationSchedule.constant(1.0, muscles.hill))
    y = ode.initial_state(model.neutral(), [0.0])
    y[model.nq] = np.inf  # an infinite angular velocity
    with pytest.raises(classic._NonFiniteRate):
        ode(0.0, y)


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("dt", [0.0, -1e-4, float("nan"), float("inf")])
def test_bad_dt(arm, arm_muscles, dt):
    model, muscles = arm, arm_muscles
    sched = ActivationSchedule.constant(1.0, muscles.hill)
    with pytest.raises(ParameterError) as exc:
        simulate_classic(model, muscles, sched, t_end_s=0.01, dt_s=dt)
    assert exc.value.field == "dt_s"


@pytest.mark.parametrize("t_end", [5e-5, 0.0, float("nan"), 0.00015])
def test_bad_t_end(arm, arm_muscles, t_end):
    model, muscles = arm, arm_muscles
    sched = ActivationSchedule.constant(1.0, muscles.hill)
    with pytest.raises(ParameterError) as exc:
        simulate_classic(model, muscles, sched, t_end_s=t_end, dt_s=1e-4)
    assert exc.value.field == "t_end_s"


def test_unknown_method_suggests(arm, arm_muscles):
    model, muscles = arm, arm_muscles
    sched = ActivationSchedule.constant(1.0, muscles.hill)
    with pytest.raises(UnknownNameError) as exc:
        simulate_classic(model, muscles, sched, method="rk4", t_end_s=0.01)
    assert exc.value.suggestion in ("rk45", "rk8")
    with pytest.raises(UnknownNameError):
        simulate_classic(model, muscles, sched, t_end_s=0.01, muscle_eval="fast")
    # aliases are accepted
    tr = simulate_classic(model, muscles, sched, method="ODE8", t_end_s=2e-4)
    assert tr.integrator == "rk8"


def test_wrong_q0(arm, arm_muscles):
    model, muscles = arm, arm_muscles
    sched = ActivationSchedule.constant(1.0, muscles.hill)
    with pytest.raises(ParameterError) as exc:
        simulate_classic(model, muscles, sched, t_end_s=0.01, q0=np.zeros(3))
    assert exc.value.field == "q0"
    with pytest.raises(ParameterError):
        simulate_classic(model, muscles, sched, t_end_s=0.01, q0=[0.0, 0.0, 0.0, 2.0])
    with pytest.raises(ParameterError):
        simulate_classic(model, muscles, sched, t_end_s=0.01, q0=[0.0, 0.0, np.nan, 1.0])


def test_other_bad_input(arm, arm_muscles, finger, finger_muscles):
    model, muscles = arm, arm_muscles
    sched = ActivationSchedule.constant(1.0, muscles.hill)
    for kw in (dict(rtol=0.0), dict(atol=-1.0), dict(dl_cc0_m=[0.0, 0.0]),
               dict(progress="bar")):
        with pytest.raises(ParameterError):
            simulate_classic(model, muscles, sched, t_end_s=0.01, **kw)
    fmodel, fmuscles = finger, finger_muscles
    with pytest.raises(ParameterError):  # schedule for 1 muscle, 3 muscles
        simulate_classic(fmodel, fmuscles, sched, t_end_s=0.01)


@pytest.mark.parametrize("level", [0.001, 1.5, float("nan")])
def test_activation_outside_a0_1(arm_muscles, level):
    muscles = arm_muscles
    with pytest.raises(ParameterError):
        ActivationSchedule.constant(level, muscles.hill)
