"""What every integrator returns: a :class:`Trajectory`, and the activation input it is driven by.

Both the variational integrator (:mod:`.variational`) and the classic Runge-Kutta
comparators (:mod:`.classic`) fill the same container, node by node, so the balance
diagnostics (:mod:`.balance`), the plots, the viewer and the files on disk treat them alike.

Balance bookkeeping at every node n (SI units):

* ``energy_j[n] = T + V`` [J]; ``work_j[n]``: cumulative work of the muscle forces on
  the skeleton since t0 [J]. The energy balance of eq. (3) per step is
  ``(E[n+1] - E[n]) - (W[n+1] - W[n])``.
* ``angular_momentum[n]``: angular momentum about the balance point (the centre of the
  first spherical joint attached to the fixed base, e.g. the finger's MCP) of the bodies
  that joint carries (its subtree), world frame [N m s]. It is the whole moving body's
  only when every moving body hangs on that joint (the bundled finger and arm); it is
  None for models without such a joint (a free-floating root, revolute-only chains).
  ``angular_impulse[n]``: cumulative impulse of the moments of gravity and of the applied
  forces (muscles, joint torques) about that point [N m s]. The balance of eq. (4)/(23)
  per step is ``(L[n+1] - L[n]) - (I[n+1] - I[n])``.
* Whole-body momenta (linear; angular about any fixed point or about the centre of mass)
  for any model, fixed or free-floating: :meth:`Trajectory.momenta`
  (:mod:`musclefinger.dynamics.momentum`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..checks import finite_array, tuple_of
from ..errors import ParameterError, ResultError
from ..fileio import atomic_save_npz, load_npz
from ..muscles.activation_dynamics import ActivationDynamics, integrate_activation
from ..muscles.degroote2016 import DeGrooteParameters
from ..muscles.hill import HillParameters, MuscleParameters, activation
from .momentum import centre_of_mass, spatial_momentum

__all__ = ["ActivationSchedule", "Trajectory", "NODE_FIELDS", "TRAJECTORY_FIELDS"]


@dataclass(frozen=True)
class ActivationSchedule:
    """Activation A(t) of each muscle, in [A0, 1].

    Build with :meth:`constant`, :meth:`step_response` (eq. 14) or :meth:`sampled`
    (piecewise linear through given node values, e.g. an optimal control solution).
    """

    kind: str
    levels: tuple[float, ...] = ()
    stimulated: tuple[bool, ...] = ()
    params: tuple[MuscleParameters, ...] = ()
    t_s: np.ndarray | None = field(default=None, compare=False)
    samples: np.ndarray | None = field(default=None, compare=False)

    @staticmethod
    def _check(values: np.ndarray, params: tuple[MuscleParameters, ...], what: str) -> None:
        a0 = np.array([p.a0 for p in params])
        vals = np.atleast_2d(values)
        bad = ~np.isfinite(vals) | (vals < a0 - 1e-12) | (vals > 1.0 + 1e-12)
        if bad.any():
            i = np.argwhere(bad)[0]
            raise ParameterError(
                f"activation outside [A0, 1] in {what}", field="activation",
                value=float(vals[tuple(i)]), valid=f"[{a0[i[-1]]:g}, 1] (A0 of that muscle)",
            )

    @classmethod
    def constant(cls, levels: Any, params: Any) -> ActivationSchedule:
        """Constant activation per muscle (``levels`` in [A0, 1])."""
        params = cls._params(params)
        lv = cls._per_muscle(levels, params, "levels")
        cls._check(lv, params, "constant levels")
        return cls("constant", tuple(float(x) for x in lv), (), params)

    @classmethod
    def step_response(cls, stimulated: Any, params: Any) -> ActivationSchedule:
        """Eq. (14): stimulated muscles follow ``A = S - exp(-t/tau)`` (at least A0) from
        t = 0; the others stay at A0."""
        params = cls._params(params)
        if isinstance(stimulated, str) or not all(
                isinstance(x, (bool, np.bool_)) for x in np.atleast_1d(
                    np.asarray(stimulated, dtype=object)).reshape(-1)):
            raise ParameterError("stimulated must be True/False per muscle",
                                 field="stimulated", value=stimulated,
                                 valid=f"one bool or {len(params)} bools")
        st = cls._per_muscle(stimulated, params, "stimulated").astype(bool)
        return cls("step", (), tuple(bool(x) for x in st), params)

    @classmethod
    def sampled(cls, t_s: Any, values: Any, params: Any) -> ActivationSchedule:
        """Piecewise-linear activation through node values (shape (n_nodes, n_muscles))."""
        params = cls._params(params)
        t = finite_array(t_s, "t_s", (None,), unit="s")
        if t.size < 1 or np.any(np.diff(t) <= 0):
            raise ParameterError("sample times must increase", field="t_s", value=t.size,
                                 valid="at least one time, strictly increasing [s]")
        if len(params) == 1 and np.ndim(values) == 1:
            values = np.asarray(values)[:, None]
        a = finite_array(values, "values", (t.size, len(params)),
                         what="one row per sample time, one column per muscle:")
        cls._check(a, params, "samples")
        return cls("sampled", (), (), params, t.copy(), a.copy())

    @classmethod
    def from_excitation(cls, t_s: Any, excitation: Any, params: Any, *,
                        dynamics: ActivationDynamics | None = None, a_start: Any = None,
                        rule: str = "backward_euler") -> ActivationSchedule:
        """The activation that De Groote et al. (2016)'s dynamics make of an excitation.

        ``excitation`` (shape (len(t_s), n_muscles), in [A0, 1]) at the times ``t_s``
        [s], usually the simulation's nodes; the activation is integrated on those times
        by ``rule`` (:func:`~musclefinger.muscles.activation_dynamics.integrate_activation`)
        from ``a_start`` (default: the first excitation, at rest) and returned as a
        :meth:`sampled` schedule through the node values. ``dynamics``: the constants
        (None: :class:`ActivationDynamics`'s defaults); a muscle file's are
        ``dynamics=muscles.activation_dynamics``.
        """
        params = cls._params(params)
        t = finite_array(t_s, "t_s", (None,), unit="s")
        if len(params) == 1 and np.ndim(excitation) == 1:
            excitation = np.asarray(excitation)[:, None]
        e = finite_array(excitation, "excitation", (t.size, len(params)),
                         what="one row per time, one column per muscle:")
        cls._check(e, params, "the excitation")
        start = e[0] if a_start is None else cls._per_muscle(a_start, params, "a_start")
        cls._check(start, params, "a_start")
        a = integrate_activation(t, e, start, dynamics, rule)
        return cls.sampled(t, a, params)

    @staticmethod
    def _params(params: Any) -> tuple[MuscleParameters, ...]:
        return tuple_of(params, (HillParameters, DeGrooteParameters), "params",
                        "muscles.hill (a tuple of the muscles' parameters)")

    @staticmethod
    def _per_muscle(values: Any, params: tuple, field_name: str) -> np.ndarray:
        """One value per muscle (a scalar is broadcast); ParameterError otherwise."""
        try:
            arr = np.asarray(values, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"{field_name} must be numbers", field=field_name,
                                 value=values, valid=f"one number or {len(params)}") from exc
        if arr.ndim > 1 or (arr.ndim == 1 and arr.size != len(params)):
            raise ParameterError(f"{field_name} must hold one value per muscle",
                                 field=field_name, value=f"shape {arr.shape}",
                                 valid=f"one value or {len(params)} (the muscles)")
        return np.broadcast_to(arr, (len(params),)).copy()

    @property
    def n_muscles(self) -> int:
        """Number of muscles."""
        return len(self.params)

    def __call__(self, t_s: float | np.ndarray) -> np.ndarray:
        """Activation at time(s) ``t_s`` [s]: shape (n_muscles,) or (len(t), n_muscles)."""
        t = np.asarray(t_s, dtype=float)
        scalar = t.ndim == 0
        t = np.atleast_1d(t)
        if self.kind == "constant":
            out = np.tile(np.array(self.levels), (t.size, 1))
        elif self.kind == "step":
            out = np.empty((t.size, self.n_muscles))
            for k, (p, on) in enumerate(zip(self.params, self.stimulated, strict=True)):
                out[:, k] = activation(t, p) if on else p.a0
        else:
            out = np.column_stack([np.interp(t, self.t_s, self.samples[:, k])
                                   for k in range(self.n_muscles)])
        return out[0] if scalar else out

    def describe(self) -> dict:
        """JSON-ready description."""
        d: dict[str, Any] = {"kind": self.kind}
        if self.kind == "constant":
            d["levels"] = list(self.levels)
        elif self.kind == "step":
            d["stimulated"] = list(self.stimulated)
        return d


#: The per-node array fields of a :class:`Trajectory` (N + 1 rows each), written once here
#: for the container, its resamplers (:meth:`Trajectory.take`, :meth:`Trajectory.subsample`)
#: and the scripts.
NODE_FIELDS: tuple[str, ...] = (
    "t_s", "q", "v", "activation", "dl_cc_m", "v_cc_m_s", "l_mtc_m", "f_mtc_n", "kinetic_j",
    "potential_j", "work_j", "fingertip_m", "p", "angular_momentum", "angular_impulse",
    "excitation", "contact_indentation_m", "contact_normal_force_n", "contact_friction_force_n",
    "contact_slip_speed_m_s", "contact_point_m", "contact_force_n")
#: Every array field of a :class:`Trajectory` (what ``trajectory.npz`` stores).
TRAJECTORY_FIELDS: tuple[str, ...] = (*NODE_FIELDS, "balance_point_m", "residual")


@dataclass
class Trajectory:
    """A simulated motion, node by node (N + 1 nodes), SI units.

    Attributes
    ----------
    model, integrator:
        Names.
    t_s:
        Node times (N + 1) [s].
    q, v:
        Configurations (N + 1, nq) and tangent velocities (N + 1, nv) [rad/s, m/s]; for
        the variational integrator v is the velocity of the discrete Legendre transform,
        ``M(q) v = p``.
    p:
        Discrete momenta in the tangent space (variational integrator only).
    activation, dl_cc_m, v_cc_m_s, l_mtc_m, f_mtc_n:
        Muscle quantities (N + 1, n_muscles): A, CC elongation [m], CC velocity [m/s],
        MTC length [m], MTC force = F_SEC [N].
    fingertip_m:
        Fingertip world positions (N + 1, 3) [m], if the model has one.
    kinetic_j, potential_j, energy_j, work_j:
        T, V, E = T + V and the cumulative muscle work (N + 1) [J].
    angular_momentum, angular_impulse:
        (N + 1, 3) [N m s] about ``balance_point_m``: the angular momentum of the subtree
        of the first spherical joint on the fixed base (not necessarily of the whole
        body; see the module docstring and :meth:`momenta`) and the impulse of the moments
        acting on it; None if the model has no spherical joint on its fixed base.
    residual:
        Per step, the largest scaled residual of the implicit solve (variational) or NaN.
    excitation:
        The excitations (N + 1, n_muscles) the activations follow, where they are known
        (an optimal control solution with activation dynamics); None otherwise.
    contact_indentation_m, contact_normal_force_n, contact_slip_speed_m_s:
        Per contact pair (:attr:`contact_names`), at the nodes' configurations and
        velocities (N + 1, n_pairs): indentation [m] (negative: apart), Hunt-Crossley
        normal force [N], slip speed [m/s]; None without contacts.
    contact_friction_force_n, contact_force_n, contact_point_m:
        (N + 1, n_pairs, 3): the friction force and the whole contact force (normal plus
        friction) on the pair's sphere [N] and the contact point [m], world frame.
    converged:
        False if the run stopped early (see ``message``).
    """

    model: str
    integrator: str
    t_s: np.ndarray
    q: np.ndarray
    v: np.ndarray
    activation: np.ndarray
    dl_cc_m: np.ndarray
    v_cc_m_s: np.ndarray
    l_mtc_m: np.ndarray
    f_mtc_n: np.ndarray
    kinetic_j: np.ndarray
    potential_j: np.ndarray
    work_j: np.ndarray
    muscle_names: tuple[str, ...] = ()
    fingertip_m: np.ndarray | None = None
    p: np.ndarray | None = None
    angular_momentum: np.ndarray | None = None
    angular_impulse: np.ndarray | None = None
    balance_point_m: np.ndarray | None = None
    residual: np.ndarray | None = None
    excitation: np.ndarray | None = None
    contact_names: tuple[str, ...] = ()
    contact_indentation_m: np.ndarray | None = None
    contact_normal_force_n: np.ndarray | None = None
    contact_friction_force_n: np.ndarray | None = None
    contact_slip_speed_m_s: np.ndarray | None = None
    contact_point_m: np.ndarray | None = None
    contact_force_n: np.ndarray | None = None
    converged: bool = True
    message: str = ""
    dt_s: float = float("nan")
    wall_time_s: float = float("nan")
    info: dict = field(default_factory=dict)

    @property
    def energy_j(self) -> np.ndarray:
        """Mechanical energy T + V at the nodes [J]."""
        return self.kinetic_j + self.potential_j

    def momenta(self, model, point_m=None) -> dict[str, np.ndarray]:
        """Whole-body momenta of the moving bodies of ``model`` at every node, world frame.

        Returns ``linear_kg_m_s`` (N+1, 3), ``angular_about_point_nms`` (about the fixed
        world point ``point_m``, default the origin), ``angular_about_com_nms`` (about the
        centre of mass) and ``com_m`` (N+1, 3); see :mod:`musclefinger.dynamics.momentum`.
        """
        lin, ang = spatial_momentum(model, self.q, self.v)
        com = centre_of_mass(model, self.q)
        point = np.zeros(3) if point_m is None else np.asarray(point_m, dtype=float)
        return {"linear_kg_m_s": lin,
                "angular_about_point_nms": ang - np.cross(point, lin),
                "angular_about_com_nms": ang - np.cross(com, lin), "com_m": com}

    def add_contact_report(self, contacts, sym) -> None:
        """Fill the ``contact_*`` fields from a :class:`~musclefinger.contact.ContactSet`
        (its :meth:`~musclefinger.contact.ContactSet.report` at every node; ``sym`` the
        model's :class:`~musclefinger.SymbolicModel`). Nothing without contacts."""
        if contacts is None or not len(contacts):
            return
        rep = contacts.report(sym, self.q, self.v)
        self.contact_names = contacts.names
        self.contact_indentation_m = rep["indentation_m"]
        self.contact_normal_force_n = rep["normal_force_n"]
        self.contact_friction_force_n = rep["friction_force_n"]
        self.contact_slip_speed_m_s = rep["slip_speed_m_s"]
        self.contact_point_m = rep["point_m"]
        self.contact_force_n = rep["force_n"]

    @property
    def steps(self) -> int:
        """Number of steps N."""
        return int(self.t_s.size - 1)

    # -- resampling ---------------------------------------------------------------------
    def take(self, nodes: np.ndarray) -> Trajectory:
        """The trajectory at the given node indices (every :data:`NODE_FIELDS` array).

        ``residual`` is kept where it has one entry per node, else dropped (None);
        ``dt_s`` and ``info`` are unchanged.
        """
        idx = np.asarray(nodes, dtype=np.intp)
        kw = {k: np.asarray(getattr(self, k))[idx].copy() for k in NODE_FIELDS
              if getattr(self, k) is not None}
        res = self.residual
        kw["residual"] = None if res is None or len(res) != self.t_s.size else res[idx].copy()
        return replace(self, **kw)

    def subsample(self, k: int) -> Trajectory:
        """Every ``k``-th node (k >= 1): ``dt_s`` times k, no per-step ``residual``."""
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
            raise ParameterError("the subsampling factor must be a whole number >= 1",
                                 field="k", value=k, valid="1, 2, 3, ...")
        out = self.take(np.arange(0, self.t_s.size, int(k)))
        return replace(out, dt_s=self.dt_s * int(k), residual=None)

    # -- disk ---------------------------------------------------------------------------
    _ARRAYS = TRAJECTORY_FIELDS

    def arrays(self) -> dict[str, np.ndarray]:
        """The array fields that are set (for ``.npz``)."""
        out = {k: np.asarray(getattr(self, k)) for k in self._ARRAYS
               if getattr(self, k) is not None}
        out["energy_j"] = self.energy_j
        out["muscle_names"] = np.array(self.muscle_names, dtype=str)
        if self.contact_names:
            out["contact_names"] = np.array(self.contact_names, dtype=str)
        return out

    def save(self, path: Path) -> Path:
        """Write ``trajectory.npz`` (atomically)."""
        meta = np.array([self.model, self.integrator, self.message], dtype=str)
        return atomic_save_npz(Path(path), meta=meta, dt_s=np.array(self.dt_s),
                               converged=np.array(self.converged), **self.arrays())

    @staticmethod
    def _check_loaded(kw: dict, path: Path) -> None:
        """Node times finite and increasing, every node array one row per node, numeric."""
        t = kw["t_s"]
        if t.ndim != 1 or t.size < 1 or not np.issubdtype(t.dtype, np.number) \
                or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise ResultError("the node times of the trajectory file are not finite and "
                              "strictly increasing", file=path, field="t_s",
                              value=f"shape {t.shape}, dtype {t.dtype}",
                              valid="a 1-D array of increasing times [s]")
        for key, arr in kw.items():
            if key in ("t_s", "balance_point_m"):
                continue
            if arr.ndim < 1 or arr.shape[0] != t.size or not np.issubdtype(arr.dtype,
                                                                          np.number):
                raise ResultError("an array of the trajectory file does not hold one row "
                                  "per node", file=path, field=key,
                                  value=f"shape {arr.shape}, dtype {arr.dtype}",
                                  valid=f"{t.size} rows of numbers (the node times t_s)")
        for key in ("q", "v"):
            if kw[key].ndim != 2 or not np.all(np.isfinite(kw[key])):
                raise ResultError("the trajectory file holds non-finite or malformed "
                                  "configurations/velocities", file=path, field=key,
                                  value=f"shape {kw[key].shape}",
                                  valid="finite numbers, one row per node")

    @classmethod
    def load(cls, path: Path) -> Trajectory:
        """Read a ``trajectory.npz`` written by :meth:`save`."""
        required = ("t_s", "q", "v", "meta")
        z = load_npz(Path(path), required)
        names = {f.name for f in fields(cls)}
        kw = {k: z[k] for k in cls._ARRAYS if k in z and k in names}
        for k in ("activation", "dl_cc_m", "v_cc_m_s", "l_mtc_m", "f_mtc_n", "kinetic_j",
                  "potential_j", "work_j"):
            if k not in kw:
                n = z["t_s"].size
                kw[k] = np.zeros((n, 0)) if k not in ("kinetic_j", "potential_j", "work_j") \
                    else np.zeros(n)
        meta = [str(x) for x in z["meta"]]
        if len(meta) < 3:
            raise ResultError("trajectory file has a malformed 'meta' entry", file=path)
        cls._check_loaded(kw, path)
        return cls(model=meta[0], integrator=meta[1], message=meta[2],
                   muscle_names=tuple(str(x) for x in z.get("muscle_names", [])),
                   contact_names=tuple(str(x) for x in z.get("contact_names", [])),
                   dt_s=float(z.get("dt_s", np.nan)),
                   converged=bool(z.get("converged", True)), **kw)
