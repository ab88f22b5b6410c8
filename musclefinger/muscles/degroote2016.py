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

Every curve evaluates on floats, numpy arrays and CasADi ``SX``/``MX``/``DM`` alike
(CasADi when any argument is a CasADi type).

The muscle: the curves in the [CC] arrangement
----------------------------------------------
:class:`DeGrooteParameters` is a muscle of these curves in SI units, with a compliant
tendon and no pennation. Its force balance is ``F_iso f_T(l_T) = F_iso (f_PE(l_M) +
a f_act(l_M) f_v(v_M))`` with ``l_T + l_M`` the length of the muscle-tendon unit: the
arrangement of the paper's [CC] model (:mod:`musclefinger.muscles.hill`), the tendon in
the place of the SEC, the passive fibre of the PEC and the active fibre of the CC. So the
muscle shares the package's state and equations: the CC elongation
``dl_CC = l_M - l_opt``, ``dl_SEC = l_T - l_slack``, the force balance (13), the CC state
rules and both elastic forms (the tendon and the passive fibre are springs with the
closed-form energies :func:`sec_energy` and :func:`pec_energy`). The element functions of
:mod:`~musclefinger.muscles.hill` dispatch on the parameters' type, so every integrator
and the DMOCC take either model (``[muscle] model = "degroote2016"`` in a problem file,
:meth:`musclefinger.MuscleSet.with_muscle_model`).

Two properties of OpenSim's curves that the [CC] model does not have, kept as published:
the tendon curve is negative below slack (it tends to ``-c3 F_iso``, a tendon that
pushes), and OpenSim's shifted passive curve pulls ``0.0186 F_iso`` at the optimal length.
The rigid tendon is not provided.

:meth:`DeGrooteParameters.from_hill` states the one mapping from a [CC] muscle (the
bundled finger's, index7's, the MJCF muscles'): the same ``F_im``, ``v_max``, ``A0``,
eq. (14)'s constants and PCSA; the optimal fibre length such that the active curve's full
width at half maximum equals that of eq. (18) (``l_opt = 22.28 mm`` for Table 1); and the
whole tendon compliant, as OpenSim's tendon slack length is: the rest of the [CC] unit's
``l_m = l_SEC0 + l_CC0`` and the muscle's inextensible tendon
(``l_slack = l_m - l_opt + tendon_length``; 22.52 mm for Table 1 alone, 80.5 mm for the
finger's MFDP with its 58.0 mm tendon). For an MJCF muscle (``l_m = L0``, the tendon
MuJoCo's rigid ``LT``) this gives ``l_opt`` within 11 % of ``L0`` on myoFinger and
``l_opt + l_slack = L0 + LT``; a muscle with MuJoCo's negative ``LT`` (a fibre-length
offset: myoFinger's mflx, adabR and adabL, myoHand's PQ_r and OP_r) leaves no tendon and
has no compliant-tendon form (ParameterError naming it).

Why hand-written
----------------
The curves are a few closed-form expressions; OpenSim, which has them in C++, is not a
dependency, and no library provides them as CasADi expressions.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, fields
from typing import Any

import casadi as ca
import numpy as np

from ..errors import ParameterError, UnknownNameError

__all__ = [
    "DeGrooteCurves",
    "DeGrooteParameters",
    "MUSCLE_MODELS",
    "active_force_length",
    "force_velocity",
    "force_velocity_inverse",
    "passive_force_length",
    "tendon_force_length",
    "tendon_force_length_inverse",
]

_CASADI_TYPES = (ca.SX, ca.MX, ca.DM)

#: The muscle models a muscle set can use: the paper's [CC] model
#: (:class:`~musclefinger.muscles.hill.HillParameters`) and this module's.
MUSCLE_MODELS = ("maas2011", "degroote2016")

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


# ------------------------------------------------------------------ the muscle, SI units


@dataclass(frozen=True)
class DeGrooteParameters:
    """A De Groote et al. (2016) muscle in SI units: compliant tendon, no pennation.

    Attributes
    ----------
    f_im_n:
        Maximal isometric force ``F_iso`` [N] (named as the [CC] model's ``F_im``).
    l_opt_m:
        Optimal fibre length [m].
    l_slack_m:
        Tendon slack length [m].
    v_max_m_s:
        Maximal shortening velocity [m/s], negative (shortening); None: OpenSim's
        default, ``-10 l_opt`` per second.
    a0:
        Pre-activation, the activation at rest [-], in (0, 1).
    stimulus, tau_s:
        The stimulus and calcium time constant [s] of the paper's eq. (14) step
        response, used where a simulation asks for it (as for the [CC] model).
    pcsa_m2:
        Physiological cross-sectional area [m^2] (a "muscle stress" objective); None:
        ``F_iso / 0.25 MPa``, the package's stated specific tension.
    curves:
        The curves' constants (:class:`DeGrooteCurves`, OpenSim's by default).
    """

    f_im_n: float
    l_opt_m: float
    l_slack_m: float
    v_max_m_s: float | None = None
    a0: float = 0.01
    stimulus: float = 1.0
    tau_s: float = 0.065
    pcsa_m2: float | None = None
    curves: DeGrooteCurves = DeGrooteCurves()

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name == "curves" or (f.name in ("v_max_m_s", "pcsa_m2")
                                      and getattr(self, f.name) is None):
                continue
            value = getattr(self, f.name)
            if not (_is_real(value) and math.isfinite(value)):
                raise ParameterError("De Groote muscle parameter must be a finite real number",
                                     field=f.name, value=value, valid="a finite float")
            object.__setattr__(self, f.name, float(value))
        if not isinstance(self.curves, DeGrooteCurves):
            raise ParameterError("curves must be DeGrooteCurves", field="curves",
                                 value=type(self.curves).__name__,
                                 valid="DeGrooteCurves() or DeGrooteCurves.paper()")
        if self.v_max_m_s is None:
            object.__setattr__(self, "v_max_m_s", -10.0 * self.l_opt_m)
        if self.pcsa_m2 is None:
            object.__setattr__(self, "pcsa_m2", self.f_im_n / SPECIFIC_TENSION_PA)
        checks = (("f_im_n", self.f_im_n > 0, "> 0 N"),
                  ("l_opt_m", self.l_opt_m > 0, "> 0 m"),
                  ("l_slack_m", self.l_slack_m > 0, "> 0 m"),
                  ("v_max_m_s", self.v_max_m_s < 0, "< 0 m/s (shortening is negative)"),
                  ("a0", 0 < self.a0 < 1, "(0, 1)"),
                  ("stimulus", self.a0 < self.stimulus <= 1, f"(a0, 1] = ({self.a0!r}, 1]"),
                  ("tau_s", self.tau_s > 0, "> 0 s"),
                  ("pcsa_m2", self.pcsa_m2 > 0, "> 0 m^2"))
        for name, ok, valid in checks:
            if not ok:
                raise ParameterError("non-physical De Groote muscle parameter", field=name,
                                     value=getattr(self, name), valid=valid)

    model = "degroote2016"

    @property
    def l_m_m(self) -> float:
        """``l_opt + l_slack`` [m]: the unit's length with a slack tendon and the fibre at
        its optimal length (the [CC] model's ``l_m``, eq. 20)."""
        return self.l_opt_m + self.l_slack_m

    @property
    def l_mslack_m(self) -> float:
        """The [CC] model's ``l_mslack`` [m]: ``l_m``, so that ``dl_PEC = dl_CC``."""
        return self.l_m_m

    @property
    def sec_stiffness_n_per_m(self) -> float:
        """The tendon's stiffness at ``F_iso`` [N/m]: ``F_iso c1 k_T e^(k_T (l_t - c2))
        / l_slack`` where ``f_T(l_t) = 1``, i.e. ``F_iso (1 + c3) k_T / l_slack``."""
        c = self.curves
        return self.f_im_n * (1.0 + c.tendon_c3) * c.tendon_kt / self.l_slack_m

    def replace(self, **changes: Any) -> DeGrooteParameters:
        """A copy with ``changes`` applied, validated again (UnknownNameError for a key
        that is no field)."""
        names = [f.name for f in fields(self)]
        for key in changes:
            if key not in names:
                raise UnknownNameError("DeGrooteParameters field", key, names)
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_hill(cls, hill: Any, tendon_length_m: float = 0.0,
                  curves: DeGrooteCurves | None = None) -> DeGrooteParameters:
        """The De Groote muscle of a [CC] muscle by the stated mapping (module docstring).

        ``hill`` is a :class:`~musclefinger.muscles.hill.HillParameters`, and
        ``tendon_length_m`` [m] the inextensible tendon in series with it
        (:attr:`musclefinger.Muscle.tendon_length_m`), which becomes part of the compliant
        tendon. The force-length relation (eq. 18) must rise above one half before
        ``dl_CC = 0`` (``fc >= 1/2``) and leave a positive tendon slack length.
        """
        if isinstance(hill, cls):
            return hill
        c = curves or DeGrooteCurves()
        if not hill.fc >= 0.5:
            raise ParameterError("the [CC] force-length relation has no half-maximum on "
                                 "its first ascending segment", field="fc", value=hill.fc,
                                 valid=">= 0.5 for the mapping onto De Groote's curves")
        rise = hill.l1_m + 0.5 / hill.fc * (hill.l2_m - hill.l1_m)
        fall = hill.l3_m + 0.5 * (hill.l4_m - hill.l3_m)
        l_opt = (fall - rise) / active_half_width(c)
        slack = hill.l_m_m + float(tendon_length_m) - l_opt
        if not slack > 0:
            raise ParameterError("the [CC] muscle's l_m and tendon leave no tendon beside "
                                 "the mapped optimal fibre length", field="l_m_m",
                                 value=hill.l_m_m, valid=f"l_m_m + tendon_length_m > l_opt = "
                                 f"{l_opt!r} m (the active curve's width)")
        return cls(f_im_n=hill.f_im_n, l_opt_m=l_opt, l_slack_m=slack,
                   v_max_m_s=hill.v_max_m_s, a0=hill.a0, stimulus=hill.stimulus,
                   tau_s=hill.tau_s, pcsa_m2=hill.pcsa_m2, curves=c)


#: specific tension assumed for the PCSA [Pa] (as HillParameters documents)
SPECIFIC_TENSION_PA = 0.25e6


@functools.lru_cache(maxsize=8)
def active_half_width(c: DeGrooteCurves | None = None) -> float:
    """The full width at half maximum of :func:`active_force_length` (in ``l_opt``):
    0.6931 for OpenSim's constants (bisection to 1e-14 on either side of the peak; cached
    per set of constants, which are frozen)."""
    c = c or DeGrooteCurves()
    grid = np.linspace(0.2, 2.0, 3601)
    vals = active_force_length(grid, c)
    k = int(np.argmax(vals))
    half = 0.5 * float(vals[k])

    def cross(lo: float, hi: float) -> float:
        up = active_force_length(lo, c) < half
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if (active_force_length(mid, c) < half) == up:
                lo = mid
            else:
                hi = mid
            if hi - lo < 1e-14:
                break
        return 0.5 * (lo + hi)

    return cross(float(grid[k]), 2.0) - cross(0.2, float(grid[k]))


# SI element functions of the [CC] arrangement (module docstring): dl_CC = l_M - l_opt,
# dl_SEC = l_T - l_slack, dl_PEC = dl_CC; forces [N], velocities [m/s], energies [J]

def sec_force(dl_sec_m: Any, p: DeGrooteParameters) -> Any:
    """Tendon force ``F_iso f_T(1 + dl_SEC/l_slack)`` [N] of the tendon elongation [m]."""
    lib, (x,) = _args(("dl_sec_m",), (dl_sec_m,))
    return _finish(lib, p.f_im_n * tendon_force_length(1.0 + x / p.l_slack_m, p.curves))


def pec_force(dl_pec_m: Any, p: DeGrooteParameters) -> Any:
    """Passive fibre force ``F_iso f_PE(1 + dl/l_opt)`` [N] of the fibre elongation [m]."""
    lib, (x,) = _args(("dl_pec_m",), (dl_pec_m,))
    return _finish(lib, p.f_im_n * passive_force_length(1.0 + x / p.l_opt_m, p.curves))


def force_length_si(dl_cc_m: Any, p: DeGrooteParameters) -> Any:
    """Active force-length ``f_act(1 + dl_CC/l_opt)`` [-] of the fibre elongation [m]."""
    lib, (x,) = _args(("dl_cc_m",), (dl_cc_m,))
    return _finish(lib, active_force_length(1.0 + x / p.l_opt_m, p.curves))


def force_velocity_si(v_cc_m_s: Any, p: DeGrooteParameters) -> Any:
    """Force-velocity ``f_v(v/|v_max|)`` [-] of the fibre velocity [m/s]."""
    lib, (x,) = _args(("v_cc_m_s",), (v_cc_m_s,))
    return _finish(lib, force_velocity(x / -p.v_max_m_s, p.curves))


def force_velocity_inverse_si(f_v: Any, p: DeGrooteParameters) -> Any:
    """The fibre velocity [m/s] at which :func:`force_velocity_si` is ``f_v`` (exact for
    every real ``f_v``)."""
    lib, (x,) = _args(("f_v",), (f_v,))
    return _finish(lib, -p.v_max_m_s * force_velocity_inverse(x, p.curves))


def sec_energy(dl_sec_m: Any, p: DeGrooteParameters) -> Any:
    """Energy of the tendon [J], the integral of :func:`sec_force` from slack:
    ``F_iso l_slack (c1/k_T (e^(k_T (l_t - c2)) - e^(k_T (1 - c2))) - c3 (l_t - 1))``."""
    c = p.curves
    lib, (d,) = _args(("dl_sec_m",), (dl_sec_m,))
    x = 1.0 + d / p.l_slack_m
    out = p.f_im_n * p.l_slack_m * (
        c.tendon_c1 / c.tendon_kt * (lib.exp(c.tendon_kt * (x - c.tendon_c2))
                                     - math.exp(c.tendon_kt * (1.0 - c.tendon_c2)))
        - c.tendon_c3 * (x - 1.0))
    return _finish(lib, out)


def pec_energy(dl_pec_m: Any, p: DeGrooteParameters) -> Any:
    """Energy of the passive fibre [J], the integral of :func:`pec_force` from the
    optimal length: ``F_iso l_opt (e0/k (e^(k (l - 1)/e0) - 1) - s (l - 1))/(e^k - s)``."""
    c = p.curves
    k, e0 = c.passive_kpe, c.passive_e0
    s = 1.0 if c.passive_min_length is None else math.exp(k * (c.passive_min_length - 1.0)
                                                          / e0)
    lib, (d,) = _args(("dl_pec_m",), (dl_pec_m,))
    x = d / p.l_opt_m
    out = p.f_im_n * p.l_opt_m * (e0 / k * (lib.exp(k * x / e0) - 1.0) - s * x) / (
        math.exp(k) - s)
    return _finish(lib, out)
