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
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..errors import ParameterError, UnknownNameError

__all__ = ["Node", "Scales", "Objective", "register_objective", "unregister_objective",
           "get_objective", "objective_names",
           "weighted"]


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
    """

    q: Any
    dl_cc_m: Any
    v_cc_m_s: Any
    act: Any
    f_mtc_n: Any
    f_im_n: Any
    pcsa_m2: Any
    tau: Any = None


@dataclass(frozen=True)
class Scales:
    """Constants from which objectives take their nominal scale.

    Attributes
    ----------
    f_im_n, pcsa_m2:
        Per muscle: maximal isometric force [N] and cross-section [m^2].
    tau_max:
        Per actuated degree of freedom: the larger absolute torque bound [N m or N].
    """

    f_im_n: Any
    pcsa_m2: Any
    tau_max: Any


@dataclass(frozen=True)
class Objective:
    """A named integrand ``phi(node) -> scalar`` and its description (with unit)."""

    name: str
    integrand: Callable[[Node], Any]
    description: str = ""
    scale: Callable[[Scales], float] | float = 1.0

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
                       scale: Callable[[Scales], float] | float = 1.0) -> Objective:
    """Add an objective to the registry (``replace=True`` to overwrite a name).

    ``scale`` is the integrand's nominal value (a number, or a function of
    :class:`Scales`), by which a problem divides it.
    """
    if not isinstance(name, str) or not name:
        raise ParameterError("an objective needs a non-empty name", field="name", value=name)
    if not callable(integrand):
        raise ParameterError("an objective's integrand must be callable", field="integrand",
                             value=type(integrand).__name__)
    if name in _REGISTRY and not replace:
        raise ParameterError(f"objective {name!r} exists already (pass replace=True)",
                             field="name", value=name)
    obj = Objective(name, integrand, description, scale)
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

#: The objectives this module registers (they cannot be unregistered).
_BUILTIN = frozenset(_REGISTRY)
