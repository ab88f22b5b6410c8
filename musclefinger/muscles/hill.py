"""Hill-type muscle model [CC] of Maas, Siebert & Leyendecker (2011), eq. (13)-(22).

One job, and long for it: every curve of the [CC] model (SEC, PEC, f_l, f_v, activation)
written once for floats, arrays and CasADi, published and C2-smoothed, with their
inverses and the node-wise evaluation.

What this module implements
---------------------------
The muscle-tendon complex (MTC) of Siebert et al. (2008), arrangement [CC]: a
contractile component CC in parallel with a parallel elastic component PEC, both
in series with a serial elastic component SEC.  The equations are those of Maas,
Siebert & Leyendecker, "Structure preserving optimal control of finger
movements", EUROMECH Colloquium 511 (2011), implemented exactly as published:

* eq. (13)  force balance ``F_SEC - F_PEC = A(t) F_im f_l(dl_CC) f_v(v_CC)``
  (:func:`force_balance_residual`, :func:`evaluate_node`);
* eq. (14)  activation ``A(t) = max(S - exp(-t/tau), A0)`` (:func:`activation`);
* eq. (15)-(16)  SEC force, exponential then linear, with the stiffness ``k`` of
  the linear part fixed by a C1 join (:func:`sec_force`,
  :attr:`HillParameters.sec_stiffness_n_per_m`);
* eq. (17)  PEC force ``k1 (exp(k2 dl_PEC) - 1)`` (:func:`pec_force`);
* the elastic energies of the SEC and PEC, the integrals of eq. (15)-(17) from
  the slack side, whose derivatives are the forces (:func:`sec_energy`,
  :func:`pec_energy`; closed forms, and Gauss-Legendre on the smoothing bands
  of the C2 curves), for use as spring potentials;
* eq. (18)  piecewise-linear force-length relation of the CC (:func:`force_length`);
* eq. (19)  force-velocity relation: Hill hyperbola (concentric) and mirrored
  hyperbola (eccentric) (:func:`force_velocity`), with its closed-form inverse
  (:func:`force_velocity_inverse`);
* eq. (20)-(21)  kinematics of the elements (:func:`sec_elongation`,
  :func:`pec_elongation`);
* eq. (22)  trapezoidal time stepping of the CC state (:func:`trapezoidal_residual`);
* the isometric equilibrium (eq. 13 with ``v_CC = 0``) used to start
  simulations (:func:`isometric_cc_state`).

Sign convention and units
-------------------------
SI units everywhere (m, s, N, m/s; ``f_l``, ``f_v``, activation and the shape
parameters are dimensionless); every field and argument name carries its unit
as a suffix (``_m``, ``_s``, ``_n``, ``_m_s``, ...).  Lengthening is positive
and shortening is negative: a concentric contraction has ``v_CC < 0``, and the
maximal shortening velocity ``v_max`` is negative (``-0.1822 m/s`` in Table 1).
``dl_CC``, ``dl_SEC`` and ``dl_PEC`` are elongations from the respective
reference lengths (eq. 20-21).  Forces are tensile-positive.

Backends
--------
Every curve is written once and evaluates on Python floats, numpy arrays and
CasADi ``SX``/``MX``/``DM`` objects.  A tiny private backend (:class:`_Ops`)
chooses ``casadi.if_else``/``casadi.exp`` when any argument is a CasADi type
and ``numpy.where``/``numpy.exp`` otherwise; float input gives a float back.
Each branch of a piecewise function is evaluated on an argument clamped to
the branch's own interval, so the branch that is not selected can neither
overflow nor divide by zero: numpy emits no warnings and no NaN appears for
finite input, and CasADi derivatives (which differentiate both branches) stay
finite.  NaN input propagates as NaN (except where a :class:`DomainError` is
documented).

Muscle models
-------------
A muscle's parameters say its model (:data:`MUSCLE_MODELS`): :class:`HillParameters`
this module's [CC] model, ``"maas2011"``;
:class:`~musclefinger.muscles.degroote2016.DeGrooteParameters` De Groote et al. (2016)'s
curves in the same arrangement (tendon for SEC, passive fibre for PEC), ``"degroote2016"``.
The element functions (``force_length``, ``force_velocity`` and its inverse, ``sec_force``,
``pec_force``, ``sec_energy``, ``pec_energy``) dispatch on that type, and everything built
on them (eq. 13's residual and node evaluation, the isometric state, both elastic forms,
the DMOCC) serves either; De Groote's curves are smooth, so ``smooth`` leaves them as they
are. :func:`with_muscle_model` converts one.

Why hand-written
----------------
No library provides this model: OpenSim-style Hill models (Millard, Thelen,
De Groote) use other curves and a different element arrangement, and none of
them is available as CasADi-differentiable expressions with the paper's
Table 1 parameters.  The model is small, so it is written out here from the
equations, with the sign convention above.

Smooth (C2) variants
--------------------
With ``smooth=True`` (or a :class:`HillSmoothing` instance) each curve is
replaced by a C2 approximation for the optimiser (exact Hessians need
continuous second derivatives).  Two private C2 building blocks are used, both
piecewise polynomials of compact support, so a smooth curve coincides *exactly*
with the published one outside a band of half-width ``w`` around each former
kink:

* a smooth ramp ``r_w(x)`` replacing ``max(x, 0)``: 0 for ``x <= -w``, ``x`` for
  ``x >= w`` and ``w (2u^3 - u^4)``, ``u = (x + w)/(2w)`` in between (its
  derivative is the cubic smoothstep, so it is C2; ``r_w(0) = 3w/16``);
* a quintic smoothstep ``s_w(x) = u^3 (10 - 15u + 6u^2)`` used to blend two
  smooth branches that join with C1 or near-C1 contact.

Applied to the curves:

* ``f_l`` (eq. 18): every corner at l1, l2, 0, l3, l4 is rounded with
  ``r_w`` (width ``fl_width_m``); the rounded curve stays in ``[0, 1]``;
* ``F_PEC`` (eq. 17): ``k1 (exp(k2 r_w(dl)) - 1)`` (width ``pec_width_m``);
* ``F_SEC`` (eq. 15-16): the toe at 0 via ``r_w`` (``sec_toe_width_m``), the C1-only
  join of the exponential and linear parts at ``dl_SEC1`` blended with ``s_w``
  (``sec_join_width_m``);
* ``f_v`` (eq. 19): the kink at ``v_max`` via ``r_w`` in velocity
  (``fv_vmax_width_m_s``); the join at 0 is only near-C1 (the two slopes are
  41.836 and 41.817 s/m, see below) and its second derivative jumps, so the two
  hyperbolae are blended with ``s_w`` (``fv_join_width_m_s``);
* activation (eq. 14): ``A0 + r_w(S - exp(-t/tau) - A0)`` (``act_width``).

Maximum deviation from the exact curves with the default :class:`HillSmoothing`
and the Table 1 parameters, measured by dense sampling (>= 2e5 points over
dl_CC in [l1 - 2 mm, l4 + 2 mm], v_CC in [2 v_max, 1 m/s], dl_SEC in
[-1, 5] mm, dl_PEC in [-10, 25] mm, t in [-0.1, 1] s; checked in
``tests/muscles/test_hill.py``):

==========  ==========================  ==========================================
curve       max abs(smooth - exact)     relative
==========  ==========================  ==========================================
f_l         0.0050 (at l1)              fraction (f_l is normalised to 1)
f_v         0.0014 (at v_max)           fraction (f_v is normalised to 1)
F_SEC       6.9e-3 N (near dl_SEC1)     6.1e-4 F_im (2.9e-3 of the finger 2.4 N)
F_PEC       7.1e-3 N (at 0)             6.4e-4 F_im (3.0e-3 of the finger 2.4 N)
activation  9.3e-4 (where A leaves A0)  fraction of full activation
==========  ==========================  ==========================================

So the force curves are within 1 % of F_im (also for the finger, F_im = 2.4 N),
and the active force ``A F_im f_l f_v`` deviates by at most about
``(0.0050 * 1.4 + 0.0014) F_im`` < 1 % of F_im.

Slopes of eq. (19) at v_CC = 0
------------------------------
With Table 1 both branches give ``f_v(0) = 1`` exactly (``C = B (A - 1)``, which
:class:`HillParameters` enforces).  Their slopes are
``-(1 + 1/gamma)/v_max = 41.836 s/m`` (concentric) and
``-C/(B^2 v_max) = 41.817 s/m`` (eccentric), i.e. about 0.0418 s/mm as stated:
equal to 0.05 %, so the published curve is C1 only to that accuracy.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, TypeAlias

import casadi as ca
import numpy as np

from musclefinger.errors import DomainError, ParameterError, UnknownNameError

from . import degroote2016 as dg
from .degroote2016 import MUSCLE_MODELS, DeGrooteParameters

__all__ = [
    "HillParameters",
    "HillSmoothing",
    "MuscleParameters",
    "MUSCLE_MODELS",
    "with_muscle_model",
    "DEFAULT_SMOOTHING",
    "FV_INVERSE_EPS",
    "force_length",
    "force_velocity",
    "force_velocity_inverse",
    "force_velocity_inverse_in_domain",
    "sec_force",
    "pec_force",
    "sec_energy",
    "pec_energy",
    "activation",
    "sec_elongation",
    "pec_elongation",
]

#: A value the curves accept and return: float, numpy array or CasADi SX/MX/DM.
Value: TypeAlias = "float | np.ndarray | ca.SX | ca.MX | ca.DM"

#: The parameters of a muscle of either model (:data:`MUSCLE_MODELS`).
MuscleParameters: TypeAlias = "HillParameters | DeGrooteParameters"

#: Default margin below the eccentric asymptote ``A`` at which the regularised
#: inverse of eq. (19) saturates (dimensionless, fraction of ``f_v``).
FV_INVERSE_EPS = 1e-3

_CASADI_TYPES = (ca.SX, ca.MX, ca.DM)


# --------------------------------------------------------------------------- backend


class _Ops:
    """Elementwise operations on one backend (numpy or CasADi)."""

    __slots__ = ("casadi", "scalar", "_inputs")

    def __init__(self, casadi: bool, scalar: bool, inputs: tuple[Any, ...]) -> None:
        self.casadi = casadi
        self.scalar = scalar
        self._inputs = inputs

    def where(self, cond: Any, a: Any, b: Any) -> Any:
        if self.casadi:
            return ca.if_else(cond, a, b)
        return np.where(cond, a, b)

    def exp(self, x: Any) -> Any:
        return ca.exp(x) if self.casadi else np.exp(x)

    def expm1(self, x: Any) -> Any:
        return ca.expm1(x) if self.casadi else np.expm1(x)

    def at_least(self, x: Any, lo: Any) -> Any:
        """``max(x, lo)`` that is the identity (derivative 1) at ``x == lo``."""
        return self.where(x >= lo, x, lo)

    def at_most(self, x: Any, hi: Any) -> Any:
        """``min(x, hi)`` that is the identity (derivative 1) at ``x == hi``."""
        return self.where(x <= hi, x, hi)

    def between(self, x: Any, lo: Any, hi: Any) -> Any:
        return self.at_most(self.at_least(x, lo), hi)

    def logical_and(self, a: Any, b: Any) -> Any:
        if self.casadi:
            return ca.logic_and(_to_casadi(a), _to_casadi(b))
        return np.logical_and(a, b)

    def finish(self, x: Any) -> Any:
        """Return a float for scalar numeric input; propagate NaN input as NaN."""
        if self.casadi:
            return x
        nan = np.zeros(np.shape(x), dtype=bool)
        for a in self._inputs:
            nan = nan | np.isnan(a)
        x = np.where(nan, np.nan, x) if nan.any() else np.asarray(x, dtype=float)
        return float(x) if self.scalar else x

    def finish_bool(self, x: Any) -> Any:
        if self.casadi:
            return x
        return bool(x) if self.scalar else np.asarray(x, dtype=bool)


def _to_casadi(a: Any) -> Any:
    if isinstance(a, _CASADI_TYPES):
        return a
    if np.ndim(a) == 0:
        return float(a)
    return ca.DM(np.asarray(a, dtype=float))


def _prepare(*args: Any) -> tuple[_Ops, list[Any]]:
    """Choose the backend for ``args`` and convert them to it."""
    if any(isinstance(a, _CASADI_TYPES) for a in args):
        conv = [_to_casadi(a) for a in args]
        return _Ops(True, False, ()), conv
    arrs = [np.asarray(a, dtype=float) for a in args]
    scalar = all(a.ndim == 0 for a in arrs)
    return _Ops(False, scalar, tuple(arrs)), arrs


def _numeric_values(x: Any) -> np.ndarray | None:
    """Values of numeric input (float, array, DM); ``None`` for SX/MX symbols."""
    if isinstance(x, (ca.SX, ca.MX)):
        return None
    if isinstance(x, ca.DM):
        return np.array(x, dtype=float)
    return np.asarray(x, dtype=float)


def _dg_fv_range(p: DeGrooteParameters) -> tuple[float, float]:
    """De Groote's ``f_v`` at ``v = -|v_max|`` and ``+|v_max|``: the range within which
    the clipped inverse is exact (OpenSim bounds the fibre velocity to that interval)."""
    return (float(dg.force_velocity(-1.0, p.curves)), float(dg.force_velocity(1.0, p.curves)))


def _ramp(o: _Ops, x: Any) -> Any:
    """``max(x, 0)``."""
    return o.where(x > 0, x, 0.0)


def _smooth_ramp(o: _Ops, x: Any, w: float) -> Any:
    """C2 ramp: 0 for x <= -w, x for x >= w, ``w (2u^3 - u^4)`` in between."""
    u = o.between((x + w) / (2.0 * w), 0.0, 1.0)
    poly = w * u * u * u * (2.0 - u)
    return o.where(x >= w, x, poly)


def _smooth_step(o: _Ops, x: Any, w: float) -> Any:
    """C2 quintic smoothstep from 0 (x <= -w) to 1 (x >= w)."""
    u = o.between((x + w) / (2.0 * w), 0.0, 1.0)
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


# ------------------------------------------------------------------------ parameters


def _check_finite_real(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ParameterError(
            "Hill muscle parameter must be a real number",
            field=name,
            value=value,
            valid="a finite float",
        )
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(
            "Hill muscle parameter must be finite", field=name, value=v, valid="a finite float"
        )
    return v


def _bad(name: str, value: float, valid: str) -> ParameterError:
    return ParameterError(
        "non-physical Hill muscle parameter", field=name, value=value, valid=valid
    )


@dataclass(frozen=True)
class HillParameters:
    """Parameters of the [CC] Hill muscle, Table 1 of Maas et al. (2011) in SI units.

    The defaults are Table 1 (rat M. gastrocnemius medialis, Siebert et al. 2008)
    converted to SI.  All fields are validated on construction (and by
    :meth:`replace`); a non-physical value raises :class:`ParameterError` naming
    the field, the value and the valid range.

    Attributes
    ----------
    l1_m, l2_m, l3_m, l4_m : float
        Corner elongations of the force-length relation, eq. (18) [m];
        ``l1 < l2 < 0 < l3 < l4``.
    fc : float
        ``f_l`` at ``l2``, where the ascending limb changes slope, eq. (18)
        [-, fraction of F_im], in (0, 1].
    v_max_m_s : float
        Maximal shortening velocity of the CC, eq. (19) [m/s], negative.
    gamma : float
        Curvature of the Hill hyperbola, eq. (19) [-], positive.
    k1_n : float
        PEC force scale, eq. (17) [N], >= 0 (0 disables the PEC).
    k2_per_m : float
        PEC exponential rate, eq. (17) [1/m], positive.
    f1_n : float
        SEC force at the exponential-to-linear transition, eq. (15)-(16) [N].
    dl_sec1_m : float
        SEC elongation at the transition, eq. (15)-(16) [m].
    ksh : float
        SEC shape parameter, eq. (15)-(16) [-].
    l_m_m : float
        SEC slack length plus CC optimal length, eq. (20) [m].
    f_im_n : float
        Maximal isometric force of the CC, eq. (13) [N].
    stimulus : float
        Stimulus ``S`` of eq. (14) [-], in (a0, 1].
    a0 : float
        Pre-activation ``A0`` of eq. (14) [-], in (0, 1).
    tau_s : float
        Calcium time constant of eq. (14) [s].
    ecc_a, ecc_b, ecc_c : float
        ``A``, ``B``, ``C`` of the eccentric branch of eq. (19) [-]; ``A > 1`` is the
        asymptote of ``f_v`` for fast lengthening.  ``f_v(0) = 1`` (continuity of
        eq. 19) requires ``C = B (A - 1)``, which Table 1 satisfies and which is
        enforced to a relative 1e-6.
    l_mslack_m : float
        SEC slack length plus PEC slack length, eq. (21) [m].  **Not given in
        the paper; the default is ours**: ``l_mslack = l_m`` (44.8 mm).  Because
        the PEC is parallel to the CC, the PEC and CC lengths are equal, and
        eq. (20)-(21) give ``dl_PEC = dl_CC + l_m - l_mslack``.  Setting the PEC
        slack length equal to the CC optimal length makes ``dl_PEC = dl_CC``:
        passive force appears only when the CC is longer than optimal, the
        usual assumption for skeletal muscle (passive tension rises on the
        descending limb of the force-length curve), and no passive force acts
        at and below the plateau.  Note that :meth:`replace` does not move it
        along when ``l_m_m`` is changed.
    pcsa_m2 : float
        Physiological cross-sectional area [m^2], used only by a "muscle stress"
        objective (``F_MTC / pcsa``).  Not in the paper.  **Our assumption**:
        ``pcsa = F_im / sigma`` with a specific tension ``sigma = 0.25 MPa``, a
        value commonly assumed for mammalian skeletal muscle (reported values
        scatter over roughly 0.2-0.35 MPa); the default is
        ``11.2 N / 0.25 MPa = 4.48e-5 m^2`` and :meth:`finger` uses
        ``2.4 N / 0.25 MPa = 9.6e-6 m^2``.  Not moved along by :meth:`replace`.
    """

    l1_m: float = -7.23e-3
    l2_m: float = -2.5e-3
    l3_m: float = 1.05e-3
    l4_m: float = 21e-3
    fc: float = 0.84
    v_max_m_s: float = -0.1822
    gamma: float = 0.151
    k1_n: float = 0.4509
    k2_per_m: float = 83.6
    f1_n: float = 1.3482
    dl_sec1_m: float = 0.7427e-3
    ksh: float = 4.3555
    l_m_m: float = 44.8e-3
    f_im_n: float = 11.2
    stimulus: float = 1.0
    a0: float = 0.01
    tau_s: float = 0.065
    ecc_a: float = 1.4
    ecc_b: float = 0.0525
    ecc_c: float = 0.021
    l_mslack_m: float = 44.8e-3
    pcsa_m2: float = 11.2 / 0.25e6

    model = "maas2011"

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, _check_finite_real(f.name, getattr(self, f.name)))
        positive = {
            "f_im_n": "> 0 N",
            "gamma": "> 0",
            "k2_per_m": "> 0 1/m",
            "f1_n": "> 0 N",
            "dl_sec1_m": "> 0 m",
            "ksh": "> 0",
            "l_m_m": "> 0 m",
            "tau_s": "> 0 s",
            "ecc_b": "> 0",
            "ecc_c": "> 0",
            "l_mslack_m": "> 0 m",
            "pcsa_m2": "> 0 m^2",
        }
        for name, valid in positive.items():
            if getattr(self, name) <= 0.0:
                raise _bad(name, getattr(self, name), valid)
        if self.k1_n < 0.0:
            raise _bad("k1_n", self.k1_n, ">= 0 N")
        if not self.l1_m < self.l2_m:
            raise _bad("l1_m", self.l1_m, f"l1_m < l2_m = {self.l2_m!r} m (l1 < l2 < 0 < l3 < l4)")
        if not self.l2_m < 0.0:
            raise _bad("l2_m", self.l2_m, "l1_m < l2_m < 0 m (l1 < l2 < 0 < l3 < l4)")
        if not self.l3_m > 0.0:
            raise _bad("l3_m", self.l3_m, "0 < l3_m < l4_m (l1 < l2 < 0 < l3 < l4)")
        if not self.l4_m > self.l3_m:
            raise _bad("l4_m", self.l4_m, f"l4_m > l3_m = {self.l3_m!r} m (l1 < l2 < 0 < l3 < l4)")
        if not 0.0 < self.fc <= 1.0:
            raise _bad("fc", self.fc, "(0, 1]")
        if not self.v_max_m_s < 0.0:
            raise _bad("v_max_m_s", self.v_max_m_s, "< 0 m/s (shortening is negative)")
        if not 0.0 < self.a0 < 1.0:
            raise _bad("a0", self.a0, "(0, 1)")
        if not self.a0 < self.stimulus <= 1.0:
            raise _bad("stimulus", self.stimulus, f"(a0, 1] = ({self.a0!r}, 1]")
        if not self.ecc_a > 1.0:
            raise _bad("ecc_a", self.ecc_a, "> 1 (eccentric asymptote of f_v)")
        c_cont = self.ecc_b * (self.ecc_a - 1.0)
        if abs(self.ecc_c - c_cont) > 1e-6 * c_cont:
            raise _bad(
                "ecc_c",
                self.ecc_c,
                f"ecc_b * (ecc_a - 1) = {c_cont!r} (f_v(0) = 1, continuity of eq. 19)",
            )

    # -- constructors --------------------------------------------------------------

    def replace(self, **changes: float) -> HillParameters:
        """Return a copy with ``changes`` applied, validated again.

        Raises
        ------
        UnknownNameError
            If a key is not a field name.
        ParameterError
            If the result is non-physical.
        """
        names = [f.name for f in dataclasses.fields(self)]
        for key in changes:
            if key not in names:
                raise UnknownNameError("HillParameters field", key, names)
        return dataclasses.replace(self, **changes)

    @classmethod
    def finger(cls, **changes: float) -> HillParameters:
        """Table 1 with ``F_im = 2.4 N``, as the paper uses for the finger muscles.

        ``pcsa_m2`` is scaled accordingly (2.4 N / 0.25 MPa = 9.6e-6 m^2).
        Further ``changes`` are applied on top (see :meth:`replace`).
        """
        return cls().replace(**{"f_im_n": 2.4, "pcsa_m2": 2.4 / 0.25e6, **changes})

    # -- derived quantities ---------------------------------------------------------

    @property
    def sec_exp_scale_n(self) -> float:
        """``F1 / (exp(ksh) - 1)``, the scale of the exponential SEC part, eq. (15) [N]."""
        return self.f1_n / math.expm1(self.ksh)

    @property
    def sec_stiffness_n_per_m(self) -> float:
        """Stiffness ``k`` of the linear SEC part, eq. (16) [N/m] (~8009 N/m for Table 1)."""
        return self.sec_exp_scale_n * self.ksh / self.dl_sec1_m * math.exp(self.ksh)

    @property
    def fl_slopes_per_m(self) -> tuple[float, float, float]:
        """Slopes of the three sloped pieces of eq. (18) [1/m]: [l1,l2], [l2,0], [l3,l4]."""
        return (
            self.fc / (self.l2_m - self.l1_m),
            (self.fc - 1.0) / self.l2_m,
            -1.0 / (self.l4_m - self.l3_m),
        )

    @property
    def fv_slope_concentric_s_per_m(self) -> float:
        """``d f_v / d v_CC`` of the concentric branch of eq. (19) at 0 [s/m]."""
        return -(1.0 + 1.0 / self.gamma) / self.v_max_m_s

    @property
    def fv_slope_eccentric_s_per_m(self) -> float:
        """``d f_v / d v_CC`` of the eccentric branch of eq. (19) at 0 [s/m]."""
        return -self.ecc_c / (self.ecc_b**2 * self.v_max_m_s)

    @property
    def specific_tension_pa(self) -> float:
        """``F_im / pcsa`` [Pa] (0.25 MPa for the defaults)."""
        return self.f_im_n / self.pcsa_m2


@dataclass(frozen=True)
class HillSmoothing:
    """Half-widths of the C2 smoothing bands (see the module docstring).

    Outside a band of half-width ``w`` around each former kink the smooth curve
    equals the published one exactly.  The widths are checked against the
    parameters when used (bands of one curve must not overlap, and the blended
    branches must stay finite): :class:`ParameterError` otherwise.

    Attributes
    ----------
    fl_width_m : float
        Corners of ``f_l``, eq. (18) [m]; < half the smallest corner spacing.
    fv_vmax_width_m_s : float
        Kink of ``f_v`` at ``v_max``, eq. (19) [m/s].
    fv_join_width_m_s : float
        Blend of the two hyperbolae of eq. (19) at 0 [m/s]; < ``B |v_max| / 2``.
    sec_toe_width_m : float
        Kink of ``F_SEC`` at 0, eq. (15) [m].
    sec_join_width_m : float
        Blend at ``dl_SEC1``, eq. (15)-(16) [m].
    pec_width_m : float
        Kink of ``F_PEC`` at 0, eq. (17) [m].
    act_width : float
        Max with ``A0`` in eq. (14) [-]; with ``act_width <= A0 + 1 - S`` the smooth
        activation still starts at exactly ``A0``.
    """

    fl_width_m: float = 0.15e-3
    fv_vmax_width_m_s: float = 0.01
    fv_join_width_m_s: float = 1e-3
    sec_toe_width_m: float = 0.1e-3
    sec_join_width_m: float = 0.1e-3
    pec_width_m: float = 1e-3
    act_width: float = 0.005

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = _check_finite_real(f.name, getattr(self, f.name))
            if v <= 0.0:
                raise ParameterError(
                    "smoothing width must be positive", field=f.name, value=v, valid="> 0"
                )
            object.__setattr__(self, f.name, v)
        if self.act_width >= 1.0:
            raise ParameterError(
                "smoothing width out of range",
                field="act_width",
                value=self.act_width,
                valid="(0, 1)",
            )


#: The smoothing used by ``smooth=True``.
DEFAULT_SMOOTHING = HillSmoothing()


def _smoothing(smooth: bool | HillSmoothing) -> HillSmoothing | None:
    if isinstance(smooth, HillSmoothing):
        return smooth
    if smooth is True or smooth is False or isinstance(smooth, np.bool_):
        return DEFAULT_SMOOTHING if smooth else None
    raise ParameterError(
        "smooth must be a bool or a HillSmoothing",
        field="smooth",
        value=smooth,
        valid="True, False or HillSmoothing(...)",
    )


def _width_error(name: str, value: float, limit: float, why: str) -> ParameterError:
    return ParameterError(
        f"smoothing width too large: {why}", field=name, value=value, valid=f"(0, {limit!r})"
    )


# --------------------------------------------------------------------------- curves


def force_length(dl_cc_m: Value, p: HillParameters, smooth: bool | HillSmoothing = False) -> Value:
    """Force-length factor ``f_l(dl_CC)`` of the CC, eq. (18).

    Piecewise linear and continuous: 0 up to ``l1``, rising to ``fc`` at ``l2``
    and to 1 at 0, plateau 1 on ``[0, l3]``, falling to 0 at ``l4``, 0 beyond.

    Parameters
    ----------
    dl_cc_m : float, array or CasADi
        CC elongation from its optimal length [m].
    p : HillParameters
        Muscle parameters.
    smooth : bool or HillSmoothing
        Round the five corners with the C2 ramp of half-width ``fl_width_m``.

    Returns
    -------
    float, array or CasADi
        ``f_l`` [-], in [0, 1].
    """
    if isinstance(p, DeGrooteParameters):
        return dg.force_length_si(dl_cc_m, p)
    o, (x,) = _prepare(dl_cc_m)
    l1, l2, l3, l4 = p.l1_m, p.l2_m, p.l3_m, p.l4_m
    s1, s2, s4 = p.fl_slopes_per_m
    f = o.where(
        x < l1,
        0.0,
        o.where(
            x <= l2,
            s1 * (x - l1),
            o.where(
                x <= 0.0,
                p.fc + s2 * (x - l2),
                o.where(x <= l3, 1.0, o.where(x <= l4, 1.0 - (x - l3) / (l4 - l3), 0.0)),
            ),
        ),
    )
    sm = _smoothing(smooth)
    if sm is not None:
        w = sm.fl_width_m
        limit = 0.5 * min(l2 - l1, -l2, l3, l4 - l3)
        if w >= limit:
            raise _width_error("fl_width_m", w, limit, "corners of f_l (eq. 18) would overlap")
        for corner, dslope in ((l1, s1), (l2, s2 - s1), (0.0, -s2), (l3, s4), (l4, -s4)):
            f = f + dslope * (_smooth_ramp(o, x - corner, w) - _ramp(o, x - corner))
    return o.finish(f)


def _fv_check(sm: HillSmoothing, p: HillParameters) -> None:
    vmax = -p.v_max_m_s
    lim_j = 0.5 * vmax * min(p.ecc_b, p.gamma)
    if sm.fv_join_width_m_s >= lim_j:
        raise _width_error(
            "fv_join_width_m_s",
            sm.fv_join_width_m_s,
            lim_j,
            "the blended hyperbolae of eq. (19) have poles nearby",
        )
    lim_v = 0.5 * vmax - sm.fv_join_width_m_s
    if sm.fv_vmax_width_m_s >= lim_v:
        raise _width_error(
            "fv_vmax_width_m_s",
            sm.fv_vmax_width_m_s,
            lim_v,
            "the smoothing bands of f_v (eq. 19) would overlap",
        )


def force_velocity(
    v_cc_m_s: Value, p: HillParameters, smooth: bool | HillSmoothing = False
) -> Value:
    """Force-velocity factor ``f_v(v_CC)`` of the CC, eq. (19).

    * eccentric, ``v_CC > 0``: ``C / (v_CC/v_max - B) + A`` (tends to ``A`` as
      ``v_CC -> +inf``);
    * concentric, ``v_max <= v_CC <= 0``: ``(v_max - v_CC) / (v_max + v_CC/gamma)``;
    * ``v_CC < v_max``: 0.

    ``f_v(0) = 1``, ``f_v(v_max) = 0``; the slopes at 0 are
    :attr:`HillParameters.fv_slope_concentric_s_per_m` (41.836 s/m) and
    :attr:`HillParameters.fv_slope_eccentric_s_per_m` (41.817 s/m).

    Parameters
    ----------
    v_cc_m_s : float, array or CasADi
        CC velocity [m/s], lengthening positive.
    p : HillParameters
        Muscle parameters.
    smooth : bool or HillSmoothing
        C2 variant: kink at ``v_max`` rounded (``fv_vmax_width_m_s``) and the two
        hyperbolae blended around 0 (``fv_join_width_m_s``).

    Returns
    -------
    float, array or CasADi
        ``f_v`` [-], in [0, A).
    """
    if isinstance(p, DeGrooteParameters):
        return dg.force_velocity_si(v_cc_m_s, p)
    o, (v,) = _prepare(v_cc_m_s)
    vmax, g, a, b, c = p.v_max_m_s, p.gamma, p.ecc_a, p.ecc_b, p.ecc_c
    sm = _smoothing(smooth)
    if sm is None:
        vc = o.between(v, vmax, 0.0)
        ve = o.at_least(v, 0.0)
        conc = (vmax - vc) / (vmax + vc / g)
        ecc = c / (ve / vmax - b) + a
        f = o.where(v > 0.0, ecc, o.where(v >= vmax, conc, 0.0))
        return o.finish(f)
    _fv_check(sm, p)
    wj = sm.fv_join_width_m_s
    vs = vmax + _smooth_ramp(o, v - vmax, sm.fv_vmax_width_m_s)
    vc = o.at_most(vs, wj)
    ve = o.at_least(vs, -wj)
    conc = (vmax - vc) / (vmax + vc / g)
    ecc = c / (ve / vmax - b) + a
    f = conc + _smooth_step(o, vs, wj) * (ecc - conc)
    return o.finish(f)


def force_velocity_inverse_in_domain(f_v: Value, p: HillParameters, eps: float = 0.0) -> Value:
    """Whether ``f_v`` lies where eq. (19) can be inverted: ``0 <= f_v < A`` (and ``<= A - eps``).

    With ``eps > 0`` this is exactly the set where the regularised inverse
    (``force_velocity_inverse(..., clip=True, eps=eps)``) equals the exact one.

    Parameters
    ----------
    f_v : float, array or CasADi
        Force-velocity factor [-].
    p : HillParameters
        Muscle parameters.
    eps : float
        Margin below ``A`` [-], >= 0.

    Returns
    -------
    bool, bool array or CasADi 0/1 expression
        NaN gives False.
    """
    if isinstance(p, DeGrooteParameters):
        o, (f,) = _prepare(f_v)
        lo, hi = _dg_fv_range(p)
        return o.finish_bool(o.logical_and(f >= lo, f <= hi))
    o, (f,) = _prepare(f_v)
    a = p.ecc_a
    res = o.logical_and(o.logical_and(f >= 0.0, f < a), f <= a - eps)
    return o.finish_bool(res)


def _check_eps(eps: float, p: HillParameters) -> float:
    e = float(eps)
    if not (math.isfinite(e) and 0.0 < e < p.ecc_a - 1.0):
        raise ParameterError(
            "invalid margin of the regularised f_v inverse",
            field="eps",
            value=eps,
            valid=f"(0, A - 1) = (0, {p.ecc_a - 1.0!r})",
        )
    return e


def _fv_domain_error(vals: np.ndarray, p: HillParameters) -> DomainError:
    bad = vals[~((vals >= 0.0) & (vals < p.ecc_a))]
    shown = bad[:5].tolist()
    return DomainError(
        f"f_v outside the invertible range of eq. (19) ({bad.size} value(s), e.g. {shown})",
        field="f_v",
        value=shown[0] if bad.size == 1 else shown,
        valid=f"[0, A) = [0, {p.ecc_a!r})",
        hint="f_v >= A means a lengthening force no CC velocity can produce; "
        "use clip=True for a regularised inverse",
    )


def force_velocity_inverse(
    f_v: Value,
    p: HillParameters,
    clip: bool | None = None,
    eps: float = FV_INVERSE_EPS,
) -> Value:
    """Closed-form inverse of eq. (19): the CC velocity ``v_CC`` giving ``f_v``.

    * concentric, ``0 <= f_v <= 1``: ``v_CC = v_max (1 - f_v) / (1 + f_v/gamma)``;
    * eccentric, ``1 < f_v < A``: ``v_CC = v_max (B + C / (f_v - A))``.

    Values ``f_v < 0`` or ``f_v >= A`` have no inverse.

    Parameters
    ----------
    f_v : float, array or CasADi
        Force-velocity factor [-].
    p : HillParameters
        Muscle parameters.
    clip : bool or None
        ``False``: exact inverse; numeric input (float, array, ``DM``) outside
        ``[0, A)`` or NaN raises :class:`DomainError`.  ``True``: regularised
        inverse, ``f_v`` is clipped into ``[0, A - eps]`` first, so the result is
        finite everywhere (``v_max`` below the range, the saturation velocity
        ``v_max (B - C/eps)`` above it; 3.82 m/s for Table 1 and the default
        ``eps``); flag the clipped points with
        :func:`force_velocity_inverse_in_domain` (same ``eps``).  ``None``
        (default): ``False`` for numeric input, ``True`` for ``SX``/``MX``
        symbols, whose domain cannot be checked; ``clip=False`` with symbols
        raises :class:`ParameterError`.
    eps : float
        Margin below ``A`` for the clipped inverse [-], in (0, A - 1).

    Returns
    -------
    float, array or CasADi
        ``v_CC`` [m/s], lengthening positive.

    Raises
    ------
    DomainError
        Numeric ``f_v`` outside ``[0, A)`` or NaN and not clipping (NaN also when
        clipping: it cannot be clipped).
    """
    if isinstance(p, DeGrooteParameters):
        if clip is None:
            clip = _numeric_values(f_v) is None
        if clip:
            o, (f,) = _prepare(f_v)
            f_v = o.finish(o.between(f, *_dg_fv_range(p)))
        return dg.force_velocity_inverse_si(f_v, p)
    vals = _numeric_values(f_v)
    if clip is None:
        clip = vals is None
    if vals is None and not clip:
        raise ParameterError(
            "the exact f_v inverse cannot check the domain of CasADi symbols",
            field="clip",
            value=clip,
            valid="True or None for SX/MX input",
        )
    if vals is not None:
        if np.isnan(vals).any():
            raise DomainError(
                "f_v is NaN; eq. (19) cannot be inverted",
                field="f_v",
                value=float("nan"),
                valid=f"[0, {p.ecc_a!r})",
            )
        if not clip and not ((vals >= 0.0) & (vals < p.ecc_a)).all():
            raise _fv_domain_error(vals, p)
    o, (f,) = _prepare(f_v)
    if clip:
        f = o.between(f, 0.0, p.ecc_a - _check_eps(eps, p))
    vmax, g, a, b, c = p.v_max_m_s, p.gamma, p.ecc_a, p.ecc_b, p.ecc_c
    # each branch on its own interval; f < A (checked or clipped) keeps f - A < 0
    fc_ = o.at_most(f, 1.0)
    fe_ = o.at_least(f, 1.0)
    conc = vmax * (1.0 - fc_) / (1.0 + fc_ / g)
    ecc = vmax * (b + c / (fe_ - a))
    return o.finish(o.where(f <= 1.0, conc, ecc))


def sec_force(dl_sec_m: Value, p: HillParameters, smooth: bool | HillSmoothing = False) -> Value:
    """Force of the serial elastic component ``F_SEC(dl_SEC)``, eq. (15)-(16).

    0 for ``dl <= 0``; ``F1/(exp(ksh) - 1) (exp(ksh dl/dl_SEC1) - 1)`` for
    ``0 < dl < dl_SEC1``; ``F1 + k (dl - dl_SEC1)`` beyond, with ``k`` of eq. (16)
    (:attr:`HillParameters.sec_stiffness_n_per_m`), so the curve is C1 at the
    join and ``F_SEC(dl_SEC1) = F1``.

    Parameters
    ----------
    dl_sec_m : float, array or CasADi
        SEC elongation [m].
    p : HillParameters
        Muscle parameters.
    smooth : bool or HillSmoothing
        C2 variant: toe at 0 rounded (``sec_toe_width_m``), join at ``dl_SEC1``
        blended (``sec_join_width_m``).

    Returns
    -------
    float, array or CasADi
        ``F_SEC`` [N], >= 0; this is the MTC force ``F_MTC`` on the skeleton.
    """
    if isinstance(p, DeGrooteParameters):
        return dg.sec_force(dl_sec_m, p)
    o, (x,) = _prepare(dl_sec_m)
    d1, ksh, f1, k, a = p.dl_sec1_m, p.ksh, p.f1_n, p.sec_stiffness_n_per_m, p.sec_exp_scale_n
    sm = _smoothing(smooth)
    if sm is None:
        xe = o.between(x, 0.0, d1)
        expo = a * o.expm1(ksh * xe / d1)
        lin = f1 + k * (x - d1)
        return o.finish(o.where(x <= 0.0, 0.0, o.where(x < d1, expo, lin)))
    w0, wj = sm.sec_toe_width_m, sm.sec_join_width_m
    if w0 + wj >= d1:
        raise _width_error(
            "sec_join_width_m",
            wj,
            d1 - w0,
            "sec_toe_width_m + sec_join_width_m must be < dl_sec1_m",
        )
    xs = _smooth_ramp(o, x, w0)
    expo = a * o.expm1(ksh * o.at_most(xs, d1 + wj) / d1)
    lin = f1 + k * (xs - d1)
    return o.finish(expo + _smooth_step(o, xs - d1, wj) * (lin - expo))


def pec_force(dl_pec_m: Value, p: HillParameters, smooth: bool | HillSmoothing = False) -> Value:
    """Force of the parallel elastic component ``F_PEC(dl_PEC)``, eq. (17).

    ``k1 (exp(k2 dl) - 1)`` for ``dl > 0``, else 0.

    Parameters
    ----------
    dl_pec_m : float, array or CasADi
        PEC elongation [m] (:func:`pec_elongation`).
    p : HillParameters
        Muscle parameters.
    smooth : bool or HillSmoothing
        C2 variant ``k1 (exp(k2 r_w(dl)) - 1)`` (``pec_width_m``).

    Returns
    -------
    float, array or CasADi
        ``F_PEC`` [N], >= 0.  (Overflows to inf only for absurd elongations,
        ``dl > 709/k2`` = 8.5 m for Table 1.)
    """
    if isinstance(p, DeGrooteParameters):
        return dg.pec_force(dl_pec_m, p)
    o, (x,) = _prepare(dl_pec_m)
    sm = _smoothing(smooth)
    xs = _ramp(o, x) if sm is None else _smooth_ramp(o, x, sm.pec_width_m)
    return o.finish(p.k1_n * o.expm1(p.k2_per_m * xs))


# ------------------------------------------------------------------- elastic energies

#: Gauss-Legendre rule for the smoothing bands of the energies: nodes mapped to [0, 1]
#: and their weights (summing to 1).
_GL_X, _GL_W = np.polynomial.legendre.leggauss(10)
_GL_NODES = tuple(float(v) for v in 0.5 * (1.0 + _GL_X))
_GL_WEIGHTS = tuple(float(v) for v in 0.5 * _GL_W)

# |z| below which expm1(z) - z is summed as its Taylor series (11 terms, error < 1e-17
# relative): the difference would cancel, and so would CasADi's derivative exp(z) - 1.
_EM1MX_SERIES = 0.1
_EM1MX_COEFFS = tuple(1.0 / math.factorial(n) for n in range(2, 13))


def _expm1_minus_x(o: _Ops, z: Any) -> Any:
    """``expm1(z) - z`` for ``z >= 0`` without cancellation, nor in its derivative."""
    zs = o.at_most(z, _EM1MX_SERIES)
    ze = o.at_least(z, _EM1MX_SERIES)
    series = _EM1MX_COEFFS[-1]
    for c in reversed(_EM1MX_COEFFS[:-1]):
        series = c + zs * series
    return o.where(z < _EM1MX_SERIES, zs * zs * series, o.expm1(ze) - ze)


def _expm1_minus_x_const(z: float) -> float:
    """:func:`_expm1_minus_x` of a float constant, by the same formula."""
    return float(_expm1_minus_x(_Ops(False, True, ()), np.asarray(z, dtype=float)))


def _piece(o: _Ops, x: Any, lo: float, hi: float) -> Any:
    """``clamp(x, lo, hi)`` with derivative 1 on ``[lo, hi)`` only, so that the pieces
    ``[lo, hi)`` of a sum of clamped integrals never count a breakpoint twice."""
    return o.where(x < lo, lo, o.where(x < hi, x, hi))


def _band_integral(force: Any, y: Any, lo: float) -> Any:
    """``int_lo^y force(t) dt`` for ``y >= lo`` by the 10-point Gauss-Legendre rule."""
    h = y - lo
    total = 0.0
    for c, wgt in zip(_GL_NODES, _GL_WEIGHTS, strict=True):
        total = total + wgt * force(lo + c * h)
    return h * total


def sec_energy(dl_sec_m: Value, p: HillParameters, smooth: bool | HillSmoothing = False) -> Value:
    """Elastic energy stored in the serial elastic component, the integral of eq. (15)-(16).

    ``E_SEC(dl) = int_{-inf}^{dl} F_SEC(s) ds`` with :func:`sec_force`, so
    ``dE_SEC/d dl_SEC = F_SEC``: the SEC as a spring potential (e.g. in a discrete
    Lagrangian).  With ``a = F1/(exp(ksh) - 1)``
    (:attr:`HillParameters.sec_exp_scale_n`) and ``k`` of eq. (16):

    * 0 for ``dl <= 0``;
    * ``a (dl_SEC1/ksh (exp(ksh dl/dl_SEC1) - 1) - dl)`` for ``0 < dl < dl_SEC1``;
    * its value at ``dl_SEC1`` plus ``F1 (dl - dl_SEC1) + k/2 (dl - dl_SEC1)^2`` beyond.

    ``expm1(z) - z`` is summed as a Taylor series for ``z < 0.1``, so neither the
    energy nor its CasADi derivative cancels near the toe: the exact derivative
    equals :func:`sec_force` to 1.3e-15 relative (round-off) for Table 1.

    Parameters
    ----------
    dl_sec_m : float, array or CasADi
        SEC elongation [m].
    p : HillParameters
        Muscle parameters.
    smooth : bool or HillSmoothing
        Energy of the C2 force curve (:func:`sec_force` with ``smooth``; a C3
        energy).  Closed forms where that curve is exactly a closed-form expression:
        0 below ``-w0``, the exponential of eq. (15) on ``[w0, dl_SEC1 - wj]`` and the
        linear eq. (16) beyond ``dl_SEC1 + wj`` (``w0 = sec_toe_width_m``,
        ``wj = sec_join_width_m``); on the two bands ``[-w0, w0]`` and
        ``[dl_SEC1 - wj, dl_SEC1 + wj]`` a 10-point Gauss-Legendre rule from the
        band's start to ``clamp(dl, band)``.  Measured for Table 1 and the
        default smoothing over dl_SEC in [-1, 5] mm (``tests/muscles/test_hill.py``
        checks 1e-10 and 1e-9 relative): the energy agrees with an adaptive
        quadrature of the force to 1.4e-17 J (3e-15 relative) and with a 30-point
        rule to 3.5e-18 J; its exact (CasADi) derivative equals the smooth force to
        6e-14 relative wherever the force exceeds 1e-17 N (at the very start of
        the toe band, where the force is below 1e-20 N and is itself computed
        from the cancelling ``dl + w0``, to 6e-9 relative).  It differs from the
        published energy by at most 1.7e-7 J (a constant beyond ``dl_SEC1 + wj``).

    Returns
    -------
    float, array or CasADi
        ``E_SEC`` [J], >= 0 and nondecreasing.  (Overflows to inf only for
        ``dl > 1e152`` m.)
    """
    if isinstance(p, DeGrooteParameters):
        return dg.sec_energy(dl_sec_m, p)
    o, (x,) = _prepare(dl_sec_m)
    d1, ksh, f1, k, a = p.dl_sec1_m, p.ksh, p.f1_n, p.sec_stiffness_n_per_m, p.sec_exp_scale_n
    scale = a * d1 / ksh
    sm = _smoothing(smooth)
    if sm is None:
        xe = _piece(o, x, 0.0, d1)
        z = o.at_least(x, d1) - d1
        e = scale * _expm1_minus_x(o, ksh * xe / d1) + z * (f1 + 0.5 * k * z)
        return o.finish(e)
    w0, wj = sm.sec_toe_width_m, sm.sec_join_width_m
    sec_force(0.0, p, sm)  # validates the widths (w0 + wj < dl_SEC1)

    def force(t: Any) -> Any:
        return sec_force(t, p, sm)

    def g(y: Any) -> Any:  # int_0^y of the exponential, eq. (15)
        return scale * _expm1_minus_x(o, ksh * y / d1)

    toe = _band_integral(force, _piece(o, x, -w0, w0), -w0)
    expo = g(_piece(o, x, w0, d1 - wj)) - scale * _expm1_minus_x_const(ksh * w0 / d1)
    join = _band_integral(force, _piece(o, x, d1 - wj, d1 + wj), d1 - wj)
    z = o.at_least(x, d1 + wj) - (d1 + wj)
    lin = z * (f1 + k * wj + 0.5 * k * z)
    return o.finish(toe + expo + join + lin)


def pec_energy(dl_pec_m: Value, p: HillParameters, smooth: bool | HillSmoothing = False) -> Value:
    """Elastic energy stored in the parallel elastic component, the integral of eq. (17).

    ``E_PEC(dl) = int_{-inf}^{dl} F_PEC(s) ds = k1 ((exp(k2 dl) - 1)/k2 - dl)`` for
    ``dl > 0``, else 0, so ``dE_PEC/d dl_PEC = F_PEC`` (:func:`pec_force`): the PEC
    as a spring potential.  ``expm1(z) - z`` is summed as a Taylor series for
    ``z < 0.1``, so neither the energy nor its CasADi derivative cancels near 0:
    the exact derivative equals :func:`pec_force` to 1.6e-15 relative (round-off)
    for Table 1.

    Parameters
    ----------
    dl_pec_m : float, array or CasADi
        PEC elongation [m] (:func:`pec_elongation`).
    p : HillParameters
        Muscle parameters.
    smooth : bool or HillSmoothing
        Energy of the C2 force curve ``k1 (exp(k2 r_w(dl)) - 1)`` (a C3 energy):
        0 below ``-w``, the closed form above from ``w`` on (where the smooth curve
        is eq. 17 exactly; ``w = pec_width_m``) and a 10-point Gauss-Legendre rule
        on ``[-w, clamp(dl, -w, w)]``.  Measured for Table 1 and the default
        smoothing over dl_PEC in [-10, 25] mm (``tests/muscles/test_hill.py``
        checks 1e-10 and 1e-9 relative): the energy agrees with an adaptive
        quadrature of the force to 1.0e-17 J (6e-16 relative) and with a 30-point
        rule to 1.1e-19 J; its exact (CasADi) derivative equals the smooth force
        to 5e-13 relative wherever the force exceeds 1e-17 N (at the very start
        of the band, where the force is below 1e-20 N and is itself computed
        from the cancelling ``dl + w``, to 6e-8 relative).  It differs from the
        published energy by at most 3.8e-6 J (a constant beyond ``w``).

    Returns
    -------
    float, array or CasADi
        ``E_PEC`` [J], >= 0 and nondecreasing.  (Overflows to inf where the force
        does, ``dl > 709/k2``.)
    """
    if isinstance(p, DeGrooteParameters):
        return dg.pec_energy(dl_pec_m, p)
    o, (x,) = _prepare(dl_pec_m)
    k1, k2 = p.k1_n, p.k2_per_m
    sm = _smoothing(smooth)
    if sm is None:
        return o.finish(k1 / k2 * _expm1_minus_x(o, k2 * o.at_least(x, 0.0)))
    w = sm.pec_width_m

    def force(t: Any) -> Any:
        return pec_force(t, p, sm)

    band = _band_integral(force, _piece(o, x, -w, w), -w)
    y = o.at_least(x, w)
    tail = k1 / k2 * (_expm1_minus_x(o, k2 * y) - _expm1_minus_x_const(k2 * w))
    return o.finish(band + tail)


def activation(t_s: Value, p: HillParameters, smooth: bool | HillSmoothing = False) -> Value:
    """Activation ``A(t)`` of eq. (14): ``S - exp(-t/tau)`` where that exceeds ``A0``, else ``A0``.

    Starts at ``A0`` for ``t <= 0`` (``S <= 1``) and rises towards ``S`` with the
    time constant ``tau``.

    Parameters
    ----------
    t_s : float, array or CasADi
        Time since the stimulus onset [s].
    p : HillParameters
        Muscle parameters (``stimulus``, ``a0``, ``tau_s``).
    smooth : bool or HillSmoothing
        C2 variant ``A0 + r_w(S - exp(-t/tau) - A0)`` (``act_width``).

    Returns
    -------
    float, array or CasADi
        ``A`` [-], in [A0, S].
    """
    o, (t,) = _prepare(t_s)
    sm = _smoothing(smooth)
    if sm is None:
        y = p.stimulus - o.exp(-o.at_least(t, 0.0) / p.tau_s)
        return o.finish(o.where(y > p.a0, y, p.a0))
    # exp argument capped at 50 (t >= -50 tau): there y < -5e21, far below the band
    y = p.stimulus - o.exp(-o.at_least(t, -50.0 * p.tau_s) / p.tau_s) - p.a0
    return o.finish(p.a0 + _smooth_ramp(o, y, sm.act_width))


# ----------------------------------------------------------------------- kinematics


def sec_elongation(l_mtc_m: Value, dl_cc_m: Value, p: HillParameters) -> Value:
    """SEC elongation from eq. (20): ``dl_SEC = l_MTC - dl_CC - l_m``.

    Parameters
    ----------
    l_mtc_m : float, array or CasADi
        Length of the muscle-tendon complex along its path [m].
    dl_cc_m : float, array or CasADi
        CC elongation [m].
    p : HillParameters
        Muscle parameters (``l_m_m``).

    Returns
    -------
    float, array or CasADi
        ``dl_SEC`` [m].
    """
    o, (lm, dl) = _prepare(l_mtc_m, dl_cc_m)
    return o.finish(lm - dl - p.l_m_m)


def pec_elongation(dl_cc_m: Value, p: HillParameters) -> Value:
    """PEC elongation from eq. (20)-(21): ``dl_PEC = dl_CC + l_m - l_mslack``.

    Parameters
    ----------
    dl_cc_m : float, array or CasADi
        CC elongation [m].
    p : HillParameters
        Muscle parameters (``l_m_m``, ``l_mslack_m``).

    Returns
    -------
    float, array or CasADi
        ``dl_PEC`` [m] (equal to ``dl_CC`` for the default ``l_mslack = l_m``).
    """
    o, (dl,) = _prepare(dl_cc_m)
    return o.finish(dl + (p.l_m_m - p.l_mslack_m))


def with_muscle_model(p: MuscleParameters, model: str,
                      tendon_length_m: float = 0.0) -> MuscleParameters:
    """The parameters ``p`` in the muscle model ``model`` (:data:`MUSCLE_MODELS`).

    Unchanged where ``p`` is of that model already; a [CC] muscle with an inextensible
    tendon of ``tendon_length_m`` [m] becomes De Groote's by
    :meth:`~musclefinger.muscles.degroote2016.DeGrooteParameters.from_hill`. A De Groote
    muscle has no [CC] counterpart (ParameterError).
    """
    if model not in MUSCLE_MODELS:
        raise UnknownNameError("muscle model", model, MUSCLE_MODELS)
    if p.model == model:
        return p
    if model == "degroote2016":
        return DeGrooteParameters.from_hill(p, tendon_length_m)
    raise ParameterError("a De Groote muscle has no [CC] (maas2011) counterpart",
                         field="model", value=model,
                         valid="'degroote2016' for a set of De Groote muscles, or load the "
                         "[CC] set again")
