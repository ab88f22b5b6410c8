"""An exact CasADi (``SX``) mirror of a :class:`pinocchio.Model`.

What it is
----------
:class:`SymbolicModel` rebuilds, as CasADi ``SX`` expression graphs, the parts
of Pinocchio that the optimal-control and simulation code needs: forward
kinematics of every joint and frame (placements, spatial velocities and frame
Jacobians), the kinetic and potential energy, the joint-space mass matrix, the
centre of mass, and the configuration-space Lie-group operations
``integrate``, ``difference`` and ``interpolate``. Each quantity is offered as
a :class:`casadi.Function` built once (lazily) and cached, and as an SX-level
building block (the ``*_sx`` methods and :meth:`SymbolicModel.kinematics_sx`)
that other modules can compose into bigger graphs without building a Function.
Numerically the functions agree with Pinocchio to round-off (the test-suite
checks 1e-12 relative / 1e-14 absolute against ``pinocchio`` on many robots).

One job: the mirror of Pinocchio's algorithms (a long file because it follows them line by
line); the quaternion and SO(3)/SE(3) maps it uses are in :mod:`musclefinger.lie`, the joint
kinds in :mod:`musclefinger.joints`.

Why it is hand-written
----------------------
Pinocchio offers CasADi scalars through ``pinocchio.casadi``, but the PyPI
wheel (``pip install pin``) is compiled without it, so ``import
pinocchio.casadi`` fails there. This module only needs the numeric model
(joint types, axes, placements, inertias, frames, gravity) and rewrites the
recursions in CasADi, following Pinocchio's own algorithms line by line.

Conventions (all Pinocchio's)
-----------------------------
* Configuration ``q`` (size ``nq``) and velocity ``v`` (size ``nv``) are laid
  out joint by joint at ``idx_q`` / ``idx_v``; lengths in m, angles in rad.
* Quaternions are stored ``[x, y, z, w]`` (Eigen's coefficient order);
  a spherical joint has ``nq = 4, nv = 3``; a free flyer ``q = [p, quat]``
  (``nq = 7``) and ``v = [linear, angular]`` (``nv = 6``).
* Continuous (unbounded revolute) joints use ``q = [cos θ, sin θ]``, ``nv = 1``;
  planar joints ``q = [x, y, cos θ, sin θ]``, ``v = [vx, vy, ω]``.
* Tangent vectors of spherical, free-flyer and planar joints are *body*
  (local) velocities: the joint frame's velocity expressed in the joint
  frame. ``integrate(q, v)`` right-multiplies by the group exponential: SO(2)
  rotation for continuous joints, quaternion ``exp3`` for spherical joints,
  the SE(3) exponential ``exp6`` (not the decoupled R³ × SO(3) one) for free
  flyers and the SE(2) one for planar joints, exactly as ``pin.integrate``.
  Like Pinocchio, integrate renormalises unit complex numbers and quaternions
  to first order (``q *= (3 - |q|²) / 2``) and, for the free flyer, flips the
  sign of the result quaternion when it has a negative dot product with the
  input one. ``difference(q0, q1)`` is the matching logarithm (``q1 = q0 ⊕
  difference``) and ``interpolate(q0, q1, t) = q0 ⊕ t·difference(q0, q1)``
  except on continuous joints, where Pinocchio's SO(2) slerp is mirrored,
  including its branches (linear blend for ``|Δθ| < 1e-6``, ``q0`` for
  ``|Δθ| > π - 1e-6``).
* Spatial velocities are ``(linear, angular)`` pairs as Pinocchio's
  ``Motion``; ``reference`` is one of ``"local"``, ``"world"`` and
  ``"local_world_aligned"`` with the meaning of ``pin.ReferenceFrame``.
* The kinetic energy includes the rotor inertia ``model.armature``, so its
  Hessian in ``v`` equals ``pin.crba`` (which adds the armature as well).
* The potential energy is ``-Σ m_i g·c_i`` with ``g = model.gravity.linear``
  (``pin.computePotentialEnergy``), in J.

Smoothness
----------
The exponential and logarithm maps switch to Taylor series (accurate to
machine precision) below a threshold on the *squared* angle, and the closed
form is evaluated on a safe argument (e.g. ``θ_safe = if_else(θ² < ε, 1,
sqrt(θ²))``) so that neither values nor CasADi Jacobians or Hessians contain
NaN at zero rotation (``v = 0``, ``q0 == q1``).

Known differences from Pinocchio
--------------------------------
* SO(2) and SE(2) logarithms use ``atan2`` and cancellation-free half-angle
  forms. Pinocchio takes ``asin``/``acos`` of the rotation matrix: its
  ``acos`` branch loses accuracy near ±π (error ≈ ``ε/|sin θ|``, up to
  ``√ε ≈ 1.5e-8``), it may return exactly 0 for ``|θ| ≲ 1.5e-8`` (when rounding pushes
  the trace above 2), and its SE(2) logarithm computes ``1 - cos θ`` (up to
  ~1e-12 absolute error for small θ). Its SE(2) exponential divides by ω
  (error ≈ ``ε |v| / ω`` for small ω). Elsewhere both agree to round-off.
* For non-unit quaternions (which Pinocchio rejects with an assertion in
  debug builds) ``difference`` returns the difference of the normalised
  quaternions; ``integrate`` mirrors Pinocchio's formula for any norm.
* ``pin.computeKineticEnergy`` (4.1) leaves out the armature of
  ``JointModelRevoluteUnaligned`` joints (their ``calc(q, v)`` does not store
  ``joint_v``) although ``pin.crba`` includes it; the mirror includes it, so
  that the Hessian of T is the mass matrix.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any, TypeAlias

import casadi as ca
import numpy as np
import pinocchio as pin

from musclefinger.errors import ModelError, ParameterError, UnknownNameError, UnsupportedJointError
from musclefinger.joints import SUPPORTED_TYPES, JointKind, joint_axis, joint_kind
from musclefinger.lie import (
    BETA,
    COSC,
    SINC,
    SMALL,
    exp3_quaternion,
    exp6_quaternion,
    first_order_normalize,
    log3_quaternion,
    log6_quaternion,
    mat3,
    quaternion_conjugate,
    quaternion_product,
    quaternion_to_matrix,
    series,
)

__all__ = [
    "SUPPORTED_JOINTS",
    "REFERENCES",
    "SymbolicModel",
    "SymbolicKinematics",
    "JointInfo",
    "quaternion_to_matrix",
    "quaternion_product",
    "exp3_quaternion",
    "log3_quaternion",
    "exp6_quaternion",
    "log6_quaternion",
]

Placement: TypeAlias = tuple[Any, Any]
"""A rigid placement ``(R, p)``: rotation 3x3 and translation 3x1 [m]."""
Motion: TypeAlias = tuple[Any, Any]
"""A spatial velocity ``(linear 3x1 [m/s], angular 3x1 [rad/s])``."""

#: Pinocchio joint types (``joint.shortname()``) that the mirror supports.
SUPPORTED_JOINTS: tuple[str, ...] = SUPPORTED_TYPES

#: Accepted names of the frames of reference of velocities and Jacobians.
REFERENCES: tuple[str, ...] = ("local", "world", "local_world_aligned")

_BASIS = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}

# ----------------------------------------------------------------------------------------------
# Small SX helpers (work on SX and MX alike)
# ----------------------------------------------------------------------------------------------
def _compose(a: Placement, b: Placement) -> Placement:
    """Placement product ``a * b`` (Pinocchio's ``SE3 * SE3``)."""
    return ca.mtimes(a[0], b[0]), ca.mtimes(a[0], b[1]) + a[1]


def _act(m: Placement, v: Motion) -> Motion:
    """``m.act(v)``: express a spatial velocity given in frame b in frame a (``m = aMb``)."""
    ang = ca.mtimes(m[0], v[1])
    return ca.mtimes(m[0], v[0]) + ca.cross(m[1], ang), ang


def _act_inv(m: Placement, v: Motion) -> Motion:
    """``m.actInv(v)``: express a spatial velocity given in frame a in frame b (``m = aMb``)."""
    rt = m[0].T
    return ca.mtimes(rt, v[0] - ca.cross(m[1], v[1])), ca.mtimes(rt, v[1])


def _rotate(m: Placement, v: Motion) -> Motion:
    """Rotate both parts of a motion by ``m``'s rotation (LOCAL -> LOCAL_WORLD_ALIGNED)."""
    return ca.mtimes(m[0], v[0]), ca.mtimes(m[0], v[1])


def _vcat(parts: Sequence[Any], like: Any) -> Any:
    if not parts:
        return type(like)(0, 1) if isinstance(like, ca.SX | ca.MX) else ca.SX(0, 1)
    return ca.vertcat(*parts)


def _densify(x: Any) -> ca.SX:
    return ca.densify(ca.SX(x) if isinstance(x, ca.DM | np.ndarray | float | int) else x)


def _axis_rotation(axis: np.ndarray, c: Any, s: Any) -> Any:
    """Rotation of angle θ (given as ``c = cos θ``, ``s = sin θ``) about a unit ``axis``.

    Basis axes give the exact sparse matrices of ``JointModelRX/RY/RZ``; other
    axes use Pinocchio's ``toRotationMatrix(axis, cos, sin)`` formula.
    """
    key = tuple(float(a) for a in axis)
    if key == _BASIS["X"]:
        return mat3([[1, 0, 0], [0, c, -s], [0, s, c]])
    if key == _BASIS["Y"]:
        return mat3([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    if key == _BASIS["Z"]:
        return mat3([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    ax, ay, az = key
    sx, sy, sz = s * ax, s * ay, s * az
    cx, cy, cz = (1 - c) * ax, (1 - c) * ay, (1 - c) * az
    xy, xz, yz = cx * ay, cx * az, cy * az
    return mat3(
        [
            [cx * ax + c, xy - sz, xz + sy],
            [xy + sz, cy * ay + c, yz - sx],
            [xz - sy, yz + sx, cz * az + c],
        ]
    )


# ----------------------------------------------------------------------------------------------
# Joints
# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class JointInfo:
    """Numeric description of one joint of the model (everything the mirror needs).

    ``kind`` is its :class:`~musclefinger.joints.JointKind`, ``axis`` the unit axis of a
    revolute or prismatic joint (else None), ``placement`` ``jointPlacements[index]``.
    """

    index: int
    name: str
    shortname: str
    kind: JointKind
    axis: np.ndarray | None
    idx_q: int
    nq: int
    idx_v: int
    nv: int
    parent: int
    placement: Placement  # (DM 3x3, DM 3x1): jointPlacements[index]


def _parse_joint(model: pin.Model, index: int) -> JointInfo:
    jmodel = model.joints[index]
    short = jmodel.shortname()
    name = model.names[index]
    kind = joint_kind(jmodel)
    if kind is None:
        raise UnsupportedJointError(
            f"joint {name!r} (index {index}) has type {short}, which the CasADi mirror "
            "(musclefinger.symbolic) does not support",
            element=name,
            field="type",
            value=short,
            valid=", ".join(SUPPORTED_JOINTS),
        )
    m = model.jointPlacements[index]
    axis = joint_axis(jmodel)
    return JointInfo(
        index=index,
        name=name,
        shortname=short,
        kind=kind,
        axis=axis,
        idx_q=int(jmodel.idx_q),
        nq=int(jmodel.nq),
        idx_v=int(jmodel.idx_v),
        nv=int(jmodel.nv),
        parent=int(model.parents[index]),
        placement=(ca.DM(np.array(m.rotation)), ca.DM(np.array(m.translation).reshape(3, 1))),
    )


def _joint_transform(j: JointInfo, q: Any) -> Placement:
    """Placement ``M_J(q)`` of the joint's child frame in its parent frame (``jdata.M``)."""
    zero = ca.DM.zeros(3, 1)
    if j.kind == "revolute":
        return _axis_rotation(j.axis, ca.cos(q[0]), ca.sin(q[0])), zero
    if j.kind == "revolute_unbounded":
        return _axis_rotation(j.axis, q[0], q[1]), zero
    if j.kind == "prismatic":
        return ca.DM.eye(3), ca.DM(j.axis.reshape(3, 1)) * q[0]
    if j.kind == "spherical":
        return quaternion_to_matrix(q), zero
    if j.kind == "free_flyer":
        return quaternion_to_matrix(q[3:7]), q[0:3]
    if j.kind == "planar":
        c, s = q[2], q[3]
        return mat3([[c, -s, 0], [s, c, 0], [0, 0, 1]]), ca.vertcat(q[0], q[1], 0)
    if j.kind == "translation":
        return ca.DM.eye(3), q[0:3]
    raise AssertionError(j.kind)  # pragma: no cover


def _joint_motion(j: JointInfo, v: Any) -> Motion:
    """Joint velocity ``jdata.v`` (child frame) for the joint's slice ``v`` of the velocity."""
    zero = ca.DM.zeros(3, 1)
    if j.kind in ("revolute", "revolute_unbounded"):
        return zero, ca.DM(j.axis.reshape(3, 1)) * v[0]
    if j.kind == "prismatic":
        return ca.DM(j.axis.reshape(3, 1)) * v[0], zero
    if j.kind == "spherical":
        return zero, v[0:3]
    if j.kind == "free_flyer":
        return v[0:3], v[3:6]
    if j.kind == "planar":
        return ca.vertcat(v[0], v[1], 0), ca.vertcat(0, 0, v[2])
    if j.kind == "translation":
        return v[0:3], zero
    raise AssertionError(j.kind)  # pragma: no cover


def _integrate_joint(j: JointInfo, q: Any, v: Any) -> Any:
    if j.kind in ("revolute", "prismatic", "translation"):
        return q + v
    if j.kind == "revolute_unbounded":
        co, so = ca.cos(v[0]), ca.sin(v[0])
        out = ca.vertcat(co * q[0] - so * q[1], so * q[0] + co * q[1])
        return first_order_normalize(out)
    if j.kind == "spherical":
        return first_order_normalize(quaternion_product(q, exp3_quaternion(v)))
    if j.kind == "free_flyer":
        quat = q[3:7]
        dp, dquat = exp6_quaternion(v[0:3], v[3:6])
        p = ca.mtimes(quaternion_to_matrix(quat), dp) + q[0:3]
        res = quaternion_product(quat, dquat)
        res = ca.if_else(ca.dot(res, quat) < 0, -res, res)
        return ca.vertcat(p, first_order_normalize(res))
    if j.kind == "planar":
        c, s = q[2], q[3]
        w = v[2]
        w2 = w * w
        small = w2 < SMALL
        ws = ca.if_else(small, 1.0, w)
        sinc = ca.if_else(small, series(w2, SINC), ca.sin(ws) / ws)  # sin ω / ω
        cosc = ca.if_else(small, series(w2, COSC) * w, (1 - ca.cos(ws)) / ws)  # (1-cos ω)/ω
        tx = sinc * v[0] - cosc * v[1]
        ty = cosc * v[0] + sinc * v[1]
        cw, sw = ca.cos(w), ca.sin(w)
        return ca.vertcat(
            c * tx - s * ty + q[0], s * tx + c * ty + q[1], c * cw - s * sw, s * cw + c * sw
        )
    raise AssertionError(j.kind)  # pragma: no cover


def _difference_joint(j: JointInfo, q0: Any, q1: Any) -> Any:
    if j.kind in ("revolute", "prismatic", "translation"):
        return q1 - q0
    if j.kind == "revolute_unbounded":
        return ca.atan2(q0[0] * q1[1] - q0[1] * q1[0], q0[0] * q1[0] + q0[1] * q1[1])
    if j.kind == "spherical":
        return log3_quaternion(quaternion_product(quaternion_conjugate(q0), q1))
    if j.kind == "free_flyer":
        quat0 = q0[3:7]
        dp = ca.mtimes(quaternion_to_matrix(quat0).T, q1[0:3] - q0[0:3])
        lin, ang = log6_quaternion(quaternion_product(quaternion_conjugate(quat0), q1[3:7]), dp)
        return ca.vertcat(lin, ang)
    if j.kind == "planar":
        c0, s0 = q0[2], q0[3]
        dx, dy = q1[0] - q0[0], q1[1] - q0[1]
        theta = ca.atan2(c0 * q1[3] - s0 * q1[2], c0 * q1[2] + s0 * q1[3])
        tx = c0 * dx + s0 * dy
        ty = -s0 * dx + c0 * dy
        t2 = theta * theta
        small = t2 < SMALL
        half = ca.if_else(small, 1.0, theta) / 2
        alpha = ca.if_else(small, 1 - t2 * series(t2, BETA), half / ca.tan(half))
        return ca.vertcat(alpha * tx + theta / 2 * ty, alpha * ty - theta / 2 * tx, theta)
    raise AssertionError(j.kind)  # pragma: no cover


def _interpolate_joint(j: JointInfo, q0: Any, q1: Any, t: Any) -> Any:
    if j.kind in ("revolute", "prismatic", "translation"):
        return q0 + t * (q1 - q0)
    if j.kind == "revolute_unbounded":
        # Pinocchio's SO(2) interpolate_impl, branches included.
        cos_t = ca.dot(q0, q1)
        sin_t = q0[0] * q1[1] - q0[1] * q1[0]
        theta = ca.atan2(sin_t, cos_t)
        a = ca.fabs(theta)
        tiny = a < 1e-6
        mid = ca.logic_and(ca.logic_not(tiny), a < math.pi - 1e-6)
        sin_safe = ca.if_else(mid, sin_t, 1.0)
        slerp = (ca.sin((1 - t) * theta) / sin_safe) * q0 + (ca.sin(t * theta) / sin_safe) * q1
        lerp = (1 - t) * q0 + t * q1
        return ca.if_else(tiny, lerp, ca.if_else(mid, slerp, q0))
    return _integrate_joint(j, q0, t * _difference_joint(j, q0, q1))


# ----------------------------------------------------------------------------------------------
# Memoised kinematics for one symbolic configuration
# ----------------------------------------------------------------------------------------------
class SymbolicKinematics:
    """Kinematics of a :class:`SymbolicModel` for one symbolic ``q`` (and optionally ``v``).

    Every joint placement and velocity is computed at most once and only for
    the joints that are asked for (and their ancestors), so many frames of the
    same configuration share one expression graph. Obtain it with
    :meth:`SymbolicModel.kinematics_sx`.

    Parameters
    ----------
    owner:
        The symbolic model.
    q:
        ``nq x 1`` configuration expression (SX intended; MX works too).
    v:
        ``nv x 1`` velocity expression, or ``None`` for placements only.
    """

    def __init__(self, owner: SymbolicModel, q: Any, v: Any = None) -> None:
        self._owner = owner
        self.q = q
        self.v = v
        self._local: dict[int, Placement] = {}
        self._world: dict[int, Placement] = {0: (ca.DM.eye(3), ca.DM.zeros(3, 1))}
        self._vel: dict[int, Motion] = {}
        self._frame: dict[int, Placement] = {}

    def _local_placement(self, i: int) -> Placement:
        if i not in self._local:
            j = self._owner._joints[i - 1]
            mj = _joint_transform(j, self.q[j.idx_q : j.idx_q + j.nq])
            self._local[i] = _compose(j.placement, mj)
        return self._local[i]

    def _chain(self, i: int, done: dict[int, Any]) -> list[int]:
        """Ancestors of ``i`` (itself included, root first) not yet in ``done``."""
        chain = []
        parents = self._owner.model.parents
        while i not in done and i > 0:
            chain.append(i)
            i = int(parents[i])
        return chain[::-1]

    def joint_placement(self, joint: int | str) -> Placement:
        """World placement ``oMi`` of a joint frame.

        Parameters
        ----------
        joint:
            Joint name or index (0 is the universe).

        Returns
        -------
        tuple
            ``(R 3x3, p 3x1 [m])``.
        """
        i = self._owner.joint_id(joint)
        for k in self._chain(i, self._world):
            parent = int(self._owner.model.parents[k])
            self._world[k] = _compose(self._world[parent], self._local_placement(k))
        return self._world[i]

    def _body_velocity(self, i: int) -> Motion:
        if self.v is None:
            raise ParameterError(
                "velocities need a velocity expression; build the kinematics with "
                "kinematics_sx(q, v)",
                field="v",
            )
        if i == 0:
            return ca.DM.zeros(3, 1), ca.DM.zeros(3, 1)
        for k in self._chain(i, self._vel):
            j = self._owner._joints[k - 1]
            vj = _joint_motion(j, self.v[j.idx_v : j.idx_v + j.nv])
            if j.parent > 0:
                lin, ang = _act_inv(self._local_placement(k), self._vel[j.parent])
                vj = (lin + vj[0], ang + vj[1])
            self._vel[k] = vj
        return self._vel[i]

    def joint_velocity(self, joint: int | str, reference: Any = "local") -> Motion:
        """Spatial velocity of a joint frame (``pin.getVelocity``).

        Parameters
        ----------
        joint:
            Joint name or index.
        reference:
            ``"local"`` (the body velocity ``data.v[i]``, in the joint frame),
            ``"world"`` or ``"local_world_aligned"``, or a ``pin.ReferenceFrame``.

        Returns
        -------
        tuple
            ``(linear 3x1 [m/s], angular 3x1 [rad/s])``.
        """
        i = self._owner.joint_id(joint)
        ref = _reference(reference)
        vel = self._body_velocity(i)
        if ref == "local":
            return vel
        placement = self.joint_placement(i)
        return _act(placement, vel) if ref == "world" else _rotate(placement, vel)

    def frame_placement(self, frame: int | str) -> Placement:
        """World placement ``oMf`` of a frame.

        Parameters
        ----------
        frame:
            Frame name or index.

        Returns
        -------
        tuple
            ``(R 3x3, p 3x1 [m])``.
        """
        f = self._owner.frame_id(frame)
        if f not in self._frame:
            parent, placement = self._owner._frames[f]
            self._frame[f] = _compose(self.joint_placement(parent), placement)
        return self._frame[f]

    def frame_position(self, frame: int | str) -> Any:
        """World position [m] (3x1) of a frame's origin."""
        f = self._owner.frame_id(frame)
        if f in self._frame:
            return self._frame[f][1]
        parent, (_, pf) = self._owner._frames[f]
        r, p = self.joint_placement(parent)
        return ca.mtimes(r, pf) + p

    def frame_velocity(self, frame: int | str, reference: Any = "local") -> Motion:
        """Spatial velocity of a frame (``pin.getFrameVelocity``).

        Parameters
        ----------
        frame:
            Frame name or index.
        reference:
            ``"local"``, ``"world"`` or ``"local_world_aligned"`` (or a
            ``pin.ReferenceFrame``).

        Returns
        -------
        tuple
            ``(linear 3x1 [m/s], angular 3x1 [rad/s])``.
        """
        f = self._owner.frame_id(frame)
        ref = _reference(reference)
        parent, placement = self._owner._frames[f]
        vel = self._body_velocity(parent)
        if ref == "world":
            return _act(self.joint_placement(parent), vel)
        local = _act_inv(placement, vel)
        if ref == "local":
            return local
        return _rotate(self.frame_placement(f), local)


def _reference(reference: Any) -> str:
    """Normalise a frame-of-reference argument to one of :data:`REFERENCES`."""
    if isinstance(reference, pin.ReferenceFrame):
        return {
            pin.ReferenceFrame.LOCAL: "local",
            pin.ReferenceFrame.WORLD: "world",
            pin.ReferenceFrame.LOCAL_WORLD_ALIGNED: "local_world_aligned",
        }[reference]
    ref = str(reference).lower()
    if ref not in REFERENCES:
        raise UnknownNameError("reference frame", str(reference), REFERENCES)
    return ref


def _sanitize(name: str) -> str:
    return re.sub(r"[^0-9A-Za-z_]", "_", name)


# ----------------------------------------------------------------------------------------------
# The model
# ----------------------------------------------------------------------------------------------
class SymbolicModel:
    """CasADi ``SX`` mirror of a Pinocchio model (see the module docstring for conventions).

    The ``casadi.Function`` attributes are built on first access and cached;
    the per-frame and per-joint factories cache one Function per argument.
    All Functions accept numbers (``numpy``/``DM``) as well as ``SX``/``MX``
    symbols.

    Parameters
    ----------
    model:
        A ``pinocchio.Model``, or any object whose ``pin`` attribute holds one.
        The mirror keeps its own copy (``pin.Model(model)``) and never modifies
        the input; later changes to the input are not seen.

    Attributes
    ----------
    model : pinocchio.Model
        The private copy of the model.
    nq, nv : int
        Sizes of the configuration and of the velocity.
    njoints, nframes : int
        Numbers of joints (universe included) and frames.

    Raises
    ------
    ModelError
        If ``model`` is not (and does not hold) a ``pinocchio.Model``.
    UnsupportedJointError
        If a joint type is not in :data:`SUPPORTED_JOINTS`; the error names the
        joint and its type.
    """

    def __init__(self, model: Any) -> None:
        source = model if isinstance(model, pin.Model) else getattr(model, "pin", None)
        if not isinstance(source, pin.Model):
            raise ModelError(
                "SymbolicModel needs a pinocchio.Model or an object with a .pin attribute "
                "holding one",
                value=type(model).__name__,
            )
        self.model: pin.Model = pin.Model(source)
        m = self.model
        self.nq: int = int(m.nq)
        self.nv: int = int(m.nv)
        self.njoints: int = int(m.njoints)
        self.nframes: int = int(m.nframes)
        self._joint_names: list[str] = list(m.names)
        self._frame_names: list[str] = [f.name for f in m.frames]
        self._joints: list[JointInfo] = [_parse_joint(m, i) for i in range(1, self.njoints)]
        self._frames: list[tuple[int, Placement]] = [
            (
                int(fr.parentJoint),
                (
                    ca.DM(np.array(fr.placement.rotation)),
                    ca.DM(np.array(fr.placement.translation).reshape(3, 1)),
                ),
            )
            for fr in m.frames
        ]
        self._inertias = [
            (
                float(inertia.mass),
                np.array(inertia.lever, dtype=float).reshape(3, 1),
                np.array(inertia.inertia, dtype=float),
            )
            for inertia in m.inertias
        ]
        self._gravity = np.array(m.gravity.linear, dtype=float).reshape(3, 1)
        self._armature = np.array(m.armature, dtype=float).reshape(-1)
        self._q = ca.SX.sym("q", self.nq)
        self._v = ca.SX.sym("v", self.nv)
        self._cache: dict[tuple[Any, ...], ca.Function] = {}

    def __repr__(self) -> str:
        return (
            f"SymbolicModel({self.model.name!r}, nq={self.nq}, nv={self.nv}, "
            f"njoints={self.njoints}, nframes={self.nframes})"
        )

    # ------------------------------------------------------------------ names
    @property
    def joint_names(self) -> list[str]:
        """Joint names in index order (``'universe'`` first)."""
        return list(self._joint_names)

    @property
    def frame_names(self) -> list[str]:
        """Frame names in index order."""
        return list(self._frame_names)

    @property
    def joints(self) -> tuple[JointInfo, ...]:
        """Every joint of the model (universe excluded), in Pinocchio's order."""
        return tuple(self._joints)

    @property
    def joint_types(self) -> dict[str, str]:
        """Joint name -> Pinocchio short name (``'JointModelRX'``, ...), universe excluded."""
        return {j.name: j.shortname for j in self._joints}

    def frame_id(self, frame: int | str) -> int:
        """Index of a frame given by name or index (UnknownNameError if there is none)."""
        return self._index("frame", frame, self.nframes, self.model.existFrame,
                           self.model.getFrameId, self._frame_names)

    def joint_id(self, joint: int | str) -> int:
        """Index of a joint given by name or index, 0 the universe (else UnknownNameError)."""
        return self._index("joint", joint, self.njoints, self.model.existJointName,
                           self.model.getJointId, self._joint_names)

    @staticmethod
    def _index(kind: str, key: int | str, count: int, exists: Any, get: Any,
               names: Sequence[str]) -> int:
        if isinstance(key, int | np.integer) and not isinstance(key, bool):
            if 0 <= int(key) < count:
                return int(key)
        elif isinstance(key, str) and exists(key):
            return int(get(key))
        raise UnknownNameError(kind, str(key), names)

    # ------------------------------------------------------------ SX building blocks
    def _column(self, x: Any, n: int, name: str) -> Any:
        """Check/convert an argument to an ``n x 1`` CasADi expression."""
        if isinstance(x, ca.DM):
            x = ca.SX(x)
        elif not isinstance(x, ca.SX | ca.MX):
            x = ca.SX(ca.DM(np.asarray(x, dtype=float).reshape(-1, 1)))
        if x.shape == (1, n) and n != 1:
            x = x.T
        if x.shape != (n, 1):
            raise ParameterError(
                f"{name} has the wrong shape", field=name, value=x.shape, valid=f"({n}, 1)"
            )
        return x

    def kinematics_sx(self, q: Any, v: Any = None) -> SymbolicKinematics:
        """Memoised kinematics for the expression ``q`` (and ``v``).

        Use one object for all the frames/joints needed at the same
        configuration so that their expressions share sub-graphs.

        Parameters
        ----------
        q:
            ``nq`` configuration (SX symbol/expression; numbers are accepted).
        v:
            ``nv`` velocity [SI, tangent space], or ``None`` (placements only).
        """
        q = self._column(q, self.nq, "q")
        if v is not None:
            v = self._column(v, self.nv, "v")
        return SymbolicKinematics(self, q, v)

    @cached_property
    def _sym(self) -> SymbolicKinematics:
        """Kinematics on the canonical symbols, shared by all cached Functions."""
        return SymbolicKinematics(self, self._q, self._v)

    def placements_sx(self, q: Any) -> list[Placement]:
        """World placements ``(R, p)`` of every joint (index 0 = universe = identity).

        Parameters
        ----------
        q:
            ``nq`` configuration expression.

        Returns
        -------
        list of tuple
            ``njoints`` pairs ``(R 3x3, p 3x1 [m])``, i.e. ``data.oMi``.
        """
        kin = self.kinematics_sx(q)
        return [kin.joint_placement(i) for i in range(self.njoints)]

    def velocities_sx(self, q: Any, v: Any) -> list[Motion]:
        """Body velocities ``(linear, angular)`` of every joint in its own frame (``data.v``).

        Parameters
        ----------
        q, v:
            ``nq`` configuration and ``nv`` velocity expressions.

        Returns
        -------
        list of tuple
            ``njoints`` pairs ``(linear 3x1 [m/s], angular 3x1 [rad/s])``.
        """
        kin = self.kinematics_sx(q, v)
        return [kin.joint_velocity(i) for i in range(self.njoints)]

    def frame_placement_sx(self, q: Any, frame: int | str) -> Placement:
        """World placement ``(R 3x3, p 3x1 [m])`` of a frame for the expression ``q``."""
        return self.kinematics_sx(q).frame_placement(frame)

    def frame_position_sx(self, q: Any, frame: int | str) -> Any:
        """World position (3x1, [m]) of a frame's origin for the expression ``q``."""
        return self.kinematics_sx(q).frame_position(frame)

    def frame_velocity_sx(
        self, q: Any, v: Any, frame: int | str, reference: Any = "local"
    ) -> Motion:
        """Spatial velocity ``(linear [m/s], angular [rad/s])`` of a frame (see ``reference``).

        ``reference`` is ``"local"``, ``"world"`` or ``"local_world_aligned"``.
        """
        return self.kinematics_sx(q, v).frame_velocity(frame, reference)

    def perturb_sx(self, q: Any, eta: Any) -> Any:
        """``integrate(q, eta)`` to first order in ``eta`` (exact first derivatives at 0).

        Linear in ``eta``, so the gradient of a function of it at ``eta = 0`` (a tangent
        derivative at q: generalised forces, the slot derivatives of the discrete
        Lagrangian) costs one reverse sweep and carries no exponential map; joints without a
        cheap form use the exact :meth:`integrate_sx`.
        """
        parts = []
        exact = None
        for j in self.joints:
            qj = q[j.idx_q:j.idx_q + j.nq]
            ej = eta[j.idx_v:j.idx_v + j.nv]
            if j.kind in ("revolute", "prismatic", "translation"):
                parts.append(qj + ej)
            elif j.kind == "revolute_unbounded":
                parts.append(ca.vertcat(qj[0] - qj[1] * ej[0], qj[1] + qj[0] * ej[0]))
            elif j.kind == "spherical":
                parts.append(quaternion_product(qj, ca.vertcat(0.5 * ej, 1)))
            else:
                if exact is None:
                    exact = self.integrate_sx(q, eta)
                parts.append(exact[j.idx_q:j.idx_q + j.nq])
        return ca.vertcat(*parts) if parts else q

    def integrate_sx(self, q: Any, v: Any) -> Any:
        """``q ⊕ v`` (``pin.integrate``) for expressions ``q`` (nq) and ``v`` (nv)."""
        q = self._column(q, self.nq, "q")
        v = self._column(v, self.nv, "v")
        parts = [
            _integrate_joint(j, q[j.idx_q : j.idx_q + j.nq], v[j.idx_v : j.idx_v + j.nv])
            for j in self._joints
        ]
        return _vcat(parts, q)

    def difference_sx(self, q0: Any, q1: Any) -> Any:
        """``q1 ⊖ q0`` (``pin.difference``): the tangent vector (nv) with ``q0 ⊕ v = q1``."""
        q0 = self._column(q0, self.nq, "q0")
        q1 = self._column(q1, self.nq, "q1")
        parts = [
            _difference_joint(j, q0[j.idx_q : j.idx_q + j.nq], q1[j.idx_q : j.idx_q + j.nq])
            for j in self._joints
        ]
        return _vcat(parts, q0)

    def interpolate_sx(self, q0: Any, q1: Any, t: Any) -> Any:
        """Interpolate from ``q0`` (``t = 0``) to ``q1`` (``t = 1``), as ``pin.interpolate``."""
        q0 = self._column(q0, self.nq, "q0")
        q1 = self._column(q1, self.nq, "q1")
        parts = [
            _interpolate_joint(j, q0[j.idx_q : j.idx_q + j.nq], q1[j.idx_q : j.idx_q + j.nq], t)
            for j in self._joints
        ]
        return _vcat(parts, q0)

    def kinetic_energy_sx(self, q: Any, v: Any) -> Any:
        """Kinetic energy [J] ``½ Σ vᵢᵀ Iᵢ vᵢ + ½ Σ armature·v²`` (``pin.computeKineticEnergy``)."""
        kin = self.kinematics_sx(q, v)
        return self._kinetic_energy(kin)

    def _kinetic_energy(self, kin: SymbolicKinematics) -> Any:
        total: Any = 0
        for j in self._joints:
            mass, lever, inertia = self._inertias[j.index]
            lin, ang = kin.joint_velocity(j.index)
            if mass != 0.0:
                vc = lin + ca.cross(ang, ca.DM(lever))
                total += mass * ca.dot(vc, vc)
            if np.any(inertia != 0.0):
                total += ca.dot(ang, ca.mtimes(ca.DM(inertia), ang))
        for k in np.flatnonzero(self._armature):
            total += float(self._armature[k]) * kin.v[int(k)] ** 2
        return 0.5 * total

    def _com_terms(self, kin: SymbolicKinematics) -> tuple[Any, float]:
        """``Σ mᵢ cᵢ`` (3x1, [kg m]) over the bodies, and the total mass [kg]."""
        weighted: Any = ca.DM.zeros(3, 1)
        total = 0.0
        for j in self._joints:
            mass, lever, _ = self._inertias[j.index]
            if mass == 0.0:
                continue
            r, p = kin.joint_placement(j.index)
            weighted = weighted + mass * (p + ca.mtimes(r, ca.DM(lever)))
            total += mass
        return weighted, total

    def potential_energy_sx(self, q: Any) -> Any:
        """Gravitational potential energy [J] ``-Σ mᵢ g·cᵢ`` (``pin.computePotentialEnergy``)."""
        weighted, _ = self._com_terms(self.kinematics_sx(q))
        return -ca.dot(weighted, ca.DM(self._gravity))

    def centre_of_mass_sx(self, q: Any) -> Any:
        """Centre of mass of the whole model [m] (3x1, ``pin.centerOfMass``).

        Raises
        ------
        ModelError
            If the model has zero total mass.
        """
        weighted, total = self._com_terms(self.kinematics_sx(q))
        if total <= 0.0:
            raise ModelError("the model has no mass; its centre of mass is undefined")
        return weighted / total

    def mass_matrix_sx(self, q: Any) -> Any:
        """Joint-space mass matrix (nv x nv, SI) as the Hessian of T in v (``pin.crba``)."""
        q = self._column(q, self.nq, "q")
        v = ca.SX.sym("v_mass", self.nv) if isinstance(q, ca.SX) else ca.MX.sym("v", self.nv)
        hess = ca.hessian(self.kinetic_energy_sx(q, v), v)[0]
        return ca.densify(ca.substitute(hess, v, ca.DM.zeros(self.nv, 1)))

    # ---------------------------------------------------------------- Functions
    def _function(self, key: tuple[Any, ...], build: Any) -> ca.Function:
        """Return the cached Function for ``key``, building it with ``build()`` the first time.

        ``build`` returns ``(name, inputs, input_names, outputs, output_names)``.
        """
        fun = self._cache.get(key)
        if fun is None:
            name, inputs, in_names, outputs, out_names = build()
            fun = ca.Function(name, inputs, [_densify(o) for o in outputs], in_names, out_names)
            self._cache[key] = fun
        return fun

    @cached_property
    def integrate(self) -> ca.Function:
        """``(q[nq], v[nv]) -> q_next[nq]``, equal to ``pin.integrate``."""
        return ca.Function(
            "integrate",
            [self._q, self._v],
            [self.integrate_sx(self._q, self._v)],
            ["q", "v"],
            ["q_next"],
        )

    @cached_property
    def difference(self) -> ca.Function:
        """``(q0[nq], q1[nq]) -> v[nv]``, equal to ``pin.difference``."""
        q0, q1 = ca.SX.sym("q0", self.nq), ca.SX.sym("q1", self.nq)
        return ca.Function(
            "difference", [q0, q1], [self.difference_sx(q0, q1)], ["q0", "q1"], ["v"]
        )

    @cached_property
    def interpolate(self) -> ca.Function:
        """``(q0[nq], q1[nq], t) -> q[nq]``, equal to ``pin.interpolate`` (t dimensionless)."""
        q0, q1, t = ca.SX.sym("q0", self.nq), ca.SX.sym("q1", self.nq), ca.SX.sym("t")
        return ca.Function(
            "interpolate",
            [q0, q1, t],
            [self.interpolate_sx(q0, q1, t)],
            ["q0", "q1", "t"],
            ["q"],
        )

    @cached_property
    def kinetic_energy(self) -> ca.Function:
        """``(q, v) -> T`` [J], equal to ``pin.computeKineticEnergy`` (armature included)."""
        return ca.Function(
            "kinetic_energy",
            [self._q, self._v],
            [_densify(self._kinetic_energy(self._sym))],
            ["q", "v"],
            ["T"],
        )

    @cached_property
    def potential_energy(self) -> ca.Function:
        """``q -> V`` [J], equal to ``pin.computePotentialEnergy`` (gravity ``model.gravity``)."""
        weighted, _ = self._com_terms(self._sym)
        energy = -ca.dot(weighted, ca.DM(self._gravity))
        return ca.Function("potential_energy", [self._q], [_densify(energy)], ["q"], ["V"])

    @cached_property
    def mass_matrix(self) -> ca.Function:
        """``q -> M`` (nv x nv; kg, kg m, kg m²), the Hessian of T in v (= ``pin.crba``)."""
        hess = ca.hessian(self._kinetic_energy(self._sym), self._v)[0]
        hess = ca.substitute(hess, self._v, ca.DM.zeros(self.nv, 1))
        return ca.Function("mass_matrix", [self._q], [ca.densify(hess)], ["q"], ["M"])

    @cached_property
    def centre_of_mass(self) -> ca.Function:
        """``q -> c[3]`` [m], equal to ``pin.centerOfMass``.

        Raises
        ------
        ModelError
            On first access, if the model has zero total mass.
        """
        weighted, total = self._com_terms(self._sym)
        if total <= 0.0:
            raise ModelError("the model has no mass; its centre of mass is undefined")
        return ca.Function(
            "centre_of_mass", [self._q], [_densify(weighted / total)], ["q"], ["com"]
        )

    def _tag(self, kind: str, index: int, names: Sequence[str]) -> str:
        return f"{kind}_{index}_{_sanitize(names[index])}"

    def frame_placement(self, frame: int | str) -> ca.Function:
        """``q -> (R 3x3, p 3 [m])``: world placement of a frame (``data.oMf``).

        Parameters
        ----------
        frame:
            Frame name or index.
        """
        f = self.frame_id(frame)
        return self._function(
            ("frame_placement", f),
            lambda: (
                self._tag("frame_placement", f, self._frame_names),
                [self._q],
                ["q"],
                list(self._sym.frame_placement(f)),
                ["R", "p"],
            ),
        )

    def frame_position(self, frame: int | str) -> ca.Function:
        """``q -> p[3]`` [m]: world position of a frame's origin."""
        f = self.frame_id(frame)
        return self._function(
            ("frame_position", f),
            lambda: (
                self._tag("frame_position", f, self._frame_names),
                [self._q],
                ["q"],
                [self._sym.frame_position(f)],
                ["p"],
            ),
        )

    def frame_velocity(self, frame: int | str, reference: Any = "local") -> ca.Function:
        """``(q, v) -> (linear 3 [m/s], angular 3 [rad/s])``: ``pin.getFrameVelocity``.

        Parameters
        ----------
        frame:
            Frame name or index.
        reference:
            ``"local"``, ``"world"`` or ``"local_world_aligned"`` (or the
            matching ``pin.ReferenceFrame``).
        """
        f = self.frame_id(frame)
        ref = _reference(reference)
        return self._function(
            ("frame_velocity", f, ref),
            lambda: (
                self._tag(f"frame_velocity_{ref}", f, self._frame_names),
                [self._q, self._v],
                ["q", "v"],
                list(self._sym.frame_velocity(f, ref)),
                ["linear", "angular"],
            ),
        )

    def frame_jacobian(self, frame: int | str, reference: Any = "local") -> ca.Function:
        """``q -> J`` (6 x nv, rows ``[linear; angular]``): ``pin.computeFrameJacobian``.

        ``J v`` is the frame velocity in ``reference`` (see :meth:`frame_velocity`).
        """
        f = self.frame_id(frame)
        ref = _reference(reference)

        def build() -> tuple[Any, ...]:
            lin, ang = self._sym.frame_velocity(f, ref)
            jac = ca.jacobian(_densify(ca.vertcat(lin, ang)), self._v)
            jac = ca.substitute(jac, self._v, ca.DM.zeros(self.nv, 1))
            return (
                self._tag(f"frame_jacobian_{ref}", f, self._frame_names),
                [self._q],
                ["q"],
                [jac],
                ["J"],
            )

        return self._function(("frame_jacobian", f, ref), build)

    def joint_placement(self, joint: int | str) -> ca.Function:
        """``q -> (R 3x3, p 3 [m])``: world placement of a joint frame (``data.oMi``)."""
        i = self.joint_id(joint)
        return self._function(
            ("joint_placement", i),
            lambda: (
                self._tag("joint_placement", i, self._joint_names),
                [self._q],
                ["q"],
                list(self._sym.joint_placement(i)),
                ["R", "p"],
            ),
        )

    def joint_velocity(self, joint: int | str, reference: Any = "local") -> ca.Function:
        """``(q, v) -> (linear 3 [m/s], angular 3 [rad/s])``: ``pin.getVelocity``.

        With ``reference="local"`` this is the body velocity ``data.v[i]`` of the
        joint, expressed in the joint frame.
        """
        i = self.joint_id(joint)
        ref = _reference(reference)
        return self._function(
            ("joint_velocity", i, ref),
            lambda: (
                self._tag(f"joint_velocity_{ref}", i, self._joint_names),
                [self._q, self._v],
                ["q", "v"],
                list(self._sym.joint_velocity(i, ref)),
                ["linear", "angular"],
            ),
        )

    def body_velocity(self, joint: int | str) -> ca.Function:
        """Body velocity of a joint in its own frame: ``joint_velocity(joint, "local")``."""
        return self.joint_velocity(joint, "local")

    def frame_positions_sx(self, q: Any, frames: Iterable[int | str]) -> list[Any]:
        """World positions (3x1 each, [m]) of several frames, sharing one kinematic graph."""
        kin = self.kinematics_sx(q)
        return [kin.frame_position(f) for f in frames]
