"""Quaternions and the exponential maps of SO(3) and SE(3), as CasADi expressions.

The building blocks of the Lie-group operations of :mod:`musclefinger.symbolic` (the
configuration space of spherical and free-flyer joints) and of the closed-form
discrete mechanics of :mod:`musclefinger.dynamics.discrete`. Everything works on CasADi
``SX`` and ``MX`` alike.

Conventions (Pinocchio's and Eigen's)
-------------------------------------
* Quaternions are stored ``[x, y, z, w]`` (Eigen's coefficient order); rotation vectors
  in rad, translations in m.
* :func:`exp3_quaternion`, :func:`log3_quaternion`, :func:`exp6_quaternion` and
  :func:`log6_quaternion` follow Pinocchio's ``quaternion::exp3/log3/exp6/log6``;
  :func:`first_order_normalize` is Pinocchio's ``firstOrderNormalize``.

Smoothness
----------
Below a threshold :data:`SMALL` on the *squared* angle the maps switch to Taylor series
(:func:`series` with the coefficient lists :data:`COS`, :data:`SINC`, :data:`COSC`,
:data:`SINCC`, :data:`ATANC`, :data:`BETA`), exact to far below machine precision, and the
closed forms are evaluated on a safe argument (:func:`safe_sqrt`), so that neither values
nor CasADi Jacobians or Hessians contain NaN at zero rotation.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from fractions import Fraction
from typing import Any

import casadi as ca

__all__ = [
    "SMALL",
    "N_TERMS",
    "COS",
    "SINC",
    "COSC",
    "SINCC",
    "ATANC",
    "BETA",
    "series",
    "safe_sqrt",
    "mat3",
    "quaternion_to_matrix",
    "quaternion_product",
    "quaternion_conjugate",
    "first_order_normalize",
    "exp3_quaternion",
    "log3_parts",
    "log3_quaternion",
    "exp6_quaternion",
    "log6_quaternion",
]


def mat3(rows: Sequence[Sequence[Any]]) -> Any:
    """A 3x3 CasADi matrix from three rows of three entries."""
    return ca.vertcat(*[ca.horzcat(*row) for row in rows])


# ----------------------------------------------------------------------------------------------
# Series used by the Taylor branches. Every series is a polynomial in a squared angle x2 and is
# used for x2 below SMALL, where N_TERMS terms are exact to far below machine precision (the
# first neglected term is < 1e-19 relative). The thresholds are large enough for the closed forms
# above them to have accurate first and second derivatives as well (no catastrophic cancellation
# in the CasADi Jacobians/Hessians).
# ----------------------------------------------------------------------------------------------
#: Threshold on a squared angle [rad^2] below which the Taylor branches are used.
SMALL = 1e-2
#: Terms of every series.
N_TERMS = 10


def _bernoulli(n: int) -> list[Fraction]:
    """Bernoulli numbers ``B_0 .. B_n`` (``B_1 = -1/2`` convention)."""
    b = [Fraction(0)] * (n + 1)
    for m in range(n + 1):
        b[m] = Fraction(1) if m == 0 else Fraction(0)
        for k in range(m):
            b[m] -= Fraction(math.comb(m + 1, k)) * b[k] / (m + 1)
    return b


def _trig_coeffs(offset: int) -> list[float]:
    """Coefficients c_k = (-1)^k / (2k + offset)! (cos, sinc, (1 - cos)/x², (x - sin)/x³)."""
    return [(-1.0) ** k / math.factorial(2 * k + offset) for k in range(N_TERMS)]


COS = _trig_coeffs(0)  # cos x
SINC = _trig_coeffs(1)  # sin x / x
COSC = _trig_coeffs(2)  # (1 - cos x) / x²
SINCC = _trig_coeffs(3)  # (x - sin x) / x³
ATANC = [(-1.0) ** k / (2 * k + 1) for k in range(N_TERMS + 2)]  # atan(y) / y
_B = _bernoulli(2 * N_TERMS + 2)
# beta(x) = 1/x² - cot(x/2) / (2x) = sum_{n>=1} -(-1)^n B_2n x^(2n-2) / (2n)!  (radius 2π)
BETA = [float(-((-1) ** n) * _B[2 * n] / math.factorial(2 * n)) for n in range(1, N_TERMS + 1)]


def series(x2: Any, coeffs: Sequence[float]) -> Any:
    """Evaluate ``Σ coeffs[k] x2^k`` by Horner's rule."""
    out: Any = coeffs[-1]
    for c in reversed(coeffs[:-1]):
        out = out * x2 + c
    return out


def safe_sqrt(x2: Any, small: Any) -> Any:
    """``sqrt(x2)`` where ``small`` is false, 1 elsewhere (keeps unused branches finite)."""
    return ca.sqrt(ca.if_else(small, 1.0, x2))


# ----------------------------------------------------------------------------------------------
# Quaternion and exponential maps ([x, y, z, w] storage)
# ----------------------------------------------------------------------------------------------
def quaternion_to_matrix(quat: Any) -> Any:
    """Rotation matrix of a quaternion stored ``[x, y, z, w]``.

    Uses Eigen's ``toRotationMatrix`` formula ``R = I + 2w[u]x + 2[u]x²``
    (``u = [x, y, z]``), which is a rotation for unit quaternions only.

    Parameters
    ----------
    quat:
        4x1 CasADi expression ``[x, y, z, w]`` (dimensionless).

    Returns
    -------
    casadi.SX
        3x3 rotation matrix (dimensionless).
    """
    x, y, z, w = quat[0], quat[1], quat[2], quat[3]
    tx, ty, tz = 2 * x, 2 * y, 2 * z
    twx, twy, twz = tx * w, ty * w, tz * w
    txx, txy, txz = tx * x, ty * x, tz * x
    tyy, tyz, tzz = ty * y, tz * y, tz * z
    return mat3(
        [
            [1 - (tyy + tzz), txy - twz, txz + twy],
            [txy + twz, 1 - (txx + tzz), tyz - twx],
            [txz - twy, tyz + twx, 1 - (txx + tyy)],
        ]
    )


def quaternion_product(a: Any, b: Any) -> Any:
    """Hamilton product ``a ⊗ b`` of two quaternions stored ``[x, y, z, w]``.

    Parameters
    ----------
    a, b:
        4x1 CasADi expressions.

    Returns
    -------
    casadi.SX
        4x1 ``[x, y, z, w]`` of ``a * b`` (Eigen's ``Quaternion::operator*``).
    """
    ax, ay, az, aw = a[0], a[1], a[2], a[3]
    bx, by, bz, bw = b[0], b[1], b[2], b[3]
    return ca.vertcat(
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by + ay * bw + az * bx - ax * bz,
        aw * bz + az * bw + ax * by - ay * bx,
        aw * bw - ax * bx - ay * by - az * bz,
    )


def quaternion_conjugate(quat: Any) -> Any:
    """Conjugate ``[-x, -y, -z, w]`` of a quaternion (its inverse if unit)."""
    return ca.vertcat(-quat[0], -quat[1], -quat[2], quat[3])


def first_order_normalize(x: Any) -> Any:
    """Pinocchio's ``firstOrderNormalize``: ``x * (3 - |x|²) / 2``."""
    return x * ((3 - ca.dot(x, x)) / 2)


def exp3_quaternion(omega: Any) -> Any:
    """Exponential map so(3) -> S³: the unit quaternion of the rotation vector ``omega``.

    Parameters
    ----------
    omega:
        3x1 rotation vector [rad] (axis times angle).

    Returns
    -------
    casadi.SX
        4x1 unit quaternion ``[sin(θ/2) ω/θ, cos(θ/2)]`` with ``θ = |ω|``,
        smooth (Taylor branch) at ``ω = 0``.
    """
    t2 = ca.dot(omega, omega)
    small = t2 < SMALL
    t = safe_sqrt(t2, small)
    h2 = t2 / 4
    w = ca.if_else(small, series(h2, COS), ca.cos(t / 2))
    s = ca.if_else(small, 0.5 * series(h2, SINC), ca.sin(t / 2) / t)
    return ca.vertcat(s * omega, w)


def log3_parts(quat: Any) -> tuple[Any, Any, Any, Any, Any, Any]:
    """Shared part of the quaternion logarithms.

    Returns ``(omega, theta2, small, vec, w, n)``: the rotation vector, its
    squared norm, the Taylor-branch flag, the sign-corrected vector part and
    scalar part (``w >= 0``) and the safe norm of the vector part.
    """
    sign = ca.if_else(quat[3] >= 0, 1.0, -1.0)
    vec = sign * quat[0:3]
    w = sign * quat[3]
    n2 = ca.dot(vec, vec)
    small = n2 < SMALL
    n = safe_sqrt(n2, small)
    # f = θ / |vec| with θ/2 = atan2(|vec|, w); for small |vec|: (2/w) atan(y)/y, y = |vec|/w.
    f = ca.if_else(small, (2 / w) * series(n2 / (w * w), ATANC), 2 * ca.atan2(n, w) / n)
    return f * vec, f * f * n2, small, vec, w, n


def log3_quaternion(quat: Any) -> Any:
    """Logarithm S³ -> so(3): the rotation vector of a quaternion ``[x, y, z, w]``.

    Parameters
    ----------
    quat:
        4x1 quaternion (unit in principle; the result only depends on its
        direction).

    Returns
    -------
    casadi.SX
        3x1 rotation vector [rad] with norm in ``[0, π]`` (``q`` and ``-q`` give
        the same result; the cut is at ``w = 0`` as in Pinocchio), smooth at the
        identity.
    """
    return log3_parts(quat)[0]


def exp6_quaternion(linear: Any, angular: Any) -> tuple[Any, Any]:
    """Exponential map se(3) -> SE(3) of the twist ``(linear, angular)`` over unit time.

    Parameters
    ----------
    linear:
        3x1 linear part [m] (velocity times 1 s).
    angular:
        3x1 angular part [rad].

    Returns
    -------
    tuple
        ``(p, quat)``: translation 3x1 [m] and unit quaternion ``[x, y, z, w]``
        (Pinocchio's ``quaternion::exp6``).
    """
    t2 = ca.dot(angular, angular)
    small = t2 < SMALL
    t = safe_sqrt(t2, small)
    sh = ca.sin(t / 2) / (t / 2)
    b = ca.if_else(small, series(t2, COSC), 0.5 * sh * sh)  # (1 - cos θ) / θ²
    c = ca.if_else(small, series(t2, SINCC), (t - ca.sin(t)) / (t2 * t))  # (θ - sin θ) / θ³
    wxv = ca.cross(angular, linear)
    p = linear + b * wxv + c * ca.cross(angular, wxv)
    return p, exp3_quaternion(angular)


def log6_quaternion(quat: Any, p: Any) -> tuple[Any, Any]:
    """Logarithm SE(3) -> se(3) of the placement given by ``quat`` and ``p``.

    Parameters
    ----------
    quat:
        4x1 unit quaternion ``[x, y, z, w]`` of the rotation.
    p:
        3x1 translation [m].

    Returns
    -------
    tuple
        ``(linear 3x1 [m], angular 3x1 [rad])``, the twist whose exponential is
        the placement (Pinocchio's ``log6(quat, p)``), smooth at the identity.
    """
    omega, t2, small, _vec, w, n = log3_parts(quat)
    theta = 2 * ca.atan2(n, w)  # only used where not small (then n is the true norm)
    beta = ca.if_else(small, series(t2, BETA), 1 / (theta * theta) - (w / n) / (2 * theta))
    wxp = ca.cross(omega, p)
    return p - 0.5 * wxp + beta * ca.cross(omega, wxp), omega
