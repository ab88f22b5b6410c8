"""Classic Runge-Kutta integration of the muscle-driven multibody ODE (the paper's comparators).

One job: the classic integrators (the ODE right-hand side on Pinocchio, rk45 and the
fixed-step rk8, their failure handling and outputs); long because of the quaternion
rate map and the muscle state it carries.

What
----
Maas et al. (2011) compare their structure-preserving variational integrator with
MATLAB/Simulink's explicit Runge-Kutta solvers. This module provides the same comparison
on the same model: the first-order ODE of the skeleton (Pinocchio's articulated-body
algorithm) coupled to the Hill-type muscle states, integrated with

* ``method="rk45"``: the adaptive Dormand-Prince 5(4) pair, SciPy's ``RK45``, with MATLAB
  ``ode45``'s default tolerances ``rtol = 1e-3``, ``atol = 1e-6`` (``ode45`` is the same
  pair with the same defaults). The solution is read off SciPy's dense output (the
  4th-order interpolant of ``RK45``) at the uniform grid ``t = 0, dt, ..., t_end``, so
  plots and balance diagnostics compare node by node with the variational integrator;
  this is the loop of ``solve_ivp(..., method="RK45", t_eval=grid)`` written out (same
  steps, same numbers) so that accepted/rejected steps can be counted and progress
  reported;
* ``method="rk8"``: a fixed-step 8th-order Runge-Kutta method, the analogue of Simulink's
  fixed-step ``ode8`` (Dormand-Prince 8(7), the solver the paper's arm example is
  compared with). SciPy's ``DOP853`` (Hairer's Dormand-Prince 8(5,3), 12 stages) is
  driven with ``first_step = max_step = dt`` and tolerances so loose (``rtol = atol =
  1e100``) that no step is ever rejected or shortened, i.e. its 8th-order solution
  formula is used as a plain explicit fixed-step method; its error estimators only steer
  a step size that is pinned. Every step is checked to really be ``dt`` (to the rounding
  of the accumulated time) and to cost exactly the 12 stage evaluations of one step; a
  violation is a :class:`SolverError`. The grid nodes are the step ends, so no dense
  output is used. ``ode8`` uses the 13-stage RK8(7)13M tableau of Prince & Dormand
  (1981) instead: the same order and family, different coefficients, so the two agree to
  the O(h^8) truncation error, not digit for digit.

Why SciPy
---------
The Runge-Kutta tableaux, error estimators, step-size control and dense output are
textbook numerics that SciPy implements and tests; they are not rewritten here. What is
written here is the right-hand side (:class:`ClassicODE`) and the bookkeeping of the
balance quantities.

The ODE
-------
State ``y = [q (nq), v (nv), dl_CC (n_muscles), W (1), I (3)]``:

* ``q_dot`` from ``v`` on the configuration Lie group (:class:`ConfigurationRate`):
  ``q_dot = v`` for revolute and prismatic joints, ``q_dot = 1/2 q (x) (w, 0)`` for the
  spherical joint's quaternion ``[x, y, z, w]`` and its local angular velocity ``w``;
* ``v_dot = aba(q, v, tau)`` (Pinocchio), ``tau = -(dl_MTC/du)^T F`` the generalised
  muscle force (:meth:`MuscleSet.generalized_force`) of the tensions ``F = F_SEC``
  (eq. 15-16, 20);
* ``dl_CC_dot = v_CC`` from the node-wise muscle evaluation (eq. 13 -> ``f_v`` -> the
  closed-form inverse of eq. 19), the way Simulink's paper model works. Where ``f_v`` is
  outside the invertible range the regularised (clipped) inverse of
  :func:`~musclefinger.muscles.cc_state.evaluate_node` is used; such evaluations are counted
  and reported in ``Trajectory.info`` (never NaN);
* ``W_dot = tau . v``: the power of the muscle forces (eq. 3);
* ``I_dot = R_j (Q_j - g_j)``: the moment about the balance point (the centre of the
  spherical base joint ``j``, :func:`~musclefinger.dynamics.balance.balance_joint`) of
  the muscle forces and gravity (eq. 4), world frame. ``Q_j`` and ``g_j`` are the three
  components of the spherical joint in the muscle generalised force and in
  ``pin.computeGeneralizedGravity``; the generalised force of a spherical joint,
  expressed in its local frame and rotated to world by its rotation ``R_j``, is the
  moment of all forces acting on its subtree about the joint centre.

Inside the right-hand side the quaternion is normalised before Pinocchio and the muscle
paths see it, but the unnormalised state is integrated, as a plain ODE solver does; the
drift of its norm is reported (``info["quaternion_norm_error_max"]``), and the node
configurations ``Trajectory.q`` are stored normalised.

Muscle evaluation
-----------------
The right-hand side is called ~1e5 times per run, so by default (``muscle_eval=
"compiled"``) the muscle part (paths, Hill model, generalised force) is one CasADi
function built once from the very same expressions (the CasADi mirror of the paths,
:class:`~musclefinger.muscles.path.SymbolicMuscles`, and
:func:`~musclefinger.muscles.cc_state.evaluate_node` on ``SX``) and evaluated through a
preallocated CasADi buffer. ``muscle_eval="reference"`` calls
:meth:`MuscleSet.tensions`, :meth:`MuscleSet.evaluate` and
:meth:`MuscleSet.generalized_force` literally (Pinocchio kinematics, ~40x slower);
both agree to round-off (checked in ``tests/dynamics/test_classic.py``).

Failures
--------
Bad input raises a typed error (:class:`ParameterError`, :class:`UnknownNameError`,
...). A failed integration (SciPy's step size underflow, a non-finite rate, a muscle
evaluation error) raises :class:`~musclefinger.errors.ConvergenceError`, the failure
contract of both integrator families: ``exc.trajectory`` is the trajectory up to the last
grid node reached (``converged = False``, the reason in ``message``).

Units
-----
SI throughout: s, m, rad, kg, N, N m, J; momenta and impulses in N m s.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np
import pinocchio as pin

from ..checks import (
    QUATERNION_NORM_TOL,
    check_mass_matrix,
    check_unit_quaternions,
    finite_array,
    positive_number,
    time_grid,
)
from ..contact.geometry import ContactSet
from ..errors import (
    ConvergenceError,
    MuscleFingerError,
    ParameterError,
    SolverError,
    UnknownNameError,
    UnsupportedJointError,
)
from ..joints import ONE_DOF_KINDS, JointKind, joint_kind
from ..muscles.cc_state import evaluate_node
from ..muscles.hill import HillSmoothing, activation
from ..muscles.path import MuscleSet
from ..symbolic import SymbolicModel
from .balance import balance_joint
from .momentum import angular_momentum_about
from .schedules import JointTorqueSchedule, activation_on_grid, torques_on_grid
from .trajectory import ActivationSchedule, Trajectory
from .wrenches import check_wrenches

if TYPE_CHECKING:
    from ..model import Model

__all__ = [
    "ClassicODE",
    "activation_function",
    "ConfigurationRate",
    "METHODS",
    "configuration_rate",
    "simulate_classic",
]

#: Method names and their aliases -> canonical integrator name.
METHODS: dict[str, str] = {
    "rk45": "rk45",
    "ode45": "rk45",
    "rk8": "rk8",
    "ode8": "rk8",
    "dop853": "rk8",
}
_MUSCLE_EVAL = ("compiled", "reference")

#: Tolerances that make DOP853 accept every step: its scaled error norm is ~1e-100.
_LOOSE_TOL = 1e100
#: Largest | |q0 quaternion| - 1 | accepted (q0 is then normalised exactly).
_Q0_NORM_TOL = QUATERNION_NORM_TOL


# --------------------------------------------------------------------------------------
# kinematics helpers
# --------------------------------------------------------------------------------------
class ConfigurationRate:
    """``q_dot`` from the tangent velocity ``v`` on the configuration Lie group.

    Revolute (``RX``, ``RY``, ``RZ``, unaligned) and prismatic (``PX``, ``PY``, ``PZ``,
    unaligned) joints: ``q_dot = v``. Spherical joints (quaternion ``[x, y, z, w]``,
    local angular velocity ``w``): ``q_dot = 1/2 q (x) (w, 0)``, i.e.
    ``d[x, y, z]/dt = 1/2 (w_q w + [x, y, z] x w)`` and ``dw_q/dt = -1/2 [x, y, z] . w``.
    The formula is linear in ``q`` and preserves ``|q|`` exactly in continuous time; it is
    applied to the given (possibly unnormalised) ``q``. Free flyers (``[p, quaternion]``,
    tangent ``[linear; angular]`` in the body frame): the quaternion as a spherical
    joint's, ``p_dot = R v_linear`` with ``R`` the normalised quaternion's rotation.

    Parameters
    ----------
    model:
        A ``pinocchio.Model``.

    Raises
    ------
    UnsupportedJointError
        For any other joint type (planar, unbounded revolute, ...).
    """

    def __init__(self, model: pin.Model) -> None:
        iq, iv, quats, flyers = [], [], [], []
        for i in range(1, model.njoints):
            j = model.joints[i]
            kind = joint_kind(j)
            if kind in ONE_DOF_KINDS:
                iq.append(j.idx_q)
                iv.append(j.idx_v)
            elif kind is JointKind.SPHERICAL:
                quats.append((int(j.idx_q), int(j.idx_v)))
            elif kind is JointKind.FREE_FLYER:
                quats.append((int(j.idx_q) + 3, int(j.idx_v) + 3))
                flyers.append((int(j.idx_q), int(j.idx_v)))
            else:
                raise UnsupportedJointError(
                    "the classic integrators support revolute, prismatic, spherical and "
                    "free-flyer joints only", element=model.names[i], value=j.shortname(),
                    valid="JointModelRX/RY/RZ/RevoluteUnaligned, JointModelPX/PY/PZ/"
                    "PrismaticUnaligned, JointModelSpherical, JointModelFreeFlyer",
                )
        self.nq = int(model.nq)
        self.nv = int(model.nv)
        self._iq = np.array(iq, dtype=np.intp)
        self._iv = np.array(iv, dtype=np.intp)
        #: (idx_q, idx_v) of every quaternion and its angular velocity (spherical joints,
        #: free flyers' rotations).
        self.quaternions: tuple[tuple[int, int], ...] = tuple(quats)
        #: (idx_q, idx_v) of every free flyer (its position, its linear velocity).
        self.flyers: tuple[tuple[int, int], ...] = tuple(flyers)

    def __call__(self, q: np.ndarray, v: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """``q_dot`` (nq) for configuration ``q`` (nq) and velocity ``v`` (nv) [1/s, m/s]."""
        if out is None:
            out = np.empty(self.nq)
        if self._iq.size:
            out[self._iq] = v[self._iv]
        for iq, iv in self.quaternions:
            x, y, z, w = q[iq:iq + 4].tolist()
            wx, wy, wz = v[iv:iv + 3].tolist()
            out[iq] = 0.5 * (w * wx + y * wz - z * wy)
            out[iq + 1] = 0.5 * (w * wy + z * wx - x * wz)
            out[iq + 2] = 0.5 * (w * wz + x * wy - y * wx)
            out[iq + 3] = -0.5 * (x * wx + y * wy + z * wz)
        for iq, iv in self.flyers:
            quat = q[iq + 3:iq + 7]
            rot = pin.Quaternion(quat / math.sqrt(float(quat @ quat))).matrix()
            out[iq:iq + 3] = rot @ v[iv:iv + 3]
        return out

    def normalise(self, q: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Copy ``q`` into ``out`` with every quaternion scaled to unit norm."""
        out[:] = q
        for iq, _ in self.quaternions:
            s = out[iq:iq + 4]
            s /= math.sqrt(float(s @ s))
        return out

    def norm_errors(self, q: np.ndarray) -> np.ndarray:
        """``| |quat| - 1 |`` per quaternion (last axis) of configurations ``q`` (..., nq)."""
        q = np.asarray(q, dtype=float)
        cols = [np.abs(np.linalg.norm(q[..., iq:iq + 4], axis=-1) - 1.0)
                for iq, _ in self.quaternions]
        if not cols:
            return np.zeros(q.shape[:-1] + (0,))
        return np.stack(cols, axis=-1)


def configuration_rate(model: pin.Model, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``q_dot`` from ``v`` (see :class:`ConfigurationRate`; builds it on every call)."""
    return ConfigurationRate(model)(np.asarray(q, dtype=float), np.asarray(v, dtype=float))


# --------------------------------------------------------------------------------------
# muscle and activation kernels
# --------------------------------------------------------------------------------------
class _CompiledMuscles:
    """(q, dl_CC, A) -> F, tau, v_CC, in_domain, l_MTC via one CasADi function + buffer.

    The caller writes the inputs into the views :attr:`q`, :attr:`dl_cc`, :attr:`act` and
    calls :meth:`eval`; the outputs are views into one output buffer, valid until the next
    call.
    """

    def __init__(self, muscles: MuscleSet, smooth: bool | HillSmoothing) -> None:
        nq, nv, n = muscles.model.nq, muscles.model.nv, len(muscles)
        self.n = n
        self._in = np.zeros(nq + 2 * n)
        self.q, self.dl_cc, self.act = self._in[:nq], self._in[nq:nq + n], self._in[nq + n:]
        self._out = np.zeros(4 * n + nv)
        o = self._out
        self.f, self.tau = o[:n], o[n:n + nv]
        self.v_cc = o[n + nv:2 * n + nv]
        self.in_domain = o[2 * n + nv:3 * n + nv]
        self.l_mtc = o[3 * n + nv:4 * n + nv]
        self._eval: Callable[[], Any] | None = None
        if n == 0:
            return
        x = ca.SX.sym("x", nq + 2 * n)
        q, dl, act = x[:nq], x[nq:nq + n], x[nq + n:]
        sym = muscles.symbolic
        lengths = sym.lengths(q)
        jac = sym.length_jacobian(q)
        f, vcc, dom = [], [], []
        for k, m in enumerate(muscles.muscles):
            node = evaluate_node(lengths[k], dl[k], act[k], m.hill, smooth)
            f.append(node.f_sec_n)
            vcc.append(node.v_cc_m_s)
            dom.append(node.in_domain)
        fv = ca.vertcat(*f)
        tau = -ca.mtimes(jac.T, fv)
        # dense: a degree of freedom no muscle crosses (an object's, a joint outside every
        # path) is a structural zero of tau, and the buffer holds the nonzeros only
        out = ca.cse(ca.densify(ca.vertcat(fv, tau, ca.vertcat(*vcc), ca.vertcat(*dom),
                                           lengths)))
        self._fun = ca.Function("classic_muscles", [x], [out])
        self._buf, self._eval = self._fun.buffer()
        self._buf.set_arg(0, memoryview(self._in))
        self._buf.set_res(0, memoryview(self._out))

    def eval(self) -> None:
        """Evaluate at the inputs currently in :attr:`q`, :attr:`dl_cc`, :attr:`act`."""
        if self._eval is not None:
            self._eval()


class _ReferenceMuscles:
    """The same interface on the public :class:`MuscleSet` API (slow, for checking)."""

    def __init__(self, muscles: MuscleSet, smooth: bool | HillSmoothing) -> None:
        self.muscles = muscles
        self.smooth = smooth
        nq, nv, n = muscles.model.nq, muscles.model.nv, len(muscles)
        self.n = n
        self.q, self.dl_cc, self.act = np.zeros(nq), np.zeros(n), np.zeros(n)
        self.f, self.tau = np.zeros(n), np.zeros(nv)
        self.v_cc, self.in_domain, self.l_mtc = np.zeros(n), np.zeros(n), np.zeros(n)

    def eval(self) -> None:
        """Evaluate at the inputs currently in :attr:`q`, :attr:`dl_cc`, :attr:`act`."""
        if self.n == 0:
            return
        ms, q, dl = self.muscles, self.q, self.dl_cc
        self.f[:] = ms.tensions(q, dl, self.smooth)
        nodes = ms.evaluate(q, dl, self.act, self.smooth)
        self.v_cc[:] = [float(nd.v_cc_m_s) for nd in nodes]
        self.in_domain[:] = [float(bool(nd.in_domain)) for nd in nodes]
        self.l_mtc[:] = ms.lengths(q)
        self.tau[:] = ms.generalized_force(q, self.f)


class _StepActivation:
    """Eq. (14) for every stimulated muscle (A0 for the others), one CasADi buffer call."""

    def __init__(self, schedule: ActivationSchedule) -> None:
        t_sym = ca.SX.sym("t")
        acts = [activation(t_sym, p) if on else ca.SX(p.a0)
                for p, on in zip(schedule.params, schedule.stimulated, strict=True)]
        self._fun = ca.Function("classic_activation", [t_sym], [ca.vertcat(*acts)])
        self._t, self._a = np.zeros(1), np.zeros(schedule.n_muscles)
        self._buf, self._eval = self._fun.buffer()
        self._buf.set_arg(0, memoryview(self._t))
        self._buf.set_res(0, memoryview(self._a))

    def __call__(self, t: float) -> np.ndarray:
        self._t[0] = t
        self._eval()
        return self._a


def activation_function(schedule: ActivationSchedule) -> Callable[[float], np.ndarray]:
    """Return a fast ``t -> A(t)`` equal to ``schedule(t)`` (constant, eq. 14 compiled, ...)."""
    n = schedule.n_muscles
    if schedule.kind == "constant":
        levels = np.array(schedule.levels, dtype=float)
        return lambda t: levels
    if schedule.kind == "step" and n:
        return _StepActivation(schedule)
    return lambda t: np.asarray(schedule(float(t)), dtype=float).reshape(n)


# --------------------------------------------------------------------------------------
# the ODE
# --------------------------------------------------------------------------------------
class _NonFiniteRate(Exception):
    """The right-hand side produced NaN or inf."""

    def __init__(self, t: float) -> None:
        super().__init__(t)
        self.t = t


@dataclass(frozen=True)
class _Layout:
    nq: int
    nv: int
    n_muscles: int
    has_impulse: bool

    @property
    def q(self) -> slice:
        return slice(0, self.nq)

    @property
    def v(self) -> slice:
        return slice(self.nq, self.nq + self.nv)

    @property
    def dl_cc(self) -> slice:
        a = self.nq + self.nv
        return slice(a, a + self.n_muscles)

    @property
    def work(self) -> int:
        return self.nq + self.nv + self.n_muscles

    @property
    def impulse(self) -> slice:
        return slice(self.work + 1, self.work + 1 + 3 * self.has_impulse)

    @property
    def size(self) -> int:
        return self.work + 1 + 3 * self.has_impulse


class ClassicODE:
    """Right-hand side ``y_dot = f(t, y)`` of the muscle-driven multibody ODE.

    ``y = [q (nq), v (nv), dl_CC (n_muscles), W (1), I (3)]`` (``I`` only if the model has
    a spherical base joint); see the module docstring for the rates. Callable as
    ``ode(t, y)`` (returns a new array each call, as SciPy's solvers require), so it can
    also be handed to ``scipy.integrate.solve_ivp`` directly.

    Parameters
    ----------
    model:
        A :class:`musclefinger.Model`.
    muscles:
        A :class:`MuscleSet` bound to ``model`` (may be empty).
    schedule:
        Activation of each muscle.
    contacts:
        A :class:`~musclefinger.contact.ContactSet` of the model, or None.
    smooth:
        Use the C2 Hill curves (``True`` or a :class:`HillSmoothing`).
    muscle_eval:
        ``"compiled"`` (CasADi buffer, default) or ``"reference"`` (public MuscleSet API).

    Attributes
    ----------
    n_calls:
        Number of right-hand side evaluations so far.
    rhs_time_s:
        Wall time spent inside them [s].
    out_of_domain_calls:
        Evaluations in which at least one muscle's ``f_v`` was outside the invertible
        range of eq. (19) (its ``v_CC`` clipped); ``out_of_domain_by_muscle`` per muscle;
        ``out_of_domain_first_t_s`` the first time that happened (None if never).
    """

    def __init__(
        self,
        model: Model,
        muscles: MuscleSet,
        schedule: ActivationSchedule,
        *,
        smooth: bool | HillSmoothing = False,
        muscle_eval: str = "compiled",
        joint_torques: JointTorqueSchedule | None = None,
        wrenches: Any = None,
        contacts: ContactSet | None = None,
    ) -> None:
        if muscle_eval not in _MUSCLE_EVAL:
            raise UnknownNameError("muscle evaluation", str(muscle_eval), _MUSCLE_EVAL)
        muscles.check_model(model)
        if schedule.n_muscles != len(muscles):
            raise ParameterError(
                "the activation schedule has the wrong number of muscles", field="schedule",
                value=schedule.n_muscles, valid=f"{len(muscles)} ({', '.join(muscles.names)})",
            )
        self.model = model
        self.muscles = muscles
        self.schedule = schedule
        self.smooth = smooth
        self.muscle_eval = muscle_eval
        self.mdl = model.pin
        self.data = self.mdl.createData()
        self._liMi = self.data.liMi  # the placement vector, bound once (a reference)
        self.rate = ConfigurationRate(self.mdl)
        self.joint = balance_joint(model)
        self._jv = (slice(self.mdl.joints[self.joint].idx_v, self.mdl.joints[self.joint].idx_v + 3)
                    if self.joint is not None else None)
        self.layout = _Layout(model.nq, model.nv, len(muscles), self.joint is not None)
        kernel = _CompiledMuscles if muscle_eval == "compiled" else _ReferenceMuscles
        self.kernel = kernel(muscles, smooth)
        self.act = activation_function(schedule)
        torques_on_grid(joint_torques, model.nv, np.zeros(1))  # checks type and size
        self.torque = joint_torques
        self.wrenches = [(w, self.mdl.getFrameId(w.frame)) for w in check_wrenches(model, wrenches)]
        self._passive = _passive_functions(muscles.passive)
        self.contacts = _check_contacts(model, contacts)
        #: ``(q, v) -> Q``: the contacts' generalised force (a CasADi function), or None
        self.contact_sym = None if self.contacts is None else SymbolicModel(self.mdl)
        self._contact = (None if self.contacts is None
                         else self.contacts.functions(self.contact_sym)[0])
        self.n_calls = 0
        self.rhs_time_s = 0.0
        self.out_of_domain_calls = 0
        self.out_of_domain_by_muscle = np.zeros(len(muscles), dtype=int)
        self.out_of_domain_first_t_s: float | None = None

    def initial_state(self, q0: np.ndarray, dl_cc0_m: np.ndarray,
                      v0: np.ndarray | None = None) -> np.ndarray:
        """``y0 = [q0, v0, dl_CC0, 0, 0]`` (v0 = 0 by default: at rest)."""
        lay = self.layout
        y0 = np.zeros(lay.size)
        y0[lay.q] = q0
        if v0 is not None:
            y0[lay.v] = v0
        y0[lay.dl_cc] = dl_cc0_m
        return y0

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        """``y_dot`` at time ``t`` [s] and state ``y``."""
        t_start = time.perf_counter()
        lay = self.layout
        nq, nv, n = lay.nq, lay.nv, lay.n_muscles
        k = self.kernel
        q = y[:nq]
        v = y[nq:nq + nv]
        qn = self.rate.normalise(q, k.q)
        k.dl_cc[:] = y[nq + nv:nq + nv + n]
        k.act[:] = self.act(t)
        k.eval()
        tau = k.tau if self.torque is None else k.tau + self.torque(t)
        for w, fid in self.wrenches:  # J(q)^T [f; m], world-aligned frame Jacobian
            jac = pin.computeFrameJacobian(self.mdl, self.data, qn, fid,
                                           pin.LOCAL_WORLD_ALIGNED)
            tau = tau + jac.T @ w(t)
        if self._contact is not None:  # contact forces work, like the muscles'
            tau = tau + np.asarray(self._contact(qn, v)).reshape(-1)
        dy = np.empty(lay.size)
        self.rate(q, v, dy[:nq])
        tau_all = tau
        if self._passive is not None:  # passive joints: damping works, the elastic part
            _, tau_el, cmat = self._passive  # is a potential (in V, not in W)
            tau = tau - cmat @ v
            tau_all = tau + np.asarray(tau_el(qn)).reshape(-1)
        dy[nq:nq + nv] = pin.aba(self.mdl, self.data, qn, v, tau_all)
        dy[nq + nv:nq + nv + n] = k.v_cc
        dy[lay.work] = tau @ v
        tau = tau_all
        if self._jv is not None:
            g = pin.computeGeneralizedGravity(self.mdl, self.data, qn)
            jv = self._jv
            # aba / computeGeneralizedGravity update liMi but not oMi; the balance joint
            # hangs on the universe, so its world rotation is liMi[j].rotation.
            dy[lay.work + 1:] = self._liMi[self.joint].rotation @ (tau[jv] - g[jv])
        self.n_calls += 1
        if n and k.in_domain.min() < 0.5:
            self._flag(t)
        self.rhs_time_s += time.perf_counter() - t_start
        with np.errstate(over="ignore", invalid="ignore"):  # detected here, not warned
            finite = math.isfinite(dy @ dy)
        if not finite:  # NaN, inf (or |dy| > 1e154, equally hopeless)
            raise _NonFiniteRate(float(t))
        return dy

    def _flag(self, t: float) -> None:
        self.out_of_domain_calls += 1
        self.out_of_domain_by_muscle += self.kernel.in_domain < 0.5
        if self.out_of_domain_first_t_s is None:
            self.out_of_domain_first_t_s = float(t)


# --------------------------------------------------------------------------------------
# input checks
# --------------------------------------------------------------------------------------
def _positive_finite(name: str, value: Any, unit: str) -> float:
    return positive_number(value, name, unit=unit)


def _grid(t_end_s: Any, dt_s: Any) -> tuple[float, float, int]:
    """``(t_end, dt, N)`` by the one time-grid rule (:func:`musclefinger.checks.time_grid`)."""
    n = time_grid(dt_s, t_end_s)
    return float(t_end_s), float(dt_s), n


def _check_q0(model: Model, q0: Any) -> np.ndarray:
    if q0 is None:
        return model.neutral()
    q = finite_array(q0, "q0", (model.nq,), what=f"nq = {model.nq} (model {model.name!r})")
    return check_unit_quaternions(model.pin, q, "q0", _Q0_NORM_TOL)


def _check_contacts(model: Model, contacts: Any) -> ContactSet | None:
    if contacts is None:
        return None
    if not isinstance(contacts, ContactSet) or not contacts.fits(model):
        raise ParameterError("contacts must be a ContactSet of this model", field="contacts",
                             value=type(contacts).__name__,
                             valid=f"ContactSet(model, pairs) for model {model.name!r}")
    return contacts if len(contacts) else None


def _check_dl_cc0(dl_cc0_m: Any, n: int) -> np.ndarray:
    return finite_array(dl_cc0_m, "dl_cc0_m", (n,), unit="m",
                        what=f"one CC elongation per muscle ({n})")


def _method(method: Any) -> str:
    key = str(method).strip().lower()
    if key not in METHODS:
        raise UnknownNameError("integrator", str(method), METHODS)
    return METHODS[key]


# --------------------------------------------------------------------------------------
# the integrators
# --------------------------------------------------------------------------------------
@dataclass
class _Run:
    """What a solver loop produced: the states at the grid nodes reached, and its counts."""

    ys: np.ndarray
    done: int = 1
    steps: int = 0
    rejected: int = 0
    h_min: float = math.inf
    h_max: float = 0.0
    failure: str | None = None


class _Progress:
    """Calls ``progress(t_done, t_end)`` whenever another 1 % of the run is done."""

    def __init__(self, progress: Callable[[float, float], Any] | None, t_end: float) -> None:
        self.fn = progress
        self.t_end = t_end
        self.next = 0.01 * t_end

    def __call__(self, t: float, final: bool = False) -> None:
        if self.fn is not None and (final or t >= self.next):
            self.fn(float(min(t, self.t_end)), self.t_end)
            self.next = (math.floor(100.0 * t / self.t_end + 1e-9) + 1) * 0.01 * self.t_end


def _guarded(name: str, t_s: float, action: Callable[[], Any]) -> tuple[Any, str | None]:
    """Run ``action`` (a solver construction or step) started at ``t_s``: (result, failure)."""
    try:
        return action(), None
    except _NonFiniteRate as exc:
        return None, f"{name} stopped: non-finite rate (NaN or inf) at t = {exc.t:.6g} s"
    except MuscleFingerError as exc:
        return None, f"{name} stopped: muscle evaluation failed after t = {t_s:.6g} s: {exc}"


def _step(name: str, solver: Any, run: _Run) -> bool:
    """One step of a SciPy solver; False (and ``run.failure`` set) if it failed."""
    msg, run.failure = _guarded(name, solver.t, solver.step)
    if run.failure is None and solver.status == "failed":
        run.failure = f"{name} failed at t = {solver.t:.6g} s: {msg}"
    return run.failure is None


def _run_rk45(ode: ClassicODE, y0: np.ndarray, grid: np.ndarray, rtol: float, atol: float,
              report: _Progress) -> _Run:
    """Adaptive RK45, the solution interpolated at the grid (``solve_ivp``'s t_eval loop)."""
    from scipy.integrate import RK45  # here: scipy.integrate takes ~0.7 s to import

    run = _Run(np.empty((grid.size, y0.size)))
    run.ys[0] = y0
    solver, run.failure = _guarded(
        "RK45", 0.0, lambda: RK45(ode, 0.0, y0, float(grid[-1]), rtol=rtol, atol=atol))
    if run.failure:
        return run
    per_attempt = RK45.n_stages
    while solver.status == "running":
        nfev = solver.nfev
        if not _step("RK45", solver, run):
            return run
        run.steps += 1
        run.rejected += (solver.nfev - nfev) // per_attempt - 1
        h = solver.t - solver.t_old
        run.h_min, run.h_max = min(run.h_min, h), max(run.h_max, h)
        stop = int(np.searchsorted(grid, solver.t, side="right"))
        if stop > run.done:
            run.ys[run.done:stop] = solver.dense_output()(grid[run.done:stop]).T
            run.done = stop
        report(solver.t)
    return run


def _run_rk8(ode: ClassicODE, y0: np.ndarray, grid: np.ndarray, dt: float,
             report: _Progress) -> _Run:
    """Fixed-step DOP853 (8th order): every step is dt and none is rejected (checked)."""
    from scipy.integrate import DOP853  # here: scipy.integrate takes ~0.7 s to import

    run = _Run(np.empty((grid.size, y0.size)))
    run.ys[0] = y0
    # t_bound half a step beyond t_end, so the last step is never clipped to a sliver.
    solver, run.failure = _guarded("DOP853", 0.0, lambda: DOP853(
        ode, 0.0, y0, float(grid[-1]) + 0.5 * dt, rtol=_LOOSE_TOL, atol=_LOOSE_TOL,
        first_step=dt, max_step=dt))
    if run.failure:
        return run
    per_step = DOP853.n_stages
    eps = np.finfo(float).eps
    for k in range(1, grid.size):
        nfev = solver.nfev
        if not _step("DOP853", solver, run):
            return run
        h = solver.t - solver.t_old
        # h = fl(t + dt) - t is dt to the rounding of t; the accumulated time may drift
        # from k dt by k such roundings.
        drift_tol = max(1e-9 * dt, 4.0 * eps * k * k * dt)
        if (abs(h - dt) > 8.0 * eps * max(solver.t, dt) or abs(solver.t - k * dt) > drift_tol
                or solver.nfev - nfev != per_step):
            raise SolverError(
                "the fixed-step DOP853 took a step other than dt (internal error)",
                element=f"step {k}", value={"h": h, "t": solver.t, "nfev": solver.nfev - nfev},
                valid=f"h = {dt!r} s, t = {k * dt!r} s, {per_step} evaluations per step",
            )
        run.steps += 1
        run.h_min, run.h_max = min(run.h_min, h), max(run.h_max, h)
        run.ys[k] = solver.y
        run.done = k + 1
        report(solver.t)
    return run


def _passive_functions(passive) -> tuple | None:
    """(V_p(q) [J], tau_p(q) = -dV_p/du [N m], C [N m s/rad]) of passive joints, or None."""
    if passive is None:
        return None
    return (*passive.functions(), passive.damping_matrix())


def _nodes(ode: ClassicODE, ys: np.ndarray, t: np.ndarray) -> dict[str, Any]:
    """All node quantities of the trajectory from the states at the grid nodes."""
    lay = ode.layout
    model, mdl, data, k = ode.model, ode.mdl, ode.data, ode.kernel
    nn, n = ys.shape[0], lay.n_muscles
    q = np.empty((nn, lay.nq))
    act = np.asarray(ode.schedule(t), dtype=float).reshape(nn, n)
    res = {name: np.empty((nn, n)) for name in ("v_cc", "in_domain", "l_mtc", "f_mtc")}
    kin, pot = np.empty(nn), np.empty(nn)
    tip_id = model.frame_id(model.fingertip_frame) if model.fingertip_frame else None
    tip = np.empty((nn, 3)) if tip_id is not None else None
    mom = point = None
    if ode.joint is not None:
        pin.forwardKinematics(mdl, data, ys[0, lay.q])
        point = data.oMi[ode.joint].translation.copy()  # fixed: the joint hangs on the base
    for i in range(nn):
        qi = ode.rate.normalise(ys[i, lay.q], q[i])
        v = ys[i, lay.v]
        k.q[:] = qi
        k.dl_cc[:] = ys[i, lay.dl_cc]
        k.act[:] = act[i]
        k.eval()
        res["v_cc"][i], res["in_domain"][i] = k.v_cc, k.in_domain
        res["l_mtc"][i], res["f_mtc"][i] = k.l_mtc, k.f
        kin[i] = pin.computeKineticEnergy(mdl, data, qi, v)
        pot[i] = pin.computePotentialEnergy(mdl, data, qi)
        if ode._passive is not None:
            pot[i] += float(ode._passive[0](qi))
        if tip is not None:
            pin.forwardKinematics(mdl, data, qi)
            tip[i] = pin.updateFramePlacement(mdl, data, tip_id).translation
    if point is not None:
        mom = angular_momentum_about(mdl, q, ys[:, lay.v], point)
    return {"q": q, "act": act, "kin": kin, "pot": pot, "tip": tip, "mom": mom,
            "point": point, **res}


def simulate_classic(
    model: Model,
    muscles: MuscleSet | None = None,
    schedule: ActivationSchedule | None = None,
    *,
    method: str = "rk45",
    t_end_s: float,
    dt_s: float = 1e-4,
    q0: np.ndarray | None = None,
    v0: np.ndarray | None = None,
    dl_cc0_m: np.ndarray | None = None,
    gravity: Any = None,
    joint_torques: JointTorqueSchedule | None = None,
    wrenches: Any = None,
    rtol: float = 1e-3,
    atol: float = 1e-6,
    smooth: bool | HillSmoothing = False,
    progress: Callable[[float, float], Any] | None = None,
    muscle_eval: str = "compiled",
    contacts: ContactSet | None = None,
) -> Trajectory:
    """Simulate the muscle-driven model with a classic Runge-Kutta integrator.

    Parameters
    ----------
    model:
        A :class:`musclefinger.Model` (revolute, prismatic, spherical and free-flyer joints);
        never modified.
    muscles:
        Its :class:`MuscleSet`; None (or empty) for a multibody system without muscles.
    schedule:
        Activation ``A(t)`` of each muscle (eq. 14 or given), in [A0, 1]; None without
        muscles.
    method:
        ``"rk45"`` (adaptive Dormand-Prince 5(4), MATLAB ``ode45``; alias ``"ode45"``) or
        ``"rk8"`` (fixed-step 8th-order DOP853, the analogue of Simulink's ``ode8``;
        aliases ``"ode8"``, ``"dop853"``). Case-insensitive.
    t_end_s:
        Final time [s]; a whole number of steps ``dt_s`` (else :class:`ParameterError`).
    dt_s:
        Node spacing [s]: the output grid of both methods and the fixed step of ``rk8``.
    q0:
        Initial configuration (nq); default ``model.neutral()``; quaternions of unit norm.
    v0:
        Initial tangent velocity (nv) [rad/s, m/s]; default 0 (at rest).
    gravity:
        Gravity vector of the simulation (world frame) [m/s^2]; None: the model's. The
        ``pinocchio.Model`` is copied, never changed.
    joint_torques:
        A :class:`~musclefinger.dynamics.schedules.JointTorqueSchedule` of generalised
        forces (nv) [N m or N] added to the muscles' in the equations of motion.
    wrenches:
        :class:`~musclefinger.dynamics.wrenches.ExternalWrenchSchedule` (one or a
        sequence): forces at frame origins and moments, world components, added as
        ``J(q)^T [f; m]``.
    dl_cc0_m:
        Initial CC elongations [m]; default the isometric equilibrium (eq. 13 with
        ``v_CC = 0``) at ``q0`` and ``schedule(0)``.
    rtol, atol:
        Tolerances of ``rk45`` (MATLAB ``ode45``'s defaults ``1e-3`` and ``1e-6``); not
        used by ``rk8``.
    smooth:
        Use the C2 Hill curves (``True`` or a :class:`HillSmoothing`).
    progress:
        Optional ``progress(t_done_s, t_end_s)``, called every 1 % of the run and at the end.
    muscle_eval:
        ``"compiled"`` (default, fast) or ``"reference"`` (the public MuscleSet API); both
        give the same numbers to round-off.
    contacts:
        A :class:`~musclefinger.contact.ContactSet` of the model: the contacts'
        generalised force ``Q_c(q, v)`` joins the applied forces (and their work).

    Returns
    -------
    Trajectory
        Every node field filled (``residual`` and ``p`` are None; ``balance_point_m`` has
        shape (3,)). ``info`` holds: ``n_steps`` (accepted), ``n_rejected``, ``n_rhs``
        (right-hand side evaluations), ``rhs_mean_us``, ``h_min_s``/``h_max_s``,
        ``quaternion_norm_error_max`` (max over nodes and spherical joints of
        ``| |quat| - 1 |`` of the integrated, unnormalised state) and
        ``quaternion_norm_error_final`` (at the last node), the out-of-domain counts of
        ``f_v`` (``fv_out_of_domain_rhs_calls``, ``fv_out_of_domain_by_muscle``,
        ``fv_out_of_domain_nodes``, ``fv_out_of_domain_first_t_s``), tolerances, timings.


    Raises
    ------
    ConvergenceError
        The solver stopped before ``t_end_s`` (step size underflow, a non-finite rate, a
        failed muscle evaluation): ``exc.trajectory`` holds the nodes reached so far
        (``converged`` False, ``message`` says why), ``exc.step``/``exc.time`` the first
        grid step not reached. The same contract as the variational integrator's.
    ParameterError
        Non-positive or non-finite ``dt_s``, ``t_end_s``, ``rtol``, ``atol``;
        ``t_end_s < dt_s`` or not a multiple of it; ``q0``/``dl_cc0_m`` of the wrong size,
        non-finite or with a non-unit quaternion; schedule/muscle mismatch; ``progress``
        not callable.
    UnknownNameError
        Unknown ``method`` or ``muscle_eval`` (with a suggestion).
    UnsupportedJointError
        A joint type other than revolute, prismatic, spherical or free flyer.
    """
    wall0 = time.perf_counter()
    integrator = _method(method)
    t_end, dt, n_steps = _grid(t_end_s, dt_s)
    rtol = _positive_finite("rtol", rtol, "")
    atol = _positive_finite("atol", atol, "")
    if progress is not None and not callable(progress):
        raise ParameterError("progress must be callable or None", field="progress",
                             value=type(progress).__name__, valid="callable(t_done, t_end)")
    if gravity is not None:
        model = model.with_gravity(gravity)
    if muscles is None:
        muscles = MuscleSet(model, [])
    activation_on_grid(schedule, len(muscles), np.zeros(1))  # checks type and size
    if schedule is None:
        schedule = ActivationSchedule.constant([], ())
    ode = ClassicODE(model, muscles, schedule, smooth=smooth, muscle_eval=muscle_eval,
                     joint_torques=joint_torques, wrenches=wrenches, contacts=contacts)
    q_init = _check_q0(model, q0)
    mass = pin.crba(model.pin, model.pin.createData(), q_init)
    check_mass_matrix(model.pin, q_init, np.triu(mass) + np.triu(mass, 1).T)
    vel0 = None if v0 is None else finite_array(v0, "v0", (model.nv,), unit="rad/s or m/s",
                                                 what=f"nv = {model.nv}")
    if dl_cc0_m is None:
        dl0 = muscles.isometric_states(q_init, schedule(0.0), smooth)
    else:
        dl0 = _check_dl_cc0(dl_cc0_m, len(muscles))
    y0 = ode.initial_state(q_init, dl0, vel0)
    grid = dt * np.arange(n_steps + 1)
    grid[-1] = t_end
    report = _Progress(progress, t_end)

    t_int = time.perf_counter()
    if integrator == "rk45":
        run = _run_rk45(ode, y0, grid, rtol, atol, report)
    else:
        run = _run_rk8(ode, y0, grid, dt, report)
    t_int = time.perf_counter() - t_int
    report(float(grid[run.done - 1]), final=True)

    t_post = time.perf_counter()
    ys, t = run.ys[:run.done], grid[:run.done]
    lay = ode.layout
    nodes = _nodes(ode, ys, t)
    t_post = time.perf_counter() - t_post

    names = muscles.names
    qerr = ode.rate.norm_errors(ys[:, lay.q])
    dom_nodes = (nodes["in_domain"] < 0.5).sum(axis=0)
    info: dict[str, Any] = {
        "method": integrator,
        "muscle_model": muscles.muscle_model,
        "scipy_solver": "RK45" if integrator == "rk45" else "DOP853 (fixed step)",
        "rtol": rtol if integrator == "rk45" else None,
        "atol": atol if integrator == "rk45" else None,
        "n_nodes": int(run.done),
        "n_steps": int(run.steps),
        "n_rejected": int(run.rejected),
        "h_min_s": float(run.h_min) if run.steps else None,
        "h_max_s": float(run.h_max) if run.steps else None,
        "n_rhs": int(ode.n_calls),
        "rhs_mean_us": 1e6 * ode.rhs_time_s / max(ode.n_calls, 1),
        "integration_wall_s": t_int,
        "postprocess_wall_s": t_post,
        "quaternion_norm_error_max": float(qerr.max()) if qerr.size else 0.0,
        "quaternion_norm_error_final": float(qerr[-1].max()) if qerr.size else 0.0,
        "fv_out_of_domain_rhs_calls": int(ode.out_of_domain_calls),
        "fv_out_of_domain_by_muscle": {m: int(c) for m, c in
                                       zip(names, ode.out_of_domain_by_muscle, strict=True)},
        "fv_out_of_domain_nodes": {m: int(c) for m, c in zip(names, dom_nodes, strict=True)},
        "fv_out_of_domain_first_t_s": ode.out_of_domain_first_t_s,
        "muscle_eval": muscle_eval,
        "smooth": bool(smooth),
        "schedule": schedule.describe(),
    }
    if run.failure is None:
        message = (f"{integrator}: {run.steps} steps ({run.rejected} rejected), "
                   f"{ode.n_calls} right-hand side evaluations")
        if ode.out_of_domain_calls:
            message += (f"; f_v outside the invertible range of eq. (19) in "
                        f"{ode.out_of_domain_calls} evaluations (v_CC clipped)")
    else:
        message = run.failure
    traj = Trajectory(
        model=model.name,
        integrator=integrator,
        t_s=t.copy(),
        q=nodes["q"],
        v=ys[:, lay.v].copy(),
        activation=nodes["act"],
        dl_cc_m=ys[:, lay.dl_cc].copy(),
        v_cc_m_s=nodes["v_cc"],
        l_mtc_m=nodes["l_mtc"],
        f_mtc_n=nodes["f_mtc"],
        kinetic_j=nodes["kin"],
        potential_j=nodes["pot"],
        work_j=ys[:, lay.work].copy(),
        muscle_names=names,
        fingertip_m=nodes["tip"],
        angular_momentum=nodes["mom"],
        angular_impulse=ys[:, lay.impulse].copy() if lay.has_impulse else None,
        balance_point_m=nodes["point"],
        residual=None,
        converged=run.failure is None,
        message=message,
        dt_s=dt,
        wall_time_s=time.perf_counter() - wall0,
        info=info,
    )
    traj.add_contact_report(ode.contacts, ode.contact_sym)
    if run.failure is not None:
        step = int(run.done)
        raise ConvergenceError(f"{integrator} did not reach the end time: {run.failure}",
                               step=step, time=float(grid[min(step, grid.size - 1)]),
                               trajectory=traj, valid=f"t_end_s = {t_end!r} s reached")
    return traj
