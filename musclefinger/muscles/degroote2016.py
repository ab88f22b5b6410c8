"""The normalised curves of De Groote et al. (2016)'s Hill-type muscle model.

De Groote, Kinney, Rao & Fregly, "Evaluation of direct collocation optimal control
problem formulations for solving the muscle redundancy problem", Ann. Biomed. Eng. 44
(2016) 2922-2936, supplementary material; the constants as OpenSim's
``DeGrooteFregly2016Muscle`` codes them (the default) or as the paper prints them.

What this module implements
---------------------------
Dimensionless curves of dimensionless arguments: ``l`` the fibre length over the optimal
fibre length, ``v`` the fibre velocity over the maximal contraction velocity (``-1``
the fastest shortening, as the package's sign convention has it: lengthening positive),
``l_t`` the tendon length over the tendon slack length; every force is over the maximal
isometric force.

* active force-length ``f_act(l) = sum_i b1i exp(-1/2 (l - b2i)^2 / (b3i + b4i l)^2)``
  (:func:`active_force_length`; the denominator is squared, the supplement prints it
  unsquared);
* force-velocity ``f_v(v) = d1 asinh(d2 v + d3) + d4`` (:func:`force_velocity`) and its
  inverse ``v = (sinh((f - d4)/d1) - d3)/d2`` (:func:`force_velocity_inverse`; the
  supplement drops the ``- d3``);
* passive force-length ``(exp(k_PE (l - 1)/e0) - 1)/(exp(k_PE) - 1)``, or OpenSim's form
  shifted to vanish at ``l = 0.2`` (:func:`passive_force_length`);
* tendon force-length ``f_T(l_t) = c1 exp(k_T (l_t - c2)) - c3``
  (:func:`tendon_force_length`) and its inverse (:func:`tendon_force_length_inverse`).

OpenSim's constants give ``f_act(1) = 1``, ``f_v(0) = 1``, ``f_v(-1) = 0``,
``f_T(1) = 0`` and a tendon strain of 4.9 % at one normalised force; the paper's rounded
ones give ``f_act(1) = 0.99933``, ``f_v(0) = 1.0023`` and ``f_T(1) = -0.0118``
(``tests/muscles/test_degroote2016.py`` checks both). OpenSim also bounds the fibre length to
``[0.2, 1.8]``; the curves here are defined for every real argument, the bound is the
caller's.

This module holds the curves only; the muscle (its element arrangement, pennation and
state) that uses them is built on it. Every curve evaluates on floats, numpy arrays and
CasADi ``SX``/``MX``/``DM`` alike (CasADi when any argument is a CasADi type).

Why hand-written
----------------
The curves are a few closed-form expressions; OpenSim, which has them in C++, is not a
dependency, and no library provides them as CasADi expressions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import casadi as ca
import numpy as np

from ..errors import ParameterError

__all__ = [
    "DeGrooteCurves",
    "active_force_length",
    "force_velocity",
    "force_velocity_inverse",
    "passive_force_length",
    "tendon_force_length",
    "tendon_force_length_inverse",
]

_CASADI_TYPES = (ca.SX, ca.MX, ca.DM)

#: OpenSim's tendon strain at one normalised force (``DeGrooteFregly2016Muscle``).
OPENSIM_TENDON_STRAIN_AT_ONE_FORCE = 0.049


@dataclass(frozen=True)
class DeGrooteCurves:
    """Constants of De Groote et al. (2016)'s curves (all dimensionless).

    ``DeGrooteCurves()`` is OpenSim's set (``DeGrooteFregly2016Muscle.h``);
    :meth:`paper` the set the paper prints (as biorbd and early OpenSim Moco code it).

    Attributes
    ----------
    active_b1, active_b2, active_b3, active_b4:
        ``(b_k1, b_k2, b_k3)`` of the three Gaussian-like terms of the active
        force-length curve, ``k = 1..4``.
    velocity_d:
        ``(d1, d2, d3, d4)`` of the force-velocity curve.
    passive_kpe, passive_e0:
        Shape ``k_PE`` and the strain ``e0`` at one normalised passive force.
    passive_min_length:
        ``None``: the paper's passive curve (zero at ``l = 1``); a number (OpenSim:
        0.2): the curve shifted to vanish at that normalised length.
    tendon_c1, tendon_c2, tendon_c3, tendon_kt:
        The tendon curve's constants.
    """

    active_b1: tuple[float, float, float] = (0.8150671134243542, 0.433004984392647, 0.1)
    active_b2: tuple[float, float, float] = (1.055033428970575, 0.716775413397760, 1.0)
    active_b3: tuple[float, float, float] = (0.162384573599574, -0.029947116970696,
                                             0.353553390593274)
    active_b4: tuple[float, float, float] = (0.063303448465465, 0.200356847296188, 0.0)
    velocity_d: tuple[float, float, float, float] = (-0.3211346127989808, -8.149, -0.374,
                                                     0.8825327733249912)
    passive_kpe: float = 4.0
    passive_e0: float = 0.6
    passive_min_length: float | None = 0.2
    tendon_c1: float = 0.2
    tendon_c2: float = 1.0
    tendon_c3: float = 0.2
    tendon_kt: float = math.log((1.0 + 0.2) / 0.2) / (1.0 + OPENSIM_TENDON_STRAIN_AT_ONE_FORCE
                                                       - 1.0)

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "passive_min_length" and value is None:
                continue
            values = value if isinstance(value, tuple) else (value,)
            size = {"velocity_d": 4}.get(f.name, 3) if isinstance(value, tuple) else 1
            if len(values) != size or not all(_is_real(x) and math.isfinite(x)
                                              for x in values):
                raise ParameterError("De Groote curve constant must be finite real numbers",
                                     field=f.name, value=value,
                                     valid=f"{size} finite float(s)")
        checks = (("passive_e0", self.passive_e0 > 0, "> 0"),
                  ("passive_kpe", self.passive_kpe != 0, "non-zero"),
                  ("tendon_c1", self.tendon_c1 > 0, "> 0"),
                  ("tendon_kt", self.tendon_kt > 0, "> 0"),
                  ("velocity_d", self.velocity_d[0] != 0 and self.velocity_d[1] != 0,
                   "d1 and d2 non-zero"))
        for name, ok, valid in checks:
            if not ok:
                raise ParameterError("non-physical De Groote curve constant", field=name,
                                     value=getattr(self, name), valid=valid)
        if self.passive_min_length is not None and not self.passive_min_length < 1.0:
            raise ParameterError("the shifted passive curve must vanish below l = 1",
                                 field="passive_min_length", value=self.passive_min_length,
                                 valid="a number < 1, or None")

    @classmethod
    def paper(cls) -> DeGrooteCurves:
        """The constants as the paper's supplement prints them (rounded; no shift)."""
        return cls(active_b1=(0.815, 0.433, 0.100), active_b2=(1.055, 0.717, 1.000),
                   active_b3=(0.162, -0.030, 0.354), active_b4=(0.063, 0.200, 0.000),
                   velocity_d=(-0.318, -8.149, -0.374, 0.886), passive_min_length=None,
                   tendon_c1=0.200, tendon_c2=0.995, tendon_c3=0.250, tendon_kt=35.0)


def _is_real(x: Any) -> bool:
    return not isinstance(x, bool) and isinstance(x, (int, float, np.integer, np.floating))


def _args(names: tuple[str, ...], values: tuple[Any, ...]) -> tuple[Any, list[Any]]:
    """The backend (``casadi`` or ``numpy``) and the arguments converted to it.

    Numeric arguments must be real numbers or arrays of them whose shapes broadcast.
    """
    if any(isinstance(v, _CASADI_TYPES) for v in values):
        return ca, [v if isinstance(v, _CASADI_TYPES) else ca.DM(np.asarray(v, float))
                    if np.ndim(v) else float(v) for v in values]
    out = []
    for name, v in zip(names, values, strict=True):
        arr = np.asarray(v)
        if arr.dtype.kind not in "biuf":
            raise ParameterError("De Groote curve argument must be real numbers", field=name,
                                 value=v, valid="a float, a numpy array or a CasADi type")
        out.append(arr.astype(float))
    try:
        np.broadcast_shapes(*(a.shape for a in out))
    except ValueError:
        raise ParameterError("De Groote curve arguments of shapes that do not broadcast",
                             field=", ".join(names),
                             value=" and ".join(str(a.shape) for a in out),
                             valid="shapes numpy broadcasts together") from None
    return np, out


def _finish(lib: Any, x: Any) -> Any:
    if lib is np and np.ndim(x) == 0:
        return float(x)
    return x


def active_force_length(l_norm: Any, c: DeGrooteCurves | None = None) -> Any:
    """Active force-length ``f_act(l)`` (dimensionless) of the normalised fibre length."""
    c = c or DeGrooteCurves()
    lib, (l_,) = _args(("l_norm",), (l_norm,))
    total = 0.0
    for b1, b2, b3, b4 in zip(c.active_b1, c.active_b2, c.active_b3, c.active_b4, strict=True):
        total = total + b1 * lib.exp(-0.5 * (l_ - b2) ** 2 / (b3 + b4 * l_) ** 2)
    return _finish(lib, total)


def force_velocity(v_norm: Any, c: DeGrooteCurves | None = None) -> Any:
    """Force-velocity ``f_v(v) = d1 asinh(d2 v + d3) + d4`` of the normalised velocity
    (``-1`` the fastest shortening)."""
    c = c or DeGrooteCurves()
    d1, d2, d3, d4 = c.velocity_d
    lib, (v,) = _args(("v_norm",), (v_norm,))
    asinh = ca.asinh if lib is ca else np.arcsinh
    return _finish(lib, d1 * asinh(d2 * v + d3) + d4)


def force_velocity_inverse(f_v: Any, c: DeGrooteCurves | None = None) -> Any:
    """The normalised velocity at which :func:`force_velocity` is ``f_v``:
    ``(sinh((f_v - d4)/d1) - d3)/d2`` (exact: the curve is strictly monotonic)."""
    c = c or DeGrooteCurves()
    d1, d2, d3, d4 = c.velocity_d
    lib, (f,) = _args(("f_v",), (f_v,))
    return _finish(lib, (lib.sinh((f - d4) / d1) - d3) / d2)


def passive_force_length(l_norm: Any, c: DeGrooteCurves | None = None) -> Any:
    """Passive force-length of the normalised fibre length: one at ``l = 1 + e0``.

    ``(exp(k_PE (l - 1)/e0) - 1)/(exp(k_PE) - 1)`` without a shift
    (``passive_min_length`` None, the paper); OpenSim's
    ``(exp(k_PE (l - 1)/e0) - s)/(exp(k_PE) - s)``, ``s = exp(k_PE (l_min - 1)/e0)``,
    which vanishes at ``l = l_min`` (0.2) and is not zero at ``l = 1``.
    """
    c = c or DeGrooteCurves()
    lib, (l_,) = _args(("l_norm",), (l_norm,))
    k, e0 = c.passive_kpe, c.passive_e0
    s = 1.0 if c.passive_min_length is None else math.exp(k * (c.passive_min_length - 1.0)
                                                          / e0)
    return _finish(lib, (lib.exp(k * (l_ - 1.0) / e0) - s) / (math.exp(k) - s))


def tendon_force_length(lt_norm: Any, c: DeGrooteCurves | None = None) -> Any:
    """Tendon force ``c1 exp(k_T (l_t - c2)) - c3`` of the normalised tendon length."""
    c = c or DeGrooteCurves()
    lib, (lt,) = _args(("lt_norm",), (lt_norm,))
    return _finish(lib, c.tendon_c1 * lib.exp(c.tendon_kt * (lt - c.tendon_c2)) - c.tendon_c3)


def tendon_force_length_inverse(f_t: Any, c: DeGrooteCurves | None = None) -> Any:
    """The normalised tendon length at which :func:`tendon_force_length` is ``f_t``:
    ``c2 + ln((f_t + c3)/c1)/k_T``, defined for ``f_t > -c3`` (NaN below with numpy)."""
    c = c or DeGrooteCurves()
    lib, (f,) = _args(("f_t",), (f_t,))
    arg = (f + c.tendon_c3) / c.tendon_c1
    if lib is np:
        with np.errstate(divide="ignore", invalid="ignore"):
            out = np.where(arg > 0, np.log(np.where(arg > 0, arg, 1.0)), np.nan)
        return _finish(lib, c.tendon_c2 + out / c.tendon_kt)
    return c.tendon_c2 + ca.log(arg) / c.tendon_kt
