"""First-order excitation-activation dynamics, the form of De Groote et al. (2016).

De Groote, Kinney, Rao & Fregly, Ann. Biomed. Eng. 44 (2016) 2922-2936: the
excitation ``e`` (the neural control, in ``[0, 1]``) drives the activation ``a`` through

    da/dt = [ (f + 1/2) / (tau_a (1/2 + 3a/2)) + (1/2 - f)(1/2 + 3a/2) / tau_d ] (e - a),
    f = 1/2 tanh(b (e - a)),

so that activation (``e > a``) follows the time constant ``tau_a (1/2 + 3a/2)`` and
deactivation ``tau_d / (1/2 + 3a/2)``, blended smoothly by ``f``. ``tau_a = 15 ms`` and
``tau_d = 60 ms`` are the paper's.

The smoothing ``b``
-------------------
The paper, OpenSim (``tanhSteepness``) and the KU Leuven solver use ``b = 0.1``; SymPy's
biomechanics module uses 10. With ``b = 0.1`` the blend hardly switches: at ``a = 0.5``
and ``|e - a| = 0.5`` the rise and fall time constants are about 26 and 28 ms, nearly
one first-order lag. With ``b = 10`` they stay distinct, about 19 and 48 ms, the
asymmetry the two time constants are there to give (deactivation slower than
activation). :class:`ActivationDynamics` defaults to ``b = 10`` for that reason;
``ActivationDynamics(smoothing=0.1)`` is OpenSim's. The rate is smooth (C-infinity) in
``e`` and ``a`` for every ``b``, as Newton's method and IPOPT need.

This module holds the rate law only; the integrators and the optimal control problems
that carry the activation as a state are built on it. It evaluates on floats, numpy
arrays and CasADi types alike.

Why hand-written
----------------
One closed-form expression; no dependency provides it as a CasADi expression.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..errors import ParameterError

__all__ = ["ActivationDynamics", "activation_rate", "time_constant_s"]

_CASADI_TYPES = (ca.SX, ca.MX, ca.DM)


@dataclass(frozen=True)
class ActivationDynamics:
    """Constants of the excitation-activation dynamics (De Groote et al. 2016).

    Attributes
    ----------
    tau_activation_s:
        Activation time constant ``tau_a`` [s] (0.015).
    tau_deactivation_s:
        Deactivation time constant ``tau_d`` [s] (0.060).
    smoothing:
        ``b`` of ``f = 1/2 tanh(b (e - a))`` (dimensionless; 10 here, 0.1 in OpenSim; see
        the module docstring).
    """

    tau_activation_s: float = 0.015
    tau_deactivation_s: float = 0.060
    smoothing: float = 10.0

    def __post_init__(self) -> None:
        for name in ("tau_activation_s", "tau_deactivation_s", "smoothing"):
            value = getattr(self, name)
            if (isinstance(value, bool) or not isinstance(value, (int, float, np.integer,
                                                                   np.floating))
                    or not math.isfinite(value) or value <= 0):
                raise ParameterError("activation dynamics constant must be a positive "
                                     "finite number", field=name, value=value,
                                     valid="a float > 0")


def _numeric(name: str, value: Any) -> np.ndarray:
    arr = np.asarray(value)
    if arr.dtype.kind not in "biuf":
        raise ParameterError("activation dynamics argument must be real numbers",
                             field=name, value=value,
                             valid="a float, a numpy array or a CasADi type")
    return arr.astype(float)


def activation_rate(excitation: Any, activation: Any,
                    p: ActivationDynamics | None = None) -> Any:
    """``da/dt`` [1/s] at excitation ``e`` and activation ``a`` (both dimensionless).

    De Groote et al. (2016); see the module docstring. Floats give a float,
    arrays broadcast, a CasADi argument gives a CasADi expression.
    """
    p = p or ActivationDynamics()
    if any(isinstance(x, _CASADI_TYPES) for x in (excitation, activation)):
        e, a, tanh = excitation, activation, ca.tanh
    else:
        e, a = _numeric("excitation", excitation), _numeric("activation", activation)
        try:
            np.broadcast_shapes(e.shape, a.shape)
        except ValueError:
            raise ParameterError("excitation and activation of shapes that do not "
                                 "broadcast", field="excitation, activation",
                                 value=f"{e.shape} and {a.shape}",
                                 valid="shapes numpy broadcasts together") from None
        tanh = np.tanh
    f = 0.5 * tanh(p.smoothing * (e - a))
    g = 0.5 + 1.5 * a
    rate = ((f + 0.5) / (p.tau_activation_s * g) + (0.5 - f) * g / p.tau_deactivation_s) \
        * (e - a)
    if not isinstance(rate, _CASADI_TYPES) and np.ndim(rate) == 0:
        return float(rate)
    return rate


def time_constant_s(excitation: Any, activation: Any,
                    p: ActivationDynamics | None = None) -> Any:
    """The local time constant ``(e - a) / (da/dt)`` [s] (for ``e != a``)."""
    e = excitation if isinstance(excitation, _CASADI_TYPES) else _numeric("excitation",
                                                                          excitation)
    a = activation if isinstance(activation, _CASADI_TYPES) else _numeric("activation",
                                                                          activation)
    out = (e - a) / activation_rate(excitation, activation, p)
    if not isinstance(out, _CASADI_TYPES) and np.ndim(out) == 0:
        return float(out)
    return out
