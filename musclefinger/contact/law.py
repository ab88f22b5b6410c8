"""The smooth compliant contact law: Hunt-Crossley normal force and regularised friction.

One job: the force of one contact from its indentation and relative velocity, as pure
functions that take floats or CasADi expressions alike (so the integrator's step, the
DMOCC and the tests evaluate the same formulas). The law is OpenSim/Simbody's
``SmoothSphereHalfSpaceForce`` (Serrancoli, Falisse et al. 2019), with the sphere's
indentation ``delta`` [m] into the other body, its rate ``v_n = d delta/dt`` [m/s]
(positive while indenting) and the tangential slip velocity ``v_t`` [m/s]:

* ``k = E^(2/3) / 2`` with ``E`` the stiffness [Pa];
* Hertz: ``F_H = 4/3 k sqrt(R k) (sqrt(delta^2 + c_f))^(3/2) (1/2 + 1/2 tanh(b_d delta))``
  (``R`` the effective radius, ``c_f`` the indentation smoothing [m^2], ``b_d`` [1/m]);
* Hunt-Crossley: ``F_n = F_H (1 + 3/2 c v_n) (1/2 + 1/2 tanh(b_v (v_n + 2/(3 c))))``
  (``c`` the dissipation [s/m], ``b_v`` [s/m]: the second factor switches the force off
  where the damping term would pull);
* friction: ``v_s = sqrt(|v_t|^2 + c_v)``, ``r = v_s / v_tr``,
  ``F_f = F_n (min(r, 1) (mu_d + 2 (mu_s - mu_d) / (1 + r^2)) + mu_v v_s)``, opposing the
  slip, ``-F_f v_t / v_s``.

Two changes to the published law, both switchable back: ``min(r, 1)`` is a kink at the
transition velocity, which Newton's method in the step and IPOPT in the DMOCC handle
badly, so it is a smooth minimum, zero at ``r = 0`` and within ``eps/2`` of the kink's
value (:func:`smooth_min_one`; ``kink_smoothing = 0`` restores the published ``min``); the
slip speed's floor ``c_v`` [m^2/s^2] is a constant of its own (OpenSim uses one constant,
1e-5, for both floors, which mixes units and is tuned for walking). The dissipation must
be positive: with ``c = 0`` the term ``2/(3c)`` is infinite (NaN in an AD graph).

The defaults of the smoothing constants are OpenSim's except where a finger needs other
ones: OpenSim's ``c_f = 1e-5 m^2`` offsets the indentation by 3.2 mm and its ``b_d = 300
1/m`` spreads the onset of contact over millimetres, the size of a fingertip's whole
indentation, so :meth:`ContactParameters.finger_pulp` sets them to 1e-12 m^2 (1 um) and
2e5 1/m. Why it is written here: neither Pinocchio nor CasADi has a compliant contact
law; the formulas are short and must be CasADi expressions.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca

from ..checks import finite_number, positive_number
from ..errors import ParameterError

__all__ = ["ContactParameters", "hertz_force", "normal_force", "friction_coefficient",
           "friction_force", "smooth_min_one"]


@dataclass(frozen=True)
class ContactParameters:
    """Constants of the smooth contact law (module docstring), SI units.

    Attributes
    ----------
    stiffness_pa:
        ``E`` [Pa]: the Hertz constant is ``k = E^(2/3) / 2``.
    dissipation_s_per_m:
        Hunt-Crossley's ``c`` [s/m], > 0. For a normal impact at speed ``v`` the
        coefficient of restitution is about ``1 - c v`` for small ``c v``.
    static_friction, dynamic_friction:
        ``mu_s >= mu_d >= 0`` [-].
    viscous_friction_s_per_m:
        ``mu_v`` [s/m], >= 0.
    transition_velocity_m_s:
        ``v_tr`` [m/s]: the slip speed at which friction reaches ``mu_s``; below it the
        regularised friction grows from zero (a "stuck" contact creeps at a speed of
        order ``v_tr``).
    indentation_smoothing_m2:
        ``c_f`` [m^2] in ``sqrt(delta^2 + c_f)``.
    indentation_sharpness_per_m:
        ``b_d`` [1/m]: the onset of contact is spread over about ``1/b_d``.
    velocity_sharpness_s_per_m:
        ``b_v`` [s/m].
    slip_smoothing_m2_per_s2:
        ``c_v`` [m^2/s^2] in ``v_s = sqrt(|v_t|^2 + c_v)``.
    kink_smoothing:
        ``eps`` [-] of the smooth ``min(r, 1)``; 0 for the published kink.
    """

    stiffness_pa: float
    dissipation_s_per_m: float
    static_friction: float = 0.0
    dynamic_friction: float = 0.0
    viscous_friction_s_per_m: float = 0.0
    transition_velocity_m_s: float = 0.01
    indentation_smoothing_m2: float = 1e-5
    indentation_sharpness_per_m: float = 300.0
    velocity_sharpness_s_per_m: float = 50.0
    slip_smoothing_m2_per_s2: float = 1e-5
    kink_smoothing: float = 1e-2

    def __post_init__(self) -> None:
        for name, unit in (("stiffness_pa", "Pa"), ("dissipation_s_per_m", "s/m"),
                           ("transition_velocity_m_s", "m/s"),
                           ("indentation_smoothing_m2", "m^2"),
                           ("indentation_sharpness_per_m", "1/m"),
                           ("velocity_sharpness_s_per_m", "s/m"),
                           ("slip_smoothing_m2_per_s2", "m^2/s^2")):
            positive_number(getattr(self, name), f"law.{name}", unit=unit)
        for name in ("static_friction", "dynamic_friction", "viscous_friction_s_per_m",
                     "kink_smoothing"):
            if finite_number(getattr(self, name), f"law.{name}") < 0:
                raise ParameterError(f"law.{name} must not be negative",
                                     field=f"law.{name}", value=getattr(self, name),
                                     valid="a finite number >= 0")
        if self.dynamic_friction > self.static_friction:
            raise ParameterError("the dynamic friction coefficient exceeds the static one",
                                 field="law.dynamic_friction",
                                 value=self.dynamic_friction,
                                 valid=f"at most static_friction = {self.static_friction}")

    @classmethod
    def finger_pulp(cls, **changes: Any) -> ContactParameters:
        """Finger pulp against a hard, dry object (values chosen, sources stated).

        * ``E = 3.0e5 Pa``: a pad of radius 8 mm then indents by 1.8 mm under 1 N (Hertz),
          the order of the fingertip-pulp displacements of 1-2 mm at 1 N measured by
          Serina, Mote and Rempel (1997, J. Biomech. 30:1035) and Pawluk and Howe (1999,
          J. Biomech. Eng. 121:605); the pulp stiffens with load as Hertz's law does.
        * ``c = 2 s/m``: the pad is lossy (a restitution of about 0.8 at 0.1 m/s; Pawluk
          and Howe report large hysteresis); chosen, not fitted.
        * ``mu_s = mu_d = 0.7``: inside the 0.4-1.5 of skin on dry smooth surfaces
          reviewed by Derler and Gerhardt (2012, Tribol. Lett. 45:1). Taken equal on
          purpose: the regularised law's drop from ``mu_s`` to ``mu_d`` above ``v_tr`` is a
          negative damping, and the implicit step then has several solutions or none
          unless h resolves it (a muscle-driven fingertip sticking on a free ball at
          h = 0.1 ms: with 0.8 and 0.6 no fallback converges, with 0.7 and 0.7 all do).
        * smoothing for millimetre indentations: ``c_f = 1e-12 m^2``, ``b_d = 2e5 1/m``,
          ``v_tr = 5 mm/s``, ``c_v = 1e-8 m^2/s^2`` (a 0.1 mm/s slip floor).

        Keyword arguments replace any of them.
        """
        values = dict(stiffness_pa=3.0e5, dissipation_s_per_m=2.0, static_friction=0.7,
                      dynamic_friction=0.7, transition_velocity_m_s=5e-3,
                      indentation_smoothing_m2=1e-12, indentation_sharpness_per_m=2e5,
                      slip_smoothing_m2_per_s2=1e-8)
        values.update(changes)
        return cls(**values)

    def summary(self) -> dict[str, float]:
        """The constants by field name (JSON-ready)."""
        return {k: float(getattr(self, k)) for k in self.__dataclass_fields__}


def _tanh(x):
    return ca.tanh(x) if isinstance(x, (ca.SX, ca.MX, ca.DM)) else ca.tanh(ca.DM(x))


def hertz_force(delta_m, radius_m, p: ContactParameters):
    """Smoothed Hertz force ``F_H`` [N] of an indentation ``delta_m`` [m] (module docstring).

    ``radius_m``: the effective radius [m] (``R1 R2 / (R1 + R2)`` for two spheres).
    """
    k = 0.5 * p.stiffness_pa ** (2.0 / 3.0)
    depth = ca.sqrt(delta_m * delta_m + p.indentation_smoothing_m2)
    onset = 0.5 + 0.5 * _tanh(p.indentation_sharpness_per_m * delta_m)
    return (4.0 / 3.0) * k * ca.sqrt(radius_m * k) * depth * ca.sqrt(depth) * onset


def normal_force(delta_m, rate_m_s, radius_m, p: ContactParameters):
    """Hunt-Crossley normal force ``F_n`` [N] (module docstring).

    ``rate_m_s``: ``v_n = d delta/dt`` [m/s], positive while the indentation grows.
    Non-negative except where the bodies part faster than ``2/(3c)``: there the damping
    factor is negative and the cutoff only shrinks it, a slight pull (as in OpenSim's law;
    finger pulp at 1 mm parting at 0.34 m/s: -3 mN against a Hertz force of 0.4 N).
    """
    c = p.dissipation_s_per_m
    damping = 1.0 + 1.5 * c * rate_m_s
    cutoff = 0.5 + 0.5 * _tanh(p.velocity_sharpness_s_per_m * (rate_m_s + 2.0 / (3.0 * c)))
    return hertz_force(delta_m, radius_m, p) * damping * cutoff


def smooth_min_one(r, eps: float):
    """``min(r, 1)`` for ``r >= 0``, smoothed: ``(s(r) + c0) / (1 + c0)`` with
    ``s(r) = (r + 1 - sqrt((r - 1)^2 + eps^2)) / 2`` and ``c0 = (sqrt(1 + eps^2) - 1)/2``,
    so that it is 0 at ``r = 0`` (no friction without slip) and tends to 1; within
    ``eps/2`` of ``min(r, 1)``. ``eps = 0``: exactly ``min(r, 1)``."""
    c0 = 0.5 * ((1.0 + eps * eps) ** 0.5 - 1.0)
    return (0.5 * (r + 1.0 - ca.sqrt((r - 1.0) * (r - 1.0) + eps * eps)) + c0) / (1.0 + c0)


def friction_coefficient(slip_speed_m_s, p: ContactParameters):
    """The ratio ``F_f / F_n`` [-] at the slip speed ``v_s`` [m/s] (module docstring)."""
    r = slip_speed_m_s / p.transition_velocity_m_s
    mu_s, mu_d = p.static_friction, p.dynamic_friction
    return (smooth_min_one(r, p.kink_smoothing) * (mu_d + 2.0 * (mu_s - mu_d) / (1.0 + r * r))
            + p.viscous_friction_s_per_m * slip_speed_m_s)


def friction_force(normal_n, slip_velocity_m_s, p: ContactParameters):
    """Friction force (3) [N] on the body slipping at ``v_t`` (3) [m/s]: ``-F_f v_t / v_s``.

    Returns ``(force, slip_speed)``: the force opposing the slip and ``v_s`` [m/s].
    """
    vt = slip_velocity_m_s
    speed = ca.sqrt(ca.dot(vt, vt) + p.slip_smoothing_m2_per_s2)
    return -(normal_n * friction_coefficient(speed, p) / speed) * vt, speed
