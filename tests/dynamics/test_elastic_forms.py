"""The two forms of the muscles' elastic elements (``elastic = "forcing" | "potential"``).

What is checked, against closed forms and balance laws:

* the linear-oscillator limit (reference section 1): a slider between two pretensioned
  muscles at zero activation is a mass on the series springs of its SEC and PEC; the step
  map of the potential form (the package's discrete equations, linearised by the implicit
  function theorem) has its mechanical eigenvalues on the unit circle for omega h from 0.1
  to 100, at the angle of the closed-form midpoint recursion
  ``cos(theta) = (1 - (omega h)^2/4) / (1 + (omega h)^2/4)``, and no eigenvalue outside;
  the forcing form's grows beyond omega h = 2 (the Stormer-Verlet limit);
* the potential form's slot derivatives against finite differences of its discrete
  Lagrangian with the springs' energy (:func:`~musclefinger.muscles.hill.sec_energy`);
* the finger's forward experiment in the potential form: the same motion as the forcing
  form at a small step, the momentum balance at the solver's tolerance, a bounded energy
  balance that includes the springs' energy and the CC's work, and at h = 2 ms (where the
  forcing form is unstable) a motion within 2 mm of the fine one;
* typed errors for an unknown form.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import musclefinger as mf
from musclefinger.dynamics.balance import balance
from musclefinger.dynamics.discrete import DiscreteMechanics
from musclefinger.dynamics.trajectory import ActivationSchedule
from musclefinger.dynamics.variational import VariationalIntegrator
from musclefinger.errors import OCPError, ParameterError
from musclefinger.muscles import MuscleSet
from musclefinger.muscles.hill import (
    HillParameters,
    pec_elongation,
    pec_force,
    sec_elongation,
    sec_force,
)
from musclefinger.muscles.path import Muscle, PathPoint

SLIDER_URDF = """<?xml version="1.0"?>
<robot name="slider">
  <link name="base"/>
  <link name="block">
    <inertial><origin xyz="0 0 0"/><mass value="{mass}"/>
      <inertia ixx="1e-6" iyy="1e-6" izz="1e-6" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="slide" type="prismatic">
    <parent link="base"/><child link="block"/><axis xyz="1 0 0"/>
    <limit lower="-0.1" upper="0.1" effort="10" velocity="10"/>
  </joint>
</robot>
"""
MASS_KG = 0.01
#: The muscles' anchors on the base, either side of the block [m].
ANCHOR_M = 0.05


@pytest.fixture(scope="module")
def slider(tmp_path_factory):
    """A block on a slider between two equal muscles, both stretched at x = 0."""
    path = tmp_path_factory.mktemp("slider") / "slider.urdf"
    path.write_text(SLIDER_URDF.format(mass=MASS_KG))
    model = mf.load_model(path).with_gravity([0.0, 0.0, 0.0])
    hill = HillParameters.finger()
    # the Hill unit 1.5 mm shorter than the path at x = 0: SEC and PEC both stretched
    hill = hill.replace(l_m_m=ANCHOR_M - 1.5e-3, l_mslack_m=ANCHOR_M - 1.5e-3 - 1e-3)
    muscles = MuscleSet(model, [
        Muscle("left", (PathPoint("base", (-ANCHOR_M, 0.0, 0.0)),
                        PathPoint("block", (0.0, 0.0, 0.0))), hill),
        Muscle("right", (PathPoint("base", (ANCHOR_M, 0.0, 0.0)),
                         PathPoint("block", (0.0, 0.0, 0.0))), hill),
    ])
    return model, muscles


def _series_equilibrium(hill, l_mtc):
    """CC elongation and series stiffness of the SEC and PEC at zero activation [m, N/m]."""
    lo, hi = -0.05, 0.05
    for _ in range(200):  # bisection of F_SEC(l - dl - l_m) - F_PEC(dl) (decreasing)
        mid = 0.5 * (lo + hi)
        g = sec_force(sec_elongation(l_mtc, mid, hill), hill) - pec_force(
            pec_elongation(mid, hill), hill)
        lo, hi = (mid, hi) if g > 0 else (lo, mid)
    dl = 0.5 * (lo + hi)
    eps = 1e-9
    ks = (sec_force(sec_elongation(l_mtc, dl - eps, hill), hill)
          - sec_force(sec_elongation(l_mtc, dl + eps, hill), hill)) / (2 * eps)
    kp = (pec_force(pec_elongation(dl + eps, hill), hill)
          - pec_force(pec_elongation(dl - eps, hill), hill)) / (2 * eps)
    return dl, ks * kp / (ks + kp)


def _step_map(dm: DiscreteMechanics, form: str, h: float, q, dl):
    """Jacobian of (q, p, dl_CC)(n) -> (q, p, dl_CC)(n+1) at a rest state, A = 0.

    The discrete equations of the form (the DEL equation and the force balance),
    linearised by the implicit function theorem on the 1-DOF vector space.
    """
    nm = dl.size
    q0, q1 = ca.SX.sym("q0"), ca.SX.sym("q1")
    p0 = ca.SX.sym("p0")
    dl0, dl1 = ca.SX.sym("dl0", nm), ca.SX.sym("dl1", nm)
    zero = ca.DM.zeros(nm)
    if form == "potential":
        e = dm.elastic
        d1, d2 = e["d12"](q0, q1, dl0, dl1, h)
        res = ca.vertcat(p0 + d1, e["balance"](q0, q1, dl0, dl1, zero, zero, h))
        p1 = d2
    else:  # the paper's form, the CC state by backward Euler
        res = ca.vertcat(p0 + dm.d1(q0, q1, h) + 0.5 * h * dm.generalized_force(q0, dl0),
                         dm.force_balance(q1, dl1, (dl1 - dl0) / h, zero))
        p1 = dm.d2(q0, q1, h) + 0.5 * h * dm.generalized_force(q1, dl1)
    z, x = ca.vertcat(q0, p0, dl0), ca.vertcat(q1, dl1)
    out = ca.vertcat(q1, p1, dl1)
    f = ca.Function("lin", [z, x], [ca.jacobian(res, z), ca.jacobian(res, x),
                                    ca.jacobian(out, z), ca.jacobian(out, x)])
    zv = np.concatenate([[q], [0.0], dl])
    xv = np.concatenate([[q], dl])
    rz, rx, oz, ox = (np.asarray(m) for m in f(zv, xv))
    return oz - ox @ np.linalg.solve(rx, rz)


@pytest.fixture(scope="module")
def slider_linear(slider):
    model, muscles = slider
    dm = DiscreteMechanics(mf.SymbolicModel(model.pin), muscles)
    hill = muscles.muscles[0].hill
    dl, k_one = _series_equilibrium(hill, ANCHOR_M)
    omega = np.sqrt(2 * k_one / MASS_KG)  # two muscles, moment arm 1 along the slide
    return dm, np.array([dl, dl]), omega


@pytest.mark.parametrize("omega_h", [0.1, 0.5, 1.0, 1.9, 2.5, 5.0, 20.0, 100.0])
def test_potential_form_oscillator_on_the_unit_circle(slider_linear, omega_h):
    dm, dl, omega = slider_linear
    h = omega_h / omega
    jac = _step_map(dm, "potential", h, 0.0, dl)
    ev = np.linalg.eigvals(jac)
    assert np.max(np.abs(ev)) <= 1 + 1e-9
    pair = ev[np.abs(ev.imag) > 1e-12]
    if omega_h < 100.0:  # at 100 the pair is near -1 (theta near pi)
        assert pair.size == 2
    theta_closed = np.arccos((1 - omega_h ** 2 / 4) / (1 + omega_h ** 2 / 4))
    mech = ev[np.argmin(np.abs(np.abs(np.angle(ev)) - theta_closed))]
    assert abs(abs(mech) - 1) < 1e-9
    assert abs(abs(np.angle(mech)) - theta_closed) < 1e-6 * max(theta_closed, 1e-3)


@pytest.mark.parametrize("omega_h, unstable", [(0.5, False), (1.9, False), (2.2, True),
                                               (5.0, True), (20.0, True)])
def test_forcing_form_unstable_beyond_two(slider_linear, omega_h, unstable):
    dm, dl, omega = slider_linear
    ev = np.linalg.eigvals(_step_map(dm, "forcing", omega_h / omega, 0.0, dl))
    rho = np.max(np.abs(ev))
    if unstable:
        # Stormer-Verlet: lambda + 1/lambda = 2 - (omega h)^2, a real pair beyond 2
        closed = abs(1 - omega_h ** 2 / 2 - omega_h * np.sqrt(omega_h ** 2 / 4 - 1))
        assert rho == pytest.approx(closed, rel=1e-6)
    else:
        assert rho <= 1 + 1e-9


def test_potential_slot_derivatives_are_those_of_the_springs_lagrangian(slider):
    """D1, D2 of the potential form against central differences of
    L_d = h [T - V_SEC - V_PEC] at the midpoint (the energies from muscles.hill)."""
    model, muscles = slider
    dm = DiscreteMechanics(mf.SymbolicModel(model.pin), muscles)
    h = 1e-3
    dl0, dl1 = np.array([0.4e-3, 0.6e-3]), np.array([0.5e-3, 0.7e-3])

    def lagrangian(qa, qb):
        qm = 0.5 * (qa + qb)
        v = (qb - qa) / h
        return h * (0.5 * MASS_KG * v * v
                    - float(dm.elastic["energy"]([qm], 0.5 * (dl0 + dl1))))

    rng = np.random.default_rng(7)
    for _ in range(5):
        qa, qb = rng.uniform(-2e-3, 2e-3, 2)
        d1, d2 = (float(x) for x in dm.elastic["d12"]([qa], [qb], dl0, dl1, h))
        eps = 1e-7
        fd1 = (lagrangian(qa + eps, qb) - lagrangian(qa - eps, qb)) / (2 * eps)
        fd2 = (lagrangian(qa, qb + eps) - lagrangian(qa, qb - eps)) / (2 * eps)
        assert d1 == pytest.approx(fd1, rel=1e-6, abs=1e-12)
        assert d2 == pytest.approx(fd2, rel=1e-6, abs=1e-12)


# ------------------------------------------------------------------ the finger, forward
@pytest.fixture(scope="module")
def flexors(finger_muscles):
    return ActivationSchedule.constant([1.0, 1.0, 0.01], finger_muscles.hill)


def _run(finger, finger_muscles, flexors, h, form, t_end=0.05):
    vi = VariationalIntegrator(finger, finger_muscles, h, compile=False, elastic=form)
    return vi, vi.run(flexors, t_end)


@pytest.fixture(scope="module")
def fine_potential(finger, finger_muscles, flexors):
    return _run(finger, finger_muscles, flexors, 1e-4, "potential")[1]


def test_forms_converge_to_one_motion(finger, finger_muscles, flexors, fine_potential):
    """The forms differ by O(h) (their CC rules are first order in the muscle state) and
    their difference halves with the step."""
    diff = []
    for h in (2e-4, 1e-4):
        pot = fine_potential if h == 1e-4 else _run(finger, finger_muscles, flexors, h,
                                                    "potential")[1]
        forcing = _run(finger, finger_muscles, flexors, h, "forcing")[1]
        diff.append(np.max(np.abs(forcing.fingertip_m - pot.fingertip_m)))
    assert diff[1] < 1e-4
    assert diff[0] / diff[1] > 1.7


def test_potential_form_balances(fine_potential):
    b = balance(fine_potential)
    assert b.momentum_max_rel < 1e-8  # the solver's tolerance (1e-9 of the scale)
    assert b.energy_max_rel < 1e-3
    # the springs' energy is part of the potential energy
    assert np.all(np.isfinite(fine_potential.potential_j))


def test_potential_form_at_two_milliseconds(finger, finger_muscles, flexors, fine_potential):
    vi, coarse = _run(finger, finger_muscles, flexors, 2e-3, "potential")
    assert coarse.converged and coarse.info["residual_max"] <= 1e-9
    assert np.linalg.norm(coarse.fingertip_m[-1] - fine_potential.fingertip_m[-1]) < 2e-3
    assert balance(coarse).momentum_max_rel < 1e-8
    # the forcing form at the same step: unstable, far from the fine motion
    _, forcing = _run(finger, finger_muscles, flexors, 2e-3, "forcing")
    assert np.linalg.norm(forcing.fingertip_m[-1] - fine_potential.fingertip_m[-1]) > 1e-2


def test_unknown_form_is_a_typed_error(finger, finger_muscles):
    with pytest.raises(ParameterError, match="elastic") as exc:
        VariationalIntegrator(finger, finger_muscles, 1e-3, elastic="springs")
    assert exc.value.field == "elastic"
    with pytest.raises(OCPError, match="choices"):
        mf.MuscleOptions(elastic="potentail")
