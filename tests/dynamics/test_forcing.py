"""Set-up and forcing through the public API alone: gravity as an option, initial
velocities, runs without muscles, joint torques as schedules, whole-body momenta, and the
one time-grid rule and failure contract of every integrator.

Truths: closed forms (the inertia of a rigid body about a point), conservation laws
(momenta of an unforced body), symmetry (gravity reversed), Pinocchio's own centroidal
momentum, and the literal discrete Euler-Lagrange equations (eq. 8).
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

import musclefinger as mf
from musclefinger.dynamics.discrete import DiscreteMechanics
from musclefinger.dynamics.momentum import (
    angular_momentum_about,
    angular_momentum_about_com,
    centre_of_mass,
    linear_momentum,
)
from musclefinger.errors import ConvergenceError, ParameterError
from musclefinger.experiments import prepare_experiment, simulate
from musclefinger.symbolic import SymbolicModel

H = 1e-4


@pytest.fixture(scope="module")
def arm():
    return mf.load_model("arm", fingertip_frame="arm_tip")


@pytest.fixture(scope="module")
def finger():
    return mf.load_model("finger")


@pytest.fixture(scope="module")
def finger_run(finger):
    muscles = mf.load_muscles(finger, "finger")
    sched = mf.ActivationSchedule.constant([1.0, 1.0, muscles.hill[2].a0], muscles.hill)
    return muscles, mf.VariationalIntegrator(finger, muscles, H, compile=False).run(sched, 0.01)


# ----------------------------------------------------------------------------- gravity
def test_gravity_option_copies_the_model_and_mirrors_the_motion(arm):
    g0 = arm.gravity.copy()
    down = mf.VariationalIntegrator(arm, None, 1e-3, compile=False).run(None, 0.1)
    up = mf.VariationalIntegrator(arm, None, 1e-3, compile=False,
                                  gravity=-g0).run(None, 0.1)
    assert np.array_equal(arm.gravity, g0)  # the user's model is untouched
    assert np.array_equal(arm.pin.gravity.linear, g0)
    # the arm is symmetric about the horizontal plane: reversed gravity mirrors z
    tip_d, tip_u = down.fingertip_m, up.fingertip_m
    assert tip_d[-1, 2] < -0.05
    np.testing.assert_allclose(tip_u[:, 2], -tip_d[:, 2], rtol=0, atol=1e-13)
    np.testing.assert_allclose(tip_u[:, :2], tip_d[:, :2], rtol=0, atol=1e-13)
    off = mf.simulate_classic(arm, None, None, t_end_s=0.1, dt_s=1e-3, gravity=[0, 0, 0])
    assert np.array_equal(off.q, np.repeat(arm.neutral()[None], off.q.shape[0], axis=0))


# -------------------------------------------------------- the spinning rigid body (ball)
W0 = np.array([3.0, 1.0, 0.5])  # body-frame angular velocity [rad/s]


def _inertia_about_joint(model):
    """Closed form: I_O = I_G + m (|c|^2 E - c c^T) of the arm's body (parallel axes)."""
    body = model.pin.inertias[model.joint_id("shoulder")]
    c = np.asarray(body.lever)
    return np.asarray(body.inertia) + body.mass * (c @ c * np.eye(3) - np.outer(c, c))


@pytest.mark.parametrize("integrator", ["variational", "rk45"])
def test_spinning_body_on_a_ball_joint(arm, integrator):
    """The arm on its ball joint, gravity off, started with angular velocity W0: the
    angular momentum about the joint centre is conserved (variational: to round-off)."""
    kw = dict(gravity=[0.0, 0.0, 0.0], v0=W0)
    if integrator == "variational":
        tr = mf.simulate_variational(arm, t_end_s=0.5, dt_s=1e-3, compile=False, **kw)
    else:
        tr = mf.simulate_classic(arm, t_end_s=0.5, dt_s=1e-3, rtol=1e-10, atol=1e-12, **kw)
    L_expected = _inertia_about_joint(arm) @ W0  # R = identity at the neutral start
    centre = np.zeros(3)
    L = angular_momentum_about(arm, tr.q, tr.v, centre)
    scale = np.linalg.norm(L_expected)
    np.testing.assert_allclose(L[0], L_expected, rtol=0, atol=1e-14 * scale)
    drift = np.max(np.linalg.norm(L - L[0], axis=1)) / scale
    assert np.linalg.norm(tr.q[-1, :4] - tr.q[0, :4]) > 0.5  # it tumbles
    if integrator == "variational":
        assert drift < 1e-12, drift
        np.testing.assert_allclose(tr.angular_momentum, L, rtol=0, atol=1e-13 * scale)
    else:
        assert drift < 1e-7, drift


def test_spinning_body_integrators_agree(arm):
    kw = dict(gravity=[0.0, 0.0, 0.0], v0=W0)
    vi = mf.simulate_variational(arm, t_end_s=0.2, dt_s=2e-4, compile=False, **kw)
    rk = mf.simulate_classic(arm, t_end_s=0.2, dt_s=2e-4, rtol=1e-11, atol=1e-13, **kw)
    # second-order variational against a converged reference: O(h^2 |w|^2) ~ 1e-6
    assert np.max(np.abs(vi.fingertip_m - rk.fingertip_m)) < 1e-6
    assert np.max(np.abs(vi.fingertip_m - rk.fingertip_m)) > 0  # not the same computation


# ------------------------------------------------------------ the free-floating body
BODY = """<link name="{name}"><inertial><origin xyz="{com}" rpy="0 0 0"/><mass value="{m}"/>
<inertia ixx="{i[0]}" ixy="0" ixz="0" iyy="{i[1]}" iyz="0" izz="{i[2]}"/></inertial></link>"""
JOINT = """<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>
<origin xyz="{xyz}" rpy="0 0 0"/><axis xyz="{axis}"/>
<limit lower="-3" upper="3" effort="1" velocity="1"/></joint>"""


def _free_body_urdf(path):
    """A torso, an upper arm on a ball joint (three revolute joints through massless
    links, fused into one spherical joint) and a forearm on a hinge."""
    parts = [BODY.format(name="torso", com="0 0 0", m=2.0, i=(0.02, 0.03, 0.04)),
             '<link name="b1"/>', '<link name="b2"/>',
             BODY.format(name="upper", com="0.15 0 0", m=0.5, i=(4e-4, 4e-3, 4e-3)),
             BODY.format(name="fore", com="0.1 0 0", m=0.3, i=(2e-4, 1e-3, 1e-3))]
    parts += [JOINT.format(name="sh_z", parent="torso", child="b1", xyz="0.1 0.1 0.2",
                           axis="0 0 1"),
              JOINT.format(name="sh_y", parent="b1", child="b2", xyz="0 0 0", axis="0 1 0"),
              JOINT.format(name="sh_x", parent="b2", child="upper", xyz="0 0 0",
                           axis="1 0 0"),
              JOINT.format(name="elbow", parent="upper", child="fore", xyz="0.3 0 0",
                           axis="0 1 0")]
    path.write_text('<?xml version="1.0"?><robot name="free">' + "".join(parts) + "</robot>")
    return path


def test_free_floating_body_gravity_off_conserves_momenta(tmp_path):
    """A free-floating three-body model, gravity off, no muscles, a random start
    velocity, at the default Newton tolerance: linear momentum and angular momentum
    (about a fixed point and about the centre of mass) conserved to round-off."""
    model = mf.load_model(_free_body_urdf(tmp_path / "free.urdf"), free_flyer=True)
    assert model.nv == 10 and [b.name for b in model.fused] == ["sh"] or model.fused
    rng = np.random.default_rng(7)
    v0 = rng.normal(size=model.nv) * np.r_[0.2, 0.2, 0.2, 2, 2, 2, 3, 3, 3, 3]
    tr = mf.simulate_variational(model, t_end_s=0.2, dt_s=1e-3, v0=v0, gravity=[0, 0, 0],
                                 compile=False)
    assert tr.converged and tr.steps == 200
    P = linear_momentum(model, tr.q, tr.v)
    L = angular_momentum_about(model, tr.q, tr.v)
    LG = angular_momentum_about_com(model, tr.q, tr.v)
    def drift(x):
        return np.max(np.linalg.norm(x - x[0], axis=1)) / np.linalg.norm(x[0])

    # the discrete momentum maps of the translations and rotations: exact (round-off)
    assert drift(P) < 1e-12, drift(P)
    assert drift(L) < 1e-12, drift(L)
    # about the moving centre of mass: L_G = L_O - G x P holds at every node, but the
    # node CoM moves by h P/m only to O(h^2), so L_G is conserved to the discretisation
    assert drift(LG) < 1e-5, drift(LG)
    assert np.ptp(centre_of_mass(model, tr.q), axis=0).max() > 1e-2  # it does move
    assert np.abs(tr.v[-1] - tr.v[0]).max() > 0.1  # and the bodies interact
    assert tr.angular_momentum is None  # no fixed ball joint: balance() says so
    assert mf.balance(tr).momentum_quantity.startswith("none")
    # the independent check of the momentum functions: Pinocchio's centroidal momentum
    data = model.pin.createData()
    for n in (0, 100, 200):
        hg = pin.computeCentroidalMomentum(model.pin, data, tr.q[n], tr.v[n])
        np.testing.assert_allclose(hg.linear, P[n], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(hg.angular, LG[n], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(data.com[0], centre_of_mass(model, tr.q[n])[0], atol=1e-15)


def test_massless_root_on_a_free_flyer_is_refused():
    """The finger on a free flyer: its hand (the root body) has no mass and the MCP sits
    at its origin, so turning the hand against the MCP moves no mass (singular M)."""
    model = mf.load_model("finger", free_flyer=True)
    with pytest.raises(ParameterError, match="singular") as exc:
        mf.simulate_variational(model, t_end_s=0.01, dt_s=1e-3, gravity=[0, 0, 0])
    assert exc.value.element in ("root_joint", "mcp")


def test_momentum_functions_match_pinocchio_on_the_fixed_finger(finger, finger_run):
    _, tr = finger_run
    data = finger.pin.createData()
    LG = angular_momentum_about_com(finger, tr.q, tr.v)
    P = linear_momentum(finger, tr.q, tr.v)
    for n in (0, 50, 100):
        hg = pin.computeCentroidalMomentum(finger.pin, data, tr.q[n], tr.v[n])
        np.testing.assert_allclose(hg.linear, P[n], rtol=1e-12, atol=1e-16)
        np.testing.assert_allclose(hg.angular, LG[n], rtol=1e-12, atol=1e-16)
    # the trajectory's angular momentum is that about the MCP centre (the balance point):
    # on the finger every moving body hangs on the MCP, so it is the whole body's
    mom = tr.momenta(finger, tr.balance_point_m)
    L = mom["angular_about_point_nms"]
    np.testing.assert_allclose(tr.angular_momentum, L, rtol=1e-9,
                               atol=1e-9 * np.abs(L).max())
    np.testing.assert_allclose(mom["angular_about_com_nms"], LG, rtol=1e-13, atol=1e-18)
    np.testing.assert_allclose(mom["linear_kg_m_s"], P, rtol=1e-13, atol=1e-18)
    assert "spherical joint" in mf.balance(tr).momentum_quantity


# ------------------------------------------------------------------- joint torques
def _torques_of(finger, tr):
    """The generalised forces that make tr.q satisfy the literal forced DEL (eq. 8) with
    the trapezoidal convention f-_n = f+_n = h/2 tau_n, node by node."""
    dm = DiscreteMechanics(SymbolicModel(finger.pin))
    q, h = tr.q, tr.dt_s
    tau = np.empty((q.shape[0], finger.nv))
    tau[0] = -2.0 * (tr.p[0] + np.asarray(dm.d1(q[0], q[1], h)).ravel()) / h
    for n in range(1, q.shape[0] - 1):
        tau[n] = -(np.asarray(dm.d2(q[n - 1], q[n], h)).ravel()
                   + np.asarray(dm.d1(q[n], q[n + 1], h)).ravel()) / h
    tau[-1] = tau[-2]
    return tau


def test_joint_torques_at_the_nodes_resimulate_a_muscle_driven_run(finger, finger_run):
    """The muscles' generalised forces, recovered from the motion alone and replayed as a
    JointTorqueSchedule without muscles, give the same motion to round-off."""
    muscles, tr = finger_run
    tau = _torques_of(finger, tr)
    q_muscles = np.array([muscles.generalized_force(tr.q[n], muscles.tensions(tr.q[n],
                                                                              tr.dl_cc_m[n]))
                          for n in range(tr.q.shape[0])])
    scale = np.abs(q_muscles).max()
    assert np.max(np.abs(tau[:-1] - q_muscles[:-1])) < 1e-6 * scale  # the same forces
    sched = mf.JointTorqueSchedule.sampled(tr.t_s, tau)
    again = mf.VariationalIntegrator(finger, None, H, compile=False).run(
        None, tr.t_s[-1], q0=tr.q[0], joint_torques=sched)
    np.testing.assert_allclose(again.q, tr.q, rtol=0, atol=1e-11)
    # and the muscle work equals the joint-torque work node for node
    np.testing.assert_allclose(again.work_j[:-1], tr.work_j[:-1], rtol=1e-7,
                               atol=1e-9 * np.abs(tr.work_j).max())


def test_constant_torque_both_integrators(arm):
    """A constant torque about the shoulder's body z axis with gravity off: the two
    families agree to the variational integrator's discretisation error, and the energy
    change equals the torque's work."""
    tau = mf.JointTorqueSchedule.constant([0.0, 0.0, 0.01])
    vi = mf.simulate_variational(arm, t_end_s=0.1, dt_s=2e-4, gravity=[0, 0, 0],
                                 joint_torques=tau, compile=False)
    rk = mf.simulate_classic(arm, t_end_s=0.1, dt_s=2e-4, gravity=[0, 0, 0],
                             joint_torques=tau, rtol=1e-11, atol=1e-13)
    assert np.max(np.abs(vi.fingertip_m - rk.fingertip_m)) < 1e-6
    assert vi.fingertip_m[-1, 1] > 0.005  # it turned about z
    for tr in (vi, rk):
        np.testing.assert_allclose(tr.energy_j - tr.energy_j[0], tr.work_j, rtol=1e-5,
                                   atol=1e-9)
    # a torque about z through the joint centre: L changes by the impulse tau t
    b = mf.balance(vi)
    assert b.momentum_max_rel < 1e-12


def test_unforced_run_needs_neither_muscles_nor_schedule(finger):
    tr = mf.VariationalIntegrator(finger, None, 1e-3, compile=False).run(t_end_s=0.01)
    assert tr.muscle_names == () and tr.activation.shape == (11, 0)
    rk = mf.simulate_classic(finger, t_end_s=0.01, dt_s=1e-3)
    assert rk.activation.shape == (11, 0)
    assert np.max(np.abs(tr.fingertip_m - rk.fingertip_m)) < 1e-4


# -------------------------------------------------------- one rule, one contract
def _grid_error(action) -> str:
    with pytest.raises(ParameterError) as exc:
        action()
    assert exc.value.field == "t_end_s"
    return str(exc.value)


def test_time_grid_same_error_everywhere(finger, finger_run):
    muscles, _ = finger_run
    sched = mf.ActivationSchedule.constant([1.0, 1.0, muscles.hill[2].a0], muscles.hill)
    exp = prepare_experiment("finger")
    messages = {
        "checks": _grid_error(lambda: mf.checks.time_grid(1e-4, 1.5e-4)),
        "variational": _grid_error(lambda: mf.VariationalIntegrator(
            finger, muscles, 1e-4, compile=False).run(sched, 1.5e-4)),
        "rk45": _grid_error(lambda: mf.simulate_classic(finger, muscles, sched,
                                                        t_end_s=1.5e-4, dt_s=1e-4)),
        "rk8": _grid_error(lambda: mf.simulate_classic(finger, muscles, sched, method="rk8",
                                                       t_end_s=1.5e-4, dt_s=1e-4)),
        **{f"experiment-{i}": _grid_error(lambda i=i: simulate(exp, i, dt_s=1e-4,
                                                               t_end_s=1.5e-4))
           for i in ("variational", "rk45", "rk8")},
    }
    assert len(set(messages.values())) == 1, messages
    proc = subprocess.run([sys.executable, "-m", "musclefinger.cli", "simulate", "finger",
                           "--t-end", "0.00015", "--quiet", "--out", "never"],
                          capture_output=True, text=True, check=False, timeout=300)
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"musclefinger simulate: error: {messages['checks']}"


def test_failure_contract_is_one_exception(finger, finger_run):
    """Both families raise ConvergenceError with the partial trajectory declared."""
    muscles, _ = finger_run
    sched = mf.ActivationSchedule.constant([1.0, 1.0, muscles.hill[2].a0], muscles.hill)
    errs = []
    with pytest.raises(ConvergenceError) as exc:
        mf.VariationalIntegrator(finger, muscles, 5e-3, compile=False).run(sched, 0.5)
    errs.append(exc.value)
    with pytest.raises(ConvergenceError) as exc:
        mf.simulate_classic(finger, muscles, sched, method="rk8", t_end_s=0.5, dt_s=5e-3)
    errs.append(exc.value)
    for err in errs:
        tr = err.trajectory
        assert isinstance(tr, mf.Trajectory) and not tr.converged and tr.message
        assert tr.steps == err.step - 1 and err.time == pytest.approx(err.step * 5e-3)
        assert np.all(np.isfinite(tr.q))


# ------------------------------------------------------------- wrenches on frames
def test_wrench_generalized_force_is_the_jacobian_transpose(finger):
    """The step function's J^T w (velocity gradient of the power) equals Pinocchio's
    frame Jacobian transpose, at seeded random configurations and wrenches."""
    import casadi as ca

    from musclefinger.dynamics.wrenches import (
        wrench_generalized_force,
        wrench_generalized_force_sx,
    )

    sym = SymbolicModel(finger.pin)
    q, w = ca.SX.sym("q", finger.nq), ca.SX.sym("w", 6)
    fn = ca.Function("jtw", [q, w], [wrench_generalized_force_sx(sym, q, "fingertip", w)])
    rng = np.random.default_rng(3)
    data = finger.pin.createData()
    for _ in range(5):
        qq = pin.integrate(finger.pin, finger.neutral(), rng.normal(size=finger.nv))
        ww = rng.normal(size=6)
        jac = pin.computeFrameJacobian(finger.pin, data, qq, finger.frame_id("fingertip"),
                                       pin.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(np.asarray(fn(qq, ww)).ravel(), jac.T @ ww, atol=1e-15)
        np.testing.assert_allclose(wrench_generalized_force(finger, qq, "fingertip", ww),
                                   jac.T @ ww, atol=1e-15)


def test_wrench_at_the_arm_tip_both_integrators(arm):
    """A force and a moment at the arm's tip, gravity off: the two families agree to the
    variational integrator's discretisation error; energy change = the wrench's work;
    the variational angular-momentum balance about the shoulder holds to round-off."""
    wrench = mf.ExternalWrenchSchedule.sampled(
        "arm_tip", [0.0, 0.1], [[0.0, 0.02, 0.01], [0.0, -0.01, 0.02]],
        [[0.001, 0.0, 0.0], [0.0, 0.0, 0.0]])
    kw = dict(t_end_s=0.1, dt_s=2e-4, gravity=[0, 0, 0], wrenches=wrench)
    vi = mf.simulate_variational(arm, compile=False, **kw)
    rk = mf.simulate_classic(arm, rtol=1e-11, atol=1e-13, **kw)
    assert np.max(np.abs(vi.fingertip_m - vi.fingertip_m[0])) > 1e-3  # it moved
    assert np.max(np.abs(vi.fingertip_m - rk.fingertip_m)) < 1e-6
    # energy change = work: the classic integrator to its tolerance, the variational one
    # to its (bounded, O(h^2)) energy balance error
    for tr, rtol in ((rk, 1e-6), (vi, 1e-3)):
        np.testing.assert_allclose(tr.energy_j - tr.energy_j[0], tr.work_j, rtol=rtol,
                                   atol=1e-12)
    assert mf.balance(vi).momentum_max_rel < 1e-12
    # the impulse about the shoulder is that of the tip force's moment p x f plus m
    np.testing.assert_allclose(vi.angular_impulse[-1], rk.angular_impulse[-1], rtol=1e-5)


def test_wrench_bad_input(arm):
    w = mf.ExternalWrenchSchedule.constant("arm_tip", [0, 0, 1.0])
    vi = mf.VariationalIntegrator(arm, None, 1e-3, compile=False)
    with pytest.raises(ParameterError, match="not built for") as exc:
        vi.run(None, 1e-3, wrenches=w)
    assert "arm_tip" in str(exc.value)
    with pytest.raises(mf.errors.UnknownNameError, match="did you mean 'arm_tip'"):
        mf.simulate_classic(arm, t_end_s=1e-3, dt_s=1e-3,
                            wrenches=mf.ExternalWrenchSchedule.constant("arm_tp"))
    with pytest.raises(ParameterError, match="ExternalWrenchSchedule"):
        mf.simulate_variational(arm, t_end_s=1e-3, dt_s=1e-3, wrenches=[[0, 0, 1]])
    with pytest.raises(ParameterError, match="force_n"):
        mf.ExternalWrenchSchedule.constant("arm_tip", [0, 1])


def test_free_flyer_increment_form_matches_literal_slot_derivatives(tmp_path):
    """The free flyer's closed-form D1/D2 (SE(3) Jacobians and adjoint) equal the literal
    slot derivatives through the SE(3) logarithm, from tiny to large increments, and the
    step is cheaper in SX instructions."""
    from musclefinger.dynamics.discrete import DiscreteMechanics
    from musclefinger.symbolic import SymbolicModel

    model = mf.load_model(_free_body_urdf(tmp_path / "free.urdf"), free_flyer=True)
    sym = SymbolicModel(model.pin)
    dm = DiscreteMechanics(sym, None)
    assert dm.increment_form
    rng = np.random.default_rng(11)
    h = 1e-3
    for scale in (1e-7, 1e-4, 0.03, 0.3, 1.2):
        for _ in range(4):
            q0 = pin.integrate(model.pin, pin.neutral(model.pin), rng.normal(size=model.nv))
            u = scale * rng.normal(size=model.nv)
            for sl in (slice(3, 6), slice(6, 9)):  # |angle| < pi: no log branch cut
                u[sl] *= min(1.0, 2.5 / np.linalg.norm(u[sl]))
            q1 = pin.integrate(model.pin, q0, u)
            d1, d2 = (np.asarray(x).ravel() for x in dm.d12_increment(q0, u, h))
            ref1 = np.asarray(dm.d1(q0, q1, h)).ravel()
            ref2 = np.asarray(dm.d2(q0, q1, h)).ravel()
            for a, b in ((d1, ref1), (d2, ref2)):
                assert np.abs(a - b).max() <= 1e-10 * np.abs(b).max(), scale
    # the integrator's step (residual and its Newton Jacobian): the closed form cuts the
    # logarithm out of it (about 40k -> 26k instructions here)
    steps = []
    for form in (True, False):
        mech = DiscreteMechanics(sym, None)
        mech.increment_form = form
        steps.append(mf.VariationalIntegrator(model, None, h, compile=False, sym=sym,
                                              mechanics=mech).step.n_instructions())
    assert steps[0] < 0.75 * steps[1]
