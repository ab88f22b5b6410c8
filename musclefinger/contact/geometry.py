"""Contact geometry on model frames and the generalised force of a set of contacts.

One job: where two bodies touch and what the contact law's force does to the model.
A :class:`ContactPair` is a sphere on a frame (a fingertip pad, the corner of a box)
against a half-space (:class:`ContactPlane`: the ground, a table or a face of an object,
on the world or on a frame) or against another sphere. Per pair at a configuration ``q``
and tangent velocity ``v``:

* sphere A (centre ``x_A``, radius ``R_A``) and plane B (point ``p_B``, outward unit
  normal ``n``): indentation ``delta = R_A - n . (x_A - p_B)``, effective radius ``R_A``;
  sphere A and sphere B: ``n = (x_A - x_B)/|x_A - x_B|``,
  ``delta = R_A + R_B - |x_A - x_B|``, effective radius ``R_A R_B/(R_A + R_B)``;
* the contact point ``x`` is the middle of the overlap (``x = x_A - (R_A - delta/2) n``),
  one point for both bodies;
* ``J = d/de [x_A^m(q + e) - x_B^m(q + e)]`` at ``e = 0`` (3 x nv; ``x^m`` the material
  point of a body that is at ``x`` at ``q``, ``q + e`` Pinocchio's ``integrate``), so the
  relative velocity is ``v_rel = J v``, the indentation rate ``v_n = -n . v_rel`` and the
  slip velocity ``v_t = v_rel - (n . v_rel) n``;
* the force on A, ``F = F_n n + F_f`` (:mod:`.law`), and ``-F`` on B at the same point:
  the generalised force is ``Q = J^T F``.

Because the two forces are equal, opposite and applied at one point, their virtual work
vanishes under any rigid motion of the whole system: contact changes neither the total
linear nor the total angular momentum (the integrator keeps both to round-off, see
:mod:`musclefinger.dynamics.discrete`, "Contact"). Written here because Pinocchio's
collision pairs give distances of meshes, not a smooth, differentiable contact force in
CasADi.
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..checks import finite_array, positive_number
from ..errors import ParameterError
from .law import ContactParameters, friction_force, normal_force

__all__ = ["ContactSphere", "ContactPlane", "ContactPair", "ContactSet", "REPORT_FIELDS"]

#: Per-pair quantities :meth:`ContactSet.report` returns, with their sizes.
REPORT_FIELDS = (("indentation_m", 1), ("indentation_rate_m_s", 1), ("normal_force_n", 1),
                 ("friction_force_n", 3), ("slip_speed_m_s", 1), ("point_m", 3),
                 ("normal", 3), ("force_n", 3))
_REPORT_ROWS = sum(size for _, size in REPORT_FIELDS)


@dataclass(frozen=True)
class ContactSphere:
    """A contact sphere on a frame: centre ``center_m`` in the frame [m], radius [m]."""

    frame: str
    radius_m: float
    center_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    name: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.frame, str) or not self.frame:
            raise ParameterError("a contact sphere sits on a frame, by name", field="sphere.frame",
                                 value=self.frame, valid="a frame name of the model")
        positive_number(self.radius_m, "sphere.radius_m", unit="m", element=self.frame)
        c = finite_array(self.center_m, "sphere.center_m", (3,), unit="m")
        object.__setattr__(self, "center_m", tuple(float(x) for x in c))
        object.__setattr__(self, "name", self.name or self.frame)


@dataclass(frozen=True)
class ContactPlane:
    """A half-space: its boundary through ``point_m`` with outward ``normal`` [-], both in
    ``frame`` (None: the world, fixed)."""

    frame: str | None = None
    point_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    name: str = ""

    def __post_init__(self) -> None:
        where = "plane"
        if self.frame is not None and (not isinstance(self.frame, str) or not self.frame):
            raise ParameterError("a plane sits on a frame, by name, or on the world (None)",
                                 field="plane.frame", value=self.frame,
                                 valid="a frame name of the model, or None")
        p = finite_array(self.point_m, f"{where}.point_m", (3,), unit="m")
        n = finite_array(self.normal, f"{where}.normal", (3,))
        norm = float(np.linalg.norm(n))
        if norm < 1e-12:
            raise ParameterError("a plane's normal must not be zero", field=f"{where}.normal",
                                 value=tuple(n), valid="three numbers, not all zero")
        object.__setattr__(self, "point_m", tuple(float(x) for x in p))
        object.__setattr__(self, "normal", tuple(float(x) / norm for x in n))
        object.__setattr__(self, "name", self.name or (self.frame or "ground"))

    @classmethod
    def inclined(cls, angle_rad: float, name: str = "incline") -> ContactPlane:
        """The world plane through the origin tilted by ``angle_rad`` about the world y axis:
        normal ``(sin a, 0, cos a)``, the surface ``z = -x tan a`` (downhill is +x for
        a > 0)."""
        a = float(angle_rad)
        return cls(None, (0.0, 0.0, 0.0), (np.sin(a), 0.0, np.cos(a)), name)


@dataclass(frozen=True)
class ContactPair:
    """A sphere against a plane or another sphere, with the law's constants."""

    sphere: ContactSphere
    other: ContactPlane | ContactSphere
    parameters: ContactParameters

    def __post_init__(self) -> None:
        if not isinstance(self.sphere, ContactSphere):
            raise ParameterError("a contact pair starts with a ContactSphere",
                                 field="pair.sphere", value=type(self.sphere).__name__,
                                 valid="ContactSphere(...)")
        if not isinstance(self.other, (ContactPlane, ContactSphere)):
            raise ParameterError("a sphere touches a ContactPlane or a ContactSphere",
                                 field="pair.other", value=type(self.other).__name__,
                                 valid="ContactPlane(...) or ContactSphere(...)")
        if not isinstance(self.parameters, ContactParameters):
            raise ParameterError("a contact pair needs ContactParameters",
                                 field="pair.parameters", value=type(self.parameters).__name__,
                                 valid="ContactParameters(...) or ContactParameters.finger_pulp()")

    @property
    def name(self) -> str:
        """``"sphere/other"``."""
        return f"{self.sphere.name}/{self.other.name}"


class ContactSet:
    """The contact pairs of a model and their CasADi functions (module docstring).

    Parameters
    ----------
    model:
        The :class:`~musclefinger.model.Model` the frames belong to.
    pairs:
        :class:`ContactPair` instances.
    """

    def __init__(self, model, pairs: Sequence[ContactPair]) -> None:
        pairs = tuple(pairs) if isinstance(pairs, (list, tuple)) else (pairs,)
        for p in pairs:
            if not isinstance(p, ContactPair):
                raise ParameterError("contacts must be ContactPair instances", field="contacts",
                                     value=type(p).__name__, valid="ContactPair(...)")
        self.model = model
        self.pairs = pairs
        self._functions: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
        mdl = model.pin
        for p in pairs:
            frames = [p.sphere.frame] + ([p.other.frame] if p.other.frame is not None else [])
            joints = [mdl.frames[model.frame_id(f)].parentJoint for f in frames]
            if len(joints) == 2 and joints[0] == joints[1]:
                raise ParameterError("a contact pair joins two frames of one body",
                                     field="pair", value=p.name,
                                     valid="frames on different bodies")
            if len(joints) == 1 and joints[0] == 0:
                raise ParameterError("a sphere on the fixed base touching the world cannot move",
                                     field="pair", value=p.name,
                                     valid="a sphere on a moving body")
        names = [p.name for p in pairs]
        if len(set(names)) != len(names):
            raise ParameterError("two contact pairs have the same name", field="contacts",
                                 value=names, valid="distinct (sphere, other) names")

    def __len__(self) -> int:
        return len(self.pairs)

    def fits(self, model) -> bool:
        """Whether these pairs act on ``model``: the one they were made for, or one with the
        same configuration size and frames (e.g. its copy with another gravity)."""
        own = self.model
        return model is own or (model.nq == own.nq
                                and tuple(model.frame_names) == tuple(own.frame_names))

    @property
    def names(self) -> tuple[str, ...]:
        """Pair names, in order."""
        return tuple(p.name for p in self.pairs)

    # -- symbolic -------------------------------------------------------------------------
    def generalized_force_sx(self, sym, q, v):
        """``(Q, report)``: the contacts' generalised force (nv) [N m or N] and the per-pair
        quantities of :data:`REPORT_FIELDS` (16 x n_pairs; ``force_n`` the whole force on the
        sphere, ``F_n n + F_f``), SX of ``q`` (nq), ``v`` (nv)."""
        nv = sym.nv
        e = ca.SX.sym("e_contact", nv)
        kin = sym.kinematics_sx(q)
        kin_e = sym.kinematics_sx(sym.perturb_sx(q, e))
        zero = ca.DM.zeros(nv)
        total = ca.SX.zeros(nv)
        cols = []
        for pair in self.pairs:
            s, o = pair.sphere, pair.other
            ra, pa = kin.frame_placement(s.frame)
            xa = pa + ca.mtimes(ra, ca.DM(s.center_m))
            if isinstance(o, ContactPlane):
                rb, pb = (kin.frame_placement(o.frame) if o.frame is not None
                          else (ca.DM.eye(3), ca.DM.zeros(3)))
                n = ca.mtimes(rb, ca.DM(o.normal))
                delta = s.radius_m - ca.dot(n, xa - (pb + ca.mtimes(rb, ca.DM(o.point_m))))
                radius = s.radius_m
            else:
                rb, pb = kin.frame_placement(o.frame)
                d = xa - (pb + ca.mtimes(rb, ca.DM(o.center_m)))
                dist = ca.sqrt(ca.dot(d, d))
                n = d / dist
                delta = s.radius_m + o.radius_m - dist
                radius = s.radius_m * o.radius_m / (s.radius_m + o.radius_m)
            x = xa - (s.radius_m - 0.5 * delta) * n
            # the material points at x of A and B, moved by the perturbation e
            ra_e, pa_e = kin_e.frame_placement(s.frame)
            y = pa_e + ca.mtimes(ra_e, ca.mtimes(ra.T, x - pa))
            if o.frame is not None:
                rb_e, pb_e = kin_e.frame_placement(o.frame)
                y = y - (pb_e + ca.mtimes(rb_e, ca.mtimes(rb.T, x - pb)))
            jac = ca.substitute(ca.jacobian(y, e), e, zero)
            v_rel = ca.mtimes(jac, v)
            vn = ca.dot(n, v_rel)
            f_n = normal_force(delta, -vn, radius, pair.parameters)
            f_t, slip = friction_force(f_n, v_rel - vn * n, pair.parameters)
            force = f_n * n + f_t
            total = total + ca.mtimes(jac.T, force)
            cols.append(ca.vertcat(delta, -vn, f_n, f_t, slip, x, n, force))
        report = ca.horzcat(*cols) if cols else ca.SX.zeros(_REPORT_ROWS, 0)
        return total, report

    def functions(self, sym) -> tuple[ca.Function, ca.Function]:
        """``(force, report)``: ``(q, v) -> Q`` and ``(q, v) -> report`` for a mirror."""
        key = sym
        if key not in self._functions:
            q, v = ca.SX.sym("q", sym.nq), ca.SX.sym("v", sym.nv)
            total, report = self.generalized_force_sx(sym, q, v)
            self._functions[key] = (
                ca.Function("contact_force", [q, v], [total], ["q", "v"], ["Q"]),
                ca.Function("contact_report", [q, v], [report], ["q", "v"], ["report"]))
        return self._functions[key]

    # -- numeric --------------------------------------------------------------------------
    def report(self, sym, q: np.ndarray, v: np.ndarray) -> dict[str, np.ndarray]:
        """Per-node, per-pair quantities (:data:`REPORT_FIELDS`) for nodes ``q`` (N, nq) and
        ``v`` (N, nv): each field an array (N, n_pairs) or (N, n_pairs, 3)."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        v = np.atleast_2d(np.asarray(v, dtype=float))
        n, k = q.shape[0], len(self.pairs)
        fn = self.functions(sym)[1].map(n)
        raw = np.transpose(np.asarray(fn(q.T, v.T)).reshape(_REPORT_ROWS, n, k), (1, 0, 2))
        out, row = {}, 0
        for name, size in REPORT_FIELDS:
            block = raw[:, row:row + size, :]
            out[name] = block[:, 0, :] if size == 1 else np.transpose(block, (0, 2, 1))
            row += size
        return out
