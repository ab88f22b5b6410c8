"""The CC state of a Hill-type muscle: the force balance (13), its node-wise evaluation
and the CC state's time stepping (22), for either muscle model.

Maas, Siebert & Leyendecker (2011), eq. (13), (20)-(22); the element functions they are
built from (:mod:`musclefinger.muscles.hill`) dispatch on the parameters' type, so every
function here serves the paper's [CC] muscle (:class:`~musclefinger.muscles.hill.HillParameters`)
and De Groote et al. (2016)'s in the same arrangement
(:class:`~musclefinger.muscles.degroote2016.DeGrooteParameters`).

* :func:`force_balance_residual`: eq. (13) as a residual scaled by ``F_im``, with the
  regularisation that makes it uniquely solvable everywhere (beyond ``v_max``, and where
  ``f_l`` vanishes); :func:`regularization_active` says where it acts;
* :func:`evaluate_node`: a node's elongations, element forces, ``f_l``, ``f_v`` and ``v_CC``
  from ``l_MTC``, ``dl_CC`` and ``A`` (the paper's explicit evaluation after eq. 21);
* :func:`trapezoidal_residual`: eq. (22);
* :func:`isometric_cc_state`: the isometric equilibrium that starts simulations.

Why hand-written
----------------
The equations are the paper's; no library has them (see :mod:`~musclefinger.muscles.hill`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from musclefinger.errors import DomainError, ParameterError, SolverError

from .degroote2016 import DeGrooteParameters
from .hill import (
    FV_INVERSE_EPS,
    HillParameters,
    HillSmoothing,
    MuscleParameters,
    Value,
    _numeric_values,
    _prepare,
    _ramp,
    _smooth_ramp,
    _smoothing,
    force_length,
    force_velocity,
    force_velocity_inverse,
    force_velocity_inverse_in_domain,
    pec_elongation,
    pec_force,
    sec_elongation,
    sec_force,
)

__all__ = [
    "MuscleNode",
    "evaluate_node",
    "force_balance_residual",
    "trapezoidal_residual",
    "isometric_cc_state",
    "regularization_active",
    "REG_FV_DAMPING",
    "REG_FL_FLOOR",
]

# Denominator ``A F_im f_l`` of eq. (13) below this fraction of F_im counts as zero.
_DEN_TINY = 1e-12


def _fl_lower_m(p: MuscleParameters) -> float:
    """The CC elongation [m] below which the active force vanishes (eq. 18's ``l1``;
    for De Groote's curves OpenSim's shortest fibre, ``0.2 l_opt``)."""
    if isinstance(p, DeGrooteParameters):
        return (0.2 - 1.0) * p.l_opt_m
    return p.l1_m


@dataclass(frozen=True)
class MuscleNode:
    """State of one muscle at one time node (result of :func:`evaluate_node`).

    Each field is a float, a numpy array or a CasADi expression, following the input.

    Attributes
    ----------
    dl_sec_m, dl_pec_m : Value
        SEC and PEC elongations, eq. (20)-(21) [m].
    f_sec_n : Value
        SEC force, eq. (15)-(16) [N]; equals ``F_MTC``, the force on the skeleton.
    f_pec_n : Value
        PEC force, eq. (17) [N].
    f_l : Value
        Force-length factor, eq. (18) [-].
    f_v : Value
        ``(F_SEC - F_PEC) / (A F_im f_l)`` from eq. (13) [-]; where ``A F_im f_l``
        vanishes (CC outside ``(l1, l4)`` or ``A <= 0``) the denominator is
        replaced by ``1e-12 F_im``, so ``f_v`` is finite but meaningless there
        (and ``in_domain`` is False).
    v_cc_m_s : Value
        CC velocity from inverting eq. (19) [m/s]; the clipped (regularised)
        inverse where ``in_domain`` is False.
    in_domain : Value
        True where ``A F_im f_l > 0`` and ``v_cc_m_s`` is the exact inverse
        (``0 <= f_v <= A - eps``); bool, bool array or CasADi 0/1 expression.
    """

    dl_sec_m: Value
    dl_pec_m: Value
    f_sec_n: Value
    f_pec_n: Value
    f_l: Value
    f_v: Value
    v_cc_m_s: Value
    in_domain: Value

    @property
    def f_mtc_n(self) -> Value:
        """Force of the muscle-tendon complex on the skeleton, ``F_MTC = F_SEC`` [N]."""
        return self.f_sec_n


def evaluate_node(
    l_mtc_m: Value,
    dl_cc_m: Value,
    act: Value,
    p: MuscleParameters,
    smooth: bool | HillSmoothing = False,
    *,
    strict: bool = False,
    eps: float = FV_INVERSE_EPS,
) -> MuscleNode:
    """Evaluate the muscle at one node, as the paper describes after eq. (21).

    From ``l_MTC``, ``A`` and the CC state ``dl_CC``: elongations (eq. 20-21), the
    element forces (eq. 15-17), ``f_l`` (eq. 18), ``f_v`` from the force balance
    (eq. 13) and ``v_CC`` by inverting eq. (19).

    Parameters
    ----------
    l_mtc_m : float, array or CasADi
        MTC length [m].
    dl_cc_m : float, array or CasADi
        CC elongation [m].
    act : float, array or CasADi
        Activation ``A`` [-] (e.g. from :func:`activation`).
    p : HillParameters or DeGrooteParameters
        Muscle parameters.
    smooth : bool or HillSmoothing
        Use the C2 curves (f_v is inverted with the exact eq. 19 inverse either way).
    strict : bool
        If True (numeric input only), raise :class:`DomainError` instead of
        flagging: when ``A F_im f_l <= 0`` (eq. 13 singular: ``f_v`` undefined) or
        ``f_v`` is outside ``[0, A)``; ``v_cc_m_s`` is then the exact inverse.
    eps : float
        Margin of the regularised inverse below ``A`` [-] (non-strict mode).

    Returns
    -------
    MuscleNode
        Element elongations and forces, ``f_l``, ``f_v``, ``v_CC`` and ``in_domain``.

    Raises
    ------
    DomainError
        NaN in numeric input; or ``strict=True`` and the node is outside the
        domain of eq. (13)/(19).
    ParameterError
        ``strict=True`` with CasADi ``SX``/``MX`` input.
    """
    for name, val in (("l_mtc_m", l_mtc_m), ("dl_cc_m", dl_cc_m), ("act", act)):
        vals = _numeric_values(val)
        if vals is not None and np.isnan(vals).any():
            raise DomainError(
                "NaN input to the muscle node evaluation",
                field=name,
                value=vals.tolist(),
                valid="finite floats",
            )
    dl_sec = sec_elongation(l_mtc_m, dl_cc_m, p)
    dl_pec = pec_elongation(dl_cc_m, p)
    f_sec = sec_force(dl_sec, p, smooth)
    f_pec = pec_force(dl_pec, p, smooth)
    f_l = force_length(dl_cc_m, p, smooth)
    o, (num, den_l, a) = _prepare(f_sec - f_pec, f_l, act)
    den = a * p.f_im_n * den_l
    tiny = _DEN_TINY * p.f_im_n
    ok_den = den > tiny
    f_v_raw = num / o.where(ok_den, den, tiny)
    f_v = o.finish(f_v_raw)
    if strict:
        den_vals = _numeric_values(den)
        if den_vals is None:
            raise ParameterError(
                "strict=True needs numeric input",
                field="strict",
                value=strict,
                valid="False for SX/MX input",
            )
        if not (den_vals > tiny).all():
            raise DomainError(
                "eq. (13) is singular: A * F_im * f_l = 0, the CC produces no force "
                "(dl_CC outside (l1, l4) or A <= 0), so f_v and v_CC are undefined",
                field="dl_cc_m, act",
                value={
                    "dl_cc_m": np.asarray(_numeric_values(dl_cc_m)).tolist(),
                    "act": np.asarray(_numeric_values(act)).tolist(),
                },
                valid="act > 0 and dl_cc_m where f_l > 0"
                + (f" (l1, l4) = ({p.l1_m!r}, {p.l4_m!r}) m"
                   if isinstance(p, HillParameters) else ""),
            )
        v_cc = force_velocity_inverse(f_v, p, clip=False)
        in_dom = o.finish_bool(np.ones(np.shape(den_vals), dtype=bool))
    else:
        v_cc = force_velocity_inverse(f_v, p, clip=True, eps=eps)
        in_fv = force_velocity_inverse_in_domain(f_v_raw, p, eps)
        in_dom = o.finish_bool(o.logical_and(ok_den, in_fv))
    return MuscleNode(
        dl_sec_m=dl_sec,
        dl_pec_m=dl_pec,
        f_sec_n=f_sec,
        f_pec_n=f_pec,
        f_l=f_l,
        f_v=f_v,
        v_cc_m_s=v_cc,
        in_domain=in_dom,
    )


def force_balance_residual(
    l_mtc_m: Value,
    dl_cc_m: Value,
    v_cc_m_s: Value,
    act: Value,
    p: MuscleParameters,
    smooth: bool | HillSmoothing = False,
    *,
    regularize: bool = False,
) -> Value:
    """Implicit force balance of eq. (13), scaled by ``F_im``.

    ``(F_SEC(dl_SEC) - F_PEC(dl_PEC) - A F_im f_l(dl_CC) f_v(v_CC)) / F_im`` with
    ``dl_SEC``, ``dl_PEC`` from eq. (20)-(21).  Zero at a consistent state; O(1)
    because of the scaling; no division, so it is defined everywhere (this is
    what the integrator and the optimiser solve, with ``v_CC`` as unknown).

    Parameters
    ----------
    l_mtc_m : float, array or CasADi
        MTC length [m].
    dl_cc_m : float, array or CasADi
        CC elongation [m].
    v_cc_m_s : float, array or CasADi
        CC velocity [m/s].
    act : float, array or CasADi
        Activation ``A`` [-].
    p : HillParameters or DeGrooteParameters
        Muscle parameters.
    smooth : bool or HillSmoothing
        Use the C2 curves.
    regularize : bool
        Make the implicit equations uniquely solvable everywhere. As published, eq. (13)
        has no unique solution for ``v_CC`` where ``f_v = 0`` (``v_CC < v_max``) or
        ``f_l = 0`` (``dl_CC`` outside ``(l1, l4)``): e.g. a slack muscle shortening faster
        than ``v_max`` leaves ``v_CC`` undetermined and Newton's Jacobian singular, and a
        slack SEC beside a stretched PEC asks the CC for a negative force. With
        ``regularize=True``, a CC shortening faster than ``v_max`` is resisted by a linear
        damping force of ``REG_FV_DAMPING F_im (v_max - v_CC) / |v_max|`` (``v_max < 0``:
        shortening), whatever its activation: a compressive force that the CE tension
        loses, so that a PEC pulling with f F_im against a slack SEC shortens the CC at
        ``v_max (1 + f / REG_FV_DAMPING)`` and a slack CC shortens at exactly ``v_max``
        (non-smooth curves); ``f_l`` is floored at ``REG_FL_FLOOR`` (0.1 % of F_im).
        With the non-smooth curves the residual is unchanged inside the physiological
        domain; with ``smooth`` the damping's C2 ramp already starts within
        ``fv_vmax_width_m_s`` of ``v_max`` (about 1e-3 F_im at ``v_max``).
        :func:`regularization_active` tells where the non-smooth branch acts, and the
        integrators count such nodes in their output.

        The damping is added, not multiplied into ``A f_l f_v``: continuing ``f_v`` itself
        (the earlier rule, slope ``-10 / |v_max|`` times ``A f_l``) makes the branch
        bilinear in the CC length and velocity, and a DMOCC optimum uses the branch
        wherever a flexor's tendon goes slack. There that product made the Lagrangian
        Hessian indefinite in the muscle variables, so IPOPT regularised it at most
        iterations (``scripts/diagnose/diagnose_curvature.py``). At ``A = A0 = 0.01`` with
        ``f_l = 1`` the two rules coincide. Millard et al. (2013, J Biomech Eng 135:021005)
        damp the fibre with the same coefficient, 0.1 F_im per v_max, over its whole
        range.

    Returns
    -------
    float, array or CasADi
        Residual [-] (force in units of ``F_im``).
    """
    f_sec = sec_force(sec_elongation(l_mtc_m, dl_cc_m, p), p, smooth)
    f_pec = pec_force(pec_elongation(dl_cc_m, p), p, smooth)
    f_l = force_length(dl_cc_m, p, smooth)
    f_v = force_velocity(v_cc_m_s, p, smooth)
    damping = 0.0
    if regularize:
        f_l, damping = _regularize(f_l, v_cc_m_s, p, smooth)
    o, (fs, fp, fl, fv, a, d) = _prepare(f_sec, f_pec, f_l, f_v, act, damping)
    return o.finish((fs - fp) / p.f_im_n - a * fl * fv + d)


#: Regularisation of eq. (13) for implicit solvers (see :func:`force_balance_residual`):
#: the damping of a CC shortening faster than v_max, in F_im per |v_max| of excess speed
#: [-], and the floor of f_l [-].
REG_FV_DAMPING = 0.1
REG_FL_FLOOR = 1e-3


def _regularize(f_l: Value, v: Value, p: MuscleParameters,
                smooth: bool | HillSmoothing) -> tuple[Value, Value]:
    """(floored f_l, the damping force beyond v_max in units of F_im)."""
    o, (fl, vv) = _prepare(f_l, v)
    sm = _smoothing(smooth)
    x = (p.v_max_m_s - vv) / abs(p.v_max_m_s)  # > 0 where the CC would shorten past v_max
    if sm is None:
        damping = REG_FV_DAMPING * _ramp(o, x)
        fl = REG_FL_FLOOR + _ramp(o, fl - REG_FL_FLOOR)
    else:
        damping = REG_FV_DAMPING * _smooth_ramp(o, x, sm.fv_vmax_width_m_s / abs(p.v_max_m_s))
        fl = REG_FL_FLOOR + _smooth_ramp(o, fl - REG_FL_FLOOR, REG_FL_FLOOR / 2)
    return o.finish(fl), o.finish(damping)


def regularization_active(dl_cc_m: Value, v_cc_m_s: Value, p: MuscleParameters) -> Value:
    """Where :func:`force_balance_residual` with ``regularize=True`` departs from eq. (13):
    ``v_CC < v_max`` or ``f_l(dl_CC) < REG_FL_FLOOR`` (numeric input only)."""
    v = np.asarray(v_cc_m_s, dtype=float)
    fl = np.asarray(force_length(np.asarray(dl_cc_m, dtype=float), p), dtype=float)
    return (v < p.v_max_m_s) | (fl < REG_FL_FLOOR)


def trapezoidal_residual(
    dl_cc0_m: Value,
    dl_cc1_m: Value,
    v0_m_s: Value,
    v1_m_s: Value,
    h_s: Value,
    *,
    scale_m_s: float = 1.0,
) -> Value:
    """Trapezoidal rule for the CC state, eq. (22), as a residual.

    ``((dl_CC1 - dl_CC0)/h - (v0 + v1)/2) / scale_m_s``.

    Parameters
    ----------
    dl_cc0_m, dl_cc1_m : float, array or CasADi
        CC elongation at the start and end of the step [m].
    v0_m_s, v1_m_s : float, array or CasADi
        CC velocity at the start and end of the step [m/s].
    h_s : float, array or CasADi
        Step size [s], > 0 (may be symbolic, e.g. a free final time).
    scale_m_s : float
        Velocity scale [m/s] dividing the residual.  The default 1 leaves it in
        m/s; ``abs(p.v_max_m_s)`` makes it O(1) (a fraction of the maximal
        shortening velocity), which is the recommended scaling for solvers.

    Returns
    -------
    float, array or CasADi
        Residual, in units of ``scale_m_s``.

    Raises
    ------
    ParameterError
        Numeric ``h_s <= 0`` or ``scale_m_s <= 0`` (or non-finite).
    """
    hv = _numeric_values(h_s)
    if hv is not None and not (np.isfinite(hv) & (hv > 0.0)).all():
        raise ParameterError(
            "time step must be positive and finite", field="h_s", value=hv.tolist(), valid="> 0 s"
        )
    s = float(scale_m_s)
    if not (math.isfinite(s) and s > 0.0):
        raise ParameterError(
            "residual scale must be positive and finite",
            field="scale_m_s",
            value=scale_m_s,
            valid="> 0 m/s",
        )
    o, (x0, x1, v0, v1, h) = _prepare(dl_cc0_m, dl_cc1_m, v0_m_s, v1_m_s, h_s)
    return o.finish(((x1 - x0) / h - 0.5 * (v0 + v1)) / s)


def isometric_cc_state(
    l_mtc_m: float,
    act: float,
    p: MuscleParameters,
    smooth: bool | HillSmoothing = False,
) -> float:
    """CC elongation in isometric equilibrium (eq. 13 with ``v_CC = 0``, ``f_v = 1``).

    Solves ``F_SEC(l_MTC - dl_CC - l_m) - F_PEC(dl_CC + l_m - l_mslack) =
    A F_im f_l(dl_CC)`` for ``dl_CC`` with Brent's method on a bracket that is
    guaranteed to contain a root: at ``dl_hi = l_MTC - l_m`` (plus the SEC toe
    width when smoothing) the SEC is slack and the residual is ``<= 0``; below
    ``l1`` the CC produces no force and the residual grows (the SEC stretches)
    until it is positive.  The residual at the root is checked.  Used to start
    simulations from rest.

    If the MTC is so short that the SEC is slack and ``f_l = 0`` and ``F_PEC = 0``
    at ``dl_hi``, that point is returned (the state is then not unique).  On a
    steep descending limb with a compliant SEC several equilibria may exist in
    principle; one of them is returned (for Table 1 the residual is monotone).

    Parameters
    ----------
    l_mtc_m : float
        MTC length [m].
    act : float
        Activation ``A`` [-], in [0, 1].
    p : HillParameters or DeGrooteParameters
        Muscle parameters.
    smooth : bool or HillSmoothing
        Use the C2 curves.

    Returns
    -------
    float
        ``dl_CC`` [m].

    Raises
    ------
    DomainError
        ``l_mtc_m`` not finite, or ``act`` not in [0, 1].
    SolverError
        No bracket found or the residual at the solution is not small.
    """
    lm = float(l_mtc_m)
    a = float(act)
    if not math.isfinite(lm):
        raise DomainError(
            "MTC length must be finite", field="l_mtc_m", value=lm, valid="finite float [m]"
        )
    if not (math.isfinite(a) and 0.0 <= a <= 1.0):
        raise DomainError("activation out of range", field="act", value=a, valid="[0, 1]")
    sm = _smoothing(smooth)

    def resid(dl: float) -> float:
        return float(
            sec_force(lm - dl - p.l_m_m, p, smooth)
            - pec_force(dl + p.l_m_m - p.l_mslack_m, p, smooth)
            - a * p.f_im_n * force_length(dl, p, smooth)
        )

    hi = lm - p.l_m_m + (sm.sec_toe_width_m if sm is not None else 0.0)
    r_hi = resid(hi)
    if r_hi == 0.0:
        return hi
    lo = min(_fl_lower_m(p) - (sm.fl_width_m if sm is not None else 0.0), hi) - 1e-3
    step = 1e-3
    r_lo = resid(lo)
    for _ in range(60):
        if r_lo > 0.0:
            break
        step *= 2.0
        lo -= step
        r_lo = resid(lo)
    if not (r_lo > 0.0 and r_hi < 0.0):
        raise SolverError(
            "no bracket for the isometric force balance (eq. 13, v_CC = 0)",
            field="l_mtc_m",
            value=lm,
            valid=f"residual/F_im at [{lo!r}, {hi!r}] m = "
            f"[{r_lo / p.f_im_n!r}, {r_hi / p.f_im_n!r}] (needs opposite signs)",
        )
    from scipy.optimize import brentq  # here: scipy.optimize takes ~0.5 s to import

    root, info = brentq(
        resid,
        lo,
        hi,
        xtol=1e-15,
        rtol=4.0 * np.finfo(float).eps,
        maxiter=500,
        full_output=True,
        disp=False,
    )
    r = resid(root) / p.f_im_n
    if not info.converged or not abs(r) <= 1e-9:
        raise SolverError(
            f"isometric force balance not solved (flag {info.flag!r}, "
            f"{info.iterations} iterations)",
            field="dl_cc_m",
            value=float(root),
            valid=f"|residual/F_im| <= 1e-9, got {r!r}",
        )
    return float(root)
