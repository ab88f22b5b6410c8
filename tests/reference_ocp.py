"""Independent reference solutions of the torque-driven swing-up problems.

Closed-form equations of motion of the bundled ``cartpole`` and ``double_pendulum``
models (written out by hand here, checked against Pinocchio in
``tests/ocp/test_reference_ocp.py``), and a direct-collocation solver (Hermite-Simpson,
separated form, CasADi + IPOPT) of the continuous optimal control problems below. Nothing
here uses musclefinger's discretisation: it is the truth a DMOCC solution of the same
problem should converge to.

Conventions (those of ``scripts/generate/make_torque_models.py``)
-------------------------------------------------------
SI units; gravity g = 9.81 m/s^2 along -z; every revolute joint turns about +y, angle 0
hangs straight down, pi points straight up, a positive angle swings the link towards -x.
Poles and links are uniform thin rods (centre of mass at L/2, inertia m L^2/12 about it).
The equations of motion are M(q) dv/dt + C(q, v) v + g(q) = tau, with v = dq/dt.

Problem ``"cartpole"`` (swing-up)
---------------------------------
* Model: cart m_c = 1 kg on the rail (joint ``slider``, coordinate x [m]); pole a uniform
  rod m_p = 0.2 kg, L = 0.5 m on the unactuated joint ``hinge`` (angle theta [rad]).
  q = (x, theta), v = (dx/dt, dtheta/dt); tau = (u, 0): the control u [N] is the horizontal
  force on the cart, none acts on the hinge.
* Horizon T = 2.0 s (fixed).
* Boundary conditions: q(0) = (0, 0), v(0) = (0, 0) (at rest, hanging down);
  q(T) = (0, pi), v(T) = (0, 0) (at rest, upright, cart back at x = 0).
* Bounds: |u(t)| <= 20 N (the URDF effort limit of ``slider``); path bounds
  |x(t)| <= 2 m and |theta(t)| <= 2 pi (the URDF joint limits; inactive at the optimum).
* Objective: minimise J = integral_0^T u(t)^2 dt  [N^2 s].

Problem ``"double_pendulum"`` (swing-up)
----------------------------------------
* Model: two uniform rods, m1 = m2 = 1 kg, l1 = l2 = 0.5 m, on ``shoulder`` (q1, angle of
  link 1 from the downward vertical) and ``elbow`` (q2, angle of link 2 relative to
  link 1). tau = u = (u1, u2) [N m], one torque at each joint.
* Horizon T = 1.0 s (fixed). At T = 2 s the minimum-effort swing-up rides the chaotic
  passive dynamics (peak torques near 3 N m): meshes of 40, 80 and 160 intervals land on
  different local optima (J = 6.67, 6.82, 6.68) and the open-loop controls do not
  re-integrate; at 1 s the problem is well posed.
* Boundary conditions: q(0) = (0, 0), v(0) = (0, 0) (hanging); q(T) = (pi, 0),
  v(T) = (0, 0) (upright).
* Bounds: |u1(t)| <= 20 N m, |u2(t)| <= 20 N m (the URDF effort limits); path bounds
  |q_i(t)| <= 2 pi (the URDF joint limits; inactive at the optimum).
* Objective: minimise J = integral_0^T (u1(t)^2 + u2(t)^2) dt  [N^2 m^2 s].

Initial guess (deterministic; the swing-ups have several local optima)
---------------------------------------------------------------------
q(t) = q(0) + (t/T) (q(T) - q(0)) (linear in time), v(t) = (q(T) - q(0))/T (constant),
u(t) = 0, at every mesh node and midpoint. A DMOCC solution meant to be compared with
these references should start from the same configurations and zero controls.

The optima found from it
------------------------
* Cart-pole, J* = 46.770796 N^2 s: one back-swing. The cart first pushes left
  (u(0) = -2.23 N) to x = -0.633 m at t = 0.64 s, the pole swings back to
  theta = -0.792 rad at t = 0.44 s, then rises through 0 monotonically to pi; the cart
  overshoots to x = +0.020 m at t = 1.71 s and returns to 0. |u| <= 13.70 N (bound 20 N
  inactive).
* Double pendulum, J* = 17.039278 N^2 m^2 s: q1 rises monotonically to 3.434 rad at
  t = 0.76 s, overshooting pi, and falls back to pi; the elbow folds back to
  q2 = -3.178 rad at t = 0.43 s and unfolds to 0. |u1| <= 6.02 N m, |u2| <= 3.52 N m
  (bounds 20 N m inactive).

Reference values (Hermite-Simpson, IPOPT tol 1e-10, from the guess above)
------------------------------------------------------------------------
:data:`REFERENCE_OBJECTIVES` lists them by number of intervals with the converged
estimate; the differences between successive refinements fall by 16 per halving (fourth
order), and ``tests/ocp/test_reference_ocp.py`` recomputes and checks them.

Discretisation
--------------
Hermite-Simpson in separated form on N uniform intervals (h = T/N): states and controls at
the N+1 nodes and the N midpoints; per interval the midpoint state
x_m = (x_k + x_k+1)/2 + h/8 (f_k - f_k+1) and x_k+1 = x_k + h/6 (f_k + 4 f_m + f_k+1),
f = (v, M^-1 (tau - C v - g)); the control is the quadratic through u_k, u_m, u_k+1 and the
objective is Simpson's rule h/6 (|u_k|^2 + 4 |u_m|^2 + |u_k+1|^2), fourth order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

G = 9.81  # gravity [m/s^2], Pinocchio's default, along -z


# --------------------------------------------------------------------------------------
# closed-form equations of motion
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CartPole:
    """Cart-pole parameters: cart mass, pole mass and length (uniform thin rod)."""

    cart_mass: float = 1.0
    pole_mass: float = 0.2
    pole_length: float = 0.5

    def terms(self, q, v):
        """(M(q), C(q, v) v, g(q)) of the cart-pole; q = (x, theta), v = (dx, dtheta).

        Pole centre of mass at (x - d sin(theta), -d cos(theta)) in (x, z), d = L/2;
        J = m_p d^2 + m_p L^2 / 12 = m_p L^2 / 3 is the pole's inertia about the hinge:

        M = [[m_c + m_p, -m_p d cos(theta)], [-m_p d cos(theta), J]],
        C v = (m_p d sin(theta) dtheta^2, 0),  g = (0, m_p g d sin(theta)).
        """
        mc, mp, L = self.cart_mass, self.pole_mass, self.pole_length
        d = 0.5 * L
        inertia = mp * d**2 + mp * L**2 / 12.0
        s, c = _sin(q[1]), _cos(q[1])
        M = ((mc + mp, -mp * d * c), (-mp * d * c, inertia))
        cv = (mp * d * s * v[1] ** 2, 0.0 * s)
        grav = (0.0 * s, mp * G * d * s)
        return M, cv, grav


@dataclass(frozen=True)
class DoublePendulum:
    """Double-pendulum parameters: masses and lengths of the two uniform thin rods."""

    m1: float = 1.0
    l1: float = 0.5
    m2: float = 1.0
    l2: float = 0.5

    def terms(self, q, v):
        """(M(q), C(q, v) v, g(q)); q = (q1, q2) with q2 relative to link 1.

        d_i = l_i/2, I_i = m_i l_i^2/12 (about the centre of mass), h = m2 l1 d2:

        M11 = I1 + m1 d1^2 + I2 + m2 (l1^2 + d2^2 + 2 l1 d2 cos q2),
        M12 = I2 + m2 (d2^2 + l1 d2 cos q2),  M22 = I2 + m2 d2^2,
        C v = (-h sin q2 (2 dq1 dq2 + dq2^2), h sin q2 dq1^2),
        g = ((m1 d1 + m2 l1) g sin q1 + m2 g d2 sin(q1 + q2), m2 g d2 sin(q1 + q2)).
        """
        m1, l1, m2, l2 = self.m1, self.l1, self.m2, self.l2
        d1, d2 = 0.5 * l1, 0.5 * l2
        i1, i2 = m1 * l1**2 / 12.0, m2 * l2**2 / 12.0
        c2, s2 = _cos(q[1]), _sin(q[1])
        s1, s12 = _sin(q[0]), _sin(q[0] + q[1])
        h = m2 * l1 * d2
        m11 = i1 + m1 * d1**2 + i2 + m2 * (l1**2 + d2**2 + 2.0 * l1 * d2 * c2)
        m12 = i2 + m2 * (d2**2 + l1 * d2 * c2)
        m22 = i2 + m2 * d2**2
        M = ((m11, m12), (m12, m22))
        cv = (-h * s2 * (2.0 * v[0] * v[1] + v[1] ** 2), h * s2 * v[0] ** 2)
        grav = ((m1 * d1 + m2 * l1) * G * s1 + m2 * G * d2 * s12, m2 * G * d2 * s12)
        return M, cv, grav


def _sin(x):
    return ca.sin(x) if isinstance(x, (ca.SX, ca.MX, ca.DM)) else math.sin(x)


def _cos(x):
    return ca.cos(x) if isinstance(x, (ca.SX, ca.MX, ca.DM)) else math.cos(x)


def _solve2(M, b):
    """M^-1 b for a 2x2 matrix given as nested tuples (works on floats and CasADi)."""
    (a, bb), (c, d) = M
    det = a * d - bb * c
    return ((d * b[0] - bb * b[1]) / det, (a * b[1] - c * b[0]) / det)


def terms_numeric(system, q, v) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M, C v, g) as NumPy arrays, for floats q and v."""
    q = [float(x) for x in q]
    v = [float(x) for x in v]
    M, cv, grav = system.terms(q, v)
    return np.array(M, dtype=float), np.array(cv, dtype=float), np.array(grav, dtype=float)


def forward_dynamics(system, q, v, tau):
    """dv/dt = M(q)^-1 (tau - C(q, v) v - g(q)), as a 2-tuple (floats or CasADi)."""
    M, cv, grav = system.terms(q, v)
    return _solve2(M, (tau[0] - cv[0] - grav[0], tau[1] - cv[1] - grav[1]))


# --------------------------------------------------------------------------------------
# the problems
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Problem:
    """One swing-up problem (see the module docstring for the full statement)."""

    name: str
    system: CartPole | DoublePendulum
    T: float
    u_max: tuple[float, ...]
    q0: tuple[float, float]
    qT: tuple[float, float]
    q_bound: tuple[float, float]  # |q_i| <= q_bound[i] (the URDF joint limits)
    actuation: tuple[tuple[float, ...], ...]  # tau = actuation @ u (2 x nu)

    @property
    def nu(self) -> int:
        return len(self.u_max)

    def tau(self, u):
        """Generalised forces from the controls."""
        return tuple(sum(row[j] * u[j] for j in range(self.nu)) for row in self.actuation)


PROBLEMS: dict[str, Problem] = {
    "cartpole": Problem("cartpole", CartPole(), 2.0, (20.0,), (0.0, 0.0), (0.0, math.pi),
                        (2.0, 2.0 * math.pi), ((1.0,), (0.0,))),
    "double_pendulum": Problem("double_pendulum", DoublePendulum(), 1.0, (20.0, 20.0),
                               (0.0, 0.0), (math.pi, 0.0), (2.0 * math.pi, 2.0 * math.pi),
                               ((1.0, 0.0), (0.0, 1.0))),
}


# --------------------------------------------------------------------------------------
# Hermite-Simpson collocation
# --------------------------------------------------------------------------------------
def _rhs_function(p: Problem) -> ca.Function:
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u", p.nu)
    acc = forward_dynamics(p.system, (x[0], x[1]), (x[2], x[3]), p.tau([u[j] for j in
                                                                        range(p.nu)]))
    return ca.Function("f", [x, u], [ca.vertcat(x[2], x[3], acc[0], acc[1])])


def initial_guess(problem: str | Problem, T: float | None = None, n_intervals: int = 80):
    """The deterministic guess at nodes and midpoints: (t, x, t_mid, x_mid), x = (q, v).

    q linear in time from q(0) to q(T), v = (q(T) - q(0))/T, controls zero.
    """
    p = PROBLEMS[problem] if isinstance(problem, str) else problem
    T = p.T if T is None else float(T)
    t = np.linspace(0.0, T, n_intervals + 1)
    tm = 0.5 * (t[:-1] + t[1:])
    q0, qT = np.array(p.q0), np.array(p.qT)

    def states(tt):
        q = q0[None, :] + (tt / T)[:, None] * (qT - q0)[None, :]
        return np.hstack([q, np.tile((qT - q0) / T, (len(tt), 1))])

    return t, states(t), tm, states(tm)


def solve_reference(problem: str, T: float | None = None, n_intervals: int = 80,
                    u_max: float | tuple[float, ...] | None = None, *, tol: float = 1e-10,
                    max_iter: int = 3000, print_level: int = 0) -> dict:
    """Solve a swing-up problem by Hermite-Simpson collocation on ``n_intervals``.

    Parameters
    ----------
    problem:
        ``"cartpole"`` or ``"double_pendulum"`` (:data:`PROBLEMS`).
    T:
        Horizon [s]; default the problem's (cart-pole 2.0 s, double pendulum 1.0 s).
    n_intervals:
        Number of uniform mesh intervals N.
    u_max:
        Control bound(s) (one value for all, or one per control); default the problem's.

    Returns
    -------
    dict
        ``objective`` (Simpson's rule of the integrated squared control), ``t`` (N+1,),
        ``q``, ``v`` (N+1, 2), ``u`` (N+1, nu), ``t_mid``, ``q_mid``, ``v_mid``, ``u_mid``
        (midpoints), ``T``, ``u_max``, ``status`` (IPOPT's return status), ``success``,
        ``iterations`` (IPOPT iterations), ``problem``.
    """
    p = PROBLEMS[problem]
    T = p.T if T is None else float(T)
    if u_max is None:
        umax = np.array(p.u_max, dtype=float)
    else:
        umax = np.broadcast_to(np.asarray(u_max, dtype=float), (p.nu,)).copy()
    N, nx, nu = int(n_intervals), 4, p.nu
    h = T / N
    f = _rhs_function(p)

    X = ca.SX.sym("X", nx, N + 1)
    Xm = ca.SX.sym("Xm", nx, N)
    U = ca.SX.sym("U", nu, N + 1)
    Um = ca.SX.sym("Um", nu, N)
    fmap = f.map(N + 1)
    fmid = f.map(N)
    F = fmap(X, U)
    Fm = fmid(Xm, Um)
    g_mid = Xm - 0.5 * (X[:, :-1] + X[:, 1:]) - h / 8.0 * (F[:, :-1] - F[:, 1:])
    g_int = X[:, 1:] - X[:, :-1] - h / 6.0 * (F[:, :-1] + 4.0 * Fm + F[:, 1:])
    J = h / 6.0 * (ca.sumsqr(U[:, :-1]) + 4.0 * ca.sumsqr(Um) + ca.sumsqr(U[:, 1:]))

    w = ca.vertcat(ca.vec(X), ca.vec(Xm), ca.vec(U), ca.vec(Um))
    g = ca.vertcat(ca.vec(g_mid), ca.vec(g_int))

    # bounds: states (joint limits; fixed at both ends), controls
    qb = np.array(p.q_bound)
    xlo = np.concatenate([-qb, [-np.inf, -np.inf]])
    xlo_all = np.tile(xlo[:, None], (1, N + 1))
    xhi_all = -xlo_all.copy()
    x0 = np.concatenate([p.q0, [0.0, 0.0]])
    xT = np.concatenate([p.qT, [0.0, 0.0]])
    xlo_all[:, 0] = xhi_all[:, 0] = x0
    xlo_all[:, -1] = xhi_all[:, -1] = xT
    xmlo = np.tile(xlo[:, None], (1, N))
    ulo = np.tile(-umax[:, None], (1, N + 1))
    umlo = np.tile(-umax[:, None], (1, N))
    F_ = lambda a: a.flatten(order="F")  # noqa: E731 - column-major, as ca.vec
    lbw = np.concatenate([F_(xlo_all), F_(xmlo), F_(ulo), F_(umlo)])
    ubw = np.concatenate([F_(xhi_all), F_(-xmlo), F_(-ulo), F_(-umlo)])

    t, xg, tm, xmg = initial_guess(p, T, N)
    w0 = np.concatenate([F_(xg.T), F_(xmg.T), np.zeros(nu * (N + 1)), np.zeros(nu * N)])

    opts = {"ipopt.tol": tol, "ipopt.max_iter": max_iter, "ipopt.print_level": print_level,
            "print_time": False, "ipopt.sb": "yes"}
    solver = ca.nlpsol("hs", "ipopt", {"x": w, "f": J, "g": g}, opts)
    sol = solver(x0=w0, lbx=lbw, ubx=ubw, lbg=0.0, ubg=0.0)
    stats = solver.stats()
    wopt = np.asarray(sol["x"]).ravel()
    i = 0

    def take(rows, cols):
        nonlocal i
        out = wopt[i : i + rows * cols].reshape((cols, rows)).T
        i += rows * cols
        return out

    Xo, Xmo, Uo, Umo = take(nx, N + 1), take(nx, N), take(nu, N + 1), take(nu, N)
    return {
        "problem": p.name, "T": T, "u_max": umax, "n_intervals": N,
        "objective": float(sol["f"]),
        "t": t, "q": Xo[:2].T, "v": Xo[2:].T, "u": Uo.T,
        "t_mid": tm, "q_mid": Xmo[:2].T, "v_mid": Xmo[2:].T, "u_mid": Umo.T,
        "status": stats["return_status"], "success": bool(stats["success"]),
        "iterations": int(stats["iter_count"]),
    }


def control_at(sol: dict, t: float) -> np.ndarray:
    """The collocation control at time t: the quadratic through u_k, u_m, u_k+1."""
    N, T = sol["n_intervals"], sol["T"]
    h = T / N
    k = min(max(int(math.floor(t / h)), 0), N - 1)
    s = (t - k * h) / h  # in [0, 1]
    a, b, c = sol["u"][k], sol["u_mid"][k], sol["u"][k + 1]
    return (2.0 * (s - 0.5) * (s - 1.0)) * a + (-4.0 * s * (s - 1.0)) * b + \
        (2.0 * s * (s - 0.5)) * c


def state_at(sol: dict, t: float) -> tuple[np.ndarray, np.ndarray]:
    """The collocation state (q, v) at time t: the cubic Hermite interpolant of the interval.

    Through x_k, x_k+1 with slopes f_k, f_k+1 (f from the closed-form dynamics); it takes
    the value x_m at the midpoint exactly, by the collocation constraint.
    """
    p = PROBLEMS[sol["problem"]]
    N, T = sol["n_intervals"], sol["T"]
    h = T / N
    k = min(max(int(math.floor(t / h)), 0), N - 1)
    s = (t - k * h) / h

    def xf(j):
        x = np.concatenate([sol["q"][j], sol["v"][j]])
        acc = forward_dynamics(p.system, x[:2], x[2:], p.tau(sol["u"][j]))
        return x, np.concatenate([x[2:], acc])

    (x0, f0), (x1, f1) = xf(k), xf(k + 1)
    x = ((2 * s**3 - 3 * s**2 + 1) * x0 + (s**3 - 2 * s**2 + s) * h * f0
         + (-2 * s**3 + 3 * s**2) * x1 + (s**3 - s**2) * h * f1)
    return x[:2], x[2:]


def reintegrate(sol: dict, pin_model, *, rtol: float = 1e-11, atol: float = 1e-11) -> dict:
    """Re-integrate the collocation controls on a Pinocchio model (``pin.aba``).

    Interval by interval with SciPy's ``solve_ivp`` (DOP853) from the exact initial state,
    so the control's kinks at the mesh nodes fall on step boundaries. Returns ``t``, ``q``,
    ``v`` at the mesh nodes.
    """
    import pinocchio as pin
    from scipy.integrate import solve_ivp

    p = PROBLEMS[sol["problem"]]
    data = pin_model.createData()
    B = np.array(p.actuation, dtype=float)

    def rhs(t, x):
        q, v = x[:2], x[2:]
        a = pin.aba(pin_model, data, q, v, B @ control_at(sol, t))
        return np.concatenate([v, a])

    t = sol["t"]
    x = np.concatenate([p.q0, [0.0, 0.0]])
    xs = [x]
    for k in range(len(t) - 1):
        r = solve_ivp(rhs, (t[k], t[k + 1]), x, method="DOP853", rtol=rtol, atol=atol)
        x = r.y[:, -1]
        xs.append(x)
    xs = np.array(xs)
    return {"t": t, "q": xs[:, :2], "v": xs[:, 2:]}


#: Optimal objectives of :func:`solve_reference` at the default T and bounds, from the
#: documented initial guess, by number of intervals, and the converged estimate
#: (Richardson extrapolation, fourth order, of the 320- and 640-interval values; the
#: successive differences shrink by 16.0 per halving). Cart-pole in N^2 s, double
#: pendulum in N^2 m^2 s.
REFERENCE_OBJECTIVES: dict[str, dict] = {
    "cartpole": {40: 46.77151850784, 80: 46.77083907207, 160: 46.77079891044,
                 320: 46.77079640171, 640: 46.77079624495, "converged": 46.77079623},
    "double_pendulum": {40: 17.03877314898, 80: 17.03924815691, 160: 17.03927613366,
                        320: 17.03927786158, 640: 17.03927796926, "converged": 17.03927798},
}
