"""Logarithmic spirals through a fingertip path (musclefinger.ocp.spiral).

What is checked, on exact logarithmic spirals made here from seeded random centres, radii,
growth rates and angle ranges (unevenly sampled, turning either way):

* :func:`spiral_through_endpoints` passes exactly through the first and last point, and on
  an exact spiral recovers its centre, ``a`` and ``b`` with deviations at round-off;
* :func:`fit_spiral` recovers centre, ``a`` and ``b`` to round-off on exact data, and on
  data with small seeded noise to the accuracy the noise allows, with an RMS deviation of
  the size of the noise;
* :func:`path_deviation_mm` equals hand-computed distances: a path offset radially by known
  amounts from a circle (a spiral with b = 0) deviates by exactly those amounts, and from
  a spiral with b != 0 by ``d / sqrt(1 + b^2)`` (the radius meets the curve at the constant
  angle ``atan(1 / b)``);
* bad input (fewer than 3 points, NaN or inf, wrong shape) raises ParameterError.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from musclefinger.errors import ParameterError
from musclefinger.ocp.spiral import (
    Spiral,
    fit_spiral,
    path_deviation_mm,
    spiral_through_endpoints,
)


def _spiral_path(seed: int, n: int = 40, noise_m: float = 0.0):
    """Points (n, 2) in (x, z) on r = a exp(b theta) about a random centre, and the truth."""
    rng = np.random.default_rng(seed)
    c = rng.uniform(-0.02, 0.02, 2)
    a = rng.uniform(0.03, 0.08)
    b = rng.uniform(-0.4, 0.4)
    t0 = rng.uniform(-np.pi + 0.1, np.pi - 0.1)  # inside arctan2's branch: a is comparable
    span = rng.uniform(0.6, 1.8) * rng.choice([-1.0, 1.0])
    th = t0 + span * np.sort(rng.uniform(0.0, 1.0, n))
    th[0], th[-1] = t0, t0 + span
    r = a * np.exp(b * th)
    xz = np.column_stack([c[0] + r * np.cos(th), c[1] + r * np.sin(th)])
    if noise_m:
        xz = xz + noise_m * rng.standard_normal(xz.shape)
    return xz, c, a, b, th


def _on_curve(sp: Spiral, theta: float) -> np.ndarray:
    r = sp.a_m * np.exp(sp.b * theta)
    return np.array([sp.centre_m[0] + r * np.cos(theta), sp.centre_m[1] + r * np.sin(theta)])


SEEDS = (1, 2, 3)


@pytest.fixture(scope="module", params=SEEDS)
def exact(request):
    xz, c, a, b, th = _spiral_path(request.param)
    return xz, c, a, b, th, spiral_through_endpoints(xz), fit_spiral(xz)


def test_through_endpoints_exact_spiral(exact):
    xz, c, a, b, th, sp, _ = exact
    t0, t1 = sp.theta_range_rad
    np.testing.assert_allclose(_on_curve(sp, t0), xz[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(_on_curve(sp, t1), xz[-1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(sp.centre_m, c, rtol=0, atol=1e-9)
    assert sp.b == pytest.approx(b, abs=1e-8)
    assert sp.a_m == pytest.approx(a, rel=1e-8)
    assert (t0, t1) == pytest.approx((th[0], th[-1]), abs=1e-8)
    assert sp.rms_mm < 1e-9 and sp.max_mm < 1e-9
    assert sp.max_mm >= sp.rms_mm >= 0.0
    # the sampled curve runs from the first to the last point
    pts = sp.points(50)
    np.testing.assert_allclose(pts[0], xz[0], atol=1e-12)
    np.testing.assert_allclose(pts[-1], xz[-1], atol=1e-12)
    json.dumps(sp.summary())  # JSON-ready


def test_fit_exact_spiral(exact):
    xz, c, a, b, _, _, sp = exact
    np.testing.assert_allclose(sp.centre_m, c, rtol=0, atol=1e-9)
    assert sp.b == pytest.approx(b, abs=1e-8)
    assert sp.a_m == pytest.approx(a, rel=1e-8)
    assert sp.rms_mm < 1e-9 and sp.max_mm < 1e-9


def test_noisy_spiral():
    sigma = 20e-6  # 20 um on a path of some centimetres
    xz, c, a, b, th = _spiral_path(7, n=60, noise_m=sigma)
    through = spiral_through_endpoints(xz)
    free = fit_spiral(xz)
    # the spiral through the endpoints still passes exactly through the (noisy) endpoints
    t0, t1 = through.theta_range_rad
    np.testing.assert_allclose(_on_curve(through, t0), xz[0], atol=1e-12)
    np.testing.assert_allclose(_on_curve(through, t1), xz[-1], atol=1e-12)
    # the free fit: parameters close to the truth, deviation of the size of the noise
    assert np.linalg.norm(np.subtract(free.centre_m, c)) < 1e-3
    assert free.b == pytest.approx(b, abs=0.02)
    r_mid = a * np.exp(b * th[len(th) // 2])
    assert free.a_m * np.exp(free.b * th[len(th) // 2]) == pytest.approx(r_mid, rel=2e-3)
    assert 0.5 * sigma * 1e3 < free.rms_mm < 1.5 * sigma * 1e3
    assert free.max_mm < 5 * sigma * 1e3
    # both are far better than a millimetre and the free fit is not worse than the
    # constrained one (beyond the radial-versus-geometric difference of their criteria)
    assert through.rms_mm < 0.2
    assert free.rms_mm <= 1.05 * through.rms_mm


def test_three_dimensional_path_uses_x_and_z():
    xz, c, a, b, _ = _spiral_path(4, n=25)
    path = np.column_stack([xz[:, 0], np.full(len(xz), 0.3), xz[:, 1]])  # y is ignored
    sp = fit_spiral(path)
    np.testing.assert_allclose(sp.centre_m, c, atol=1e-9)
    assert sp.rms_mm < 1e-9


def test_deviation_from_circle_is_the_radial_offset():
    # b = 0: the spiral is a circle and a radial offset is the distance itself
    centre, radius = np.array([0.01, -0.02]), 0.05
    th = np.linspace(0.2, 1.4, 30)
    sp = Spiral(tuple(centre), radius, 0.0, (float(th[0]), float(th[-1])), 0.0, 0.0)
    d = 0.3e-3
    for sign in (1.0, -1.0):  # outside and inside
        pts = centre + (radius + sign * d) * np.column_stack([np.cos(th), np.sin(th)])
        rms, mx = path_deviation_mm(pts, sp)
        assert rms == pytest.approx(0.3, abs=1e-9)
        assert mx == pytest.approx(0.3, abs=1e-9)
    # offsets varying from point to point: RMS and maximum of the offsets
    rng = np.random.default_rng(11)
    di = rng.uniform(-0.5e-3, 0.5e-3, th.size)
    pts = centre + (radius + di)[:, None] * np.column_stack([np.cos(th), np.sin(th)])
    rms, mx = path_deviation_mm(pts, sp)
    assert rms == pytest.approx(1e3 * np.sqrt(np.mean(di**2)), abs=1e-9)
    assert mx == pytest.approx(1e3 * np.max(np.abs(di)), abs=1e-9)
    # a point on the circle has no deviation; one at the centre is a radius away
    rms, mx = path_deviation_mm(np.vstack([centre + radius * np.array([np.cos(0.5), np.sin(0.5)]),
                                           centre + radius * np.array([np.cos(0.9), np.sin(0.9)]),
                                           centre]), sp)
    assert mx == pytest.approx(1e3 * radius, rel=1e-12)
    assert rms == pytest.approx(1e3 * radius / np.sqrt(3), rel=1e-12)


def test_deviation_from_spiral_radial_offset():
    # a radial offset d from r = a exp(b theta) is at the distance d sin(psi) from the curve,
    # psi = atan(1 / b) the constant angle between radius and tangent, to O(d^2 / r)
    centre, a, b = np.array([0.0, 0.0]), 0.06, 0.3
    th = np.linspace(-1.0, 0.5, 25)
    sp = Spiral(tuple(centre), a, b, (float(th[0]), float(th[-1])), 0.0, 0.0)
    d = 10e-6
    r = a * np.exp(b * th) + d
    pts = np.column_stack([r * np.cos(th), r * np.sin(th)])
    rms, mx = path_deviation_mm(pts, sp)
    expect = 1e3 * d / np.sqrt(1 + b**2)
    assert rms == pytest.approx(expect, rel=1e-3)
    assert mx == pytest.approx(expect, rel=1e-3)
    # exactly on the curve: zero
    r = a * np.exp(b * th)
    rms, mx = path_deviation_mm(np.column_stack([r * np.cos(th), r * np.sin(th)]), sp)
    assert mx < 1e-9


@pytest.mark.parametrize("fn", [spiral_through_endpoints, fit_spiral])
def test_bad_paths(fn):
    xz, *_ = _spiral_path(5, n=10)
    with pytest.raises(ParameterError):
        fn(xz[:2])
    with pytest.raises(ParameterError):
        fn(xz[:0])
    bad = xz.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ParameterError, match="NaN"):
        fn(bad)
    bad[3, 1] = np.inf
    with pytest.raises(ParameterError):
        fn(bad)
    with pytest.raises(ParameterError):
        fn(np.column_stack([xz, xz]))  # 4 columns
    with pytest.raises(ParameterError):
        fn(xz.ravel())  # 1-D


def test_deviation_bad_path():
    sp = Spiral((0.0, 0.0), 0.05, 0.1, (0.0, 1.0), 0.0, 0.0)
    with pytest.raises(ParameterError):
        path_deviation_mm(np.zeros((2, 2)), sp)
    with pytest.raises(ParameterError):
        path_deviation_mm(np.array([[0.05, 0.0], [np.nan, 0.01], [0.04, 0.03]]), sp)


def _arc_path(seed: int) -> np.ndarray:
    """A fingertip-like path (x, z): an arc about a joint with a wobbling radius, noisy."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(30, 100))
    th = np.linspace(rng.uniform(-0.5, 0.0), rng.uniform(-1.5, -0.6), n)
    r = 0.09 * (1 + 0.1 * np.sin(rng.uniform(1, 5) * th))
    return np.column_stack([r * np.cos(th), r * np.sin(th)]) + 1e-4 * rng.standard_normal((n, 2))


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_stopping_runaway_starts_keeps_the_fits(seed, monkeypatch):
    # starts whose centre runs off are stopped early; the fits are those found when every
    # start runs to its end (no stopping: an infinite limit)
    from musclefinger.ocp import spiral

    xz = _arc_path(seed) if seed % 2 else _spiral_path(seed + 20, n=50, noise_m=1e-4)[0]
    through, free = spiral_through_endpoints(xz), fit_spiral(xz)
    monkeypatch.setattr(spiral, "_FAR_SPANS", np.inf)
    through_all = spiral_through_endpoints(xz)
    free_all = fit_spiral(xz, start=through_all)
    for a, b in ((through, through_all), (free, free_all)):
        np.testing.assert_allclose(a.centre_m, b.centre_m, rtol=0, atol=1e-9)
        assert a.rms_mm == pytest.approx(b.rms_mm, abs=1e-9)
        assert a.b == pytest.approx(b.b, abs=1e-9)


@pytest.mark.parametrize("radius_m", [1.0, 0.5])
def test_gently_curved_path_fit_is_not_cut_short(radius_m):
    """A 2 cm arc of a circle of radius 0.5-1 m (a spiral with b = 0) has its centre far
    beyond the span limit at which starts heading off are stopped: the fit still finds
    that centre, as it does with no limit."""
    import musclefinger.ocp.spiral as S

    th = np.linspace(-np.pi / 2, -np.pi / 2 + 0.02 / radius_m, 60)
    xz = np.column_stack([radius_m * np.cos(th), radius_m * (1.0 + np.sin(th))])
    fit = S.fit_spiral(xz)
    assert fit.centre_m == pytest.approx((0.0, radius_m), abs=1e-6)
    assert fit.rms_mm < 1e-6
