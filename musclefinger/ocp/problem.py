"""Optimal control problems declared apart from their transcription and solver.

One job: the problem's declaration and the validation of every field.

A :class:`Problem` is data: which model and muscle set, which joint-torque actuators, the
horizon, the start, the terms (targets, final conditions, bounds) and the objective as a
weighted sum of registered terms, plus the settings of the muscle discretisation, the
initial guess and the solver. It knows nothing of the grasp: the grasp is one instance
(the bundled problem file ``grasp.toml``, see :mod:`.problem_file`). The DMOCC
transcription (:mod:`.transcription`) turns a problem into an NLP, :mod:`.solver` runs
IPOPT on it and :mod:`.verify` checks the result.

Every field is validated here, by type and range, when the object is made; names of
frames, joints and muscles are checked against the model when the problem is transcribed
(:func:`check_against_model`). Units are SI: metres, radians, seconds, newtons, N m.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..codegen import has_compiler
from ..contact.geometry import ContactPair
from ..dynamics.discrete import ELASTIC_FORMS
from ..errors import OCPError, closest
from ..model.scene import SceneObject
from ..muscles.activation_dynamics import ACTIVATION_RULES, ActivationDynamics
from ..muscles.degroote2016 import MUSCLE_MODELS
from .objectives import EXCITATION_OBJECTIVES, get_objective
from .validation import (
    AXES,
    check_bool,
    check_bool_or_auto,
    check_bounds_pair,
    check_choice,
    check_components,
    check_float,
    check_int,
    check_name,
    check_vector,
)

__all__ = [
    "Horizon", "Start", "TorqueActuator", "FrameTarget", "FinalConfiguration", "FinalRest",
    "JointBounds", "FramePathBounds", "ContactHold", "MuscleOptions", "TranscriptionOptions",
    "Guess",
    "SolverOptions", "Problem",
    "Term", "check_against_model", "IPOPT_OPTION_TYPES", "AUTO_MOMENTA_NODES", "FIT_LEVELS",
    "FIT_SWEEPS",
]

# --------------------------------------------------------------------------------------
# the parts of a problem
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Horizon:
    """The time grid: ``nodes`` time nodes ``t_n = n dt_s``, n = 0 .. nodes - 1.

    Attributes
    ----------
    nodes:
        Number of time nodes (>= 3: the discrete Euler-Lagrange equations (eq. 8) need
        one interior node).
    dt_s:
        Time step h [s].
    """

    nodes: int = 101
    dt_s: float = 5e-4

    def __post_init__(self) -> None:
        object.__setattr__(self, "nodes", check_int(self.nodes, "nodes", lo=3, owner="horizon"))
        object.__setattr__(self, "dt_s", check_float(self.dt_s, "dt_s", positive=True,
                                                owner="horizon", unit="s"))

    @property
    def duration_s(self) -> float:
        """T = (nodes - 1) dt [s]."""
        return (self.nodes - 1) * self.dt_s


@dataclass(frozen=True)
class Start:
    """The state at t = 0.

    Attributes
    ----------
    configuration:
        q(0) in Pinocchio's coordinates (nq entries; unit quaternions for spherical
        joints), or None for the model's neutral configuration.
    velocity:
        v(0) [rad/s, m/s] (nv entries), or None for rest. The start enters the discrete
        problem through the discrete Legendre transform, ``p-_0 = M(q_0) v(0)``, as in
        the forward integrator.
    """

    configuration: tuple[float, ...] | None = None
    velocity: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        for name in ("configuration", "velocity"):
            val = getattr(self, name)
            if val is not None:
                object.__setattr__(self, name, check_vector(val, name, owner="start"))


@dataclass(frozen=True)
class TorqueActuator:
    """A joint-torque (or force) actuator on every degree of freedom of one joint.

    The torque ``tau`` enters the forced discrete Euler-Lagrange equations (eq. 8) as the
    muscles do, through trapezoidal discrete forces ``f-_n = f+_n = h/2 tau_n`` (eq. 6).

    Attributes
    ----------
    joint:
        Joint name.
    lower, upper:
        Bounds per degree of freedom of the joint [N m for rotations, N for translations];
        a single number applies to every degree of freedom.
    """

    joint: str
    lower: float | tuple[float, ...] = -1.0
    upper: float | tuple[float, ...] = 1.0

    def __post_init__(self) -> None:
        owner = "torques"
        check_name(self.joint, "joint", owner)
        for name in ("lower", "upper"):
            val, where = getattr(self, name), f"{owner}.{self.joint}"
            if isinstance(val, (Sequence, np.ndarray)) and not isinstance(val, str):
                object.__setattr__(self, name, check_vector(val, name, owner=where))
            else:
                object.__setattr__(self, name, check_float(val, name, owner=where))
        lo, hi = self.lower, self.upper  # one number applies to every degree of freedom
        n = max(len(v) if isinstance(v, tuple) else 1 for v in (lo, hi))
        lo = lo if isinstance(lo, tuple) else (lo,) * n
        hi = hi if isinstance(hi, tuple) else (hi,) * n
        if len(lo) == len(hi):
            check_bounds_pair(lo, hi, f"{owner}.{self.joint}")

    def bounds(self, ndof: int) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) arrays of length ``ndof``."""
        out = []
        for name in ("lower", "upper"):
            val = getattr(self, name)
            arr = np.full(ndof, val) if isinstance(val, float) else np.asarray(val)
            if arr.size != ndof:
                raise OCPError(f"the joint has {ndof} degrees of freedom",
                               field=f"torques.{self.joint}.{name}", value=val,
                               valid=f"one number or a list of {ndof}")
            out.append(arr.astype(float))
        check_bounds_pair(tuple(out[0]), tuple(out[1]), f"torques.{self.joint}")
        return out[0], out[1]


@dataclass(frozen=True)
class FrameTarget:
    """A frame's world position at the final node inside a box (or at a point).

    Attributes
    ----------
    frame:
        Frame name (e.g. ``fingertip``).
    lower_m, upper_m:
        Box corners for the chosen components [m] (equal for a point target).
    components:
        Which world components are constrained, e.g. ``"xz"``.
    """

    frame: str
    lower_m: tuple[float, ...]
    upper_m: tuple[float, ...]
    components: str = "xyz"

    def __post_init__(self) -> None:
        owner = "target"
        check_name(self.frame, "frame", owner)
        comps = check_components(self.components, owner)
        object.__setattr__(self, "components", comps)
        n = len(comps)
        lo = check_vector(self.lower_m, "lower_m", size=n, owner=owner)
        hi = check_vector(self.upper_m, "upper_m", size=n, owner=owner)
        check_bounds_pair(lo, hi, owner, ("lower_m", "upper_m"), strict=False)
        object.__setattr__(self, "lower_m", lo)
        object.__setattr__(self, "upper_m", hi)

    @classmethod
    def point(cls, frame: str, point_m: Sequence[float], tolerance_m: float = 0.0,
              components: str = "xyz") -> FrameTarget:
        """A point target with a tolerance per component [m] (a cube of half-width)."""
        tol = check_float(tolerance_m, "tolerance_m", nonneg=True, owner="target", unit="m")
        comps = check_components(components, "target")
        p = check_vector(point_m, "point_m", size=len(comps), owner="target")
        return cls(frame, tuple(x - tol for x in p), tuple(x + tol for x in p), comps)

    @classmethod
    def box(cls, frame: str, box: Mapping[str, Sequence[float]]) -> FrameTarget:
        """From ``{"x": (lo, hi), "z": (lo, hi)}`` [m]."""
        if not isinstance(box, Mapping) or not box:
            raise OCPError("a box needs at least one axis", field="target.box_m", value=box,
                           valid="e.g. {x = [0.07, 0.076], z = [-0.046, -0.04]}")
        comps = check_components("".join(box), "target")
        lo, hi = [], []
        for axis in comps:
            pair = check_vector(box[axis], f"box_m.{axis}", size=2, owner="target")
            lo.append(pair[0])
            hi.append(pair[1])
        return cls(frame, tuple(lo), tuple(hi), comps)

    @property
    def indices(self) -> tuple[int, ...]:
        """World axes constrained (0 = x, 1 = y, 2 = z)."""
        return tuple(AXES.index(c) for c in self.components)


@dataclass(frozen=True)
class FinalConfiguration:
    """The configuration at the final node, within a tolerance.

    Imposed on the group as ``|difference(q_target, q_N)| <= tolerance`` per tangent
    component [rad or m] of the joints named (all joints when None).
    """

    configuration: tuple[float, ...]
    tolerance: float = 0.0
    joints: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "configuration", check_vector(self.configuration, "configuration",
                                                          owner="final"))
        object.__setattr__(self, "tolerance", check_float(self.tolerance, "tolerance", nonneg=True,
                                                     owner="final"))
        if self.joints is not None:
            if isinstance(self.joints, str) or not isinstance(self.joints, Sequence):
                raise OCPError("must be a list of joint names", field="final.joints",
                               value=self.joints, valid="a list of joint names")
            object.__setattr__(self, "joints", tuple(check_name(j, "joints", "final")
                                                     for j in self.joints))


@dataclass(frozen=True)
class FinalRest:
    """Zero discrete momentum at the final node, ``p+_N = 0`` (rest-to-rest)."""


@dataclass(frozen=True)
class JointBounds:
    """Joint-range bounds at every node after the first.

    ``source="model"`` takes the URDF ranges (revolute and prismatic joints directly, a
    fused spherical joint on the base by its flexion angle about y, from the middle
    revolute of the triple it was fused from); ``ranges`` adds or overrides
    ``joint -> (lo, hi)`` [rad or m].
    """

    source: str | None = "model"
    ranges: Mapping[str, tuple[float, float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        check_choice(self.source, "source", ("model", None), owner="joint_bounds")
        if not isinstance(self.ranges, Mapping):
            raise OCPError("must be a table joint -> [lo, hi]", field="joint_bounds.ranges",
                           value=self.ranges, valid="e.g. {pip = [0.0, 1.9]}")
        out = {}
        for k, v in self.ranges.items():
            pair = check_vector(v, str(k), size=2, owner="joint_bounds.ranges")
            check_bounds_pair((pair[0],), (pair[1],), f"joint_bounds.ranges.{k}")
            out[check_name(k, "ranges", "joint_bounds")] = pair
        object.__setattr__(self, "ranges", out)


@dataclass(frozen=True)
class FramePathBounds:
    """A frame's world position inside a box at every node after the first [m], or from
    ``from_s`` [s] on (a hold phase: an object's frame kept within a box while it is held).
    """

    frame: str
    lower_m: tuple[float, ...]
    upper_m: tuple[float, ...]
    components: str = "xyz"
    from_s: float = 0.0

    def __post_init__(self) -> None:
        owner = "path"
        check_name(self.frame, "frame", owner)
        object.__setattr__(self, "from_s", check_float(self.from_s, "from_s", nonneg=True,
                                                  owner=owner, unit="s"))
        comps = check_components(self.components, owner)
        object.__setattr__(self, "components", comps)
        lo = check_vector(self.lower_m, "lower_m", size=len(comps), owner=owner, allow_inf=True)
        hi = check_vector(self.upper_m, "upper_m", size=len(comps), owner=owner, allow_inf=True)
        check_bounds_pair(lo, hi, owner, ("lower_m", "upper_m"))
        object.__setattr__(self, "lower_m", lo)
        object.__setattr__(self, "upper_m", hi)

    @property
    def indices(self) -> tuple[int, ...]:
        """World axes constrained (0 = x, 1 = y, 2 = z)."""
        return tuple(AXES.index(c) for c in self.components)


@dataclass(frozen=True)
class ContactHold:
    """A contact pair held from ``from_s`` [s] on: at every step of the horizon from then,
    the pair's force at the step's midpoint (the discrete forcing that acts) has a normal
    force of at least ``min_normal_force_n`` [N] and a friction force inside the cone
    shrunk by ``friction_margin`` [-]: ``|F_f| <= (1 - friction_margin) mu_s F_n``.

    With the smooth law the friction is ``mu(v_s) F_n`` with ``mu`` rising to ``mu_s`` at
    the transition speed, so the margin keeps the contact on the stuck side of it (a slip
    below the speed where ``mu`` reaches ``(1 - margin) mu_s``).
    """

    pair: str
    from_s: float = 0.0
    min_normal_force_n: float = 0.0
    friction_margin: float = 0.0

    def __post_init__(self) -> None:
        owner = "hold"
        check_name(self.pair, "pair", owner)
        object.__setattr__(self, "from_s", check_float(self.from_s, "from_s", nonneg=True,
                                                  owner=owner, unit="s"))
        object.__setattr__(self, "min_normal_force_n", check_float(
            self.min_normal_force_n, "min_normal_force_n", nonneg=True, owner=owner, unit="N"))
        margin = check_float(self.friction_margin, "friction_margin", nonneg=True, owner=owner)
        if margin >= 1.0:
            raise OCPError("the friction margin leaves no cone", field="hold.friction_margin",
                           value=margin, valid="0 <= margin < 1")
        object.__setattr__(self, "friction_margin", margin)


Term = (FrameTarget | FinalConfiguration | FinalRest | JointBounds | FramePathBounds
        | ContactHold)


@dataclass(frozen=True)
class MuscleOptions:
    """How the muscles are discretised in the NLP.

    Attributes
    ----------
    smooth:
        The C2 Hill curves (IPOPT's exact Hessian needs them).
    rate_limit:
        ``|A(n+1) - A(n)| <= h / tau``: activations change no faster than eq. (14)'s step
        response allows (tau of each muscle).
    rule:
        The CC state between nodes. ``"trapezoid"`` is the paper's eq. (22),
        ``(dl_CC(n+1) - dl_CC(n)) / h = (v_CC(n) + v_CC(n+1)) / 2``; ``"backward_euler"``
        (the default) is ``(dl_CC(n+1) - dl_CC(n)) / h = v_CC(n+1)``. With the CC velocity
        an algebraic variable of the force balance (13) at each node, the trapezoidal rule
        propagates any perturbation of v_CC undamped and alternating in sign from node to
        node (its amplification factor is -1 however stiff the muscle), the ringing seen
        in the extensor's v_CC, and a nearly flat direction of the NLP; backward Euler is
        L-stable and couples each v_CC to its own interval only (both rules are measured
        side by side by ``scripts/bench/bench_ocp.py``). It is first order in the muscle
        state; the skeleton stays second order. The forward re-simulation uses the same
        rule, so its gap stays at round-off.
    max_shortening:
        ``None`` (the default) or a number ``c >= 1``: bound every CC velocity after the
        first node by ``v_CC >= c v_max``. Beyond ``v_max`` eq. (13) has ``f_v = 0`` and
        no unique solution; the NLP's force balance continues Hill's curve there (the
        regularisation of :func:`musclefinger.muscles.cc_state.force_balance_residual`: a CC
        whose parallel element pulls harder than its tendon shortens faster than
        ``v_max``), and an optimum may use that branch: the verification reports how far
        (``shortening_speed_ratio_max``, ``regularized_nodes``). The bundled grasp does,
        up to about twice ``v_max`` while a flexor's tendon is slack and its PEC pulls
        (the branch's damping is then all that balances the PEC); with ``c = 1.5`` its
        optimum stays within 1.5 ``v_max`` at a higher effort, and with ``c = 1.05`` IPOPT
        reports it infeasible, as it does at ``c = 1`` exactly (which leaves a slack
        muscle no interior point).
    activation_dynamics:
        ``False`` (the default): the activations are the controls. ``True``: the
        excitations are (one variable ``e_n in [A0, 1]`` per muscle and node), and the
        activations follow them by De Groote et al. (2016)'s first-order dynamics
        (:mod:`musclefinger.muscles.activation_dynamics`), one constraint
        :func:`~musclefinger.muscles.activation_dynamics.step_residual` per muscle and
        interval, by ``activation_rule``, starting at rest (``a_0 = e_0``); the rate limit
        (``rate_limit``) still bounds the activations. The forward re-simulation
        integrates the activation from the solved excitations by the same rule
        (:meth:`~musclefinger.dynamics.trajectory.ActivationSchedule.from_excitation`),
        see :mod:`.excitation`.
    activation_rule:
        The rule of one step of the activation dynamics: ``"backward_euler"`` (the
        default, L-stable) or ``"trapezoid"``
        (:data:`~musclefinger.muscles.activation_dynamics.ACTIVATION_RULES`).
    elastic:
        How the SEC and PEC enter the discrete mechanics
        (:data:`~musclefinger.dynamics.discrete.ELASTIC_FORMS`). ``"forcing"`` (the
        default), the paper's: the MTC force at the nodes as the trapezoidal discrete
        forces, the force balance (13) at every node, the CC state by ``rule``; the
        explicit tendon force makes the step stable only for ``omega h < 2`` (0.65 ms on
        the finger). ``"potential"``: the springs inside the midpoint discrete Lagrangian,
        the CC force as the interval's forcing, the force balance at every interval's
        midpoint with the interval's CC velocity ``(dl_CC(n+1) - dl_CC(n))/h = v_CC(n+1)``
        (``rule`` does not apply) and at the first node with ``v_CC(0) = 0``; stable at any
        step (:mod:`musclefinger.dynamics.discrete`, "Elastic elements"). The forward
        re-simulation uses the same form.
    model:
        The muscle model (:data:`~musclefinger.muscles.hill.MUSCLE_MODELS`):
        ``"maas2011"`` (the default), the paper's [CC] model, the muscle set as loaded;
        ``"degroote2016"``, De Groote et al. (2016)'s curves with a compliant tendon in the
        same arrangement, a [CC] set mapped muscle by muscle
        (:meth:`~musclefinger.muscles.degroote2016.DeGrooteParameters.from_hill`).
    tau_activation_s, tau_deactivation_s, activation_smoothing:
        The constants of the dynamics, ``tau_a`` and ``tau_d`` [s] and the smoothing
        ``b``, or None (the default): not set by the problem. :meth:`activation_constants`
        resolves them, each on its own: the problem's where set, else the muscle set's
        (a muscle file's ``[activation]`` table,
        :attr:`~musclefinger.muscles.path.MuscleSet.activation_dynamics`), else
        :class:`~musclefinger.muscles.activation_dynamics.ActivationDynamics`'s defaults
        (15 ms, 60 ms, 10).
    """

    smooth: bool = True
    rate_limit: bool = True
    rule: str = "backward_euler"
    max_shortening: float | None = None
    activation_dynamics: bool = False
    activation_rule: str = "backward_euler"
    tau_activation_s: float | None = None
    tau_deactivation_s: float | None = None
    activation_smoothing: float | None = None
    elastic: str = "forcing"
    model: str = "maas2011"

    def __post_init__(self) -> None:
        for name in ("smooth", "rate_limit", "activation_dynamics"):
            object.__setattr__(self, name, check_bool(getattr(self, name), name, "muscle"))
        check_choice(self.rule, "rule", ("trapezoid", "backward_euler"), owner="muscle")
        check_choice(self.elastic, "elastic", ELASTIC_FORMS, owner="muscle")
        check_choice(self.model, "model", MUSCLE_MODELS, owner="muscle")
        check_choice(self.activation_rule, "activation_rule", ACTIVATION_RULES, owner="muscle")
        for name, unit in (("tau_activation_s", "s"), ("tau_deactivation_s", "s"),
                           ("activation_smoothing", "")):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, check_float(getattr(self, name), name,
                                                      positive=True, owner="muscle",
                                                      unit=unit))
        if self.max_shortening is not None:
            c = check_float(self.max_shortening, "max_shortening", owner="muscle")
            if c < 1.0:
                raise OCPError("must be at least 1 (a multiple of v_max)",
                               field="muscle.max_shortening", value=self.max_shortening,
                               valid="a number >= 1, e.g. 1.5, or no entry for no bound")
            object.__setattr__(self, "max_shortening", c)

    def activation_constants(self, muscles=None) -> ActivationDynamics:
        """The constants of the activation dynamics (:attr:`activation_dynamics`).

        The one place of their precedence, constant by constant: the problem's
        (``tau_activation_s``, ``tau_deactivation_s``, ``activation_smoothing``, where not
        None), else those of the muscle set ``muscles``
        (:attr:`~musclefinger.muscles.path.MuscleSet.activation_dynamics`, a muscle file's
        ``[activation]`` table; none without a set), else
        :class:`~musclefinger.muscles.activation_dynamics.ActivationDynamics`'s defaults.
        """
        return ActivationDynamics(**{
            field: own if own is not None else getattr(base, field)
            for field, own, base in self._activation_sources(muscles)})

    def activation_constant_sources(self, muscles=None) -> dict[str, str]:
        """Where each constant of :meth:`activation_constants` comes from: ``"problem"``,
        ``"muscles"`` or ``"default"`` (keys the fields of ``ActivationDynamics``)."""
        return {field: "problem" if own is not None else
                "muscles" if base is not _DEFAULT_ACTIVATION else "default"
                for field, own, base in self._activation_sources(muscles)}

    def _activation_sources(self, muscles):
        base = getattr(muscles, "activation_dynamics", None) or _DEFAULT_ACTIVATION
        return (("tau_activation_s", self.tau_activation_s, base),
                ("tau_deactivation_s", self.tau_deactivation_s, base),
                ("smoothing", self.activation_smoothing, base))


_DEFAULT_ACTIVATION = ActivationDynamics()


#: With ``TranscriptionOptions(momenta="auto")`` (the default), horizons of more nodes than
#: this get the discrete momenta as variables. Up to 501 nodes the momentum form is no
#: cheaper on the grasp: per iteration 6.3 against 5.6 ms at 26 nodes, 112 against 77 ms
#: at 501 (``34f7ecb:docs/bench/ocp_momenta.json``, run beside other benchmarks, and
#: ``docs/bench/ocp.json``, run alone; an earlier pair of runs from the paper's guess: 106
#: against 91 ms, 14.6 against 15.7 s of solve at 501). At 1001 the positions-only form's
#: factorisation takes 5.6 s per iteration against 0.22 s
#: (``81d74a6:docs/bench/ocp_grasp_N1001.json``,
#: ``34f7ecb:docs/bench/ocp_grasp_momenta_scaling.json``),
#: and from IPOPT's own start (its estimate of the first multipliers) it fails or does not
#: finish its first iteration in 30 minutes unless ``constr_mult_init_max = 0`` skips the
#: estimate, where the momentum form solves from IPOPT's own start
#: (``docs/bench/ocp_large.json``).
AUTO_MOMENTA_NODES = 501


@dataclass(frozen=True)
class TranscriptionOptions:
    """How the skeleton's discrete mechanics are written as NLP constraints.

    Attributes
    ----------
    momenta:
        ``False``: the configurations alone are the skeleton's variables and the forced
        discrete Euler-Lagrange equations (eq. 8) are the constraints, one three-node
        stencil per interior node, with the start's and the final rest's discrete
        Legendre transforms as rows. ``True``: the discrete momentum ``p_n`` of every
        node is a variable too, and the constraints are the two discrete Legendre
        transforms of every step, ``p_n = -D1 L_d(q_n, q_{n+1}) - h/2 (Q_n + tau_n)`` and
        ``p_{n+1} = D2 L_d(q_n, q_{n+1}) + h/2 (Q_{n+1} + tau_{n+1})`` (eq. 8 is their
        difference at each node, so the solutions are the same); the start momentum and
        final rest become bounds on ``p_0`` and ``p_N``. (In the NLP the second transform
        is written as the momentum balance, its difference with the first, see
        :mod:`.transcription`.) The rows are then first differences: the constraint
        Jacobian's condition number grows as N rather than N^2 (3.5 against 15.3 times
        from 26 to 101 nodes on the grasp, ``tests/ocp/test_momenta.py``), and on the grasp at
        N = 1001 IPOPT + MUMPS takes 0.22 s per iteration instead of 5.6 s (100 iterations
        instead of 371, the same optimum; ``34f7ecb:docs/bench/ocp_grasp_momenta_scaling.json``).
        It costs nv more variables and rows per node (per iteration 25 against 18 ms at
        101 nodes, 112 against 77 ms at 501 in the batteries' runs, the momentum one
        beside other jobs), and iteration counts move as any change of the NLP moves them
        (``34f7ecb:docs/bench/ocp_momenta.json``). ``"auto"`` (the default): ``True`` for
        horizons of more than :data:`AUTO_MOMENTA_NODES` nodes, else ``False``, so every
        problem of up to 501 nodes (the paper's experiments, the default and quick
        benchmark batteries) keeps the positions-only form, and long horizons get the
        form whose cost per iteration stays linear in N. (The stage functions differ
        between the forms, so a first build on either side of the threshold compiles its
        own.) :meth:`uses_momenta` resolves it; a solve's
        ``summary.json`` records the form used as ``momenta_variables``.
    """

    momenta: bool | str = "auto"

    def __post_init__(self) -> None:
        object.__setattr__(self, "momenta",
                           check_bool_or_auto(self.momenta, "momenta", "transcription"))

    def uses_momenta(self, nodes: int) -> bool:
        """Whether a horizon of ``nodes`` nodes gets the momenta as variables."""
        if self.momenta == "auto":
            return int(nodes) > AUTO_MOMENTA_NODES
        return bool(self.momenta)


@dataclass(frozen=True)
class Guess:
    """The initial guess of the NLP.

    Attributes
    ----------
    kind:
        ``"forward"``: a forward simulation with the variational integrator at constant
        controls (as in the paper); ``"interpolate"``: the geodesic from the start to the
        final configuration term (muscles in isometric equilibrium); ``"auto"``:
        ``interpolate`` where a final configuration is given, else ``forward``; or the path
        of a previous ``solution.npz``, resampled onto the nodes.
    activation:
        Constant activations of the forward guess per muscle, in the muscle set's order,
        or a table ``muscle -> A``; None: every muscle at its A0.
    torque:
        Constant torques of the forward guess per actuated degree of freedom [N m, N]; None:
        zero.
    fit:
        Choose the forward guess's constant activations instead of taking them as given:
        starting from ``activation``, a coordinate search over each muscle's level on the
        ladder :data:`FIT_LEVELS` (clipped to its A0) keeps the levels whose forward run
        violates the problem's terms least (the summed violation of the target, path-bound,
        final-configuration, final-rest and joint-bound rows at the guess, in the rows'
        scaled units; in the momentum form final rest is a variable bound, not a row),
        ties broken by the target rows' distance from their boxes' centres
        (:meth:`musclefinger.ocp.DMOCC.initial_guess`). One forward run per level tried (a
        few dozen: 0.5-1.3 s over the benchmark battery, 0.6 s for the grasp at 101 nodes). A
        forward guess of a problem with muscles only. It changes the start, so it may change
        the local optimum found. The paper's guess (every flexor fully active) overshoots the
        grasp's box and drives the DIP past its bound; a fitted guess starts inside the joint
        bounds and at or near the target (``0376b3e:docs/bench/ocp_guess_fit.json``). False by
        default here; the grasp (:func:`~musclefinger.ocp.grasp.grasp_problem`, ``grasp.toml``)
        has it, with the objective scaled at the guess
        (:attr:`SolverOptions.objective_scaling`): the benchmark battery's fastest setting
        (``docs/bench/ocp.json``).
    """

    kind: str = "auto"
    activation: tuple[float, ...] | Mapping[str, float] | None = None
    torque: tuple[float, ...] | None = None
    fit: bool = False

    def __post_init__(self) -> None:
        if isinstance(self.kind, Path):
            object.__setattr__(self, "kind", str(self.kind))
        if not isinstance(self.kind, str) or not self.kind:
            raise OCPError("must be 'forward', 'interpolate', 'auto' or a solution.npz path",
                           field="guess.kind", value=self.kind,
                           valid="'forward', 'interpolate', 'auto' or a path")
        if self.kind not in ("forward", "interpolate", "auto") and not self.kind.endswith(".npz"):
            hint = closest(self.kind, ("forward", "interpolate", "auto"))
            raise OCPError("is neither a guess kind nor a .npz file", field="guess.kind",
                           value=self.kind, valid="'forward', 'interpolate', 'auto' or a "
                           "path ending in .npz", hint=f"did you mean {hint!r}?" if hint else None)
        act = self.activation
        if isinstance(act, Mapping):
            out = {}
            for k, v in act.items():
                a = check_float(v, str(k), owner="guess.activation")
                if not 0.0 <= a <= 1.0:
                    raise OCPError("an activation lies in [A0, 1]", field=f"guess.activation.{k}",
                                   value=v, valid="0 <= A <= 1")
                out[check_name(k, "activation", "guess")] = a
            object.__setattr__(self, "activation", out)
        elif act is not None:
            vec = check_vector(act, "activation", owner="guess")
            bad = [a for a in vec if not 0.0 <= a <= 1.0]
            if bad:
                raise OCPError("an activation lies in [A0, 1]", field="guess.activation",
                               value=bad[0], valid="0 <= A <= 1")
            object.__setattr__(self, "activation", vec)
        if self.torque is not None:
            object.__setattr__(self, "torque", check_vector(self.torque, "torque", owner="guess"))
        object.__setattr__(self, "fit", check_bool(self.fit, "fit", owner="guess"))
        if self.fit and self.kind not in ("forward", "auto"):
            raise OCPError("only a forward guess is fitted", field="guess.fit", value=True,
                           valid=f"false, or guess.kind 'forward' (not {self.kind!r})")


#: The activation levels :attr:`Guess.fit` tries for each muscle (each clipped to the
#: muscle's A0) [-].
FIT_LEVELS = (0.0, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0)
#: At most this many sweeps over the muscles in :attr:`Guess.fit`'s coordinate search.
FIT_SWEEPS = 4


#: IPOPT options a problem may set, with their value type (misspelt names are refused
#: before IPOPT starts, with a suggestion).
IPOPT_OPTION_TYPES: dict[str, type] = {
    "tol": float, "acceptable_tol": float, "acceptable_iter": int, "constr_viol_tol": float,
    "dual_inf_tol": float, "compl_inf_tol": float, "max_iter": int, "max_cpu_time": float,
    "max_wall_time": float, "mu_strategy": str, "mu_init": float, "mu_oracle": str,
    "linear_solver": str, "hessian_approximation": str, "limited_memory_max_history": int,
    "nlp_scaling_method": str, "obj_scaling_factor": float, "bound_push": float,
    "bound_frac": float, "bound_relax_factor": float, "warm_start_init_point": str,
    "warm_start_bound_push": float, "warm_start_mult_bound_push": float,
    "print_level": int, "print_frequency_iter": int, "derivative_test": str,
    "expect_infeasible_problem": str, "start_with_resto": str, "fixed_variable_treatment": str,
    "honor_original_bounds": str, "check_derivatives_for_naninf": str, "mumps_mem_percent": int,
    "mumps_pivtol": float, "mumps_pivtolmax": float, "mumps_pivot_order": int,
    "mumps_scaling": int, "mumps_permuting_scaling": int, "ma57_automatic_scaling": str,
    "mu_linear_decrease_factor": float, "mu_superlinear_decrease_power": float, "alpha_for_y": str,
    "recalc_y": str, "max_soc": int, "watchdog_shortened_iter_trigger": int,
    "accept_every_trial_step": str, "limited_memory_initialization": str,
    "nlp_scaling_max_gradient": float, "adaptive_mu_globalization": str,
    "hessian_constant": str, "jac_c_constant": str, "jac_d_constant": str,
    "least_square_init_primal": str, "least_square_init_duals": str,
    "perturb_always_cd": str, "jacobian_regularization_value": float,
    "jacobian_regularization_exponent": float, "constr_mult_init_max": float,
    "bound_mult_init_method": str, "bound_mult_init_val": float, "neg_curv_test_tol": float,
}


@dataclass(frozen=True)
class SolverOptions:
    """Settings of the NLP solver.

    Attributes
    ----------
    max_iter, tol, print_level:
        IPOPT's iteration limit, tolerance and verbosity (0 .. 12).
    hessian:
        ``"exact"``: IPOPT with the exact Lagrangian Hessian; ``"gauss-newton"``: the
        objective's Hessian only (positive semidefinite; robust far from the solution,
        linear convergence near it); ``"hybrid"``: Gauss-Newton iterations to
        ``hybrid_tol``, then the exact Hessian from there (IPOPT warm-started with the
        iterate and its multipliers). ``exact`` is the default: on the grasp the
        Gauss-Newton phase converges too slowly to pay off (``docs/bench/``).
    hybrid_tol:
        Where ``hybrid`` switches to the exact Hessian (IPOPT's overall tolerance).
    objective_scaling:
        How IPOPT sees the objective (its ``obj_scaling_factor``): a positive number (the
        factor itself; 1 leaves the weighted objective as it is), or ``"guess"``: the
        factor ``objective_scaling_target / |J(x0)|``, so that the objective IPOPT works
        on has the magnitude ``objective_scaling_target`` at the initial guess, whatever
        the terms' nominal scales. The barrier terms of the interior-point method (``mu``
        times the logarithms of the bound distances) are absolute, so an objective much
        smaller than they are leaves the first barrier problems dominated by the bounds.
        An ``obj_scaling_factor`` in ``ipopt`` overrides it.
    objective_scaling_target:
        The magnitude of the scaled objective at the guess for ``"guess"``.
    compile:
        Compile the per-iteration functions to C (cached on disk): ``True``, ``False`` or
        ``"auto"`` (when a C compiler is present).
    solver:
        ``"ipopt"`` (with MUMPS), the only one so far: a structure-exploiting solver
        (e.g. fatrop, which CasADi's wheel carries) needs the NLP in its stage form and is
        not wired yet, so it is refused rather than silently replaced by IPOPT.
    ipopt:
        Further IPOPT options by name (checked against :data:`IPOPT_OPTION_TYPES`).
    """

    max_iter: int = 1000
    tol: float = 1e-9
    print_level: int = 0
    hessian: str = "exact"
    hybrid_tol: float = 1e-3
    objective_scaling: float | str = 1.0
    objective_scaling_target: float = 1.0
    compile: bool | str = "auto"
    solver: str = "ipopt"
    ipopt: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        o = "solver"
        object.__setattr__(self, "max_iter", check_int(self.max_iter, "max_iter", lo=0, owner=o))
        object.__setattr__(self, "tol", check_float(self.tol, "tol", positive=True, owner=o))
        object.__setattr__(self, "hybrid_tol", check_float(self.hybrid_tol, "hybrid_tol",
                                                      positive=True, owner=o))
        if self.objective_scaling != "guess":
            if isinstance(self.objective_scaling, str):
                raise OCPError("must be a positive number or 'guess'",
                               field="solver.objective_scaling", value=self.objective_scaling,
                               valid="a number > 0 or 'guess'")
            object.__setattr__(self, "objective_scaling", check_float(
                self.objective_scaling, "objective_scaling", positive=True, owner=o))
        object.__setattr__(self, "objective_scaling_target", check_float(
            self.objective_scaling_target, "objective_scaling_target", positive=True,
            owner=o))
        pl = check_int(self.print_level, "print_level", lo=0, owner=o)
        if pl > 12:
            raise OCPError("IPOPT's print level is 0 .. 12", field="solver.print_level",
                           value=pl, valid="0 .. 12")
        object.__setattr__(self, "print_level", pl)
        check_choice(self.hessian, "hessian", ("exact", "gauss-newton", "hybrid"), owner=o)
        check_choice(self.compile, "compile", (True, False, "auto"), owner=o)
        check_choice(self.solver, "solver", ("ipopt",), owner=o)
        if not isinstance(self.ipopt, Mapping):
            raise OCPError("must be a table of IPOPT options", field="solver.ipopt",
                           value=self.ipopt, valid="e.g. {mu_strategy = 'adaptive'}")
        opts = {}
        for k, v in self.ipopt.items():
            key = str(k).removeprefix("ipopt.")
            typ = IPOPT_OPTION_TYPES.get(key)
            if typ is None:
                hint = closest(key, IPOPT_OPTION_TYPES)
                raise OCPError("is not an IPOPT option this package passes on",
                               field=f"solver.ipopt.{key}", value=v,
                               valid="one of IPOPT's options (see IPOPT_OPTION_TYPES)",
                               hint=f"did you mean {hint!r}?" if hint else None)
            if typ is float:
                v = check_float(v, key, owner="solver.ipopt")
            elif typ is int:
                v = check_int(v, key, owner="solver.ipopt")
            elif not isinstance(v, str):
                raise OCPError("must be a string", field=f"solver.ipopt.{key}", value=v,
                               valid="a string option value")
            opts[key] = v
        object.__setattr__(self, "ipopt", opts)

    def compiles(self) -> bool:
        """Whether the forward runs of a problem (guess, re-simulation) use compiled steps.

        As the problem's own functions: compiled unless :attr:`compile` is False or there
        is no C compiler (the integrator's step functions are cached on disk the same way).
        """
        return self.compile is not False and has_compiler()


@dataclass(frozen=True)
class Problem:
    """An optimal control problem: model, actuators, horizon, start, terms, objective.

    Attributes
    ----------
    model:
        A bundled model name (``finger``, ``arm``, ...), a URDF path, or a robot name.
    muscles:
        The muscle set: a bundled name, a muscle-set TOML path, or None for none.
    passive:
        Passive joint properties (:mod:`musclefinger.passive`): None keeps the muscle
        set's own (the ``[[passive]]`` tables of its file, if any); ``"none"`` removes
        them; otherwise a passive file, a muscle file with ``[[passive]]`` tables, or a
        bundled name (``"finger"``: ``finger_passive.toml``, off by default for the
        paper's finger; ``"kamper2002"``: the published set for ``finger`` and
        ``index7``, no model's default), read by :func:`musclefinger.load_passive`.
    torques:
        Joint-torque actuators (alone, for torque-driven models, or beside muscles as
        reserve actuators).
    horizon, start:
        The time grid and the state at t = 0.
    terms:
        Targets, final conditions and bounds (:data:`Term`).
    objective:
        Weights of registered objective terms (:mod:`.objectives`), e.g.
        ``{"forces": 1.0, "activations": 0.01}``. Each term's integral is divided by its
        nominal scale (``Objective.scale``) and by the duration, so the weights are
        dimensionless and the scaled objective is of order one.
    muscle, transcription, guess, solver:
        Muscle discretisation, the skeleton's constraints (:class:`TranscriptionOptions`),
        initial guess, solver settings.
    name:
        A label for results.
    source:
        The problem file it was read from, if any (relative paths in the problem are
        resolved against its folder).
    locked:
        Joints of the model welded at given values, joint name -> value [rad or m] (a
        tuple of ``nq`` numbers for a joint with more than one coordinate); empty: none.
        The problem is posed on the model with these joints locked
        (:mod:`musclefinger.model.locking`): its configurations (start, final) are the free
        joints' only, and muscles that cross no free joint are left out of its set.
    objects:
        Free objects (:class:`~musclefinger.model.SceneObject`) added to the model
        (:func:`~musclefinger.model.add_objects`), each on a free-flyer joint and with a
        body frame of its name; the start's configuration and velocity then include
        theirs (the neutral configuration puts them at their initial poses).
    contacts:
        Contact pairs (:class:`~musclefinger.contact.ContactPair`) between frames of the
        model and its objects: their forces are the discrete forcing of every interval of
        the DEL constraints (:mod:`musclefinger.dynamics.discrete`, "Contact").
    gravity_m_s2:
        The gravity vector (world frame) [m/s^2], e.g. ``(0, 0, 0)`` for a movement
        without gravity; None: the model's.
    """

    model: str = "finger"
    muscles: str | None = None
    passive: str | None = None
    torques: tuple[TorqueActuator, ...] = ()
    horizon: Horizon = field(default_factory=Horizon)
    start: Start = field(default_factory=Start)
    terms: tuple[Term, ...] = ()
    objective: Mapping[str, float] = field(default_factory=lambda: {"forces": 1.0})
    muscle: MuscleOptions = field(default_factory=MuscleOptions)
    transcription: TranscriptionOptions = field(default_factory=TranscriptionOptions)
    guess: Guess = field(default_factory=Guess)
    solver: SolverOptions = field(default_factory=SolverOptions)
    name: str = "problem"
    source: str | None = None
    locked: Mapping[str, float | tuple[float, ...]] = field(default_factory=dict)
    objects: tuple[SceneObject, ...] = ()
    contacts: tuple[ContactPair, ...] = ()
    gravity_m_s2: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if isinstance(self.model, Path):
            object.__setattr__(self, "model", str(self.model))
        check_name(self.model, "model")
        if self.muscles is not None:
            if isinstance(self.muscles, Path):
                object.__setattr__(self, "muscles", str(self.muscles))
            check_name(self.muscles, "muscles")
        if self.passive is not None:
            if isinstance(self.passive, Path):
                object.__setattr__(self, "passive", str(self.passive))
            check_name(self.passive, "passive")
            if self.muscles is None:
                raise OCPError("passive joint properties act with a muscle set",
                               field="passive", value=self.passive,
                               valid="a muscle set (muscles = ...) or no passive entry")
        for name, typ in (("horizon", Horizon), ("start", Start), ("muscle", MuscleOptions),
                          ("transcription", TranscriptionOptions), ("guess", Guess),
                          ("solver", SolverOptions)):
            if not isinstance(getattr(self, name), typ):
                raise OCPError(f"must be a {typ.__name__}", field=name,
                               value=type(getattr(self, name)).__name__, valid=typ.__name__)
        torques = tuple(self.torques)
        seen = set()
        for t in torques:
            if not isinstance(t, TorqueActuator):
                raise OCPError("must be TorqueActuator objects", field="torques",
                               value=type(t).__name__, valid="TorqueActuator(joint, lo, hi)")
            if t.joint in seen:
                raise OCPError("two actuators on one joint", field="torques", value=t.joint,
                               valid="one actuator per joint")
            seen.add(t.joint)
        object.__setattr__(self, "torques", torques)
        terms = tuple(self.terms)
        term_types = (FrameTarget, FinalConfiguration, FinalRest, JointBounds,
                      FramePathBounds, ContactHold)
        for t in terms:
            if not isinstance(t, term_types):
                raise OCPError("is not a problem term", field="terms", value=type(t).__name__,
                               valid=", ".join(c.__name__ for c in term_types))
        # kinds in a fixed order (the transcription takes each kind apart, so their order
        # carries no meaning); within a kind the order is kept
        terms = tuple(sorted(terms, key=lambda t: term_types.index(type(t))))
        for typ in (FinalConfiguration, FinalRest, JointBounds):
            if sum(isinstance(t, typ) for t in terms) > 1:
                raise OCPError(f"at most one {typ.__name__} term", field="terms",
                               value=typ.__name__, valid="one")
        object.__setattr__(self, "terms", terms)
        if self.muscles is None and not torques:
            raise OCPError("the problem has no actuators", field="muscles/torques",
                           value=None, valid="a muscle set, torque actuators, or both")
        if not isinstance(self.objective, Mapping) or not self.objective:
            raise OCPError("needs at least one weighted term", field="objective",
                           value=self.objective, valid="e.g. {forces = 1.0}")
        obj = {}
        for k, v in self.objective.items():
            get_objective(k)  # unknown names fail with a suggestion
            obj[str(k)] = check_float(v, str(k), nonneg=True, owner="objective")
        if not any(w > 0 for w in obj.values()):
            raise OCPError("every weight is zero", field="objective", value=obj,
                           valid="at least one positive weight")
        for k in EXCITATION_OBJECTIVES:
            if obj.get(k, 0.0) > 0 and not self.muscle.activation_dynamics:
                raise OCPError("an excitation objective needs the excitations as controls",
                               field=f"objective.{k}", value=obj[k],
                               valid="muscle.activation_dynamics = true, or an activation "
                                     "term (e.g. 'activations')")
        object.__setattr__(self, "objective", obj)
        check_name(self.name, "name")
        object.__setattr__(self, "locked", _locked(self.locked))
        for name, typ in (("objects", SceneObject), ("contacts", ContactPair)):
            items = getattr(self, name)
            if not isinstance(items, (list, tuple)):
                raise OCPError(f"must be a sequence of {typ.__name__} objects", field=name,
                               value=type(items).__name__, valid=f"({typ.__name__}(...), ...)")
            items = tuple(items)
            for item in items:
                if not isinstance(item, typ):
                    raise OCPError(f"must be {typ.__name__} objects", field=name,
                                   value=type(item).__name__, valid=f"{typ.__name__}(...)")
            object.__setattr__(self, name, items)
        if self.gravity_m_s2 is not None:
            object.__setattr__(self, "gravity_m_s2",
                               check_vector(self.gravity_m_s2, "gravity_m_s2", size=3,
                                       owner="model"))
        names = [o.name for o in self.objects]
        if len(set(names)) != len(names):
            raise OCPError("two objects have the same name", field="objects", value=names,
                           valid="distinct names")

    # -- conveniences ------------------------------------------------------------------
    def terms_of(self, typ: type) -> tuple:
        """The terms of one kind."""
        return tuple(t for t in self.terms if isinstance(t, typ))

    @property
    def final_rest(self) -> bool:
        """Whether the problem ends at rest."""
        return bool(self.terms_of(FinalRest))

    @property
    def guess_kind(self) -> str:
        """The guess's kind with ``"auto"`` resolved: ``"interpolate"`` where a final
        configuration is given, else ``"forward"`` (or a ``solution.npz`` path)."""
        kind = self.guess.kind
        if kind == "auto":
            return "interpolate" if self.terms_of(FinalConfiguration) else "forward"
        return kind

    def replace(self, **changes: Any) -> Problem:
        """A copy with fields replaced (unknown names refused with a suggestion)."""
        names = {f.name for f in fields(self)}
        for k in changes:
            if k not in names:
                hint = closest(k, names)
                raise OCPError("is not a field of Problem", field=k, value=changes[k],
                               valid=", ".join(sorted(names)),
                               hint=f"did you mean {hint!r}?" if hint else None)
        return replace(self, **changes)


def _locked(value: Any) -> dict[str, float | tuple[float, ...]]:
    """``Problem.locked`` checked for types (names are checked by the model)."""
    if not isinstance(value, Mapping):
        raise OCPError("must be a table joint -> value", field="locked", value=value,
                       valid="{joint: value [rad or m], ...}")
    out: dict[str, float | tuple[float, ...]] = {}
    for k, v in value.items():
        check_name(k, str(k), owner="locked")
        if isinstance(v, (list, tuple)):
            if not v:
                raise OCPError("must be a number or a non-empty list of numbers",
                               field=f"locked.{k}", value=list(v),
                               valid="a finite number [rad or m], or nq numbers")
            out[k] = tuple(check_float(x, str(k), owner="locked") for x in v)
        else:
            out[k] = check_float(v, str(k), owner="locked")
    return out


def check_against_model(problem: Problem, model, muscles) -> None:
    """Check the problem's names and sizes against a loaded model and muscle set."""
    src = problem.source
    held = {k: tuple(v) if isinstance(v, tuple) else (v,) for k, v in problem.locked.items()}
    have = {k: tuple(v) for k, v in getattr(model, "locked_joints", {}).items()}
    if held != have:
        raise OCPError("the model's locked joints are not the problem's", file=src,
                       field="model.locked", value=sorted(have),
                       valid="the model loaded with the problem's locked joints: "
                       + (", ".join(sorted(held)) or "none"),
                       hint="load it with load_problem_models(problem)")
    if problem.gravity_m_s2 is not None and not np.array_equal(
            np.asarray(problem.gravity_m_s2), np.asarray(model.gravity)):
        raise OCPError("the model's gravity is not the problem's", file=src,
                       field="model.gravity_m_s2", value=list(model.gravity),
                       valid=f"the model with gravity {list(problem.gravity_m_s2)} m/s^2",
                       hint="load it with load_problem_models(problem)")
    have_objects = tuple(getattr(model, "objects", ()))
    if have_objects != problem.objects:  # equal objects, in order, the model's last joints
        raise OCPError("the model's objects are not the problem's", file=src, field="objects",
                       value=[o.name for o in have_objects],
                       valid="the model with the problem's objects added: "
                       + (", ".join(o.name for o in problem.objects) or "none"),
                       hint="load it with load_problem_models(problem)")
    joints = set(model.joint_names)
    frames = set(model.frame_names)
    for i, p in enumerate(problem.contacts):
        for part, frame in (("sphere", p.sphere.frame), ("other", p.other.frame)):
            if frame is not None and frame not in frames:
                hint = closest(frame, frames)
                raise OCPError("the model has no such frame", file=src,
                               field=f"contact[{i}].{part}.frame", value=frame,
                               valid="a frame of the model or of an object",
                               hint=f"did you mean {hint!r}?" if hint else None)
    for i, t in enumerate(problem.torques):
        if t.joint not in joints:
            hint = closest(t.joint, joints)
            raise OCPError("the model has no such joint", file=src, field=f"torque[{i}].joint",
                           value=t.joint, valid=", ".join(sorted(joints)),
                           hint=f"did you mean {hint!r}?" if hint else None)
    for t in problem.terms:
        frame = getattr(t, "frame", None)
        if frame is not None and frame not in frames:
            hint = closest(frame, frames)
            kind = "target" if isinstance(t, FrameTarget) else "path"
            index = problem.terms_of(type(t)).index(t)
            raise OCPError("the model has no such frame", file=src,
                           field=f"{kind}[{index}].frame", value=frame,
                           valid="a frame of the model",
                           hint=f"did you mean {hint!r}?" if hint else None)
        if isinstance(t, JointBounds):
            for j in t.ranges:
                if j not in joints:
                    hint = closest(j, joints)
                    raise OCPError("the model has no such joint", file=src,
                                   field="joint_bounds.ranges", value=j,
                                   valid=", ".join(sorted(joints)),
                                   hint=f"did you mean {hint!r}?" if hint else None)
        if isinstance(t, FinalConfiguration):
            if len(t.configuration) != model.nq:
                raise OCPError(f"the model has nq = {model.nq}", file=src,
                               field="final.configuration", value=len(t.configuration),
                               valid=f"{model.nq} numbers")
            for j in t.joints or ():
                if j not in joints:
                    raise OCPError("the model has no such joint", file=src,
                                   field="final.joints", value=j,
                                   valid=", ".join(sorted(joints)))
    pairs = [c.name for c in problem.contacts]
    for i, t in enumerate(problem.terms_of(ContactHold)):
        if t.pair not in pairs:
            hint = closest(t.pair, pairs)
            raise OCPError("the problem has no such contact pair", file=src,
                           field=f"hold[{i}].pair", value=t.pair,
                           valid=", ".join(pairs) or "a [[contact]] table first",
                           hint=f"did you mean {hint!r}?" if hint else None)
    for kind, t in ([("path", t) for t in problem.terms_of(FramePathBounds)]
                    + [("hold", t) for t in problem.terms_of(ContactHold)]):
        if t.from_s > problem.horizon.duration_s * (1 + 1e-12):
            i = problem.terms_of(type(t)).index(t)
            raise OCPError(f"the {kind} term starts after the horizon", file=src,
                           field=f"{kind}[{i}].from_s", value=t.from_s,
                           valid=f"at most T = {problem.horizon.duration_s:g} s")
    st = problem.start
    if st.configuration is not None and len(st.configuration) != model.nq:
        raise OCPError(f"the model has nq = {model.nq}", file=src, field="start.configuration",
                       value=len(st.configuration), valid=f"{model.nq} numbers")
    if st.velocity is not None and len(st.velocity) != model.nv:
        raise OCPError(f"the model has nv = {model.nv}", file=src, field="start.velocity",
                       value=len(st.velocity), valid=f"{model.nv} numbers")
    nm = len(muscles) if muscles is not None else 0
    act = problem.guess.activation
    if isinstance(act, tuple) and len(act) != nm:
        raise OCPError(f"the muscle set has {nm} muscles", file=src, field="guess.activation",
                       value=list(act), valid=f"{nm} activations")
    if isinstance(act, dict):
        names = set(muscles.names) if nm else set()
        for k in act:
            if k not in names:
                hint = closest(k, names)
                raise OCPError("the muscle set has no such muscle", file=src,
                               field=f"guess.activation.{k}", value=k,
                               valid=", ".join(sorted(names)),
                               hint=f"did you mean {hint!r}?" if hint else None)
    if nm == 0:
        for k, w in problem.objective.items():
            if w > 0 and k in ("forces", "activations", "stress", "weighted",
                               "activations_cubed", "metabolic", *EXCITATION_OBJECTIVES):
                raise OCPError("the objective weighs muscle terms but the problem has no "
                               "muscles", file=src, field=f"objective.{k}", value=w,
                               valid="torque terms (e.g. 'torques') for a torque-driven problem")
