"""Logarithmic (equiangular) spirals through a fingertip path (Littler 1973; Kamper et al. 2003).

A logarithmic spiral about a centre c is ``r(theta) = a exp(b theta)`` in polar coordinates
(r, theta) about c, here in the sagittal x-z plane. Two comparisons are offered:

* :func:`spiral_through_endpoints`: the spiral through the start and end points of the
  path, as the paper draws it (Maas et al. 2011, Fig. 8). Two points fix a and b for a
  given centre; the centre, which the paper does not state, is chosen as the one that
  brings this spiral closest to the path (least squares of the radial deviation).
* :func:`fit_spiral`: a least-squares fit with a free centre, a and b (Kamper et al.
  2003 fit fingertip paths this way, explaining > 98 % of the variance).

Deviations are reported as geometric distances from each path point to the spiral curve
(the arc between the path's first and last polar angle, with a margin), RMS and maximum,
in millimetres. Fits use :func:`scipy.optimize.least_squares` (with the residuals'
analytic Jacobians); only the spiral model and the distance evaluation are written here.
Starts whose centre runs off towards infinity (where the spiral becomes a straight line
over the path) are stopped early: see :data:`_FAR_SPANS`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError

__all__ = ["Spiral", "spiral_through_endpoints", "fit_spiral", "path_deviation_mm",
           "path_distances_mm"]


@dataclass(frozen=True)
class Spiral:
    """A logarithmic spiral ``r = a exp(b theta)`` about ``centre_m`` in the x-z plane.

    Attributes
    ----------
    centre_m:
        (x, z) of the centre [m].
    a_m:
        Radius at theta = 0 [m].
    b:
        Growth rate [1/rad].
    theta_range_rad:
        Polar angles of the path's first and last points (unwrapped) [rad].
    rms_mm, max_mm:
        Deviation of the path from the spiral [mm].
    """

    centre_m: tuple[float, float]
    a_m: float
    b: float
    theta_range_rad: tuple[float, float]
    rms_mm: float
    max_mm: float

    def points(self, n: int = 200, margin_rad: float = 0.0) -> np.ndarray:
        """Points (n, 2) in (x, z) [m] along the spiral over its angle range."""
        t0, t1 = self.theta_range_rad
        s = np.sign(t1 - t0) or 1.0
        th = np.linspace(t0 - s * margin_rad, t1 + s * margin_rad, n)
        r = self.a_m * np.exp(self.b * th)
        return np.column_stack([self.centre_m[0] + r * np.cos(th),
                                self.centre_m[1] + r * np.sin(th)])

    def summary(self) -> dict:
        """JSON-ready description."""
        return {"centre_m": list(self.centre_m), "a_m": self.a_m, "b": self.b,
                "theta_range_rad": list(self.theta_range_rad), "rms_mm": self.rms_mm,
                "max_mm": self.max_mm}


#: A start whose centre runs farther than this many path spans from the path is stopped
#: there (checked at the accepted iterates, where the Jacobian is evaluated): it heads for
#: a centre at infinity, where the spiral is a straight line over the path, and would use
#: up its evaluations getting there slowly. Its cost then stays above that of the best
#: straight line's (the residuals are along the radius, at least the distances to the
#: line); only if no other start fits better than such a line are the stopped starts run
#: again to the end, so the fit is the one found without stopping them.
_FAR_SPANS = 20.0


def _xz(path_m: np.ndarray) -> np.ndarray:
    p = np.asarray(path_m, dtype=float)
    if p.ndim != 2 or p.shape[1] not in (2, 3) or p.shape[0] < 3:
        raise ParameterError("a fingertip path needs at least 3 points in 2-D (x, z) or 3-D",
                             field="path", value=getattr(p, "shape", None))
    if not np.all(np.isfinite(p)):
        raise ParameterError("the fingertip path contains NaN or inf", field="path")
    return p[:, [0, 2]] if p.shape[1] == 3 else p


def _polar(xz: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d = xz - c
    r = np.hypot(d[:, 0], d[:, 1])
    th = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    return r, th


def _polar_jacobian(xz: np.ndarray, c: np.ndarray, r: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Derivatives (n, 2) of the polar radius and angle of each point w.r.t. the centre."""
    d = xz - c
    r2 = r**2
    dr = -d / r[:, None]
    dth = np.column_stack([d[:, 1] / r2, -d[:, 0] / r2])
    return dr, dth


def _curve(sp: Spiral, th: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points (n, 2) of the spiral at polar angles ``th`` and their derivatives d/dtheta."""
    r = sp.a_m * np.exp(sp.b * th)
    cos, sin = np.cos(th), np.sin(th)
    pts = np.column_stack([sp.centre_m[0] + r * cos, sp.centre_m[1] + r * sin])
    der = np.column_stack([r * (sp.b * cos - sin), r * (sp.b * sin + cos)])
    return pts, der


def path_deviation_mm(xz: np.ndarray, sp: Spiral) -> tuple[float, float]:
    """RMS and maximum distance [mm] from the path points to the spiral curve."""
    d = path_distances_mm(xz, sp)
    return float(np.sqrt(np.mean(d**2))), float(np.max(d))


def path_distances_mm(xz: np.ndarray, sp: Spiral) -> np.ndarray:
    """Distance [mm] from each path point to the spiral curve.

    The distance is to the continuous arc (the path's angle range with a 0.2 rad margin):
    the nearest of 4000 samples, then the foot of the perpendicular by a few Gauss-Newton
    steps in the polar angle, kept inside the arc. (The nearest sample alone is off by up
    to half the sample spacing, some micrometres, which is not a small part of the
    deviation of a good fit.)
    """
    xz = _xz(xz)
    t0, t1 = sp.theta_range_rad
    s = np.sign(t1 - t0) or 1.0
    lo, hi = sorted((t0 - s * 0.2, t1 + s * 0.2))
    grid = np.linspace(lo, hi, 4000)
    curve, _ = _curve(sp, grid)
    k = np.empty(xz.shape[0], dtype=int)
    for i0 in range(0, xz.shape[0], 256):  # bounded memory for long paths
        blk = xz[i0:i0 + 256]
        k[i0:i0 + 256] = np.argmin(np.sum((blk[:, None, :] - curve[None, :, :])**2, axis=2),
                                   axis=1)
    d = np.linalg.norm(xz - curve[k], axis=1)
    th = grid[k]
    for _ in range(8):
        pts, der = _curve(sp, th)
        step = np.sum((xz - pts) * der, axis=1) / np.maximum(np.sum(der**2, axis=1), 1e-300)
        th = np.clip(th + step, lo, hi)
    d = np.minimum(d, np.linalg.norm(xz - _curve(sp, th)[0], axis=1))
    return 1e3 * d


def _ab_through(r: np.ndarray, th: np.ndarray) -> tuple[float, float]:
    dth = th[-1] - th[0]
    if abs(dth) < 1e-9:
        b = 0.0
    else:
        b = float(np.log(r[-1] / r[0]) / dth)
    a = float(r[0] * np.exp(-b * th[0]))
    return a, b


def _centre_guesses(xz: np.ndarray) -> list[np.ndarray]:
    lo, hi = xz.min(axis=0), xz.max(axis=0)
    span = max(float(np.max(hi - lo)), 1e-3)
    mid = 0.5 * (lo + hi)
    out = [np.array([0.0, 0.0]), mid]
    for dx, dz in ((-1, 0), (0, 1), (1, 0), (0, -1), (-1, 1), (1, 1)):
        out.append(mid + 0.5 * span * np.array([dx, dz]))
    return out


@dataclass(frozen=True)
class _Fit:
    """A least-squares run from ``x0``: its point ``x`` and cost ``0.5 |res(x)|^2``, and
    whether it was stopped for running off (:data:`_FAR_SPANS`)."""

    x0: np.ndarray
    x: np.ndarray
    cost: float
    escaped: bool = False


class _Escaped(Exception):
    def __init__(self, x: np.ndarray) -> None:
        super().__init__("the centre ran off")
        self.x = x


def _least_squares(res: Callable, jac: Callable, x0: np.ndarray, x_scale, max_nfev: int,
                   far: Callable[[np.ndarray], bool] | None = None) -> _Fit | None:
    """``scipy.optimize.least_squares`` from ``x0`` (tolerances 1e-12), stopped when an
    accepted iterate is ``far``; None if it cannot start."""
    from scipy.optimize import least_squares  # here: it takes ~0.5 s to import

    def guarded_jac(x: np.ndarray) -> np.ndarray:
        if far is not None and far(x):
            raise _Escaped(np.array(x, dtype=float))
        return jac(x)

    try:
        r = least_squares(res, x0, jac=guarded_jac, x_scale=x_scale, xtol=1e-12, ftol=1e-12,
                          gtol=1e-12, max_nfev=max_nfev)
    except _Escaped as stop:
        f = res(stop.x)
        return _Fit(np.asarray(x0), stop.x, 0.5 * float(f @ f), True)
    except ValueError:
        return None
    return _Fit(np.asarray(x0), r.x, float(r.cost))


def _far_centre(xz: np.ndarray) -> Callable[[np.ndarray], bool]:
    """True of a point whose centre (its first two entries) lies more than
    :data:`_FAR_SPANS` path spans from the middle of the path's bounding box."""
    lo, hi = xz.min(axis=0), xz.max(axis=0)
    mid, span = 0.5 * (lo + hi), max(float(np.max(hi - lo)), 1e-3)

    def far(x: np.ndarray) -> bool:
        return bool(np.hypot(x[0] - mid[0], x[1] - mid[1]) > _FAR_SPANS * span)

    return far


def _line_cost(xz: np.ndarray, through_ends: bool) -> float:
    """``0.5 sum d_i^2``, d_i the distances of the points to the chord from the first to
    the last point (``through_ends``) or to the best straight line (total least squares)."""
    if through_ends:
        u = xz[-1] - xz[0]
        n = np.array([-u[1], u[0]]) / max(float(np.hypot(*u)), 1e-300)
        return 0.5 * float(np.sum(((xz - xz[0]) @ n) ** 2))
    d = xz - xz.mean(axis=0)
    return 0.5 * float(np.linalg.eigvalsh(d.T @ d)[0])


def _best(results: list[_Fit | None], rerun: Callable[[np.ndarray], _Fit | None],
          line_cost: float) -> _Fit:
    """The run of least cost. Stopped runs are run again to the end (``rerun`` from their
    start) unless a run that was not stopped fits better than a straight line; a stopped
    run whose cost where it stopped is already below a straight line's or the best
    finished run's is run to the end in any case (a gently curved path's centre may lie
    beyond the span limit)."""
    ok = [r for r in results
          if r is not None and np.all(np.isfinite(r.x)) and np.isfinite(r.cost)]
    near = [r for r in ok if not r.escaped]
    best_near = min((r.cost for r in near), default=np.inf)
    if len(near) < len(ok) and not best_near < line_cost:
        again = [r for r in ok if r.escaped]
    else:  # a stopped run already below a straight line or the best run is not heading
        # for a centre at infinity: its centre lies beyond the span limit, so finish it
        again = [r for r in ok if r.escaped and (r.cost < line_cost or r.cost < best_near)]
    if again:
        ok = [r for r in (rerun(r.x0) if (r.escaped and any(r is a for a in again)) else r
                          for r in ok)
              if r is not None and np.all(np.isfinite(r.x)) and np.isfinite(r.cost)]
        near = [r for r in ok if not r.escaped]
    if not near:
        raise ParameterError("no logarithmic spiral could be fitted to the path", field="path")
    return min(near, key=lambda r: r.cost)


def spiral_through_endpoints(path_m: np.ndarray) -> Spiral:
    """The spiral through the path's first and last points closest to the path."""
    xz = _xz(path_m)
    span = float(np.max(np.ptp(xz, axis=0))) or 1e-3

    def res(c: np.ndarray) -> np.ndarray:
        r, th = _polar(xz, c)
        if np.any(r < 1e-9):
            return np.full(xz.shape[0], 1e3)
        a, b = _ab_through(r, th)
        return r - a * np.exp(b * th)

    def jac(c: np.ndarray) -> np.ndarray:
        # e_i = r_0 exp(b (th_i - th_0)), b = log(r_N / r_0) / (th_N - th_0)
        r, th = _polar(xz, c)
        if np.any(r < 1e-9):
            return np.zeros((xz.shape[0], 2))
        dr, dth = _polar_jacobian(xz, c, r)
        a, b = _ab_through(r, th)
        e = a * np.exp(b * th)
        span_th = th[-1] - th[0]
        if abs(span_th) < 1e-9:
            db = np.zeros(2)
        else:
            db = ((dr[-1] / r[-1] - dr[0] / r[0]) - b * (dth[-1] - dth[0])) / span_th
        de = e[:, None] * (dr[0] / r[0] + np.outer(th - th[0], db) + b * (dth - dth[0]))
        return dr - de

    far = _far_centre(xz)
    # far-off centres overflow exp() on the way; those trials are dropped, not reported
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        results = [_least_squares(res, jac, c0, span, 300, far) for c0 in _centre_guesses(xz)]
        best = _best(results, lambda x0: _least_squares(res, jac, x0, span, 300),
                     _line_cost(xz, through_ends=True))
    c = best.x
    r, th = _polar(xz, c)
    a, b = _ab_through(r, th)
    if not (np.isfinite(a) and np.isfinite(b) and a > 0):
        raise ParameterError("no logarithmic spiral could be fitted to the path", field="path")
    sp = Spiral((float(c[0]), float(c[1])), a, b, (float(th[0]), float(th[-1])), 0.0, 0.0)
    rms, mx = path_deviation_mm(xz, sp)
    return Spiral(sp.centre_m, a, b, sp.theta_range_rad, rms, mx)


def fit_spiral(path_m: np.ndarray, start: Spiral | None = None) -> Spiral:
    """Least-squares logarithmic spiral with free centre, a and b (radial residuals).

    ``start``: the path's :func:`spiral_through_endpoints` if already known (one of the
    starting points of the fit; computed here otherwise).
    """
    xz = _xz(path_m)
    span = float(np.max(np.ptp(xz, axis=0))) or 1e-3
    if start is None:
        start = spiral_through_endpoints(xz)

    def res(x: np.ndarray) -> np.ndarray:
        c, log_a, b = x[:2], x[2], x[3]
        r, th = _polar(xz, c)
        return r - np.exp(log_a + b * th)

    def jac(x: np.ndarray) -> np.ndarray:
        c, log_a, b = x[:2], x[2], x[3]
        r, th = _polar(xz, c)
        dr, dth = _polar_jacobian(xz, c, np.maximum(r, 1e-300))
        e = np.exp(log_a + b * th)
        return np.column_stack([dr - (e * b)[:, None] * dth, -e, -e * th])

    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        guesses = [np.array([*start.centre_m, np.log(start.a_m), start.b])]
        for c0 in _centre_guesses(xz):
            r, th = _polar(xz, c0)
            if np.all(r > 1e-9):
                a, b = _ab_through(r, th)
                guesses.append(np.array([*c0, np.log(a), b]))
        scale = [span, span, 1.0, 1.0]
        far = _far_centre(xz)
        results = [_least_squares(res, jac, g, scale, 400, far) for g in guesses
                   if np.all(np.isfinite(g))]
        best = _best(results, lambda x0: _least_squares(res, jac, x0, scale, 400),
                     _line_cost(xz, through_ends=False))
    c, log_a, b = best.x[:2], best.x[2], best.x[3]
    with np.errstate(over="ignore"):
        a_fit = float(np.exp(log_a))
    if not np.isfinite(a_fit):
        raise ParameterError("no logarithmic spiral could be fitted to the path", field="path")
    _, th = _polar(xz, c)
    sp = Spiral((float(c[0]), float(c[1])), a_fit, float(b),
                (float(th[0]), float(th[-1])), 0.0, 0.0)
    rms, mx = path_deviation_mm(xz, sp)
    return Spiral(sp.centre_m, sp.a_m, sp.b, sp.theta_range_rad, rms, mx)
