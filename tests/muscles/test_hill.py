"""Tests of the [CC] Hill muscle, eq. (13)-(22) of Maas, Siebert & Leyendecker (2011)."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from musclefinger import muscles
from musclefinger.errors import DomainError, ParameterError, UnknownNameError
from musclefinger.muscles import cc_state, hill
from musclefinger.muscles.cc_state import (
    evaluate_node,
    force_balance_residual,
    isometric_cc_state,
    trapezoidal_residual,
)
from musclefinger.muscles.hill import (
    DEFAULT_SMOOTHING,
    HillParameters,
    HillSmoothing,
    activation,
    force_length,
    force_velocity,
    force_velocity_inverse,
    force_velocity_inverse_in_domain,
    pec_elongation,
    pec_energy,
    pec_force,
    sec_elongation,
    sec_energy,
    sec_force,
)

# numpy evaluation must never warn (overflow/invalid from unused branches)
pytestmark = pytest.mark.filterwarnings("error")

P = HillParameters()
PF = HillParameters.finger()
SM = DEFAULT_SMOOTHING


def _derivs(fn, x0: np.ndarray, smooth) -> tuple[np.ndarray, np.ndarray]:
    """First and second derivatives of a scalar curve by CasADi AD at the points x0."""
    x = ca.SX.sym("x")
    y = fn(x, P, smooth=smooth)
    d1 = ca.jacobian(y, x)
    d2 = ca.jacobian(d1, x)
    f = ca.Function("d", [x], [d1, d2]).map(len(x0))
    a, b = f(np.asarray(x0, dtype=float)[None, :])
    return np.array(a).ravel(), np.array(b).ravel()


# ------------------------------------------------------------------ closed forms


def test_float_in_float_out() -> None:
    for fn, x in (
        (force_length, 0.0),
        (force_velocity, 0.0),
        (sec_force, 1e-3),
        (pec_force, 1e-3),
        (activation, 0.1),
    ):
        for smooth in (False, True):
            assert type(fn(x, P, smooth=smooth)) is float
    assert type(force_velocity_inverse(0.5, P)) is float
    assert type(force_velocity_inverse_in_domain(0.5, P)) is bool
    assert type(sec_elongation(0.05, 0.0, P)) is float
    assert isinstance(force_length(np.zeros(3), P), np.ndarray)


def test_force_velocity_closed_forms() -> None:
    assert force_velocity(0.0, P) == pytest.approx(1.0, abs=1e-15)
    assert force_velocity(P.v_max_m_s, P) == 0.0
    assert force_velocity(1.5 * P.v_max_m_s, P) == 0.0
    assert force_velocity(1e6, P) == pytest.approx(P.ecc_a, abs=1e-6)
    assert force_velocity(1e300, P) == pytest.approx(P.ecc_a)
    v = np.linspace(0.0, 50.0, 1001)
    assert np.all(np.diff(force_velocity(v, P)) > 0) and np.all(force_velocity(v, P) < P.ecc_a)
    # the concentric hyperbola at half speed
    vh = 0.5 * P.v_max_m_s
    assert force_velocity(vh, P) == pytest.approx(0.5 * P.v_max_m_s / (P.v_max_m_s + vh / P.gamma))


def test_force_velocity_equal_slopes_at_zero() -> None:
    # analytic slopes of both branches at v = 0 (paper: about 0.0418 s/mm)
    sc, se = P.fv_slope_concentric_s_per_m, P.fv_slope_eccentric_s_per_m
    assert sc == pytest.approx(41.836, abs=1e-3)
    assert se == pytest.approx(41.817, abs=1e-3)
    assert abs(sc - se) / sc < 1e-3
    # one-sided AD slopes of the exact curve
    d1, _ = _derivs(force_velocity, np.array([-1e-12, 1e-12]), False)
    assert d1[0] == pytest.approx(sc, rel=1e-9)
    assert d1[1] == pytest.approx(se, rel=1e-9)
    # one-sided central-free finite differences
    h = 1e-8
    assert (1.0 - force_velocity(-h, P)) / h == pytest.approx(sc, rel=1e-5)
    assert (force_velocity(h, P) - 1.0) / h == pytest.approx(se, rel=1e-5)


def test_sec_closed_forms() -> None:
    k = P.sec_stiffness_n_per_m
    assert k == pytest.approx(8009.0, rel=1e-3)  # 8.009 N/mm, eq. (16)
    assert sec_force(P.dl_sec1_m, P) == pytest.approx(P.f1_n, rel=1e-14)
    assert sec_force(0.0, P) == 0.0 and sec_force(-1e-3, P) == 0.0
    # continuity and C1 at the join dl_SEC1 (exponential vs linear branch)
    d = 1e-12
    lim_l = sec_force(P.dl_sec1_m - d, P)
    assert lim_l == pytest.approx(P.f1_n, abs=1e-7)
    d1, _ = _derivs(sec_force, np.array([P.dl_sec1_m * (1 - 1e-12), P.dl_sec1_m]), False)
    assert d1[0] == pytest.approx(k, rel=1e-9) and d1[1] == pytest.approx(k, rel=1e-12)
    # linear part
    assert sec_force(2e-3, P) == pytest.approx(P.f1_n + k * (2e-3 - P.dl_sec1_m))


def test_pec_closed_forms() -> None:
    assert pec_force(0.0, P) == 0.0 and pec_force(-5e-3, P) == 0.0
    assert pec_force(10e-3, P) == pytest.approx(P.k1_n * (math.exp(P.k2_per_m * 10e-3) - 1))


def test_force_length_corners_and_continuity() -> None:
    corners = [P.l1_m, P.l2_m, 0.0, P.l3_m, P.l4_m]
    values = [0.0, P.fc, 1.0, 1.0, 0.0]
    d = 1e-13
    for c, v in zip(corners, values, strict=True):
        assert force_length(c, P) == pytest.approx(v, abs=1e-14)
        assert force_length(c - d, P) == pytest.approx(v, abs=1e-9)
        assert force_length(c + d, P) == pytest.approx(v, abs=1e-9)
    x = np.linspace(0.0, P.l3_m, 101)
    assert np.all(force_length(x, P) == 1.0)
    assert force_length(P.l1_m - 1e-3, P) == 0.0 and force_length(P.l4_m + 1e-3, P) == 0.0
    assert force_length(0.5 * (P.l3_m + P.l4_m), P) == pytest.approx(0.5)


def test_kinematics() -> None:
    assert sec_elongation(0.05, 1e-3, P) == pytest.approx(0.05 - 1e-3 - P.l_m_m)
    assert pec_elongation(1e-3, P) == pytest.approx(1e-3)  # default l_mslack = l_m
    q = P.replace(l_mslack_m=0.04)
    assert pec_elongation(1e-3, q) == pytest.approx(1e-3 + P.l_m_m - 0.04)
    # eq. (20) and (21) give the same l_MTC
    l_mtc, dl_cc = 0.047, 2e-3
    assert sec_elongation(l_mtc, dl_cc, q) + pec_elongation(dl_cc, q) + q.l_mslack_m == (
        pytest.approx(l_mtc)
    )


def test_activation() -> None:
    assert activation(0.0, P) == P.a0
    assert activation(-1.0, P) == P.a0 and activation(-1e6, P) == P.a0
    assert activation(0.0, P, smooth=True) == P.a0
    t = np.linspace(0.0, 1.0, 2001)
    a = activation(t, P)
    assert np.all(np.diff(a) >= 0.0) and np.all(a >= P.a0) and np.all(a <= P.stimulus)
    assert activation(P.tau_s, P) == pytest.approx(1.0 - math.exp(-1.0))
    assert activation(10 * P.tau_s, P) == pytest.approx(1.0, abs=1e-4)
    half = P.replace(stimulus=0.5)
    assert activation(5 * P.tau_s, half) == pytest.approx(0.5 - math.exp(-5.0))
    assert activation(1e300, P) == pytest.approx(1.0)


# --------------------------------------------------------------------- inverse


def test_force_velocity_inverse_round_trips() -> None:
    f = np.linspace(0.0, P.ecc_a - 1e-3, 20001)
    v = force_velocity_inverse(f, P)
    assert np.all(np.diff(v) > 0)
    np.testing.assert_allclose(force_velocity(v, P), f, rtol=0, atol=1e-12)
    vc = np.linspace(P.v_max_m_s, 0.0, 10001)  # concentric
    np.testing.assert_allclose(
        force_velocity_inverse(force_velocity(vc, P), P), vc, rtol=1e-12, atol=1e-14
    )
    ve = np.linspace(0.0, 2.0, 10001)  # eccentric
    np.testing.assert_allclose(
        force_velocity_inverse(force_velocity(ve, P), P), ve, rtol=1e-12, atol=1e-14
    )
    assert force_velocity_inverse(1.0, P) == 0.0
    assert force_velocity_inverse(0.0, P) == pytest.approx(P.v_max_m_s)


@pytest.mark.parametrize("bad", [P.ecc_a, 1.5, 1e9, -1e-9, -1.0, float("nan")])
def test_force_velocity_inverse_domain_errors(bad: float) -> None:
    with pytest.raises(DomainError) as ei:
        force_velocity_inverse(bad, P)
    assert ei.value.field == "f_v" and "f_v" in str(ei.value)
    with pytest.raises(DomainError):
        force_velocity_inverse(np.array([0.5, bad]), P)
    with pytest.raises(DomainError):
        force_velocity_inverse(ca.DM([0.5, bad]), P)
    if math.isnan(bad):
        with pytest.raises(DomainError):
            force_velocity_inverse(bad, P, clip=True)
    else:
        assert "[0, 1.4)" in str(ei.value)
        assert not force_velocity_inverse_in_domain(bad, P)


def test_force_velocity_inverse_regularised() -> None:
    eps = hill.FV_INVERSE_EPS
    v_sat = P.v_max_m_s * (P.ecc_b - P.ecc_c / eps)
    assert force_velocity_inverse(5.0, P, clip=True) == pytest.approx(v_sat)
    assert force_velocity_inverse(P.ecc_a, P, clip=True) == pytest.approx(v_sat)
    assert force_velocity_inverse(-3.0, P, clip=True) == pytest.approx(P.v_max_m_s)
    assert force_velocity_inverse(0.7, P, clip=True) == force_velocity_inverse(0.7, P)
    f = ca.SX.sym("f")
    g = ca.Function(
        "g", [f], [force_velocity_inverse(f, P), force_velocity_inverse_in_domain(f, P, eps)]
    )
    for val, ok in (
        (0.5, 1),
        (1.2, 1),
        (P.ecc_a - eps, 1),
        (P.ecc_a - eps / 2, 0),
        (3.0, 0),
        (-0.1, 0),
    ):
        v, dom = g(val)
        assert np.isfinite(float(v)) and int(dom) == ok
    with pytest.raises(ParameterError):
        force_velocity_inverse(f, P, clip=False)
    with pytest.raises(ParameterError):
        force_velocity_inverse(0.5, P, clip=True, eps=0.0)
    # in-domain helper on arrays, exact domain [0, A)
    np.testing.assert_array_equal(
        force_velocity_inverse_in_domain(np.array([-1e-12, 0.0, 1.0, 1.3999, 1.4, np.nan]), P),
        [False, True, True, True, False, False],
    )


# ------------------------------------------------------------- CasADi backends


def _cases(smooth: bool):
    rng = np.random.default_rng(20110309)
    n = 150

    def u(lo: float, hi: float) -> np.ndarray:
        return rng.uniform(lo, hi, n)

    return [
        ("force_length", lambda x: force_length(x, P, smooth), [u(-12e-3, 25e-3)]),
        ("force_velocity", lambda v: force_velocity(v, P, smooth), [u(-0.4, 0.6)]),
        ("sec_force", lambda x: sec_force(x, P, smooth), [u(-1e-3, 4e-3)]),
        ("pec_force", lambda x: pec_force(x, P, smooth), [u(-10e-3, 30e-3)]),
        ("activation", lambda t: activation(t, P, smooth), [u(-0.1, 0.5)]),
        ("fv_inverse", lambda f: force_velocity_inverse(f, P, clip=True), [u(-0.3, 1.6)]),
        ("fv_in_domain", lambda f: force_velocity_inverse_in_domain(f, P, 1e-3), [u(-0.3, 1.6)]),
        ("sec_elongation", lambda a, b: sec_elongation(a, b, P), [u(0.04, 0.05), u(-5e-3, 5e-3)]),
        ("pec_elongation", lambda a: pec_elongation(a, P), [u(-5e-3, 5e-3)]),
        (
            "balance",
            lambda a, b, c, d: force_balance_residual(a, b, c, d, P, smooth),
            [u(0.044, 0.05), u(-8e-3, 22e-3), u(-0.3, 0.5), u(0.0, 1.0)],
        ),
        (
            "trapezoidal",
            lambda a, b, c, d, e: trapezoidal_residual(a, b, c, d, e, scale_m_s=0.18),
            [u(-1e-3, 1e-3), u(-1e-3, 1e-3), u(-0.1, 0.1), u(-0.1, 0.1), u(1e-4, 1e-2)],
        ),
        (
            "node",
            lambda a, b, c: _node_fields(evaluate_node(a, b, c, P, smooth)),
            [u(0.044, 0.05), u(-9e-3, 23e-3), u(0.0, 1.0)],
        ),
    ]


def _node_fields(nd: cc_state.MuscleNode) -> list:
    return [
        nd.dl_sec_m,
        nd.dl_pec_m,
        nd.f_sec_n,
        nd.f_pec_n,
        nd.f_l,
        nd.f_v,
        nd.v_cc_m_s,
        nd.in_domain,
    ]


@pytest.mark.parametrize("smooth", [False, True])
def test_numeric_matches_casadi(smooth: bool) -> None:
    for name, fn, args in _cases(smooth):
        ref = fn(*args)
        ref = [np.asarray(r, dtype=float) for r in (ref if isinstance(ref, list) else [ref])]
        assert all(np.all(np.isfinite(r)) for r in ref), name
        for sym in (ca.SX, ca.MX):
            xs = [sym.sym(f"a{i}", a.size) for i, a in enumerate(args)]
            out = fn(*xs)
            out = out if isinstance(out, list) else [out]
            f = ca.Function(name, xs, out)
            got = f(*args)
            got = got if isinstance(got, (list, tuple)) else [got]
            for r, g in zip(ref, got, strict=True):
                np.testing.assert_allclose(
                    np.array(g).ravel(), r, rtol=1e-12, atol=1e-14, err_msg=f"{name} {sym.__name__}"
                )
        dm = fn(*[ca.DM(a) for a in args])
        dm = dm if isinstance(dm, list) else [dm]
        for r, g in zip(ref, dm, strict=True):
            np.testing.assert_allclose(
                np.array(g, dtype=float).ravel(), r, rtol=1e-12, atol=1e-14, err_msg=f"{name} DM"
            )


def test_numpy_never_warns_or_nans_on_extreme_input() -> None:
    x = np.concatenate([np.linspace(-1e3, 1e3, 2001), [-1e300, 1e300, 0.0, -0.0, 1e-300]])
    xp = np.concatenate([np.linspace(-1e3, 8.0, 2001), [-1e300, 0.0]])  # PEC is exp: stop at 8 m
    for smooth in (False, True):
        for fn, arg in (
            (force_length, x),
            (force_velocity, x),
            (sec_force, x),
            (pec_force, xp),
            (activation, x),
        ):
            y = fn(arg, P, smooth=smooth)
            assert np.all(np.isfinite(y)), fn.__name__
    assert np.all(np.isfinite(force_velocity_inverse(x, P, clip=True)))
    assert math.isnan(force_length(float("nan"), P))  # NaN propagates, never invented


# ------------------------------------------------------------ smooth variants


def _dense(lo: float, hi: float, n: int = 200_001) -> np.ndarray:
    return np.linspace(lo, hi, n)


def test_smooth_deviation_bounds() -> None:
    x = _dense(P.l1_m - 2e-3, P.l4_m + 2e-3)
    dfl = np.abs(force_length(x, P, smooth=True) - force_length(x, P))
    v = _dense(2 * P.v_max_m_s, 1.0)
    dfv = np.abs(force_velocity(v, P, smooth=True) - force_velocity(v, P))
    s = _dense(-1e-3, 5e-3)
    dsec = np.abs(sec_force(s, P, smooth=True) - sec_force(s, P))
    q = _dense(-10e-3, 25e-3)
    dpec = np.abs(pec_force(q, P, smooth=True) - pec_force(q, P))
    t = _dense(-0.1, 1.0)
    dact = np.abs(activation(t, P, smooth=True) - activation(t, P))
    # the numbers stated in the module docstring
    assert dfl.max() < 0.0051 and dfv.max() < 0.0015 and dact.max() < 9.5e-4
    assert dsec.max() < 7.0e-3 and dpec.max() < 7.2e-3
    # force curves within 1 % of F_im, also for the finger (F_im = 2.4 N)
    assert max(dsec.max(), dpec.max()) < 0.01 * PF.f_im_n
    # the smoothing acts somewhere (guards against a no-op)
    assert min(dfl.max(), dfv.max(), dsec.max(), dpec.max(), dact.max()) > 1e-5
    # ranges are kept
    fl = force_length(x, P, smooth=True)
    assert fl.min() >= 0.0 and fl.max() <= 1.0
    assert force_velocity(v, P, smooth=True).min() >= 0.0


def test_smooth_equals_exact_outside_bands() -> None:
    x = _dense(P.l1_m - 2e-3, P.l4_m + 2e-3, 50_001)
    far = np.ones_like(x, dtype=bool)
    for c in (P.l1_m, P.l2_m, 0.0, P.l3_m, P.l4_m):
        far &= np.abs(x - c) >= SM.fl_width_m
    np.testing.assert_array_equal(force_length(x[far], P, smooth=True), force_length(x[far], P))
    v = _dense(2 * P.v_max_m_s, 1.0, 50_001)
    far = (np.abs(v - P.v_max_m_s) >= SM.fv_vmax_width_m_s) & (np.abs(v) >= SM.fv_join_width_m_s)
    np.testing.assert_allclose(
        force_velocity(v[far], P, smooth=True), force_velocity(v[far], P), rtol=1e-13, atol=1e-15
    )
    s = _dense(-1e-3, 5e-3, 50_001)
    far = (np.abs(s) >= SM.sec_toe_width_m) & (np.abs(s - P.dl_sec1_m) >= SM.sec_join_width_m)
    np.testing.assert_allclose(
        sec_force(s[far], P, smooth=True), sec_force(s[far], P), rtol=1e-13, atol=1e-15
    )


def _bands():
    w = SM
    yb = np.array([-w.act_width, 0.0, w.act_width])
    t_act = -P.tau_s * np.log(P.stimulus - P.a0 - yb)  # where S - exp(-t/tau) - A0 = y
    return [
        (
            force_length,
            [
                c + s * w.fl_width_m
                for c in (P.l1_m, P.l2_m, 0.0, P.l3_m, P.l4_m)
                for s in (-1, 0, 1)
            ],
            w.fl_width_m,
        ),
        (
            force_velocity,
            [
                P.v_max_m_s - w.fv_vmax_width_m_s,
                P.v_max_m_s,
                P.v_max_m_s + w.fv_vmax_width_m_s,
                -w.fv_join_width_m_s,
                0.0,
                w.fv_join_width_m_s,
            ],
            w.fv_join_width_m_s,
        ),
        (
            sec_force,
            [
                -w.sec_toe_width_m,
                0.0,
                w.sec_toe_width_m,
                P.dl_sec1_m - w.sec_join_width_m,
                P.dl_sec1_m,
                P.dl_sec1_m + w.sec_join_width_m,
            ],
            w.sec_join_width_m,
        ),
        (pec_force, [-w.pec_width_m, 0.0, w.pec_width_m], w.pec_width_m),
        (activation, list(t_act), float(t_act[2] - t_act[0])),
    ]


def _jumps(fn, points, width, smooth):
    """Relative jumps of f' and f'' across each point (AD, one step of 1e-6 width each side)."""
    pts = np.asarray(points)
    dlt = 1e-6 * width
    a1, a2 = _derivs(fn, pts - dlt, smooth)
    b1, b2 = _derivs(fn, pts + dlt, smooth)
    around = np.concatenate([np.linspace(c - 2 * width, c + 2 * width, 201) for c in pts])
    g1, g2 = _derivs(fn, around, smooth)
    s1, s2 = max(np.abs(g1).max(), 1e-300), max(np.abs(g2).max(), 1e-300)
    return np.abs(b1 - a1) / s1, np.abs(b2 - a2) / s2


@pytest.mark.parametrize("k", range(5))
def test_smooth_curves_are_c2(k: int) -> None:
    fn, points, width = _bands()[k]
    j1, j2 = _jumps(fn, points, width, True)
    assert j1.max() < 1e-4, (fn.__name__, j1)
    assert j2.max() < 1e-4, (fn.__name__, j2)


def test_c2_check_detects_the_exact_kinks() -> None:
    # the same measure on the exact curves shows the jumps that smoothing removes
    _, j2 = _jumps(sec_force, [P.dl_sec1_m], SM.sec_join_width_m, False)
    assert j2.max() > 0.5  # exponential/linear join is only C1
    _, j2 = _jumps(force_velocity, [0.0], SM.fv_join_width_m_s, False)
    assert j2.max() > 0.5  # the hyperbolae meet with different curvature
    j1, _ = _jumps(force_length, [P.l1_m], SM.fl_width_m, False)
    assert j1.max() > 0.5


def test_smoothing_validation() -> None:
    with pytest.raises(ParameterError) as ei:
        HillSmoothing(fl_width_m=-1e-4)
    assert ei.value.field == "fl_width_m"
    with pytest.raises(ParameterError) as ei:
        force_length(0.0, P, smooth=HillSmoothing(fl_width_m=0.6e-3))
    assert ei.value.field == "fl_width_m" and "fl_width_m" in str(ei.value)
    with pytest.raises(ParameterError) as ei:
        force_velocity(0.0, P, smooth=HillSmoothing(fv_join_width_m_s=6e-3))
    assert ei.value.field == "fv_join_width_m_s"
    with pytest.raises(ParameterError):
        sec_force(0.0, P, smooth=HillSmoothing(sec_join_width_m=0.7e-3))
    with pytest.raises(ParameterError):
        force_length(0.0, P, smooth="yes")  # type: ignore[arg-type]
    narrow = HillSmoothing(fl_width_m=0.05e-3)
    x = np.linspace(-9e-3, 23e-3, 20001)
    assert np.abs(force_length(x, P, smooth=narrow) - force_length(x, P)).max() < 0.002


# ------------------------------------------------------- node, residuals, solver


@pytest.mark.parametrize("smooth", [False, True])
@pytest.mark.parametrize("act", [P.a0, 0.3, 1.0])
@pytest.mark.parametrize("extra_mm", [0.2, 1.0, 2.0, 4.0, 12.0])
def test_isometric_cc_state(smooth: bool, act: float, extra_mm: float) -> None:
    l_mtc = P.l_m_m + extra_mm * 1e-3
    dl = isometric_cc_state(l_mtc, act, P, smooth)
    assert abs(force_balance_residual(l_mtc, dl, 0.0, act, P, smooth)) < 1e-10
    node = evaluate_node(l_mtc, dl, act, P, smooth, strict=True)
    assert node.in_domain
    assert node.f_v == pytest.approx(1.0, abs=1e-8)
    assert abs(node.v_cc_m_s) < 1e-9
    assert node.f_mtc_n == node.f_sec_n > 0.0


def test_isometric_cc_state_finger_and_errors() -> None:
    dl = isometric_cc_state(PF.l_m_m + 1e-3, 1.0, PF)
    assert abs(force_balance_residual(PF.l_m_m + 1e-3, dl, 0.0, 1.0, PF)) < 1e-10
    with pytest.raises(DomainError) as ei:
        isometric_cc_state(0.05, 1.5, P)
    assert ei.value.field == "act"
    with pytest.raises(DomainError):
        isometric_cc_state(float("nan"), 1.0, P)


def test_evaluate_node_consistency() -> None:
    l_mtc, dl_cc, act = P.l_m_m + 2.5e-3, 1e-3, 0.8
    nd = evaluate_node(l_mtc, dl_cc, act, P)
    assert nd.in_domain is True
    assert nd.f_v == pytest.approx((nd.f_sec_n - nd.f_pec_n) / (act * P.f_im_n * nd.f_l))
    assert force_velocity(nd.v_cc_m_s, P) == pytest.approx(nd.f_v, abs=1e-12)
    assert force_balance_residual(l_mtc, dl_cc, nd.v_cc_m_s, act, P) == pytest.approx(0, abs=1e-12)
    # arrays
    nda = evaluate_node(np.full(3, l_mtc), np.array([1e-3, 1.5e-3, 2e-3]), act, P)
    assert nda.in_domain.dtype == bool and nda.in_domain.all()


def test_evaluate_node_out_of_domain_is_flagged_or_raises() -> None:
    # SEC pulls harder than the CC can resist at any lengthening speed: f_v >= A
    l_mtc, dl_cc, act = P.l_m_m + 5e-3, 0.0, 0.2
    nd = evaluate_node(l_mtc, dl_cc, act, P)
    assert nd.f_v > P.ecc_a and nd.in_domain is False
    assert nd.v_cc_m_s == pytest.approx(force_velocity_inverse(nd.f_v, P, clip=True))
    with pytest.raises(DomainError) as ei:
        evaluate_node(l_mtc, dl_cc, act, P, strict=True)
    assert ei.value.field == "f_v"
    # slack SEC, PEC stretched: f_v < 0
    nd = evaluate_node(P.l_m_m + 10e-3, 12e-3, 1.0, P)
    assert nd.f_v < 0 and nd.in_domain is False and nd.v_cc_m_s == pytest.approx(P.v_max_m_s)
    # f_l = 0 (CC beyond l4): eq. (13) singular, handled without NaN/inf
    nd = evaluate_node(P.l_m_m + 30e-3, 25e-3, 1.0, P)
    assert nd.f_l == 0.0 and nd.in_domain is False
    assert math.isfinite(nd.f_v) and math.isfinite(nd.v_cc_m_s)
    with pytest.raises(DomainError) as ei:
        evaluate_node(P.l_m_m + 30e-3, 25e-3, 1.0, P, strict=True)
    assert "singular" in str(ei.value)
    with pytest.raises(DomainError):
        evaluate_node(P.l_m_m + 2e-3, 0.0, 0.0, P, strict=True)  # A = 0
    with pytest.raises(DomainError) as ei:
        evaluate_node(float("nan"), 0.0, 1.0, P)
    assert ei.value.field == "l_mtc_m"
    # symbolic: flagged as an expression, strict refused
    x = ca.SX.sym("x")
    nd = evaluate_node(x, 0.0, 0.2, P)
    f = ca.Function("f", [x], [nd.in_domain, nd.v_cc_m_s])
    dom, v = f(l_mtc)
    assert int(dom) == 0 and np.isfinite(float(v))
    with pytest.raises(ParameterError):
        evaluate_node(x, 0.0, 0.2, P, strict=True)


def test_force_balance_residual_scaling() -> None:
    l_mtc, dl_cc, v, act = 0.047, 1e-3, -0.05, 0.6
    fs = sec_force(sec_elongation(l_mtc, dl_cc, P), P)
    fp = pec_force(pec_elongation(dl_cc, P), P)
    expect = (fs - fp - act * P.f_im_n * force_length(dl_cc, P) * force_velocity(v, P)) / P.f_im_n
    assert force_balance_residual(l_mtc, dl_cc, v, act, P) == pytest.approx(expect, rel=1e-14)


def test_trapezoidal_residual() -> None:
    h = 1e-4
    assert trapezoidal_residual(0.0, h * 0.03, 0.02, 0.04, h) == pytest.approx(0.0, abs=1e-15)
    r = trapezoidal_residual(0.0, 1e-6, 0.0, 0.0, h)
    assert r == pytest.approx(1e-2)
    assert trapezoidal_residual(0.0, 1e-6, 0.0, 0.0, h, scale_m_s=0.1822) == (
        pytest.approx(1e-2 / 0.1822)
    )
    for bad in (0.0, -1e-3, float("nan")):
        with pytest.raises(ParameterError) as ei:
            trapezoidal_residual(0.0, 0.0, 0.0, 0.0, bad)
        assert ei.value.field == "h_s"
    with pytest.raises(ParameterError):
        trapezoidal_residual(0.0, 0.0, 0.0, 0.0, h, scale_m_s=0.0)
    hs = ca.SX.sym("h")  # symbolic step (free final time) is accepted
    assert isinstance(trapezoidal_residual(0.0, 1e-6, 0.0, 0.0, hs), ca.SX)


# ---------------------------------------------------------------- parameters


def test_defaults_are_table1_in_si() -> None:
    assert (P.l1_m, P.l2_m, P.l3_m, P.l4_m) == (-7.23e-3, -2.5e-3, 1.05e-3, 21e-3)
    assert (P.v_max_m_s, P.k2_per_m, P.dl_sec1_m, P.l_m_m, P.f_im_n) == (
        -0.1822,
        83.6,
        0.7427e-3,
        44.8e-3,
        11.2,
    )
    assert P.l_mslack_m == P.l_m_m
    assert P.specific_tension_pa == pytest.approx(0.25e6)
    assert PF.f_im_n == 2.4 and PF.specific_tension_pa == pytest.approx(0.25e6)
    assert PF.replace(f_im_n=3.0).f_im_n == 3.0
    with pytest.raises(UnknownNameError):
        P.replace(fim=3.0)
    with pytest.raises(ParameterError):
        P.replace(tau_s=-1.0)
    with pytest.raises(AttributeError):
        P.f_im_n = 3.0  # type: ignore[misc]


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("f_im_n", 0.0),
        ("f_im_n", -2.4),
        ("l4_m", 1.05e-3),  # l4 <= l3
        ("l4_m", 0.5e-3),
        ("l1_m", -2e-3),  # l1 >= l2
        ("l2_m", 1e-4),
        ("l3_m", 0.0),
        ("fc", 0.0),
        ("fc", 1.2),
        ("v_max_m_s", 0.0),
        ("v_max_m_s", 0.18),
        ("gamma", 0.0),
        ("k1_n", -0.1),
        ("k2_per_m", 0.0),
        ("f1_n", 0.0),
        ("dl_sec1_m", -1e-4),
        ("ksh", 0.0),
        ("l_m_m", 0.0),
        ("a0", 0.0),
        ("a0", 1.0),
        ("tau_s", 0.0),
        ("stimulus", 0.005),
        ("stimulus", 1.5),
        ("ecc_a", 1.0),
        ("ecc_c", 0.03),  # violates f_v(0) = 1
        ("l_mslack_m", 0.0),
        ("pcsa_m2", 0.0),
        ("f_im_n", float("nan")),
        ("tau_s", float("inf")),
        ("ksh", "4.3"),
        ("fc", True),
    ],
)
def test_parameter_validation(field: str, value: object) -> None:
    with pytest.raises(ParameterError) as ei:
        HillParameters(**{field: value})
    assert ei.value.field == field
    assert field in str(ei.value)


@pytest.mark.parametrize("act", [0.01, 0.3, 1.0])
def test_regularised_branch_is_activation_independent_damping(act):
    """Beyond v_max the regularised force balance adds the damping
    ``REG_FV_DAMPING F_im (v_max - v) / |v_max|``: with the SEC slack and the PEC pulling
    with F_PEC, the balance (13) then holds at ``v = v_max (1 + F_PEC / (REG_FV_DAMPING
    F_im))`` whatever the activation (published curves: f_v = 0 beyond v_max)."""
    from scipy.optimize import brentq

    dl_cc = 2e-3  # PEC stretched (l_mslack = l_m)
    l_mtc = P.l_m_m + dl_cc - 0.5e-3  # SEC 0.5 mm short of slack
    assert float(hill.sec_force(hill.sec_elongation(l_mtc, dl_cc, P), P)) == 0.0
    f_pec = float(hill.pec_force(hill.pec_elongation(dl_cc, P), P)) / P.f_im_n
    assert f_pec > 0
    expected = P.v_max_m_s * (1.0 + f_pec / cc_state.REG_FV_DAMPING)
    res = lambda v: float(cc_state.force_balance_residual(l_mtc, dl_cc, v, act, P,  # noqa: E731
                                                      regularize=True))
    root = brentq(res, 1.0001 * P.v_max_m_s, 100.0 * P.v_max_m_s, xtol=1e-15, rtol=1e-14)
    assert root == pytest.approx(expected, rel=1e-10)
    # and the balance is unchanged inside the physiological range (v > v_max)
    v_in = 0.5 * P.v_max_m_s
    assert res(v_in) == float(cc_state.force_balance_residual(l_mtc, dl_cc, v_in, act, P))


# ------------------------------------------------------------------ elastic energies
# E_SEC, E_PEC: integrals of eq. (15)-(17), used as spring potentials, so dE/dl = F.


def _energy_cases(p: HillParameters, smooth: bool):
    """(energy, force, range [m], breakpoints [m], toe [m]) of the SEC and the PEC."""
    d1 = p.dl_sec1_m
    if smooth:
        w0, wj, w = SM.sec_toe_width_m, SM.sec_join_width_m, SM.pec_width_m
        sec_bp, pec_bp = [-w0, 0.0, w0, d1 - wj, d1, d1 + wj], [-w, 0.0, w]
        toes = (-w0, -w)
    else:
        sec_bp, pec_bp, toes = [0.0, d1], [0.0], (0.0, 0.0)
    return [
        (sec_energy, sec_force, (-1e-3, 5e-3), sec_bp, toes[0]),
        (pec_energy, pec_force, (-10e-3, 25e-3), pec_bp, toes[1]),
    ]


def _energy_grid(rng, bps) -> np.ndarray:
    """Dense grid over ``rng`` plus points on and around every breakpoint (each band)."""
    around = [b + s for b in bps for s in (-1e-7, -1e-8, 0.0, 1e-8, 1e-7)]
    return np.sort(np.concatenate([np.linspace(*rng, 20_001) + 1.234567e-9, around]))


_ENERGY_PARAMS = [pytest.param(P, id="table1"), pytest.param(PF, id="finger")]


@pytest.mark.parametrize("p", _ENERGY_PARAMS)
@pytest.mark.parametrize("smooth", [False, True])
def test_energy_derivative_fd_equals_force(p: HillParameters, smooth: bool) -> None:
    h = 1e-9
    for energy, force, rng, bps, _ in _energy_cases(p, smooth):
        x = _energy_grid(rng, bps)
        if not smooth:  # the published forces have kinks (F' jumps): FD is wrong there
            x = x[np.min(np.abs(x[:, None] - np.array(bps)[None, :]), axis=1) > 2 * h]
        fd = (energy(x + h, p, smooth) - energy(x - h, p, smooth)) / (2 * h)
        f = force(x, p, smooth)
        e = energy(x, p, smooth)
        # FD-limited: truncation ~1e-6 |F| and rounding ~eps |E| / h (2e-8 N at 5 mm)
        tol = 1e-6 * np.abs(f) + 4 * np.finfo(float).eps * np.abs(e) / h + 1e-15
        assert np.all(np.abs(fd - f) <= tol), (energy.__name__, x[np.abs(fd - f) > tol][:5])


@pytest.mark.parametrize("p", _ENERGY_PARAMS)
@pytest.mark.parametrize("smooth", [False, True])
def test_energy_exact_derivative_equals_force(p: HillParameters, smooth: bool) -> None:
    # measured: 1.6e-15 published, 5e-13 smooth where F > 1e-17 N; the floor 1e-20 N
    # is for the start of a smooth band, where F ~ (dl + w)^3 is itself computed
    # from the cancelling dl + w (8e-9 relative for F = 2.6e-27 N)
    rtol, atol = (1e-9, 1e-20) if smooth else (1e-12, 0.0)
    for energy, force, rng, bps, _ in _energy_cases(p, smooth):
        x = np.concatenate(
            [_energy_grid(rng, bps), [b + s for b in bps for s in (-1e-12, 1e-12)]]
        )
        xs = ca.SX.sym("x")
        grad = ca.Function("g", [xs], [ca.gradient(energy(xs, p, smooth), xs)])
        g = np.array(grad.map(len(x))(x[None, :])).ravel()
        f = force(x, p, smooth)
        bad = np.abs(g - f) > rtol * np.abs(f) + atol  # published: exact 0 where F is 0
        assert not bad.any(), (energy.__name__, x[bad][:5], g[bad][:5], f[bad][:5])


@pytest.mark.parametrize("p", _ENERGY_PARAMS)
@pytest.mark.parametrize("smooth", [False, True])
def test_energy_zero_below_toe_continuous_nondecreasing(p: HillParameters, smooth: bool) -> None:
    for energy, force, rng, bps, toe in _energy_cases(p, smooth):
        assert energy(toe, p, smooth) == 0.0
        below = np.concatenate([np.linspace(rng[0], toe, 101), [-1e3, -1e300]])
        np.testing.assert_array_equal(energy(below, p, smooth), 0.0)
        d = 1e-12
        for b in bps:
            # across b the energy changes by the force times 2d, nothing more
            jump = energy(b + d, p, smooth) - energy(b - d, p, smooth)
            assert jump == pytest.approx(2 * d * force(b, p, smooth), rel=1e-3, abs=1e-20)
        e = energy(_energy_grid(rng, bps), p, smooth)
        assert np.all(np.diff(e) >= -1e-18) and e.min() >= 0.0 and e.max() > 0.0


@pytest.mark.parametrize("smooth", [False, True])
def test_energy_backends_agree(smooth: bool) -> None:
    for energy, _, rng, bps, _ in _energy_cases(P, smooth):
        x = _energy_grid(rng, bps)[::50]
        ref = energy(x, P, smooth)
        assert isinstance(ref, np.ndarray) and ref.shape == x.shape
        scalars = [energy(float(v), P, smooth) for v in x]
        assert all(type(v) is float for v in scalars)
        np.testing.assert_array_equal(scalars, ref)
        for sym in (ca.SX, ca.MX):
            xs = sym.sym("x", x.size)
            got = ca.Function("e", [xs], [energy(xs, P, smooth)])(x)
            np.testing.assert_allclose(np.array(got).ravel(), ref, rtol=1e-13, atol=1e-20)
        dm = energy(ca.DM(x), P, smooth)
        assert isinstance(dm, ca.DM)
        np.testing.assert_allclose(np.array(dm).ravel(), ref, rtol=1e-13, atol=1e-20)


def test_energy_closed_forms() -> None:
    a, d1, ksh, k = P.sec_exp_scale_n, P.dl_sec1_m, P.ksh, P.sec_stiffness_n_per_m
    e1 = a * (d1 / ksh * math.expm1(ksh) - d1)
    assert sec_energy(d1, P) == pytest.approx(e1, rel=1e-14)
    x = 0.3e-3
    expo = a * (d1 / ksh * math.expm1(ksh * x / d1) - x)
    assert sec_energy(x, P) == pytest.approx(expo, rel=1e-13)
    x = 3e-3
    lin = e1 + P.f1_n * (x - d1) + 0.5 * k * (x - d1) ** 2
    assert sec_energy(x, P) == pytest.approx(lin, rel=1e-14)
    x = 10e-3
    k1, k2 = P.k1_n, P.k2_per_m
    assert pec_energy(x, P) == pytest.approx(k1 * (math.expm1(k2 * x) / k2 - x), rel=1e-13)
    # no cancellation near the toe: the leading Taylor terms
    for x in (1e-9, 1e-6):
        assert pec_energy(x, P) == pytest.approx(k1 * k2 * x**2 / 2 * (1 + k2 * x / 3), rel=1e-12)
        s = ksh / d1
        assert sec_energy(x, P) == pytest.approx(a * s * x**2 / 2 * (1 + s * x / 3), rel=1e-9)
    assert sec_energy(0.0, P) == 0.0 and pec_energy(0.0, P) == 0.0
    assert sec_energy(-1.0, P) == 0.0 and pec_energy(-1.0, P) == 0.0


@pytest.mark.parametrize("smooth", [False, True])
def test_energy_against_adaptive_quadrature(smooth: bool) -> None:
    from scipy.integrate import quad

    for energy, force, rng, bps, toe in _energy_cases(P, smooth):
        for x in np.linspace(toe, rng[1], 9)[1:] - 0.37e-4:
            pts = [b for b in bps if toe < b < x]
            q, _ = quad(
                lambda t, force=force: force(t, P, smooth),
                toe,
                x,
                points=pts or None,
                epsabs=1e-22,
                epsrel=1e-13,
                limit=200,
            )
            assert energy(float(x), P, smooth) == pytest.approx(q, rel=1e-10), (energy, x)


@pytest.mark.parametrize("p", _ENERGY_PARAMS)
def test_smooth_energy_close_to_published(p: HillParameters) -> None:
    for (energy, force, rng, bps, toe), _ in zip(
        _energy_cases(p, True), _energy_cases(p, False), strict=True
    ):
        x = _energy_grid(rng, bps)
        dev_f = np.abs(force(x, p, True) - force(x, p)).max()
        dev_e = np.abs(energy(x, p, True) - energy(x, p))
        # the energies differ by int_toe^x (F_smooth - F): at most dev_F (x - toe)
        assert np.all(dev_e <= dev_f * np.maximum(x - toe, 0.0) * (1 + 1e-9) + 1e-18)
        assert dev_e.max() > 0.0


def test_energy_numpy_never_warns_and_propagates_nan() -> None:
    x = np.concatenate([np.linspace(-1e3, 1e3, 2001), [-1e300, 0.0, -0.0, 1e-300]])
    xp = np.concatenate([np.linspace(-1e3, 8.0, 2001), [-1e300, 0.0]])  # PEC is exp
    for smooth in (False, True):
        assert np.all(np.isfinite(sec_energy(x, P, smooth)))
        assert np.all(np.isfinite(pec_energy(xp, P, smooth)))
        assert math.isnan(sec_energy(float("nan"), P, smooth))
        assert math.isnan(pec_energy(float("nan"), P, smooth))


def test_energy_exported() -> None:
    assert muscles.sec_energy is sec_energy and muscles.pec_energy is pec_energy
    assert "sec_energy" in muscles.__all__ and "pec_energy" in hill.__all__
