"""Contact between bodies: geometry on model frames and a smooth compliant contact law.

* :mod:`~musclefinger.contact.law`: :class:`ContactParameters` and the Hunt-Crossley
  normal force with regularised Coulomb-Stribeck friction (OpenSim's
  ``SmoothSphereHalfSpaceForce``), as pure functions of floats or CasADi expressions;
* :mod:`~musclefinger.contact.geometry`: spheres on frames against planes or spheres
  (:class:`ContactPair`), and :class:`ContactSet`, their generalised force and per-pair
  report.

The contact forces enter the discrete Euler-Lagrange equations as the discrete forcing of
each step, at its midpoint (:mod:`musclefinger.dynamics.discrete`, "Contact").
"""

from .geometry import REPORT_FIELDS, ContactPair, ContactPlane, ContactSet, ContactSphere
from .law import (
    ContactParameters,
    friction_coefficient,
    friction_force,
    hertz_force,
    normal_force,
)

__all__ = ["ContactParameters", "ContactSphere", "ContactPlane", "ContactPair", "ContactSet",
           "REPORT_FIELDS", "hertz_force", "normal_force", "friction_coefficient",
           "friction_force"]
