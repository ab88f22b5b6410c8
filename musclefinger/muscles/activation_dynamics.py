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

Discretisation on the nodes
---------------------------
The activation is decoupled from the mechanics (its rate depends on ``e`` and ``a``
only), so a forward simulation integrates it on the node grid first and passes the node
activations on (:func:`integrate_activation`,
:meth:`~musclefinger.dynamics.trajectory.ActivationSchedule.from_excitation`): exactly
what an integrator carrying ``a`` as a state would do with the same rule. One rule per
step, :func:`step_residual`, written once for numpy and CasADi (so that an optimal
control problem can state the same constraint):

* ``"backward_euler"`` (the default): ``a1 - a0 - h g(e1, a1) = 0``, L-stable, first
  order; its root lies between ``a0`` and ``e1``, so the activation never leaves the
  range of the excitation and its start;
* ``"trapezoid"``: ``a1 - a0 - h/2 (g(e0, a0) + g(e1, a1)) = 0``, second order, not
  L-stable (it may overshoot for ``h`` beyond the time constants).

The rate is decreasing in ``a`` on ``[0, 1]^2`` (``tests/muscles/test_degroote2016.py`` checks
it), so each rule has one root per step, which a bracketed Newton iteration finds.

It evaluates on floats, numpy arrays and CasADi types alike.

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

from ..errors import ParameterError, SolverError

__all__ = ["ACTIVATION_RULES", "ActivationDynamics", "activation_rate", "integrate_activation",
           "optional_dynamics", "step_residual", "time_constant_s"]

#: Rules of one step of the activation dynamics on the nodes (module docstring).
ACTIVATION_RULES = ("backward_euler", "trapezoid")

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


def optional_dynamics(value: Any, field: str = "activation_dynamics"
                      ) -> ActivationDynamics | None:
    """``value`` if it is an :class:`ActivationDynamics` or None, else a ParameterError
    naming ``field`` (e.g. a muscle set's constants)."""
    if value is not None and not isinstance(value, ActivationDynamics):
        raise ParameterError("activation dynamics constants must be an ActivationDynamics "
                             "or None", field=field, value=type(value).__name__,
                             valid="ActivationDynamics(...) or None")
    return value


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


def _rate_slope(e: np.ndarray, a: np.ndarray, p: ActivationDynamics) -> np.ndarray:
    """``d(da/dt)/da`` [1/s] of :func:`activation_rate` (numpy)."""
    b, ta, td = p.smoothing, p.tau_activation_s, p.tau_deactivation_s
    th = np.tanh(b * (e - a))
    f, df = 0.5 * th, -0.5 * b * (1.0 - th * th)
    g = 0.5 + 1.5 * a
    k = (f + 0.5) / (ta * g) + (0.5 - f) * g / td
    dk = df / (ta * g) - 1.5 * (f + 0.5) / (ta * g * g) - df * g / td + 1.5 * (0.5 - f) / td
    return dk * (e - a) - k


def _rule(rule: str) -> str:
    if rule not in ACTIVATION_RULES:
        raise ParameterError("unknown rule for the activation dynamics", field="rule",
                             value=rule, valid=", ".join(ACTIVATION_RULES))
    return rule


def step_residual(a0: Any, a1: Any, e0: Any, e1: Any, h_s: Any,
                  p: ActivationDynamics | None = None, rule: str = "backward_euler") -> Any:
    """Residual of one step of the activation dynamics from node 0 to node 1 (dimensionless).

    ``a1 - a0 - h g(e1, a1)`` (``"backward_euler"``) or
    ``a1 - a0 - h/2 (g(e0, a0) + g(e1, a1))`` (``"trapezoid"``), ``g`` the rate of
    :func:`activation_rate` and ``h_s`` the step [s]; numpy or CasADi.
    """
    rate1 = activation_rate(e1, a1, p)
    if _rule(rule) == "backward_euler":
        return a1 - a0 - h_s * rate1
    return a1 - a0 - 0.5 * h_s * (activation_rate(e0, a0, p) + rate1)


def integrate_activation(t_s: Any, excitation: Any, a_start: Any,
                         p: ActivationDynamics | None = None, rule: str = "backward_euler",
                         *, tol: float = 1e-14, max_iter: int = 100) -> np.ndarray:
    """The activation at the times ``t_s`` [s] from the excitation there.

    ``excitation`` has shape (len(t_s), n_muscles) (or (len(t_s),) for one muscle), in
    ``[0, 1]``; ``a_start`` the activation at ``t_s[0]`` (one value or one per muscle).
    Each step solves :func:`step_residual` by Newton's method kept inside the bracket the
    rule guarantees (bisection where a Newton step would leave it); a step whose residual
    stays above ``tol`` raises :class:`~musclefinger.errors.SolverError`.
    Returns shape (len(t_s), n_muscles).
    """
    _rule(rule)
    p = p or ActivationDynamics()
    t = _numeric("t_s", t_s).reshape(-1)
    if t.size < 1 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise ParameterError("the times of the excitation must be finite and strictly "
                             "increasing", field="t_s", value=f"{t.size} times",
                             valid="at least one time, strictly increasing [s]")
    e = _numeric("excitation", excitation)
    e = e.reshape(-1, 1) if e.ndim == 1 else e
    if e.ndim != 2 or e.shape[0] != t.size:
        raise ParameterError("the excitation needs one row per time", field="excitation",
                             value=f"shape {e.shape}", valid=f"({t.size}, n_muscles)")
    if not np.all(np.isfinite(e)) or e.min(initial=0.0) < 0 or e.max(initial=0.0) > 1:
        raise ParameterError("the excitation must be finite and within [0, 1]",
                             field="excitation", value=f"[{e.min():g}, {e.max():g}]",
                             valid="values in [0, 1]")
    a = np.empty_like(e)
    start = _numeric("a_start", a_start)
    try:
        a[0] = np.broadcast_to(start, e.shape[1:])
    except ValueError:
        raise ParameterError("a_start must be one value or one per muscle",
                             field="a_start", value=f"shape {start.shape}",
                             valid=f"one value or {e.shape[1]}") from None
    if not np.all(np.isfinite(a[0])) or a[0].min(initial=0) < 0 or a[0].max(initial=0) > 1:
        raise ParameterError("a_start must be within [0, 1]", field="a_start",
                             value=a_start, valid="values in [0, 1]")
    for n in range(t.size - 1):
        h = t[n + 1] - t[n]
        a0, e0, e1 = a[n], e[n], e[n + 1]
        # the root lies between e1 and the point where the step would land without the
        # new rate (a0, or a0 + h/2 g0 for the trapezoid)
        c = a0 if rule == "backward_euler" else a0 + 0.5 * h * activation_rate(e0, a0, p)
        lo, hi = np.minimum(c, e1), np.maximum(c, e1)
        x = np.clip(a0, lo, hi)
        for _ in range(max_iter):
            r = step_residual(a0, x, e0, e1, h, p, rule)
            if np.all(np.abs(r) <= tol):
                break
            lo, hi = np.where(r > 0, lo, x), np.where(r > 0, x, hi)
            dr = 1.0 - (h if rule == "backward_euler" else 0.5 * h) * _rate_slope(e1, x, p)
            newton = x - r / np.where(dr > 0, dr, np.inf)
            inside = (newton > lo) & (newton < hi) & (dr > 0)
            x = np.where(inside, newton, 0.5 * (lo + hi))
        r = step_residual(a0, x, e0, e1, h, p, rule)
        if not np.all(np.abs(r) <= tol):
            raise SolverError("the activation dynamics did not converge", field="t_s",
                              value=float(t[n + 1]),
                              valid=f"a step residual <= {tol:g} (largest "
                                    f"{float(np.max(np.abs(r))):.3g})")
        a[n + 1] = x
    return a
