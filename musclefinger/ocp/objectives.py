"""Objectives of the DMOCC problem: a registry of integrands, integrated by the trapezoidal rule.

An objective is ``J = int_0^T phi(node) dt``, evaluated on the discrete trajectory as
``h sum_n w_n phi(node_n)`` with trapezoidal weights ``w_0 = w_N = 1/2``, else 1. The
integrand ``phi`` receives a :class:`Node` of CasADi expressions (configuration, muscle
states, activations, muscle forces) and returns a scalar expression.

Built in (the paper's eq. 24 and the alternatives its authors name as next steps):

==============  ===================================================  ==========
name            integrand                                            unit
==============  ===================================================  ==========
``forces``      sum of squared muscle forces F_MTC^2 (eq. 24)         N^2
``activations`` sum of squared activations A^2                        1
``stress``      sum of squared muscle stresses (F_MTC / pcsa)^2       Pa^2
``weighted``    forces/F_im^2 + activations, an equal-weight sum of   1
                the normalised terms (build others with
                :func:`weighted`)
``torques``     sum of squared joint torques of the torque actuators  N^2 m^2
==============  ===================================================  ==========

Each objective has a nominal scale (:attr:`Objective.scale`, a function of the
:class:`Scales` of the problem): the value of its integrand at a typical state (e.g.
``sum F_im^2`` for the forces, the number of muscles for the activations, the squared
torque bounds for the torques). A problem's objective ``sum_k w_k int phi_k dt`` is solved
as ``sum_k w_k int phi_k dt / (T scale_k)``, so weights are dimensionless and the scaled
objective is of order one, the same for any initial guess.

Users add their own with :func:`register_objective`, e.g.::

    register_objective("flexor_forces", lambda n: n.f_mtc_n[0]**2 + n.f_mtc_n[1]**2)

Objectives of rates (derivatives in time) need consecutive nodes: an objective with
``span = s > 1`` receives a :class:`Window` of ``s`` consecutive nodes and the step h, and is
summed over the ``N + 2 - s`` windows of the horizon as ``h sum_n phi(window_n)`` (each
window standing for the interval around its centre). Built in, beside the node terms:

======================  ===============================================  ==============
name                    integrand                                        unit
======================  ===============================================  ==============
``activations_cubed``   sum of cubed activations A^3                      1
``metabolic``           muscle energy rate, heat plus positive work       W
                        (:func:`metabolic_rate`)
``jerk``                squared fingertip jerk, third differences of its  m^2 s^-6
                        world position over 4 nodes (span 4)
``torque_change``       squared rate of the joint torques of muscles and  N^2 m^2 s^-2
                        actuators, first differences (span 2)
======================  ===============================================  ==============

``jerk`` is the minimum-jerk model of hand paths (Flash & Hogan 1985) on the fingertip;
``torque_change`` the minimum torque-change model (Uno, Kawato & Suzuki 1989) on the
generalised forces the muscles (and actuators) exert on the joints.

With the excitations as the controls (``MuscleOptions(activation_dynamics=True)``, the
activations following them by first-order dynamics) every term above keeps meaning what it
says (``activations`` squares the activations, ``metabolic`` is linear in them), and the
effort can be put on the neural controls instead (:data:`EXCITATION_OBJECTIVES`; a problem
without activation dynamics refuses them):

======================  ===============================================  ==========
name                    integrand                                        unit
======================  ===============================================  ==========
``excitations``         sum of squared excitations e^2                    1
``excitations_cubed``   sum of cubed excitations e^3                      1
======================  ===============================================  ==========
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..errors import OCPError, ParameterError, UnknownNameError

__all__ = ["Node", "Window", "Scales", "Objective", "register_objective",
           "unregister_objective", "get_objective", "objective_names", "weighted",
           "metabolic_rate", "frame_jerk", "MUSCLE_DENSITY_KG_M3",
           "ACTIVATION_MAINTENANCE_W_KG", "HILL_A_OVER_F0", "V_MAX_OPTIMAL_LENGTHS_S",
           "EXCITATION_OBJECTIVES"]


@dataclass(frozen=True)
class Node:
    """CasADi expressions at one node, handed to an objective's integrand.

    Attributes
    ----------
    q:
        Configuration (nq).
    dl_cc_m, v_cc_m_s, act, f_mtc_n:
        Per muscle: CC elongation [m], CC velocity [m/s], activation [-], MTC force [N].
    f_im_n, pcsa_m2:
        Per muscle constants: maximal isometric force [N], cross-section [m^2].
    tau:
        Torques of the torque actuators, per actuated degree of freedom [N m or N]
        (empty without torque actuators).
    joint_torque:
        The generalised forces of the muscles and actuators on the joints, per degree of
        freedom (nv) [N m or N].
    v_max_m_s:
        Per muscle constant: the maximal shortening velocity of the CC [m/s] (negative).
    frame_position:
        ``frame name -> its world position (3) [m]`` at this node.
    exc:
        Per muscle: the excitation [-] where the excitations are the controls
        (``MuscleOptions.activation_dynamics``); None otherwise.
    """

    q: Any
    dl_cc_m: Any
    v_cc_m_s: Any
    act: Any
    f_mtc_n: Any
    f_im_n: Any
    pcsa_m2: Any
    tau: Any = None
    joint_torque: Any = None
    v_max_m_s: Any = None
    frame_position: Callable[[str], Any] | None = None
    exc: Any = None


@dataclass(frozen=True)
class Window:
    """Consecutive nodes ``nodes[0] .. nodes[span - 1]`` and the step ``h`` [s], handed to
    an objective of ``span > 1``."""

    nodes: tuple[Node, ...]
    h: Any


@dataclass(frozen=True)
class Scales:
    """Constants from which objectives take their nominal scale.

    Attributes
    ----------
    f_im_n, pcsa_m2:
        Per muscle: maximal isometric force [N] and cross-section [m^2].
    tau_max:
        Per actuated degree of freedom: the larger absolute torque bound [N m or N].
    v_max_m_s:
        Per muscle: the maximal shortening velocity [m/s].
    duration_s:
        The horizon T [s].
    torque_n_m:
        The problem's generalised-force scale [N m] (gravity, the muscles' reach and the
        torque bounds; :func:`~.transcription.ocp_force_scale`).
    frame_reach_m:
        ``frame name -> its distance from the root of its chain at the neutral
        configuration [m]``.
    """

    f_im_n: Any
    pcsa_m2: Any
    tau_max: Any
    v_max_m_s: Any = None
    duration_s: float = 1.0
    torque_n_m: float = 1.0
    frame_reach_m: Callable[[str], float] | None = None


@dataclass(frozen=True)
class Objective:
    """A named integrand ``phi(node) -> scalar`` and its description (with unit).

    ``span > 1``: the integrand takes a :class:`Window` of ``span`` consecutive nodes.
    """

    name: str
    integrand: Callable[[Node], Any]
    description: str = ""
    scale: Callable[[Scales], float] | float = 1.0
    span: int = 1

    def nominal(self, scales: Scales) -> float:
        """The nominal value of the integrand (positive, finite) for these constants."""
        val = self.scale(scales) if callable(self.scale) else self.scale
        val = float(val)
        if not (val > 0 and val < float("inf")):
            raise ParameterError(f"objective {self.name!r} has no usable scale here",
                                 field="scale", value=val, valid="a positive finite number")
        return val


_REGISTRY: dict[str, Objective] = {}


def register_objective(name: str, integrand: Callable[[Node], Any], description: str = "",
                       *, replace: bool = False,
                       scale: Callable[[Scales], float] | float = 1.0,
                       span: int = 1) -> Objective:
    """Add an objective to the registry (``replace=True`` to overwrite a name).

    ``scale`` is the integrand's nominal value (a number, or a function of
    :class:`Scales`), by which a problem divides it. ``span``: the consecutive nodes the
    integrand takes (1: a :class:`Node`; more: a :class:`Window`).
    """
    if isinstance(span, bool) or not isinstance(span, int) or span < 1:
        raise ParameterError("an objective's span is a number of consecutive nodes",
                             field="span", value=span, valid="an integer >= 1")
    if not isinstance(name, str) or not name:
        raise ParameterError("an objective needs a non-empty name", field="name", value=name)
    if not callable(integrand):
        raise ParameterError("an objective's integrand must be callable", field="integrand",
                             value=type(integrand).__name__)
    if name in _REGISTRY and not replace:
        raise ParameterError(f"objective {name!r} exists already (pass replace=True)",
                             field="name", value=name)
    obj = Objective(name, integrand, description, scale, span)
    _REGISTRY[name] = obj
    return obj


def unregister_objective(name: str) -> Objective:
    """Remove a user objective from the registry and return it (built-ins stay)."""
    if name in _BUILTIN:
        raise ParameterError(f"objective {name!r} is built in and cannot be removed",
                             field="name", value=name, valid="a user-registered objective")
    if name not in _REGISTRY:
        raise UnknownNameError("objective", name, _REGISTRY)
    return _REGISTRY.pop(name)


def get_objective(name: str | Objective) -> Objective:
    """An objective by name (an :class:`Objective` is returned as is)."""
    if isinstance(name, Objective):
        return name
    if name not in _REGISTRY:
        raise UnknownNameError("objective", name, _REGISTRY)
    return _REGISTRY[name]


def objective_names() -> tuple[str, ...]:
    """Names in the registry."""
    return tuple(_REGISTRY)


def _sumsq(x: Any) -> Any:
    return ca.sumsqr(x)


def weighted(weights: Mapping[str, float], name: str | None = None) -> Objective:
    """A weighted sum of registered objectives, ``sum_k w_k phi_k``.

    Terms with units (``forces`` [N^2], ``stress`` [Pa^2]) enter as they are; normalise
    them through the weights (e.g. ``{"forces": 1 / 2.4**2, "activations": 1.0}``).
    """
    terms = [(get_objective(k), float(w)) for k, w in weights.items()]
    if not terms:
        raise ParameterError("a weighted objective needs at least one term", field="weights")
    if any(o.span != 1 for o, _ in terms):
        raise ParameterError("a weighted objective sums node terms (span 1); give terms of "
                             "consecutive nodes their own weight in the problem",
                             field="weights", value=[o.name for o, _ in terms if o.span != 1])
    label = name or "weighted(" + ", ".join(f"{o.name}={w:g}" for o, w in terms) + ")"
    return Objective(label, lambda n: sum(w * o.integrand(n) for o, w in terms),
                     "weighted sum of " + ", ".join(o.name for o, _ in terms),
                     lambda s: sum(w * o.nominal(s) for o, w in terms))


def _sum(x: Any) -> float:
    return float(np.sum(np.asarray(x, dtype=float)))


register_objective("forces", lambda n: _sumsq(n.f_mtc_n),
                   "squared muscle forces, sum F_MTC^2 [N^2] (eq. 24)",
                   scale=lambda s: _sum(np.square(s.f_im_n)))
register_objective("activations", lambda n: _sumsq(n.act), "squared activations, sum A^2 [-]",
                   scale=lambda s: float(np.size(s.f_im_n)))
register_objective("stress", lambda n: _sumsq(n.f_mtc_n / n.pcsa_m2),
                   "squared muscle stress, sum (F_MTC / pcsa)^2 [Pa^2]",
                   scale=lambda s: _sum(np.square(np.asarray(s.f_im_n) / np.asarray(s.pcsa_m2))))
register_objective("weighted", lambda n: _sumsq(n.f_mtc_n / n.f_im_n) + _sumsq(n.act),
                   "sum (F_MTC/F_im)^2 + sum A^2, equal weights of the normalised terms [-]",
                   scale=lambda s: 2.0 * float(np.size(s.f_im_n)))
register_objective("torques", lambda n: _sumsq(n.tau),
                   "squared joint torques of the torque actuators, sum tau^2 [N^2 m^2]",
                   scale=lambda s: _sum(np.square(s.tau_max)))


# --------------------------------------------------------------------------------------
# metabolic energy, jerk, torque change
# --------------------------------------------------------------------------------------
#: Density of mammalian skeletal muscle [kg/m^3] (Mendez & Keys 1960, the value Umberger
#: et al. 2003 use).
MUSCLE_DENSITY_KG_M3 = 1059.7
#: Activation and maintenance heat rate at full activation [W/kg]: Umberger, Gerritsen &
#: Martin 2003 (Comput Methods Biomech Biomed Engin 6:99-111), 1.28 %FT + 25 W/kg, for a
#: muscle of 50 % fast-twitch fibres (our assumption; the finger's fibre types are not given).
ACTIVATION_MAINTENANCE_W_KG = 1.28 * 50.0 + 25.0
#: Hill's coefficient of the heat of shortening, a / F_0 (Hill 1938, Proc R Soc Lond B
#: 126:136-195: the shortening heat rate is a v, a about a quarter of the isometric force).
HILL_A_OVER_F0 = 0.25
#: Maximal shortening velocity in optimal CC lengths per second, used to give the [CC]
#: model (which has no separate CC optimal length) a muscle mass: l_opt = |v_max| / 10 s^-1
#: (10 l_opt/s, the value commonly assumed for mammalian muscle, e.g. Zajac 1989).
V_MAX_OPTIMAL_LENGTHS_S = 10.0
#: Width of the smoothed positive part, a fraction of |v_max| (for velocities) and of
#: F_im |v_max| (for powers).
_SMOOTH_FRACTION = 0.01


def _positive_part(x: Any, width: Any) -> Any:
    """``(x + sqrt(x^2 + width^2)) / 2``: a C-infinity positive part (IPOPT's Hessian needs
    smooth terms); within ``width / 2`` of ``max(x, 0)``."""
    return 0.5 * (x + np.sqrt(x * x + width * width)) if not isinstance(x, (ca.SX, ca.MX)) \
        else 0.5 * (x + ca.sqrt(x * x + width * width))


def metabolic_rate(act: Any, v_cc_m_s: Any, f_mtc_n: Any, f_im_n: Any, pcsa_m2: Any,
                   v_max_m_s: Any) -> Any:
    """Metabolic energy rate of the muscles [W], summed: a Hill-type heat and work model.

    Per muscle, with the states the [CC] model has (activation A, CC velocity v_CC, force
    F; shortening is v_CC < 0)::

        E' = m h_AM A  +  (a/F_0) F_im A s(-v_CC)  +  s(-F v_CC)

    the activation-maintenance heat (Umberger et al. 2003's rate h_AM at 50 % fast-twitch
    fibres, linear in A as in Bhargava, Pandy & Anderson 2004, J Biomech 37:81-88), Hill's
    (1938) shortening heat (a = F_im / 4, scaled by A) and the positive mechanical work rate
    of the CC (negative work is not credited), ``s`` a smoothed positive part.
    Simplifications, stated: the muscle mass is ``m = rho pcsa l_opt`` with
    ``l_opt = |v_max| / (10 /s)``; no dependence of the heat rates on fibre length, no
    separate fibre types, no lengthening heat, and the CC force taken as F_MTC (the PEC
    force, zero at and below the optimal length, is left out of the work rate). Works on
    CasADi expressions and on numpy arrays alike.
    """
    vmax = abs(v_max_m_s) if not isinstance(v_max_m_s, (ca.SX, ca.DM)) else ca.fabs(v_max_m_s)
    mass = MUSCLE_DENSITY_KG_M3 * pcsa_m2 * vmax / V_MAX_OPTIMAL_LENGTHS_S
    heat_am = mass * ACTIVATION_MAINTENANCE_W_KG * act
    heat_sh = HILL_A_OVER_F0 * f_im_n * act * _positive_part(-v_cc_m_s, _SMOOTH_FRACTION * vmax)
    work = _positive_part(-f_mtc_n * v_cc_m_s, _SMOOTH_FRACTION * f_im_n * vmax)
    total = heat_am + heat_sh + work
    return ca.sum1(total) if isinstance(total, (ca.SX, ca.MX, ca.DM)) else np.sum(total, axis=-1)


def _metabolic_scale(s: Scales) -> float:
    """Full activation, isometric, plus shortening at a tenth of v_max at F_im [W]."""
    f, pcsa = np.asarray(s.f_im_n, float), np.asarray(s.pcsa_m2, float)
    vmax = np.abs(np.asarray(s.v_max_m_s if s.v_max_m_s is not None else np.ones_like(f)))
    mass = MUSCLE_DENSITY_KG_M3 * pcsa * vmax / V_MAX_OPTIMAL_LENGTHS_S
    return _sum(mass * ACTIVATION_MAINTENANCE_W_KG + 0.1 * vmax * f * (1 + HILL_A_OVER_F0))


def frame_jerk(frame: str) -> Callable[[Window], Any]:
    """The squared jerk of a frame's world position [m^2/s^6] on a window of 4 nodes,
    ``|x_3 - 3 x_2 + 3 x_1 - x_0|^2 / h^6`` (the third difference)."""
    def integrand(w: Window) -> Any:
        x = [n.frame_position(frame) for n in w.nodes]
        return ca.sumsqr((x[3] - 3 * x[2] + 3 * x[1] - x[0]) / w.h**3)

    return integrand


def _jerk_scale(frame: str) -> Callable[[Scales], float]:
    """720 D^2 / T^6 with D the frame's reach: the mean squared jerk of a minimum-jerk
    movement over D in T (its integral is 720 D^2 / T^5, Flash & Hogan 1985)."""
    def scale(s: Scales) -> float:
        reach = s.frame_reach_m(frame) if s.frame_reach_m is not None else 1.0
        return 720.0 * reach**2 / s.duration_s**6

    return scale


def _torque_change(w: Window) -> Any:
    a, b = w.nodes
    return ca.sumsqr((b.joint_torque - a.joint_torque) / w.h)


register_objective("activations_cubed", lambda n: ca.sum1(n.act**3),
                   "cubed activations, sum A^3 [-]", scale=lambda s: float(np.size(s.f_im_n)))
register_objective("metabolic", lambda n: metabolic_rate(n.act, n.v_cc_m_s, n.f_mtc_n, n.f_im_n,
                                                         n.pcsa_m2, n.v_max_m_s),
                   "metabolic energy rate, activation-maintenance and shortening heat plus "
                   "positive CC work [W] (metabolic_rate)", scale=_metabolic_scale)
register_objective("jerk", frame_jerk("fingertip"),
                   "squared fingertip jerk [m^2 s^-6] (third differences over 4 nodes)",
                   scale=_jerk_scale("fingertip"), span=4)
register_objective("torque_change", _torque_change,
                   "squared rate of change of the joint torques of muscles and actuators "
                   "[N^2 m^2 s^-2] (first differences)",
                   scale=lambda s: (s.torque_n_m / s.duration_s) ** 2, span=2)

#: The objectives of the excitations (the controls with ``MuscleOptions.activation_dynamics``).
EXCITATION_OBJECTIVES = ("excitations", "excitations_cubed")


def _excitations(n: Node) -> Any:
    if n.exc is None:
        raise OCPError("an excitation objective needs the excitations as controls",
                       field="objective", value="excitations",
                       valid="muscle.activation_dynamics = true")
    return n.exc


register_objective("excitations", lambda n: _sumsq(_excitations(n)),
                   "squared excitations, sum e^2 [-] (with activation dynamics)",
                   scale=lambda s: float(np.size(s.f_im_n)))
register_objective("excitations_cubed", lambda n: ca.sum1(_excitations(n)**3),
                   "cubed excitations, sum e^3 [-] (with activation dynamics)",
                   scale=lambda s: float(np.size(s.f_im_n)))

#: The objectives this module registers (they cannot be unregistered).
_BUILTIN = frozenset(_REGISTRY)
