"""Muscle routing: paths of points fixed in bodies, their lengths, moment arms and forces.

One job: the geometry of muscle paths (points, via points, wrapping surfaces, pulley
branches) and what follows from it, numerically and in CasADi; the wrapping geometry of
conditional wraps lives in :mod:`.wrapping`.

A muscle path is an ordered list of points (origin, via points, insertion), each fixed in a
named body or frame of the model, given in metres in that frame. The path is the polyline
through them. From that one definition this module evaluates, numerically with Pinocchio
and symbolically with the CasADi mirror (:class:`musclefinger.SymbolicModel`):

* the path length L(q) and the musculotendon length the Hill unit sees,
  ``l_MTC(q) = L(q) - tendon_length_m`` (an inextensible external tendon in series with
  the Hill unit, zero unless the muscle file says otherwise; see ``models/README.md``);
* its Jacobian in the tangent space, ``dl/du`` with ``q' = integrate(q, u)`` (so a
  spherical joint contributes three components: its local angular velocity axes);
* the moment arms ``r = -dl/du`` (positive when shortening the muscle rotates the joint
  positively: for the bundled models, positive for flexion), and the rate
  ``dl_MTC/dt = (dl/du) v``;
* the generalised force of a tension F >= 0 along the path, ``Q = r F = -(dl/du)^T F``,
  whose power is ``Q . v = -F dl_MTC/dt`` (so its work over a motion is ``-int F dl``);
* the world positions of the points, for the viewer.

Wrapping cylinders. Between two points a path may follow a cylinder (:class:`WrapCylinder`,
fixed in a frame, e.g. a joint frame with its axis on the joint axis): the tendon runs from
the point before to a tangent point, along the cylinder on the given ``side``, and from a
second tangent point to the point after; with an axial offset the part on the cylinder is a
helix (the unrolled path is straight). The tendon is held on the cylinder at every angle:
where the joint bends away from the tendon's side it wraps (the extensor over the
knuckle); where it bends towards it, the same formula ``t_p + t_q + R theta`` with a negative
wrap angle is the ideal pulley of a flexor sheath. Either way the moment arm about the
cylinder's axis is exactly its radius, at every joint angle, which fixed via points cannot
give: a chord between two via points near a joint swings through the joint centre when it
bends (about 34 degrees for a 3 mm / 10 mm pair) and the moment arm changes sign. The
Jacobian uses the envelope property of the tangent construction: the rate of length is
``e_p . (v_Tp - v_P) + e_q . (v_Q - v_Tq)`` with the tangent points moving with the
cylinder's frame.

Conditional wraps and pulleys (MuJoCo's spatial tendons). A :class:`WrapSurface` (sphere
or cylinder, optional side point) between two points wraps only where the straight segment
would cut it (see :mod:`musclefinger.muscles.wrapping`). A :class:`Pulley` starts a new
branch of the path, from the point after it; every segment after it counts ``1/divisor``
in the length (its rate and moment arms too), so a branch carries ``F/divisor``.

Written by hand because neither Pinocchio nor CasADi has muscle paths; every kinematic
quantity comes from Pinocchio (numeric) or from the CasADi mirror (symbolic).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np
import pinocchio as pin

from ..errors import (
    ModelError,
    MuscleFingerError,
    MusclePathError,
    ParameterError,
    UnknownNameError,
    closest,
)
from ..passive import PassiveJoints
from ..symbolic import SymbolicModel
from .activation_dynamics import ActivationDynamics, optional_dynamics
from .cc_state import MuscleNode, evaluate_node, isometric_cc_state
from .degroote2016 import DeGrooteParameters
from .hill import HillParameters, MuscleParameters, sec_elongation, sec_force, with_muscle_model
from .wrapping import NumericOps, SymbolicOps, WrapSurface, as_tuple, wrap_segment

if TYPE_CHECKING:
    from ..model import Model
    from ..symbolic import SymbolicModel

__all__ = ["PathPoint", "WrapCylinder", "WrapSurface", "Pulley", "Muscle", "MuscleSet",
           "SymbolicMuscles"]

#: Consecutive points closer than this at the neutral configuration are an error [m].
COINCIDENT_TOL_M = 1e-6


def _finite_vector(values: Sequence[float], what: str, muscle: str, n: int = 3) -> tuple:
    try:
        arr = np.asarray(values, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise MusclePathError(f"{what} must be {n} numbers", element=muscle, field=what,
                              value=values) from exc
    if arr.size != n or not np.all(np.isfinite(arr)):
        raise MusclePathError(f"{what} must be {n} finite numbers", element=muscle,
                              field=what, value=values, valid=f"{n} finite numbers in metres")
    return tuple(float(x) for x in arr)


# --------------------------------------------------------------------------------------
# geometry, written once for numpy and CasADi
# --------------------------------------------------------------------------------------
class _NumpyOps(NumericOps):
    """The wrapping module's float operations (one owner), with numpy's vector ones.

    ``sqrt`` stays numpy's: a point inside an always-engaged cylinder gives NaN here (a
    path error to see), not the conditional wrap's 0.
    """

    sqrt = staticmethod(np.sqrt)
    cross = staticmethod(np.cross)

    @staticmethod
    def dot(a, b):
        """Dot product as a float."""
        return float(np.dot(a, b))

    @staticmethod
    def norm(a):
        """Euclidean norm as a float."""
        return float(np.linalg.norm(a))


class _CasadiOps(SymbolicOps):
    """The wrapping module's CasADi operations, with CasADi's vector ones (unfloored sqrt)."""

    sqrt = staticmethod(ca.sqrt)
    cross = staticmethod(ca.cross)
    dot = staticmethod(ca.dot)
    norm = staticmethod(ca.norm_2)


def _wrap_segment(P, Q, C, a, e1, radius, sigma, o):
    """Length P -> cylinder -> Q and the two tangent points (see the module docstring)."""
    e2 = o.cross(a, e1)
    dp, dq = P - C, Q - C
    p1, p2, zp = o.dot(dp, e1), o.dot(dp, e2), o.dot(dp, a)
    q1, q2, zq = o.dot(dq, e1), o.dot(dq, e2), o.dot(dq, a)
    tp = o.sqrt(p1 * p1 + p2 * p2 - radius * radius)
    tq = o.sqrt(q1 * q1 + q2 * q2 - radius * radius)
    phi_p = sigma * o.atan2(p2, p1) - o.atan2(tp, radius)
    phi_q = sigma * o.atan2(q2, q1) + o.atan2(tq, radius)
    theta = phi_p - phi_q
    planar = tp + tq + radius * theta
    dz = zq - zp
    length = o.sqrt(planar * planar + dz * dz)
    ap, aq = sigma * phi_p, sigma * phi_q
    t_p = C + radius * (o.cos(ap) * e1 + o.sin(ap) * e2) + a * (zp + dz * tp / planar)
    t_q = C + radius * (o.cos(aq) * e1 + o.sin(aq) * e2) + a * (zp + dz * (planar - tq) / planar)
    return length, t_p, t_q, theta


def _path(elems, o):
    """Length of one path and its rate terms ``(e, A, frame_A, B, frame_B)``: the rate is
    ``sum e . (v_B - v_A)`` with A and B moving with their frames."""
    length = 0.0
    terms = []
    scale = 1.0
    i = 0
    sym = o is _CasadiOps
    while i < len(elems) - 1:
        kind_a, xa, fa = elems[i][:3]
        nxt = elems[i + 1]
        if kind_a == "pulley":
            scale = 1.0 / xa
            i += 1
            continue
        if nxt[0] == "pulley":
            i += 1
            continue
        if nxt[0] == "wrap":
            _, (c, a, e1, radius, sigma), fw = nxt[:3]
            xb, fb = elems[i + 2][1], elems[i + 2][2]
            seg, tp, tq, _ = _wrap_segment(xa, xb, c, a, e1, radius, sigma, o)
            length = length + scale * seg
            ep = (tp - xa) / o.norm(tp - xa)
            eq = (xb - tq) / o.norm(xb - tq)
            terms += [(scale * ep, xa, fa, tp, fw), (scale * eq, tq, fw, xb, fb)]
            i += 2
        elif nxt[0] == "surface":
            _, (c, rot, radius, kind, side, inside), fw = nxt[:3]
            xb, fb = elems[i + 2][1], elems[i + 2][2]
            so = SymbolicOps if sym else NumericOps
            state, t0, t1, wlen = wrap_segment(so, as_tuple(xa), as_tuple(xb), as_tuple(c),
                                               rot, radius, kind,
                                               None if side is None else as_tuple(side),
                                               inside=inside)
            tp = ca.vertcat(*t0) if sym else np.array(t0)
            tq = ca.vertcat(*t1) if sym else np.array(t1)
            d = xb - xa
            if sym:  # norms floored: no infinite partial derivative in a masked branch
                def nrm(v):
                    return SymbolicOps.sqrt(ca.dot(v, v))
            else:
                nrm = o.norm
            straight = nrm(d)
            la, lb = nrm(tp - xa), nrm(xb - tq)
            if sym:
                on = state > 0.5
                length = length + scale * ca.if_else(on, la + wlen + lb, straight)
                ep = ca.if_else(on, (tp - xa) / ca.fmax(la, 1e-15), 0)
                eq = ca.if_else(on, (xb - tq) / ca.fmax(lb, 1e-15), 0)
                es = ca.if_else(on, 0, d / ca.fmax(straight, 1e-15))
                terms += [(scale * ep, xa, fa, tp, fw), (scale * eq, tq, fw, xb, fb),
                          (scale * es, xa, fa, xb, fb)]
            elif state > 0.5:
                length = length + scale * (la + wlen + lb)
                if la > 0:
                    terms.append((scale * (tp - xa) / la, xa, fa, tp, fw))
                if lb > 0:
                    terms.append((scale * (xb - tq) / lb, tq, fw, xb, fb))
            else:
                length = length + scale * straight
                terms.append((scale * d / straight, xa, fa, xb, fb))
            i += 2
        else:
            xb, fb = nxt[1], nxt[2]
            d = xb - xa
            n = o.norm(d)
            length = length + scale * n
            terms.append((scale * d / n, xa, fa, xb, fb))
            i += 1
    return length, terms


@dataclass(frozen=True)
class PathPoint:
    """A point of a muscle path, fixed in a body or frame.

    Attributes
    ----------
    frame:
        Name of a body (link) or frame of the model.
    position_m:
        Coordinates of the point in that frame [m].
    """

    frame: str
    position_m: tuple[float, float, float]


@dataclass(frozen=True)
class Pulley:
    """The start of a new branch of a path (MuJoCo's ``<pulley divisor>``).

    Attributes
    ----------
    divisor:
        Every segment after it counts ``1/divisor`` in the path length: the branch carries
        ``F/divisor`` of the tendon force F (divisor > 0).
    """

    divisor: float = 1.0


@dataclass(frozen=True)
class WrapCylinder:
    """A cylinder the path follows between its neighbouring points (a tendon pulley).

    Attributes
    ----------
    frame:
        Body, joint or frame the cylinder is fixed in (e.g. the joint frame ``"pip"``).
    radius_m:
        Radius [m]: the moment arm about the axis.
    axis:
        Cylinder axis in that frame (normalised here).
    side:
        Direction in that frame, perpendicular to the axis, of the side of the cylinder
        the tendon runs on (e.g. ``(0, 0, -1)`` palmar for the finger).
    centre_m:
        A point of the axis in that frame [m].
    """

    frame: str
    radius_m: float
    axis: tuple[float, float, float] = (0.0, 1.0, 0.0)
    side: tuple[float, float, float] = (0.0, 0.0, -1.0)
    centre_m: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Muscle:
    """One muscle: its path and its Hill-type parameters.

    Attributes
    ----------
    name:
        Unique name (e.g. ``"MFDP"``).
    points:
        Origin, via points and insertion, in order (at least two).
    hill:
        Parameters of the Hill-type [CC] model (SI).
    tendon_length_m:
        Length of an inextensible external tendon in series with the Hill unit [m]:
        ``l_MTC = path length - tendon_length_m``. Zero means the whole path is the
        Hill unit.
    role:
        Free text, e.g. ``"flexor"`` or ``"extensor"``.
    description:
        Free text.
    """

    name: str
    points: tuple[PathPoint, ...]
    hill: HillParameters = field(default_factory=HillParameters)
    tendon_length_m: float = 0.0
    role: str = ""
    description: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise MusclePathError("a muscle needs a non-empty name", field="name", value=self.name)
        pts = tuple(
            p if isinstance(p, (PathPoint, WrapCylinder, WrapSurface, Pulley))
            else PathPoint(str(p[0]), tuple(p[1]))  # type: ignore[index]
            for p in self.points
        )
        n_points = sum(isinstance(p, PathPoint) for p in pts)
        if n_points < 2:
            raise MusclePathError(
                "a muscle path needs at least two points (origin and insertion)",
                element=self.name, field="points", value=n_points, valid=">= 2 points",
            )
        fixed = []
        for i, p in enumerate(pts):
            if isinstance(p, PathPoint):
                fixed.append(PathPoint(p.frame, _finite_vector(
                    p.position_m, f"points[{i}].position_m", self.name)))
                continue
            where = f"points[{i}]"
            if isinstance(p, Pulley):
                d = p.divisor
                if isinstance(d, bool) or not isinstance(d, (int, float)) \
                        or not math.isfinite(d) or d <= 0:
                    raise MusclePathError("a pulley divisor must be positive",
                                          element=self.name, field=f"{where}.divisor",
                                          value=d, valid="> 0")
                if i == 0 or i == len(pts) - 1 or not isinstance(pts[i - 1], PathPoint) \
                        or not isinstance(pts[i + 1], PathPoint) or i + 2 >= len(pts):
                    raise MusclePathError(
                        "a pulley must stand between a point and a branch of at least two "
                        "points", element=self.name, field=where,
                        valid="point, Pulley, point, point, ...")
                fixed.append(Pulley(float(d)))
                continue
            if isinstance(p, WrapSurface):
                if i == 0 or i == len(pts) - 1 or not isinstance(pts[i - 1], PathPoint) \
                        or not isinstance(pts[i + 1], PathPoint):
                    raise MusclePathError(
                        "a wrapping surface must stand between two points",
                        element=self.name, field=where, valid="point, surface, point")
                if p.kind not in ("sphere", "cylinder") or not (
                        isinstance(p.radius_m, (int, float)) and math.isfinite(p.radius_m)
                        and p.radius_m > 0):
                    raise MusclePathError(
                        "a wrapping surface is a sphere or a cylinder with a positive radius",
                        element=self.name, field=where, value=(p.kind, p.radius_m),
                        valid="kind 'sphere' or 'cylinder', radius_m > 0")
                fixed.append(p)
                continue
            if i == 0 or i == len(pts) - 1 or not isinstance(pts[i - 1], PathPoint) \
                    or not isinstance(pts[i + 1], PathPoint):
                raise MusclePathError(
                    "a wrapping cylinder must stand between two points", element=self.name,
                    field=where, valid="point, cylinder, point")
            r = p.radius_m
            if isinstance(r, bool) or not isinstance(r, (int, float)) or not math.isfinite(r) \
                    or r <= 0:
                raise MusclePathError("a wrapping cylinder needs a positive radius",
                                      element=self.name, field=f"{where}.radius_m", value=r,
                                      valid="> 0 m")
            axis = np.array(_finite_vector(p.axis, f"{where}.axis", self.name))
            side = np.array(_finite_vector(p.side, f"{where}.side", self.name))
            if np.linalg.norm(axis) < 1e-12:
                raise MusclePathError("the cylinder axis is zero", element=self.name,
                                      field=f"{where}.axis", value=p.axis)
            axis = axis / np.linalg.norm(axis)
            side = side - (side @ axis) * axis
            if np.linalg.norm(side) < 1e-9:
                raise MusclePathError("the wrap side must not be parallel to the axis",
                                      element=self.name, field=f"{where}.side", value=p.side)
            fixed.append(WrapCylinder(
                p.frame, float(r), tuple(float(x) for x in axis),
                tuple(float(x) for x in side / np.linalg.norm(side)),
                _finite_vector(p.centre_m, f"{where}.centre_m", self.name)))
        object.__setattr__(self, "points", tuple(fixed))
        if not isinstance(self.hill, (HillParameters, DeGrooteParameters)):
            raise MusclePathError("hill must be a HillParameters or DeGrooteParameters",
                                  element=self.name, field="hill",
                                  value=type(self.hill).__name__)
        t = self.tendon_length_m
        if isinstance(t, bool) or not isinstance(t, (int, float, np.integer, np.floating)):
            raise MusclePathError("tendon_length_m must be a number", element=self.name,
                                  field="tendon_length_m", value=t, valid=">= 0 m")
        t = float(t)
        if not math.isfinite(t) or t < 0:
            raise MusclePathError("tendon_length_m must be finite and >= 0", element=self.name,
                                  field="tendon_length_m", value=t, valid=">= 0 m")
        object.__setattr__(self, "tendon_length_m", t)


def _iterable(value) -> tuple:
    try:
        return tuple(value)
    except TypeError:
        return (None,)


class MuscleSet:
    """Muscles bound to a model: numeric (Pinocchio) and symbolic (CasADi) evaluation.

    The model and the muscle definitions are checked here: every point must lie on a body
    or frame of the model, and consecutive points must not coincide at the neutral
    configuration.

    Parameters
    ----------
    model:
        A :class:`musclefinger.Model`.
    muscles:
        The muscles, with unique names.
    passive:
        The passive joint properties of the model as actuated
        (:class:`musclefinger.passive.PassiveJoints`, or a sequence of
        :class:`~musclefinger.passive.PassiveDof`), or None (the default: none). Every
        integrator and the optimal control problem apply them.
    omitted:
        Names of muscles of the set this one was made from that were left out (by
        :meth:`acting`: they cross no free joint); a record for results, empty by default.
    activation_dynamics:
        The constants of the muscles' excitation-activation dynamics
        (:class:`~musclefinger.muscles.activation_dynamics.ActivationDynamics`; a muscle
        file's ``[activation]`` table), or None (the default: the set states none). The
        DMOCC takes them where its problem leaves them unset
        (:meth:`musclefinger.ocp.problem.MuscleOptions.activation_constants`).
    """

    def __init__(self, model: Model, muscles: Sequence[Muscle], *, passive=None,
                 omitted: Sequence[str] = (),
                 activation_dynamics: ActivationDynamics | None = None) -> None:
        self.model = model
        #: the constants of the activation dynamics the set states (None: none)
        self.activation_dynamics = optional_dynamics(activation_dynamics)
        #: names of muscles left out of the set this one was made from (a record)
        self.omitted: tuple[str, ...] = tuple(str(n) for n in omitted)
        if passive is not None and not isinstance(passive, PassiveJoints):
            passive = PassiveJoints(model, passive)
        elif passive is not None and passive.pin is not model.pin:
            # checked for another model: check the same entries against this one
            passive = PassiveJoints(model, passive.dofs, source=passive.source)
        #: passive joint properties (None: none)
        self.passive = passive if passive is not None and len(passive) else None
        if isinstance(muscles, (str, bytes)) or not all(
                isinstance(m, Muscle) for m in _iterable(muscles)):
            raise MusclePathError("muscles must be a sequence of Muscle objects",
                                  field="muscles", value=type(muscles).__name__,
                                  valid="[Muscle(...), ...] (or load_muscles(model, file))")
        self.muscles: tuple[Muscle, ...] = tuple(muscles)
        names = [m.name for m in self.muscles]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise MusclePathError("muscle names must be unique", field="name",
                                  value=sorted(dup))
        frames = [f.name for f in model.pin.frames]
        self._frame_ids: list[list[int]] = []
        self._side_ids: list[dict[int, int]] = []
        for m in self.muscles:
            ids = []
            sides: dict[int, int] = {}
            for i, p in enumerate(m.points):
                if isinstance(p, Pulley):
                    ids.append(-1)
                    continue
                if isinstance(p, WrapSurface) and p.side_frame:
                    if not model.pin.existFrame(p.side_frame):
                        raise UnknownNameError("frame", p.side_frame, frames,
                                               element=m.name, field=f"points[{i}].side_frame")
                    sides[i] = int(model.pin.getFrameId(p.side_frame))
                if not model.pin.existFrame(p.frame):
                    guess = closest(p.frame, frames)
                    # no file=: the bad point is in the muscle definitions (load_muscles
                    # names their file), not in the model's URDF
                    raise MusclePathError(
                        f"point {i} of muscle {m.name!r} is on a body the model "
                        f"{model.name!r} lacks",
                        element=m.name, field=f"points[{i}].frame",
                        value=p.frame, valid="a body or frame of the model: " + ", ".join(frames),
                        hint=f"did you mean {guess!r}?" if guess else None,
                    )
                ids.append(int(model.pin.getFrameId(p.frame)))
            self._frame_ids.append(ids)
            self._side_ids.append(sides)
        self._data = model.pin.createData()
        # whether a side point lies inside its surface, where both move with one joint
        # (then it never changes, and only that branch of the wrap is built)
        self._inside: list[dict[int, bool]] = []
        data0 = self._fk(model.neutral())
        for k, m in enumerate(self.muscles):
            flags: dict[int, bool] = {}
            for i, el in enumerate(m.points):
                if not isinstance(el, WrapSurface) or not el.side_frame:
                    continue
                fs, fg = self._side_ids[k][i], self._frame_ids[k][i]
                if model.pin.frames[fs].parentJoint != model.pin.frames[fg].parentJoint:
                    continue
                xs = data0.oMf[fs].act(np.array(el.side_m))
                local = np.array(el.rotation).T @ (data0.oMf[fg].actInv(xs)
                                                   - np.array(el.centre_m))
                flags[i] = bool(np.linalg.norm(local) < el.radius_m)
            self._inside.append(flags)
        # wrap direction of every cylinder, fixed at the neutral configuration
        self._sigma: list[list[float]] = [[0.0] * len(m.points) for m in self.muscles]
        data = self._fk(model.neutral())
        for k, m in enumerate(self.muscles):
            for i, el in enumerate(m.points):
                if isinstance(el, WrapCylinder):
                    self._sigma[k][i] = self._wrap_sign(data, k, i)
        with np.errstate(all="ignore"):  # absurd coordinates: refused below, not warned
            pts = self.point_positions(model.neutral())
            segs = [np.linalg.norm(np.diff(xyz, axis=0), axis=1) for xyz in pts]
            lengths = self.lengths(model.neutral())
        for m, seg in zip(self.muscles, segs, strict=True):
            where = [i for i, p in enumerate(m.points) if isinstance(p, PathPoint)]
            # a branch may start where the last one passed (a pulley in between)
            bad = np.array([b for b in np.flatnonzero(seg < COINCIDENT_TOL_M)
                            if not any(isinstance(p, Pulley)
                                       for p in m.points[where[b]:where[b + 1]])], dtype=int)
            if bad.size:
                i, j = where[int(bad[0])], where[int(bad[0]) + 1]
                raise MusclePathError(
                    f"points {i} and {j} of muscle {m.name!r} coincide at the neutral "
                    "configuration (the path direction is undefined there)",
                    element=m.name, field=f"points[{i}:{j + 1}]", value=float(seg[int(bad[0])]),
                    valid=f"consecutive points at least {COINCIDENT_TOL_M} m apart",
                )
        for m, lm in zip(self.muscles, lengths, strict=True):
            if not (math.isfinite(lm) and lm > 0.0):
                raise MusclePathError(
                    f"muscle {m.name!r} has no positive finite musculotendon length at the "
                    "neutral configuration (l_MTC = path length - tendon_length_m)",
                    element=m.name, field="points / tendon_length_m", value=float(lm),
                    valid=f"0 < l_MTC < inf (path length {float(lm) + m.tendon_length_m!r} m, "
                    f"tendon {m.tendon_length_m!r} m)")

    def _wrap_sign(self, data: pin.Data, k: int, i: int) -> float:
        m = self.muscles[k]
        cyl = m.points[i]
        ids = self._frame_ids[k]
        frame = data.oMf[ids[i]]
        c = frame.act(np.array(cyl.centre_m))
        a = frame.rotation @ np.array(cyl.axis)
        e1 = frame.rotation @ np.array(cyl.side)
        e2 = np.cross(a, e1)
        angles = []
        for j in (i - 1, i + 1):
            x = data.oMf[ids[j]].act(np.array(m.points[j].position_m)) - c
            rho = np.hypot(x @ e1, x @ e2)
            if rho <= cyl.radius_m * (1 + 1e-9):
                raise MusclePathError(
                    f"point {j} of muscle {m.name!r} lies inside the wrapping cylinder "
                    f"points[{i}] at the neutral configuration",
                    element=m.name, field=f"points[{j}]", value=float(rho),
                    valid=f"a distance from the axis > radius {cyl.radius_m} m")
            angles.append(np.arctan2(x @ e2, x @ e1))
        if abs(angles[0] - angles[1]) < 1e-12:
            raise MusclePathError(
                f"the points around cylinder points[{i}] of muscle {m.name!r} are at the same "
                "angle about its axis", element=m.name, field=f"points[{i}]")
        return 1.0 if angles[0] > angles[1] else -1.0

    # -- basic facts --------------------------------------------------------------------
    @property
    def muscle_model(self) -> str:
        """The muscles' model (:data:`~musclefinger.muscles.hill.MUSCLE_MODELS`), or
        ``"mixed"``."""
        models = {m.hill.model for m in self.muscles}
        return models.pop() if len(models) == 1 else "mixed"

    def with_muscle_model(self, model: str) -> MuscleSet:
        """A copy of this set with every muscle in the muscle model ``model``
        (:func:`~musclefinger.muscles.hill.with_muscle_model`: a [CC] muscle becomes De
        Groote's by the stated mapping, its inextensible tendon part of the compliant
        one); the same paths, passive properties and activation dynamics. This set itself
        where nothing changes."""
        if all(m.hill.model == model for m in self.muscles):
            return self
        changed = []
        for m in self.muscles:
            if m.hill.model != model:
                try:
                    m = dataclasses.replace(m, hill=with_muscle_model(
                        m.hill, model, m.tendon_length_m), tendon_length_m=0.0)
                except MuscleFingerError as exc:
                    raise ParameterError(f"muscle {m.name!r}: {exc.message}", element=m.name,
                                         field=exc.field, value=exc.value,
                                         valid=exc.valid) from exc
            changed.append(m)
        return MuscleSet(self.model, changed, passive=self.passive, omitted=self.omitted,
                         activation_dynamics=self.activation_dynamics)

    def with_passive(self, passive) -> MuscleSet:
        """A copy of this set with other passive joint properties (None: without)."""
        return MuscleSet(self.model, self.muscles, passive=passive, omitted=self.omitted,
                         activation_dynamics=self.activation_dynamics)

    def fits(self, model: Model) -> bool:
        """Whether these muscles act on ``model``: the model they were loaded for, or one
        with the same configuration and velocity sizes and the same frames (the same URDF
        loaded again)."""
        own = self.model
        return own is model or (own.nq == model.nq and own.nv == model.nv
                                and list(own.frame_names) == list(model.frame_names))

    def check_model(self, model: Model, *, error: type[MuscleFingerError] = ParameterError,
                    ) -> None:
        """Raise ``error`` (a :mod:`musclefinger.errors` class) unless :meth:`fits` ``model``."""
        if not self.fits(model):
            raise error("the muscle set was loaded for a different model", field="muscles",
                        value=getattr(self.model, "name", None),
                        valid=f"muscles loaded for model {model.name!r}",
                        hint="load them with musclefinger.muscles.load_muscles(model, ...)")

    def on_model(self, model: Model) -> MuscleSet:
        """These muscles, loaded for a full model, acting on its locked ``model``.

        Same muscles, parameters and activation dynamics; passive properties of locked
        joints are dropped
        (:mod:`musclefinger.model.locking`).

        Parameters
        ----------
        model:
            A model with locked joints (:func:`musclefinger.lock_joints`) whose full model
            (``model.full``) this set :meth:`fits`.

        Returns
        -------
        MuscleSet
            The set bound to ``model``.

        Raises
        ------
        ModelError
            ``model`` has no locked joints, or this set was loaded for another model than
            its full model.
        """
        if model.full is None or not self.fits(model.full):
            raise ModelError("the muscle set was loaded for another model than this locked "
                             "model's full model", field="muscles", value=self.model.name,
                             valid=f"muscles loaded for model {model.name!r} without locks")
        passive = None
        if self.passive is not None:
            passive = [d for d in self.passive.dofs if d.joint not in model.locked_joints]
            passive = passive or None
        return MuscleSet(model, self.muscles, passive=passive,
                         activation_dynamics=self.activation_dynamics)

    def in_scene(self, scene: Model) -> MuscleSet:
        """These muscles acting on ``scene``, their model with free objects added
        (:func:`~musclefinger.model.add_objects`): the same muscles, passive properties
        and activation dynamics, bound to the scene's larger configuration.

        Raises
        ------
        ModelError
            ``scene`` is not this set's model plus objects.
        """
        own, n = self.model, len(self.model.frame_names)
        if not scene.objects or scene.frame_names[:n] != own.frame_names or (
                scene.nq - own.nq != 7 * (len(scene.objects) - len(own.objects))):
            raise ModelError("the scene is not the muscle set's model with objects added",
                             field="muscles", value=own.name, valid="add_objects(its model)")
        return MuscleSet(scene, self.muscles, passive=self.passive, omitted=self.omitted,
                         activation_dynamics=self.activation_dynamics)

    def acting(self) -> MuscleSet:
        """The muscles of this set whose path crosses at least one joint of its model.

        A muscle all of whose frames (points, wrapping surfaces, side points) move with one
        joint has a constant path length, so zero moment arms on every degree of freedom
        at every configuration; it is left out (on a model with locked joints, its force
        would do no work and move nothing).

        Returns
        -------
        MuscleSet
            This set itself when nothing is left out; otherwise a new set whose
            :attr:`omitted` names the muscles left out (after any this set had omitted
            already), with this set's passive properties and activation dynamics.

        Raises
        ------
        ModelError
            No muscle of the set crosses a joint.
        """
        frames = self.model.pin.frames
        keep, drop = [], []
        for m in self.muscles:
            joints = {frames[self.model.frame_id(name)].parentJoint
                      for name in self._path_frames(m)}
            (keep if len(joints) > 1 else drop).append(m)
        if not drop:
            return self
        if not keep:
            raise ModelError("no muscle of the set crosses a free joint of the model",
                             field="muscles", value=list(self.names),
                             valid="a muscle set with a muscle spanning two moving bodies")
        passive = self.passive.dofs if self.passive is not None else None
        return MuscleSet(self.model, keep, passive=passive,
                         omitted=tuple(self.omitted) + tuple(m.name for m in drop),
                         activation_dynamics=self.activation_dynamics)

    @staticmethod
    def _path_frames(muscle: Muscle) -> list[str]:
        """Names of the frames a muscle's path is attached to (points, surfaces, sides)."""
        names = []
        for p in muscle.points:
            frame = getattr(p, "frame", None)
            if frame:
                names.append(frame)
            side = getattr(p, "side_frame", None)
            if side:
                names.append(side)
        return names

    @property
    def names(self) -> tuple[str, ...]:
        """Muscle names in order."""
        return tuple(m.name for m in self.muscles)

    def __len__(self) -> int:
        return len(self.muscles)

    def __getitem__(self, name: str) -> Muscle:
        for m in self.muscles:
            if m.name == name:
                return m

        raise UnknownNameError("muscle", name, self.names)

    @property
    def hill(self) -> tuple[MuscleParameters, ...]:
        """Hill-type parameters of each muscle (either model)."""
        return tuple(m.hill for m in self.muscles)

    @property
    def tendon_lengths_m(self) -> np.ndarray:
        """Inextensible tendon length of each muscle [m]."""
        return np.array([m.tendon_length_m for m in self.muscles])

    # -- numeric ------------------------------------------------------------------------
    def _fk(self, q: np.ndarray) -> pin.Data:
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.size != self.model.nq:
            raise MusclePathError("configuration has the wrong size", field="q", value=q.size,
                                  valid=f"nq = {self.model.nq}")
        pin.framesForwardKinematics(self.model.pin, self._data, q)
        return self._data

    def _elements(self, data: pin.Data, k: int) -> list[tuple]:
        """World geometry of muscle k's path: ("point", x, frame) / ("wrap", (...), frame)."""
        out = []
        m = self.muscles[k]
        for i, (el, f) in enumerate(zip(m.points, self._frame_ids[k], strict=True)):
            if isinstance(el, Pulley):
                out.append(("pulley", el.divisor, -1))
                continue
            frame = data.oMf[f]
            if isinstance(el, PathPoint):
                out.append(("point", frame.act(np.array(el.position_m)), f))
            elif isinstance(el, WrapSurface):
                side = None
                if el.side_frame:
                    side = data.oMf[self._side_ids[k][i]].act(np.array(el.side_m))
                rot = frame.rotation @ np.array(el.rotation)
                out.append(("surface", (frame.act(np.array(el.centre_m)),
                                        tuple(tuple(float(x) for x in r) for r in rot),
                                        el.radius_m, el.kind, side,
                                        self._inside[k].get(i)), f))
            else:
                out.append(("wrap", (frame.act(np.array(el.centre_m)),
                                     frame.rotation @ np.array(el.axis),
                                     frame.rotation @ np.array(el.side), el.radius_m,
                                     self._sigma[k][i]), f))
        return out

    def point_positions(self, q: np.ndarray) -> list[np.ndarray]:
        """World positions of every muscle's points (cylinders left out), (n, 3) each [m]."""
        data = self._fk(q)
        return [np.array([e[1] for e in self._elements(data, k) if e[0] == "point"])
                for k in range(len(self.muscles))]

    def path_polylines(self, q: np.ndarray, arc_samples: int = 12,
                       frames: bool = False, point_indices: bool = False) -> list:
        """Each path as a polyline for drawing, with the arcs on wrapping cylinders [m].

        With ``frames=True`` each entry is ``(points, frame_names)``: the frame each vertex
        moves with (tangent and arc points move with their cylinder's frame). The tendon
        force acts on the bodies at these vertices: ``F (e_next - e_prev)`` at each one.
        With ``point_indices=True`` each entry also ends with an int array: where the
        muscle's path points (:meth:`point_positions`) are among the vertices.
        """
        data = self._fk(q)
        o = _NumpyOps
        out = []
        for k in range(len(self.muscles)):
            elems = self._elements(data, k)
            m = self.muscles[k]
            pts = [elems[0][1]]
            names = [m.points[0].frame]
            where = [0]
            for i in range(1, len(elems)):
                kind, geo, _ = elems[i]
                if kind == "point":
                    where.append(len(pts))
                    pts.append(geo)
                    names.append(m.points[i].frame)
                    continue
                if kind == "pulley":
                    continue
                if kind == "surface":
                    c, rot, radius, skind, side, inside = geo
                    state, t0, t1, _ = wrap_segment(
                        NumericOps, as_tuple(elems[i - 1][1]), as_tuple(elems[i + 1][1]),
                        as_tuple(c), rot, radius, skind,
                        None if side is None else as_tuple(side), inside=inside)
                    if state > 0.5:
                        pts += [np.array(t0), np.array(t1)]
                        names += [m.points[i].frame] * 2
                    continue
                c, a, e1, radius, sigma = geo
                _, tp, tq, theta = _wrap_segment(elems[i - 1][1], elems[i + 1][1], c, a, e1,
                                                 radius, sigma, o)
                pts.append(tp)
                names.append(m.points[i].frame)
                if theta > 0:  # draw the arc where the tendon lies on the cylinder
                    e2 = np.cross(a, e1)
                    zp, zq = (tp - c) @ a, (tq - c) @ a
                    ang_p = np.arctan2((tp - c) @ e2, (tp - c) @ e1)
                    for s_ in np.linspace(0, 1, arc_samples)[1:-1]:
                        ang = ang_p - sigma * s_ * theta
                        pts.append(c + radius * (np.cos(ang) * e1 + np.sin(ang) * e2)
                                   + a * (zp + s_ * (zq - zp)))
                pts.append(tq)
                names += [m.points[i].frame] * (len(pts) - len(names))
            entry = (np.array(pts), names) if frames else (np.array(pts),)
            if point_indices:
                entry += (np.array(where, dtype=int),)
            out.append(entry if len(entry) > 1 else entry[0])
        return out

    def wrap_states(self, q: np.ndarray) -> list[np.ndarray]:
        """State of every conditional wrap (:class:`WrapSurface`) of each muscle at q, in
        path order: 0 disengaged (straight), 1 wrapped, 2 inside wrap (int arrays)."""
        data = self._fk(q)
        out = []
        for k in range(len(self.muscles)):
            elems = self._elements(data, k)
            states = []
            for i, (kind, geo, _) in enumerate(elems):
                if kind != "surface":
                    continue
                c, rot, radius, skind, side, inside = geo
                state, *_ = wrap_segment(NumericOps, as_tuple(elems[i - 1][1]),
                                         as_tuple(elems[i + 1][1]), as_tuple(c), rot, radius,
                                         skind, None if side is None else as_tuple(side),
                                         inside=inside)
                states.append(int(state))
            out.append(np.array(states, dtype=int))
        return out

    def path_lengths(self, q: np.ndarray) -> np.ndarray:
        """Length of each path [m] (straight segments and wraps)."""
        data = self._fk(q)
        return np.array([_path(self._elements(data, k), _NumpyOps)[0]
                         for k in range(len(self.muscles))])

    def lengths(self, q: np.ndarray) -> np.ndarray:
        """Musculotendon length of each Hill unit, l_MTC = path length - tendon length [m]."""
        return self.path_lengths(q) - self.tendon_lengths_m

    def length_jacobian(self, q: np.ndarray) -> np.ndarray:
        """dl_MTC/du in the tangent space, shape (n_muscles, nv) [m/rad or m/m]."""
        data = self._fk(q)
        mdl = self.model.pin
        pin.computeJointJacobians(mdl, data, np.asarray(q, dtype=float))
        jac = np.zeros((len(self.muscles), mdl.nv))
        cache: dict[int, np.ndarray] = {}

        def point_jacobian(x: np.ndarray, f: int) -> np.ndarray:
            if f not in cache:
                cache[f] = pin.getFrameJacobian(mdl, data, f, pin.LOCAL_WORLD_ALIGNED)
            jf = cache[f]
            return jf[:3] - pin.skew(x - data.oMf[f].translation) @ jf[3:]

        for k in range(len(self.muscles)):
            _, terms = _path(self._elements(data, k), _NumpyOps)
            for e, xa, fa, xb, fb in terms:
                jac[k] += e @ (point_jacobian(xb, fb) - point_jacobian(xa, fa))
        return jac

    def moment_arms(self, q: np.ndarray) -> np.ndarray:
        """Moment arms r = -dl_MTC/du, shape (n_muscles, nv) [m]."""
        return -self.length_jacobian(q)

    def length_rates(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """dl_MTC/dt = (dl/du) v [m/s]."""
        return self.length_jacobian(q) @ np.asarray(v, dtype=float)

    def generalized_force(self, q: np.ndarray, tensions_n: np.ndarray) -> np.ndarray:
        """Generalised force of tensions F >= 0 [N] along the paths: Q = -(dl/du)^T F."""
        return -self.length_jacobian(q).T @ np.asarray(tensions_n, dtype=float)

    # -- Hill model at the nodes (numeric) ----------------------------------------------
    def isometric_states(self, q: np.ndarray, act: np.ndarray, smooth: bool = False) -> np.ndarray:
        """CC elongations [m] in isometric equilibrium (eq. 13, v_CC = 0) at posture q."""
        act = np.broadcast_to(np.asarray(act, dtype=float), (len(self),))
        lengths = self.lengths(q)
        return np.array([isometric_cc_state(float(lm), float(a), m.hill, smooth)
                         for lm, a, m in zip(lengths, act, self.muscles, strict=True)])

    def evaluate(self, q: np.ndarray, dl_cc_m: np.ndarray, act: np.ndarray,
                 smooth: bool = False) -> list[MuscleNode]:
        """Node-wise evaluation (eq. 13-21) of every muscle at q: forces and v_CC."""
        act = np.broadcast_to(np.asarray(act, dtype=float), (len(self),))
        lengths = self.lengths(q)
        return [evaluate_node(float(lm), float(d), float(a), m.hill, smooth)
                for lm, d, a, m in zip(lengths, np.asarray(dl_cc_m, dtype=float), act,
                                       self.muscles, strict=True)]

    def tensions(self, q: np.ndarray, dl_cc_m: np.ndarray, smooth: bool = False) -> np.ndarray:
        """MTC forces F_MTC = F_SEC(l_MTC - dl_CC - l_m) [N] (eq. 15, 16, 20)."""
        lengths = self.lengths(q)
        return np.array([sec_force(sec_elongation(float(lm), float(d), m.hill), m.hill, smooth)
                         for lm, d, m in zip(lengths, np.asarray(dl_cc_m, dtype=float),
                                             self.muscles, strict=True)])

    # -- symbolic -----------------------------------------------------------------------
    @cached_property
    def symbolic(self) -> SymbolicMuscles:
        """The CasADi evaluation of these muscles (built once, on first use)."""
        return SymbolicMuscles(self, SymbolicModel(self.model.pin))

    def with_symbolic(self, sym: SymbolicModel) -> SymbolicMuscles:
        """CasADi evaluation sharing an existing :class:`SymbolicModel`."""
        return SymbolicMuscles(self, sym)


class SymbolicMuscles:
    """CasADi functions of a :class:`MuscleSet`, built once.

    Attributes
    ----------
    points:
        ``q -> P``: world positions of all path points, (3, total points) [m].
    lengths:
        ``q -> l_MTC`` (n_muscles) [m].
    length_jacobian:
        ``q -> dl_MTC/du`` (n_muscles x nv), the derivative along ``integrate(q, u)``,
        built from the point velocities (``dl/dt = sum_k e_k . (v_{k+1} - v_k)``, linear
        in the tangent velocity) rather than by differentiating through ``integrate``.
    length_rates:
        ``(q, v) -> dl_MTC/dt`` [m/s].
    moment_arms:
        ``q -> -dl_MTC/du``.
    generalized_force:
        ``(q, F) -> Q = -(dl/du)^T F`` (nv).
    """

    def __init__(self, mset: MuscleSet, sym: SymbolicModel) -> None:
        self.muscle_set = mset
        self.sym = sym
        nq, nv = sym.nq, sym.nv
        q = ca.SX.sym("q", nq)
        v = ca.SX.sym("v", nv)
        kin = sym.kinematics_sx(q, v)
        cols, lengths, rates = [], [], []
        frames: dict[int, tuple] = {}

        def frame(fid: int, name: str) -> tuple:
            if fid not in frames:
                rot, trans = kin.frame_placement(name)
                lin, ang = kin.frame_velocity(name, "local_world_aligned")
                frames[fid] = (rot, trans, lin, ang)
            return frames[fid]

        for k, m in enumerate(mset.muscles):
            elems = []
            for i, (el, fid) in enumerate(zip(m.points, mset._frame_ids[k], strict=True)):
                if isinstance(el, Pulley):
                    elems.append(("pulley", el.divisor, -1))
                    continue
                rot, trans = frame(fid, el.frame)[:2]
                if isinstance(el, PathPoint):
                    x = trans + ca.mtimes(rot, ca.DM(el.position_m))
                    elems.append(("point", x, fid))
                    cols.append(x)
                elif isinstance(el, WrapSurface):
                    side = None
                    if el.side_frame:
                        sid = mset._side_ids[k][i]
                        srot, strans = frame(sid, el.side_frame)[:2]
                        side = strans + ca.mtimes(srot, ca.DM(el.side_m))
                    wr = ca.mtimes(rot, ca.DM(np.array(el.rotation)))
                    elems.append(("surface", (trans + ca.mtimes(rot, ca.DM(el.centre_m)),
                                              [[wr[r, c] for c in range(3)] for r in range(3)],
                                              el.radius_m, el.kind, side,
                                              mset._inside[k].get(i)), fid))
                else:
                    elems.append(("wrap", (trans + ca.mtimes(rot, ca.DM(el.centre_m)),
                                           ca.mtimes(rot, ca.DM(el.axis)),
                                           ca.mtimes(rot, ca.DM(el.side)), el.radius_m,
                                           mset._sigma[k][i]), fid))
            length, terms = _path(elems, _CasadiOps)

            def vel(x, fid):
                _, trans, lin, ang = frames[fid]
                return lin + ca.cross(ang, x - trans)

            rate = 0
            for e, xa, fa, xb, fb in terms:
                rate = rate + ca.dot(e, vel(xb, fb) - vel(xa, fa))
            lengths.append(length - m.tendon_length_m)
            rates.append(rate)
        l_q = ca.vertcat(*lengths)
        self.points = ca.Function("muscle_points", [q], [ca.horzcat(*cols)], ["q"], ["points"])
        self.lengths = ca.Function("muscle_lengths", [q], [l_q], ["q"], ["l_mtc"])
        # the rate is linear in the tangent velocity v: its Jacobian is dl/du at q
        jac = ca.jacobian(ca.vertcat(*rates), v)
        self.length_rates = ca.Function("muscle_length_rates", [q, v], [ca.mtimes(jac, v)],
                                        ["q", "v"], ["l_dot"])
        self.length_jacobian = ca.Function("muscle_length_jacobian", [q], [jac], ["q"], ["dl_du"])
        self.moment_arms = ca.Function("muscle_moment_arms", [q], [-jac], ["q"], ["r"])
        # Q = -(dl/du)^T F as one reverse sweep: the tangent gradient of F . l_MTC at q,
        # through the first-order perturbation integrate(q, e) (no exponential map)
        f = ca.SX.sym("f", len(mset.muscles))
        e = ca.SX.sym("e", nv)
        weighted = ca.dot(f, self.lengths(sym.perturb_sx(q, e)))
        self.generalized_force = ca.Function(
            "muscle_generalized_force", [q, f],
            [-ca.substitute(ca.gradient(weighted, e), e, ca.DM.zeros(nv))], ["q", "f"], ["Q"]
        )
