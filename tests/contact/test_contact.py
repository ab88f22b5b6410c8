"""Contact: the smooth law against its published equations and closed forms of mechanics.

Independent truths: the law's equations written out here (OpenSim's
``SmoothSphereHalfSpaceForce``, Serrancoli, Falisse et al. 2019); Hunt and Crossley's
phase-plane integral for the rebound speed of a normal impact; the steady creep speed and
the sliding acceleration of a box on an inclined plane (a cubic, and Newton's law); the
conservation of the total linear and angular momentum of free bodies in contact, and of
the angular momentum of a finger and a ball about the finger's fixed ball joint; the
objects' inertias against the textbook closed forms.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import brentq

from musclefinger.contact import (
    ContactPair,
    ContactParameters,
    ContactPlane,
    ContactSet,
    ContactSphere,
    friction_coefficient,
    normal_force,
)
from musclefinger.dynamics import (
    ActivationSchedule,
    Trajectory,
    VariationalIntegrator,
    balance,
    simulate_classic,
)
from musclefinger.dynamics.discrete import DiscreteMechanics
from musclefinger.dynamics.momentum import angular_momentum_about, linear_momentum
from musclefinger.errors import ModelError, ParameterError, UnknownNameError
from musclefinger.model import Model, SceneObject, add_objects
from musclefinger.symbolic import SymbolicModel

G = 9.81


def world(objects, gravity=(0.0, 0.0, 0.0)):
    """A model of free objects only (an empty world plus the objects)."""
    return add_objects(Model(pin.Model(), "world", None), objects).with_gravity(gravity)


def sharp(**changes):
    """Constants with negligible smoothing (the closed forms are for the sharp law)."""
    values = dict(stiffness_pa=1e6, dissipation_s_per_m=1.0, indentation_smoothing_m2=1e-14,
                  indentation_sharpness_per_m=1e6, slip_smoothing_m2_per_s2=1e-14,
                  kink_smoothing=0.0)
    values.update(changes)
    return ContactParameters(**values)


# -- the law ------------------------------------------------------------------------------
def test_law_matches_the_published_equations():
    p = ContactParameters(stiffness_pa=2e5, dissipation_s_per_m=1.5, static_friction=0.9,
                          dynamic_friction=0.5, viscous_friction_s_per_m=0.1,
                          kink_smoothing=0.0)
    rng = np.random.default_rng(7)
    for delta, vn, vs, radius in zip(rng.uniform(-1e-3, 4e-3, 20), rng.uniform(-0.5, 0.5, 20),
                                     rng.uniform(0, 0.05, 20), rng.uniform(2e-3, 2e-2, 20),
                                     strict=True):
        k = 0.5 * p.stiffness_pa ** (2 / 3)
        fh = (4 / 3 * k * np.sqrt(radius * k) * np.sqrt(delta**2 + 1e-5) ** 1.5
              * (0.5 + 0.5 * np.tanh(300 * delta)))
        fhc = fh * (1 + 1.5 * 1.5 * vn) * (0.5 + 0.5 * np.tanh(50 * (vn + 2 / (3 * 1.5))))
        assert float(normal_force(delta, vn, radius, p)) == pytest.approx(fhc, rel=1e-12,
                                                                          abs=1e-300)
        r = vs / 0.01
        mu = min(r, 1) * (0.5 + 2 * (0.9 - 0.5) / (1 + r * r)) + 0.1 * vs
        assert float(friction_coefficient(vs, p)) == pytest.approx(mu, rel=1e-12)


def test_smoothed_kink_stays_within_its_bound():
    p = ContactParameters(stiffness_pa=1e5, dissipation_s_per_m=1.0, static_friction=0.8,
                          dynamic_friction=0.6, kink_smoothing=1e-2)
    exact = ContactParameters(**{**p.summary(), "kink_smoothing": 0.0})
    for vs in np.linspace(0, 0.05, 101):
        a, b = float(friction_coefficient(vs, p)), float(friction_coefficient(vs, exact))
        assert abs(a - b) <= 0.8 * 1e-2 / 2 + 1e-15
    assert float(friction_coefficient(0.0, p)) == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("changes", [dict(dissipation_s_per_m=0.0),
                                     dict(stiffness_pa=-1.0),
                                     dict(static_friction=0.3, dynamic_friction=0.5),
                                     dict(transition_velocity_m_s=0.0),
                                     dict(kink_smoothing=-1.0)])
def test_bad_constants_are_refused(changes):
    values = dict(stiffness_pa=1e5, dissipation_s_per_m=1.0)
    values.update(changes)
    with pytest.raises(ParameterError) as err:
        ContactParameters(**values)
    assert err.value.field.startswith("law.")


# -- objects ------------------------------------------------------------------------------
def test_object_inertias_are_the_closed_forms():
    box = SceneObject("box", "box", (0.04, 0.02, 0.06), 0.05)
    x, y, z = box.size_m
    assert np.allclose(box.inertia.inertia,
                       0.05 / 12 * np.diag([y * y + z * z, x * x + z * z, x * x + y * y]),
                       rtol=1e-12, atol=0)
    ball = SceneObject("ball", "sphere", (0.02,), 0.03)
    assert np.allclose(ball.inertia.inertia, 0.4 * 0.03 * 0.02**2 * np.eye(3), rtol=1e-12)
    can = SceneObject("can", "cylinder", (0.02, 0.1), 0.2)
    i_axis, i_side = 0.5 * 0.2 * 0.02**2, 0.2 * (3 * 0.02**2 + 0.1**2) / 12
    assert np.allclose(np.diag(can.inertia.inertia), [i_side, i_side, i_axis], rtol=1e-12)


def test_objects_join_the_model_at_their_poses(finger):
    ball = SceneObject("ball", "sphere", (0.01,), 0.02, (0.1, 0.0, 0.05), (0, 0, 1, 1))
    scene = add_objects(finger, [ball])
    assert scene.nq == finger.nq + 7 and scene.nv == finger.nv + 6
    assert finger.nq == finger.pin.nq  # the model itself is unchanged
    q = scene.neutral()
    data = scene.create_data()
    pin.framesForwardKinematics(scene.pin, data, q)
    placement = data.oMf[scene.frame_id("ball")]
    assert np.allclose(placement.translation, [0.1, 0.0, 0.05])
    assert np.allclose(pin.Quaternion(placement.rotation).coeffs(),
                       np.array([0, 0, 1, 1]) / np.sqrt(2))
    assert scene.mass_kg == pytest.approx(finger.mass_kg + 0.02)
    names = [g.name for g in scene.visual.geometryObjects]
    assert "object_ball" in names
    with pytest.raises(ModelError):
        add_objects(scene, [ball])
    with pytest.raises(ParameterError):
        SceneObject("cube", "cube", (0.01,), 0.1)
    with pytest.raises(ParameterError):
        SceneObject("b", "box", (0.01, 0.01), 0.1)


def test_contact_set_checks_its_frames(finger):
    p = ContactParameters.finger_pulp()
    with pytest.raises(UnknownNameError):
        ContactSet(finger, [ContactPair(ContactSphere("no_such_frame", 0.01), ContactPlane(), p)])
    with pytest.raises(ParameterError):
        ContactSet(finger, [ContactPair(ContactSphere(finger.fingertip_frame, 0.01),
                                        ContactSphere(finger.fingertip_frame, 0.01), p)])


# -- mechanics ----------------------------------------------------------------------------
def _drop():
    """A 10 g ball of radius 1 cm just above the ground, the sharp law between them."""
    model = world([SceneObject("ball", "sphere", (0.01,), 0.01, (0.0, 0.0, 0.0105))])
    p = sharp()
    return model, p, ContactSet(model, [ContactPair(ContactSphere("ball", 0.01), ContactPlane(),
                                                    p)])


def _rebound(v_in, c):
    """The speed after a normal impact at ``v_in`` (negative: away), from
    ``int_{v_in}^{v_out} v/(1 + a v) dv = 0``, ``a = 3c/2``."""
    a = 1.5 * c
    return brentq(lambda v: (v - v_in) / a - np.log((1 + a * v) / (1 + a * v_in)) / a**2,
                  max(-1 / a + 1e-12, -2 * v_in), -1e-12 * v_in)


def test_normal_impact_rebounds_as_hunt_crossley_says():
    """Rebound speed against the phase-plane integral (no gravity, a frictionless plane).

    Hunt-Crossley, ``m v dv/d delta = -K delta^(3/2) (1 + a v)`` with ``a = 3c/2``, gives
    over a whole impact ``int v/(1 + a v) dv = 0`` between the speeds in and out; the
    midpoint forcing is second order, so the error falls fourfold when h halves.
    """
    model, p, contacts = _drop()
    v_in = 0.5
    v_out = _rebound(v_in, p.dissipation_s_per_m)
    v0 = np.array([0, 0, -v_in, 0, 0, 0])
    errors = []
    for h in (4e-5, 2e-5):
        vi = VariationalIntegrator(model, None, h, contacts=contacts, compile=False)
        traj = vi.run(None, 0.01, v0=v0)
        assert vi.fallback_steps == 0
        errors.append(abs(traj.v[-1, 2] + v_out))
        report = contacts.report(vi.sym, traj.q, traj.v)
        assert report["normal_force_n"][-1, 0] < 1e-9  # separated
        assert report["indentation_m"].max() > 1e-4
    assert errors[1] < 1e-5 * v_in
    assert 3.0 < errors[0] / errors[1] < 5.0
    # the restitution of a slow impact is about 1 - c v (ContactParameters' docstring)
    slow = 0.01
    v_slow = _rebound(slow, p.dissipation_s_per_m)
    assert -v_slow / slow == pytest.approx(1 - p.dissipation_s_per_m * slow, abs=2 * slow**2)


def test_classic_integrator_with_contact_meets_the_same_closed_form():
    """RK45 (tight tolerances) on the same impact: the same rebound speed; the variational
    integrator's and its own agree with the phase-plane integral."""
    model, p, contacts = _drop()
    v_in = 0.5
    v_out = _rebound(v_in, p.dissipation_s_per_m)
    traj = simulate_classic(model, None, method="rk45", t_end_s=0.01, dt_s=1e-4,
                            v0=np.array([0, 0, -v_in, 0, 0, 0]), contacts=contacts,
                            rtol=1e-10, atol=1e-12)
    assert traj.v[-1, 2] == pytest.approx(-v_out, rel=1e-5)
    assert traj.contact_names == ("ball/ground",)
    assert traj.contact_normal_force_n.shape == (traj.t_s.size, 1)


def test_contact_fields_are_saved_and_read_back(tmp_path):
    model, _, contacts = _drop()
    traj = VariationalIntegrator(model, None, 1e-4, contacts=contacts, compile=False).run(
        None, 0.005, v0=np.array([0, 0, -0.5, 0, 0, 0]))
    back = Trajectory.load(traj.save(tmp_path / "trajectory.npz"))
    assert back.contact_names == traj.contact_names
    for name in ("contact_indentation_m", "contact_normal_force_n", "contact_friction_force_n",
                 "contact_slip_speed_m_s", "contact_point_m", "contact_force_n"):
        assert np.array_equal(getattr(back, name), getattr(traj, name)), name


def _box_on_incline(angle, t_end):
    """A flat box (6 x 6 x 1 cm, 100 g) on four corner spheres, released on the incline."""
    half, height, r = 0.03, 0.01, 0.002
    rot = pin.exp3(np.array([0.0, angle, 0.0]))
    n = rot[:, 2]
    box = SceneObject("box", "box", (2 * half, 2 * half, height), 0.1,
                      tuple(n * (height / 2 - 1e-4)), tuple(pin.Quaternion(rot).coeffs()))
    model = world([box], gravity=(0.0, 0.0, -G))
    p = sharp(stiffness_pa=1e7, dissipation_s_per_m=5.0, static_friction=0.8,
              dynamic_friction=0.6)
    corners = [(sx * (half - r), sy * (half - r), -height / 2 + r)
               for sx in (-1, 1) for sy in (-1, 1)]
    pairs = [ContactPair(ContactSphere("box", r, c, f"corner{k}"), ContactPlane.inclined(angle), p)
             for k, c in enumerate(corners)]
    contacts = ContactSet(model, pairs)
    vi = VariationalIntegrator(model, None, 5e-4, contacts=contacts, compile=False)
    traj = vi.run(None, t_end)
    # the centre's velocity along the slope (downhill +x for a positive angle)
    down = np.array([np.cos(angle), 0.0, -np.sin(angle)])
    world_v = np.array([pin.Quaternion(q[3:7]).matrix() @ v[:3]
                        for q, v in zip(traj.q, traj.v, strict=True)])
    return traj, world_v @ down, p, contacts, vi


def test_box_on_an_incline_creeps_below_the_friction_angle():
    """Below ``tan a = mu_s`` the regularised friction holds the box at a steady creep
    speed ``r v_tr``, ``r`` the root in (0, 1) of ``r (mu_d + 2 (mu_s - mu_d)/(1 + r^2)) =
    tan a``, i.e. of ``mu_d r^3 - t r^2 + (2 mu_s - mu_d) r - t = 0``."""
    angle = np.arctan(0.4)
    traj, speed, p, _, _ = _box_on_incline(angle, 0.3)
    t, mu_s, mu_d = np.tan(angle), p.static_friction, p.dynamic_friction
    roots = np.roots([mu_d, -t, 2 * mu_s - mu_d, -t])
    r = [x.real for x in roots if abs(x.imag) < 1e-12 and 0 < x.real < 1]
    assert len(r) == 1
    assert speed[-1] == pytest.approx(r[0] * p.transition_velocity_m_s, rel=1e-3)
    assert abs(speed[-1] - speed[-40]) < 1e-6  # steady


def test_box_on_an_incline_slides_above_the_friction_angle():
    """Above it the box accelerates at ``g (sin a - mu cos a)``, ``mu -> mu_d`` as the slip
    grows (``r`` of order 50 here: ``mu - mu_d = 2 (mu_s - mu_d)/(1 + r^2) < 2e-4``)."""
    angle = np.arctan(1.0)
    traj, speed, p, contacts, vi = _box_on_incline(angle, 0.3)
    late = slice(-201, None)
    accel = np.polyfit(traj.t_s[late], speed[late], 1)[0]
    expected = G * (np.sin(angle) - p.dynamic_friction * np.cos(angle))
    assert accel == pytest.approx(expected, rel=2e-3)
    report = contacts.report(vi.sym, traj.q[-1:], traj.v[-1:])
    # the normal forces carry the weight's normal component
    assert report["normal_force_n"].sum() == pytest.approx(0.1 * G * np.cos(angle), rel=1e-2)


def test_free_bodies_in_contact_keep_their_momenta():
    """Two spheres in an oblique impact with friction (no gravity): the total linear and
    angular momentum (Pinocchio's, from the nodes' velocities) are conserved to round-off
    while friction spins both."""
    a = SceneObject("a", "sphere", (0.01,), 0.02, (0.0, 0.0, 0.0))
    b = SceneObject("b", "sphere", (0.015,), 0.05, (0.03, 0.008, 0.002), (0.1, 0.2, 0.3, 0.9))
    model = world([a, b])
    p = ContactParameters.finger_pulp(stiffness_pa=1e6)
    contacts = ContactSet(model, [ContactPair(ContactSphere("a", 0.01), ContactSphere("b", 0.015),
                                              p)])
    v0 = np.zeros(12)
    v0[0], v0[4] = 0.4, 3.0  # a flies at b and spins about its y axis
    # the step resolves the regularised friction's time constant (stick at 0.018 s)
    vi = VariationalIntegrator(model, None, 2e-5, contacts=contacts, compile=False)
    traj = vi.run(None, 0.03, v0=v0)
    lin = linear_momentum(model, traj.q, traj.v)
    ang = angular_momentum_about(model, traj.q, traj.v, np.array([0.1, -0.2, 0.3]))
    assert np.abs(lin - lin[0]).max() <= 1e-13 * np.abs(lin[0]).max()
    assert np.abs(ang - ang[0]).max() <= 1e-12 * np.abs(ang).max()
    report = contacts.report(vi.sym, traj.q, traj.v)
    assert report["normal_force_n"].max() > 0.1
    assert np.abs(report["friction_force_n"]).max() > 1e-3
    assert np.abs(traj.v[-1, 9:12]).max() > 1e-2  # b spins after the impact


def test_finger_hitting_a_ball_keeps_the_angular_momentum_about_its_ball_joint(finger):
    """A swinging finger strikes a free ball (no gravity, muscles or passive joints): the
    MCP's reaction has no moment about its centre and contact is internal, so the angular
    momentum of finger plus ball about that centre is conserved, and the integrator's own
    balance of the finger's (contact moment included) holds to round-off."""
    tip = finger.fingertip_frame
    data = finger.create_data()
    q0 = finger.neutral()
    v0 = np.zeros(finger.nv)
    v0[1] = 8.0  # an MCP rotation [rad/s]
    pin.computeJointJacobians(finger.pin, data, q0)
    pin.framesForwardKinematics(finger.pin, data, q0)
    jac = pin.getFrameJacobian(finger.pin, data, finger.frame_id(tip),
                               pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
    v_tip = jac @ v0
    x_tip = data.oMf[finger.frame_id(tip)].translation
    centre = x_tip + v_tip / np.linalg.norm(v_tip) * (0.006 + 0.01 + 0.001)
    scene = add_objects(finger, [SceneObject("ball", "sphere", (0.01,), 0.03, tuple(centre))])
    scene = scene.with_gravity([0, 0, 0])
    contacts = ContactSet(scene, [ContactPair(ContactSphere(tip, 0.006),
                                              ContactSphere("ball", 0.01),
                                              ContactParameters.finger_pulp())])
    vi = VariationalIntegrator(scene, None, 1e-4, contacts=contacts, compile=False)
    v_start = np.concatenate([v0, np.zeros(6)])
    traj = vi.run(None, 0.02, v0=v_start)
    mcp = finger.pin.getJointId(finger.pin.names[1])
    d = finger.create_data()
    pin.forwardKinematics(finger.pin, d, q0)
    point = d.oMi[mcp].translation
    total = angular_momentum_about(scene, traj.q, traj.v, point)
    assert np.abs(total - total[0]).max() <= 1e-12 * np.abs(total).max()
    report = contacts.report(vi.sym, traj.q, traj.v)
    assert report["normal_force_n"].max() > 0.05  # they did touch
    assert np.linalg.norm(traj.v[-1, -6:-3]) > 1e-3  # the ball was pushed
    bal = balance(traj)
    assert bal.momentum_max_rel <= 1e-11


def test_muscles_act_on_a_scene_as_on_their_model(finger, finger_muscles):
    """A muscle-driven finger beside a free ball (no contact): both integrators move the
    finger exactly as without the ball, and the ball falls freely (g t^2 / 2)."""
    ball = SceneObject("ball", "sphere", (0.01,), 0.03, (0.1, 0.0, -0.02))
    scene = add_objects(finger, [ball])
    muscles = finger_muscles.in_scene(scene)
    act = [1.0, 1.0, finger_muscles.hill[2].a0]
    alone = ActivationSchedule.constant(act, finger_muscles.hill)
    beside = ActivationSchedule.constant(act, muscles.hill)
    g = float(np.linalg.norm(finger.gravity))
    for run in (lambda m, mu, s: VariationalIntegrator(m, mu, 1e-4, compile=False).run(s, 0.01),
                lambda m, mu, s: simulate_classic(m, mu, s, method="rk45", t_end_s=0.01,
                                                  dt_s=1e-4, rtol=1e-9, atol=1e-12)):
        a, b = run(finger, finger_muscles, alone), run(scene, muscles, beside)
        assert np.abs(a.fingertip_m - b.fingertip_m).max() < 1e-7
        assert b.q[-1, -5] == pytest.approx(-0.02 - 0.5 * g * 0.01**2, abs=1e-9)
    with pytest.raises(ModelError):
        finger_muscles.in_scene(finger)


def test_head_on_impact_of_two_free_spheres_meets_the_closed_forms():
    """Two free spheres, head on, no gravity: the relative speed rebounds as the
    phase-plane integral says (independent of the masses), and the largest indentation is
    ``delta^(5/2) = 5/2 (mu/K) (v/a - ln(1 + a v)/a^2)`` with the reduced mass ``mu`` and
    ``K = 4/3 sqrt(R) k^(3/2)``, ``R = R1 R2/(R1 + R2)``."""
    r1, r2, m1, m2 = 0.01, 0.02, 0.01, 0.04
    model = world([SceneObject("a", "sphere", (r1,), m1, (0.0, 0.0, 0.0)),
                   SceneObject("b", "sphere", (r2,), m2, (r1 + r2 + 1e-4, 0.0, 0.0))])
    p = sharp()
    contacts = ContactSet(model, [ContactPair(ContactSphere("a", r1), ContactSphere("b", r2), p)])
    v_in = 0.4
    v0 = np.zeros(12)
    v0[0] = v_in
    traj = VariationalIntegrator(model, None, 2e-5, contacts=contacts, compile=False).run(
        None, 0.02, v0=v0)
    assert traj.contact_normal_force_n[-1, 0] < 1e-12  # apart again
    rel = traj.v[-1, 6] - traj.v[-1, 0]  # b's minus a's speed along x (no rotation)
    assert rel == pytest.approx(-_rebound(v_in, p.dissipation_s_per_m), rel=1e-4)
    a, k = 1.5 * p.dissipation_s_per_m, 0.5 * p.stiffness_pa ** (2 / 3)
    mu, radius = m1 * m2 / (m1 + m2), r1 * r2 / (r1 + r2)
    stiff = 4 / 3 * np.sqrt(radius) * k**1.5
    deepest = (2.5 * mu / stiff * (v_in / a - np.log(1 + a * v_in) / a**2)) ** 0.4
    assert traj.contact_indentation_m.max() == pytest.approx(deepest, rel=1e-3)


def test_increment_form_and_literal_slot_derivatives_agree_with_contacts():
    """With contact forcing on free flyers, the closed-form increment slot derivatives
    equal the literal ones (``d1``, ``d2`` at ``integrate(q0, u)``) to round-off."""
    a = SceneObject("a", "sphere", (0.01,), 0.02, (0.0, 0.0, 0.0))
    b = SceneObject("b", "sphere", (0.015,), 0.05, (0.024, 0.003, 0.001), (0.1, 0.2, 0.3, 0.9))
    model = world([a, b], gravity=(0.0, 0.0, -G))
    contacts = ContactSet(model, [
        ContactPair(ContactSphere("a", 0.01), ContactSphere("b", 0.015),
                    ContactParameters.finger_pulp()),
        ContactPair(ContactSphere("b", 0.015), ContactPlane.inclined(0.2), sharp())])
    sym = SymbolicModel(model.pin)
    dm = DiscreteMechanics(sym, None, contacts=contacts)
    rng = np.random.default_rng(4)
    q0 = model.neutral()
    h = 1e-3
    for _ in range(5):
        u = rng.normal(scale=1e-3, size=model.nv)
        q1 = np.asarray(sym.integrate(q0, u)).ravel()
        d1u, d2u = (np.asarray(x).ravel() for x in dm.d12_increment(q0, u, h))
        d1, d2 = (np.asarray(f(q0, q1, h)).ravel() for f in (dm.d1, dm.d2))
        scale = np.abs(d1).max()
        assert np.abs(d1u - d1).max() <= 1e-10 * scale
        assert np.abs(d2u - d2).max() <= 1e-10 * scale
        # and the contact part is there: without contacts the derivatives differ
        bare = np.asarray(DiscreteMechanics(sym, None).d12_increment(q0, u, h)[0]).ravel()
        assert np.abs(bare - d1u).max() > 1e-6 * scale
