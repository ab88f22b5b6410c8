"""Passive joint properties: elastic limit moments (a potential) and joint damping.

What
----
Real finger joints carry moments that no muscle produces: ligaments and the joint capsule
resist motion towards the ends of the range (stiffening steeply there), and the tissues
damp motion. Per degree of freedom (dof) of a joint this module models

* an **elastic limit moment** from the double-exponential potential

      V(theta) = A_lo w_lo exp((theta_lo - theta)/w_lo) + A_hi w_hi exp((theta - theta_hi)/w_hi)
      M(theta) = -dV/dtheta = A_lo exp((theta_lo - theta)/w_lo) - A_hi exp((theta - theta_hi)/w_hi)

  [J, N m] (``A_lo = limit_moment_nm`` [N m], the flexing moment at the lower limit;
  ``w_lo = width_rad`` [rad], the angle over which it grows by e; ``A_hi =
  upper_limit_moment_nm`` and ``w_hi = upper_width_rad`` the same for the extending moment
  at the upper limit, equal to the lower side's when not given; ``theta_lo``, ``theta_hi``
  the range [rad]): a flexing moment below the lower limit, an extending one above the
  upper limit, small in between when the widths are small. This is the double-exponential
  form used for passive joint moments in the biomechanics literature (e.g. Riener & Edrich
  1999 for the leg; for the finger's MCP Knutson et al. 2000, J Biomech 33:1675, Eq. 2:
  ``A1 (exp(-k1 (theta - theta1)) - 1) - A2 (exp(k2 (theta - theta2)) - 1)``, which is
  this one up to the constant ``A2 - A1``), written with interpretable parameters per
  limit. With wide widths it also represents a stiffness over the whole range. The
  models' default sets come from stated rules (narrow walls at the limits); the bundled
  set ``"kamper2002"`` fits the published static passive torques of the relaxed index
  finger (muscle-tendon units included) where they exist and keeps the rules elsewhere
  (see ``models/README.md``).
* **damping** ``tau = -c v`` (``c = damping_nm_s_rad`` [N m s/rad], ``v`` the dof's
  velocity): a dissipative force.

Because the elastic part is a potential of the configuration, it enters the discrete
Lagrangian of the variational integrator exactly like gravity (midpoint rule, eq. 5) and
the integrator stays symplectic and momentum consistent; it appears in the energy balance
as potential energy. Damping is a non-conservative force in the forced DEL (eq. 6-8):
on the step [t_n, t_n+1] with tangent increment ``u = difference(q_n, q_n+1)`` the
discrete forces are ``f-_n = f+_n = -C u / 2`` (the damping force ``-C u/h`` at the step's
velocity, times h/2 on each side), whose discrete work ``(f-_n + f+_n)/h . u = -u^T C u/h``
(never positive) is the energy the step dissipates (see
:class:`musclefinger.dynamics.discrete.DiscreteMechanics`).

Dofs and angles
---------------
A revolute joint has one dof, ``"flexion"``: its own angle. A spherical joint (the fused
MCP) has three, read from its rotation ``R`` (joint frame: x along the limb, y the flexion
axis, z the ab/adduction axis) in the chart ``R = Ry(flexion) Rz(abduction) Rx(axial)``:

    flexion = atan2(-R[2,0], R[0,0]),  abduction = atan2(R[1,0], hypot(R[1,1], R[1,2])),
    axial = atan2(-R[1,2], R[1,1]),

smooth everywhere but at abduction = +-90 degrees (outside any finger's range); for a pure
flexion it is the flexion angle the problem's joint bounds use. Their velocities (for the
damping) are the tangent components y, z and x of the joint (body angular velocity).

Where the data lives
--------------------
In the muscle/actuator file (:mod:`musclefinger.muscles.io`), as ``[[passive]]`` tables
beside the ``[[muscles]]``: the passive properties belong to a model *as actuated* (the
paper's finger has none, the anatomical ``index7`` has them), and the URDF has no place
for them. :class:`MuscleSet` carries them (``muscles.passive``); every integrator and the
optimal control problem see them through it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from .errors import MuscleFileError, MuscleFingerError, ParameterError, UnknownNameError, closest
from .joints import JointKind, joint_kind
from .lie import quaternion_to_matrix
from .symbolic import SymbolicModel

__all__ = ["PassiveDof", "PassiveJoints", "DOFS", "limit_moment", "limit_potential",
           "spherical_angles"]

#: Dof names of a spherical joint -> index of its velocity in the joint's tangent.
SPHERICAL_DOFS = {"axial": 0, "flexion": 1, "abduction": 2}
#: All dof names.
DOFS = tuple(SPHERICAL_DOFS)
#: Fields of a ``[[passive]]`` table.
FIELDS = ("joint", "dof", "lower_rad", "upper_rad", "limit_moment_nm", "width_rad",
          "upper_limit_moment_nm", "upper_width_rad", "damping_nm_s_rad")
#: Optional fields (absent: the upper side equals the lower side).
OPTIONAL_FIELDS = ("upper_limit_moment_nm", "upper_width_rad")


def _number(value: Any, field: str, joint: str, *, positive: bool = False,
            nonneg: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not math.isfinite(float(value)):
        raise ParameterError("must be a finite number", element=joint, field=field,
                             value=value, valid="a finite real number")
    v = float(value)
    if positive and not v > 0:
        raise ParameterError("must be positive", element=joint, field=field, value=v,
                             valid="> 0")
    if nonneg and v < 0:
        raise ParameterError("must not be negative", element=joint, field=field, value=v,
                             valid=">= 0")
    return v


@dataclass(frozen=True)
class PassiveDof:
    """Passive properties of one degree of freedom of one joint (SI units).

    Attributes
    ----------
    joint:
        Joint name in the model.
    dof:
        ``"flexion"`` (a revolute joint's angle, or a spherical joint's flexion),
        ``"abduction"`` or ``"axial"`` (spherical joints only).
    lower_rad, upper_rad:
        The range at whose ends the two exponential terms equal ``limit_moment_nm`` and
        ``upper_limit_moment_nm`` [rad].
    limit_moment_nm:
        Flexing (lower-limit) term of the elastic moment at the lower limit, A_lo [N m]
        (0, with a zero upper one: no elastic part); also the upper one when that is None.
    width_rad:
        Angle over which the lower term grows by a factor e, w_lo [rad]; also the upper
        one when that is None.
    upper_limit_moment_nm:
        Extending (upper-limit) term at the upper limit, A_hi [N m], or None (= A_lo).
    upper_width_rad:
        Angle over which the upper term grows by e, w_hi [rad], or None (= w_lo).
    damping_nm_s_rad:
        Damping coefficient c [N m s/rad] (0: no damping).
    """

    joint: str
    dof: str = "flexion"
    lower_rad: float = 0.0
    upper_rad: float = 0.0
    limit_moment_nm: float = 0.0
    width_rad: float = 0.1
    damping_nm_s_rad: float = 0.0
    upper_limit_moment_nm: float | None = None
    upper_width_rad: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.joint, str) or not self.joint:
            raise ParameterError("joint must be a joint name", field="joint", value=self.joint,
                                 valid="a non-empty string")
        if self.dof not in DOFS:
            raise ParameterError("unknown dof", element=self.joint, field="dof", value=self.dof,
                                 valid=", ".join(DOFS))
        lo = _number(self.lower_rad, "lower_rad", self.joint)
        hi = _number(self.upper_rad, "upper_rad", self.joint)
        if not lo < hi:
            raise ParameterError("the range must have lower_rad < upper_rad",
                                 element=self.joint, field="lower_rad, upper_rad",
                                 value=(lo, hi), valid="lower_rad < upper_rad")
        object.__setattr__(self, "lower_rad", lo)
        object.__setattr__(self, "upper_rad", hi)
        object.__setattr__(self, "limit_moment_nm",
                           _number(self.limit_moment_nm, "limit_moment_nm", self.joint,
                                   nonneg=True))
        object.__setattr__(self, "width_rad",
                           _number(self.width_rad, "width_rad", self.joint, positive=True))
        if self.upper_limit_moment_nm is not None:
            object.__setattr__(self, "upper_limit_moment_nm",
                               _number(self.upper_limit_moment_nm, "upper_limit_moment_nm",
                                       self.joint, nonneg=True))
        if self.upper_width_rad is not None:
            object.__setattr__(self, "upper_width_rad",
                               _number(self.upper_width_rad, "upper_width_rad", self.joint,
                                       positive=True))
        object.__setattr__(self, "damping_nm_s_rad",
                           _number(self.damping_nm_s_rad, "damping_nm_s_rad", self.joint,
                                   nonneg=True))

    @property
    def upper_moment_nm(self) -> float:
        """A_hi [N m]: ``upper_limit_moment_nm``, or ``limit_moment_nm`` when not given."""
        return self.limit_moment_nm if self.upper_limit_moment_nm is None \
            else self.upper_limit_moment_nm

    @property
    def upper_width(self) -> float:
        """w_hi [rad]: ``upper_width_rad``, or ``width_rad`` when not given."""
        return self.width_rad if self.upper_width_rad is None else self.upper_width_rad

    @property
    def elastic(self) -> bool:
        """Whether this dof has an elastic moment (either term non-zero)."""
        return self.limit_moment_nm > 0 or self.upper_moment_nm > 0

    def as_table(self) -> dict:
        """The ``[[passive]]`` table of this dof (field -> value; optional fields only
        when given)."""
        return {k: getattr(self, k) for k in FIELDS
                if not (k in OPTIONAL_FIELDS and getattr(self, k) is None)}


def limit_potential(theta, dof: PassiveDof):
    """Elastic potential V(theta) [J] of one dof (floats, numpy or CasADi)."""
    exp = ca.exp if isinstance(theta, (ca.SX, ca.MX, ca.DM)) else np.exp
    a, w, b, v = dof.limit_moment_nm, dof.width_rad, dof.upper_moment_nm, dof.upper_width
    return a * w * exp((dof.lower_rad - theta) / w) + b * v * exp((theta - dof.upper_rad) / v)


def limit_moment(theta, dof: PassiveDof):
    """Elastic moment M(theta) = -dV/dtheta [N m] of one dof (floats, numpy or CasADi)."""
    exp = ca.exp if isinstance(theta, (ca.SX, ca.MX, ca.DM)) else np.exp
    a, w, b, v = dof.limit_moment_nm, dof.width_rad, dof.upper_moment_nm, dof.upper_width
    return a * exp((dof.lower_rad - theta) / w) - b * exp((theta - dof.upper_rad) / v)


def spherical_angles(rot) -> dict:
    """(flexion, abduction, axial) [rad] of a rotation in the chart of the module docstring.

    ``rot`` is a 3x3 numpy array or CasADi matrix; the result has the same kind.
    """
    if isinstance(rot, (ca.SX, ca.MX, ca.DM)):
        atan2, sqrt = ca.atan2, ca.sqrt
    else:
        rot = np.asarray(rot, dtype=float)
        atan2, sqrt = np.arctan2, np.sqrt
    return {
        "flexion": atan2(-rot[2, 0], rot[0, 0]),
        "abduction": atan2(rot[1, 0], sqrt(rot[1, 1] ** 2 + rot[1, 2] ** 2)),
        "axial": atan2(-rot[1, 2], rot[1, 1]),
    }


class PassiveJoints:
    """The passive properties of a model's joints, checked against the model.

    Parameters
    ----------
    model:
        The :class:`musclefinger.Model` (or a bare ``pinocchio.Model``).
    dofs:
        :class:`PassiveDof` entries, at most one per (joint, dof).
    source:
        Where they were read from (for error messages), optional.
    """

    def __init__(self, model, dofs: Sequence[PassiveDof], *, source: Any = None) -> None:
        mdl = getattr(model, "pin", model)
        self.pin = mdl
        self.source = source
        dofs = tuple(dofs)
        if not all(isinstance(d, PassiveDof) for d in dofs):
            raise ParameterError("passive entries must be PassiveDof objects", file=source,
                                 field="passive", valid="[PassiveDof(...), ...]")
        seen = set()
        self._where: list[tuple[int, JointKind, int]] = []  # (joint id, kind, tangent index)
        for k, d in enumerate(dofs):
            if not mdl.existJointName(d.joint):
                raise UnknownNameError("joint", d.joint, list(mdl.names)[1:], file=source,
                                       field=f"passive[{k}].joint")
            jid = int(mdl.getJointId(d.joint))
            kind = joint_kind(mdl.joints[jid])
            if kind is JointKind.SPHERICAL:
                iv = int(mdl.joints[jid].idx_v) + SPHERICAL_DOFS[d.dof]
            elif kind is JointKind.REVOLUTE:
                if d.dof != "flexion":
                    raise ParameterError(
                        "a revolute joint has one dof, its angle", file=source,
                        element=d.joint, field=f"passive[{k}].dof", value=d.dof,
                        valid='"flexion"')
                iv = int(mdl.joints[jid].idx_v)
            else:
                raise ParameterError(
                    "passive properties are supported on revolute (bounded) and spherical "
                    "joints", file=source, element=d.joint, field=f"passive[{k}].joint",
                    value=mdl.joints[jid].shortname(), valid="revolute, spherical")
            if (d.joint, d.dof) in seen:
                raise ParameterError("a dof is given twice", file=source, element=d.joint,
                                     field=f"passive[{k}].dof", value=d.dof,
                                     valid="one entry per (joint, dof)")
            seen.add((d.joint, d.dof))
            self._where.append((jid, kind, iv))
        self.dofs = dofs
        self._angle_fn = None

    def __len__(self) -> int:
        return len(self.dofs)

    def __repr__(self) -> str:
        return f"PassiveJoints({len(self.dofs)} dofs: " + ", ".join(
            f"{d.joint}.{d.dof}" for d in self.dofs) + ")"

    @property
    def elastic(self) -> bool:
        """Whether any dof has an elastic limit moment."""
        return any(d.elastic for d in self.dofs)

    @property
    def damped(self) -> bool:
        """Whether any dof is damped."""
        return any(d.damping_nm_s_rad > 0 for d in self.dofs)

    def damping_matrix(self) -> np.ndarray:
        """The diagonal damping matrix C (nv x nv) [N m s/rad]: damping force -C v."""
        c = np.zeros((self.pin.nv, self.pin.nv))
        for d, (_, _, iv) in zip(self.dofs, self._where, strict=True):
            c[iv, iv] += d.damping_nm_s_rad
        return c

    def angles_sx(self, q) -> list:
        """The angle of every dof [rad] as CasADi expressions of q (nq)."""
        out = []
        for d, (jid, kind, _) in zip(self.dofs, self._where, strict=True):
            iq = int(self.pin.joints[jid].idx_q)
            if kind is JointKind.SPHERICAL:
                out.append(spherical_angles(quaternion_to_matrix(q[iq:iq + 4]))[d.dof])
            else:
                out.append(q[iq])
        return out

    def angles(self, q: np.ndarray) -> np.ndarray:
        """The angle of every dof [rad] at a configuration (nq), numeric."""
        q = np.asarray(q, dtype=float).reshape(-1)
        if not self.dofs:
            return np.zeros(0)
        if self._angle_fn is None:
            qs = ca.SX.sym("q", self.pin.nq)
            self._angle_fn = ca.Function("passive_angles", [qs], [ca.vertcat(*self.angles_sx(qs))])
        return np.asarray(self._angle_fn(q)).reshape(-1)

    def potential_sx(self, q):
        """Elastic potential energy of all dofs [J] (CasADi expression of q)."""
        total = ca.SX(0) if not isinstance(q, ca.MX) else ca.MX(0)
        for d, theta in zip(self.dofs, self.angles_sx(q), strict=True):
            if d.elastic:
                total = total + limit_potential(theta, d)
        return total

    def potential(self, q: np.ndarray) -> float:
        """Elastic potential energy [J] at q (numeric; sum of :func:`limit_potential`)."""
        return float(sum(limit_potential(float(t), d) for d, t in
                         zip(self.dofs, self.angles(q), strict=True)
                         if d.elastic))

    def functions(self) -> tuple[ca.Function, ca.Function]:
        """``(q -> V_p [J], q -> tau_p [N m or N])`` as CasADi functions.

        ``tau_p = -dV_p/du`` at ``u = 0`` with ``q' = integrate(q, u)``: the generalised
        elastic moment in the tangent space (what the classic integrators add to the
        joint torques; the variational integrator takes V_p into its Lagrangian).
        """
        sym = SymbolicModel(self.pin)
        q, e = ca.SX.sym("q", self.pin.nq), ca.SX.sym("e", self.pin.nv)
        tau = -ca.substitute(ca.gradient(self.potential_sx(sym.integrate(q, e)), e), e,
                             ca.DM.zeros(self.pin.nv))
        return (ca.Function("passive_energy", [q], [self.potential_sx(q)]),
                ca.Function("passive_moment", [q], [tau]))

    def as_tables(self) -> list[dict]:
        """The ``[[passive]]`` tables of the muscle file."""
        return [d.as_table() for d in self.dofs]


def passive_from_tables(model, tables: Sequence[Any], *, file: Any = None) -> PassiveJoints:
    """:class:`PassiveJoints` from the ``[[passive]]`` tables of a muscle file.

    Raises :class:`~musclefinger.errors.ParameterError` (or UnknownNameError) naming the
    file, the entry and the field.
    """
    dofs = []
    for k, t in enumerate(tables):
        where = f"passive[{k}]"
        if not isinstance(t, dict):
            raise MuscleFileError("a passive entry must be a table", file=file, field=where,
                                  value=t, valid="[[passive]] joint = ..., dof = ...")
        for key in t:
            if key not in FIELDS:
                guess = closest(key, FIELDS)
                raise MuscleFileError(f"unknown field {key!r} in {where}", file=file,
                                      field=f"{where}.{key}", value=key,
                                      valid=", ".join(FIELDS),
                                      hint=f"did you mean {guess!r}?" if guess else None)
        for key in ("joint", "lower_rad", "upper_rad"):
            if key not in t:
                raise MuscleFileError(f"missing field {key!r} in {where}", file=file,
                                      field=f"{where}.{key}", valid=", ".join(FIELDS))
        try:
            dofs.append(PassiveDof(**t))
        except MuscleFingerError as exc:
            raise MuscleFileError(exc.message, file=file, element=exc.element,
                                  field=f"{where}.{exc.field}", value=exc.value,
                                  valid=exc.valid) from exc
        except TypeError as exc:  # e.g. a non-string joint name reaching a comparison
            raise MuscleFileError(f"bad passive entry: {exc}", file=file, field=where,
                                  value=t) from exc
    return PassiveJoints(model, dofs, source=file)
