"""The step of the variational integrator: its CasADi functions (eq. 5-12, 13-22).

One job: building the step of the forward variational stepper (the residual of a step,
its unrolled Newton iterations, the fallback steps, the per-step outputs, the compiled or
virtual-machine step function and its definition key); running it, node after node, is
:mod:`.variational`'s job, and the discrete mechanics it solves live in :mod:`.discrete`.

One step n -> n+1 solves the forced discrete Euler-Lagrange equation (eq. 8) written with
the momentum of the step before,

    p(n) + D1 L_d(q(n), q(n+1)) + h/2 Q(q(n), dl_CC(n)) = 0,   q(n+1) = integrate(q(n), u),

for the increment u (the nodal reparametrisation, eq. 11-12), and the muscle equations at
node n+1: force balance (13) and the trapezoidal rule (22) for every muscle. Then
``p(n+1) = D2 L_d(q(n), q(n+1)) + h/2 Q(q(n+1), dl_CC(n+1))``. Q is the total generalised
force at a node: the muscles', plus joint torques tau(t_n)
(:class:`~musclefinger.dynamics.schedules.JointTorqueSchedule`) and the wrenches on frames
``J(q_n)^T w(t_n)`` (:class:`~musclefinger.dynamics.wrenches.ExternalWrenchSchedule`),
all as the trapezoidal discrete forces ``f-_n = f+_n = h/2 Q_n``.

Structure exploited
-------------------
With the trapezoidal discrete forces ``f-_n = f+_n = h/2 Q_n`` the DEL equation of step
n -> n+1 contains the muscle forces of node n only, which are known. So a step is two
solves in sequence, not one coupled solve:

1. the DEL equation for u alone (nv unknowns): from the predictor ``2 u(n) - u(n-1)``
   one Newton step with the exact Jacobian, factorised (unrolled LU), then chord steps
   with that factorisation (``del_iterations`` in all). The residual uses the closed-form
   increment form :meth:`DiscreteMechanics.increment_sx` (no logarithm, one kinematic
   pass). The cheaper iteration matrix ``-M(q_mid)/h`` (the leading part of the
   Jacobian) was tried: it contracts only by O(h |v|) per iteration and needs twice the
   fallbacks of fast motions (a freely swinging finger at 1 ms steps);
2. with q(n+1) known, each muscle's force balance (13) (regularised where it is
   degenerate, see :func:`~musclefinger.muscles.cc_state.force_balance_residual`) is one
   scalar equation in v_CC(n+1), decreasing in v_CC (dl_CC(n+1) follows from (22)
   exactly), solved by a safeguarded Newton iteration with the exact derivative from the
   predictor ``2 v(n) - v(n-1)`` (``muscle_iterations``): the evaluated points bracket
   the root, steps leaving the bracket become bisections and no step exceeds |v_max|
   (the residual is nearly flat where a slack CC shortens at v_max on the f_l floor).

Potential form
--------------
With ``elastic="potential"`` the SEC and PEC are springs inside the midpoint discrete
Lagrangian and the CC force is the interval's forcing (:mod:`.discrete`, "Elastic
elements"): the DEL equation of step n -> n+1 has the springs' generalised force at the
step's midpoint, which depends on the unknown CC elongations dl_CC(n+1), and each muscle's
force balance holds at the midpoint with the interval's CC velocity
``v_CC(n+1) = (dl_CC(n+1) - dl_CC(n))/h``. The step is then one coupled solve in
``(u, dl_CC(n+1))``, done as Newton in u on the DEL equation with the CC elongations
following u: each iteration first solves every muscle's midpoint balance at the
midpoint's MTC lengths (the safeguarded scalar Newton above, in the interval's velocity),
then steps u with the Schur complement of the coupled Jacobian
``dr/du - dr/d(dl) (dg/d(dl))^-1 dg/du`` (diagonal in the muscles), factorised once and
reused (chord) as in the forcing form; after the last iteration the balance is solved once
more at the final u. The Jacobian is exact in the skeleton's terms and Gauss-Newton in the
springs': ``-(h/4) J^T diag(k) J`` with J the MTC lengths' tangent Jacobian at the
midpoint and k the SEC stiffness in series with the CC's balance,
``F' (1 + F' / (2 F_im dg/d(dl)))`` (the midpoint's derivative taken as u/2, the
springs' geometric term ``F d^2 l/du^2`` dropped: about 1.5 % of the stiffness term on the
finger). The exact Jacobian of the springs' midpoint force was four fifths of the step
(finger: 45k SX instructions, now 31k; the forcing form's 11k) and gave the same steps and
the same fallbacks on the finger's runs from 0.1 to 5 ms; the deep fallback keeps it
(exact Newton: at 5 ms on index7's fast flexion the Gauss-Newton iteration does not
converge where the exact one does). The carried momentum has no
muscle term, the carried nodal force only the joint torques' and wrenches'.

Every step returns the largest scaled residual of all its equations at the returned point
(DEL scaled by the run's momentum scale, carried in the state; force balance by F_im,
trapezoid by |v_max|), which the run checks (:mod:`.variational`, "Acceptance"). The
fallbacks are a deeper iteration (:attr:`VariationalStep.step_deep`: exact Newton
Jacobian, more iterations; an MX function calling the fast step's pieces, so cheap to
build; with contacts a damped Newton, each iteration taking the fraction 1, 1/2, 1/4 or
1/8 of the Newton step with the smallest residual: friction saturating above its
transition speed has a flat linearisation there, and plain Newton bounces between slip
directions where a fingertip comes to stick) and CasADi's
iterating Newton rootfinder on the coupled system (:attr:`VariationalStep.step_robust`).

Speed
-----
The step function is one straight-line CasADi SX function (common subexpressions merged
with ``casadi.cse``), integrated in chunks by ``mapaccum`` (one CasADi call per chunk,
no Python per step); the step also returns every per-node output (velocity, energies,
fingertip, angular momentum, muscle forces, work and impulse increments), so nothing is
recomputed afterwards. With a C compiler (``compile=True``, or ``"auto"`` for long runs or
when a compiled copy is cached) the step function is generated as C, compiled once with
``-O1`` into a shared library cached on disk under a hash of the source
(:mod:`musclefinger.codegen`), and the chunk maps the compiled step; without one, CasADi's
virtual machine runs the same function (slower; the same operations in the same order, so
the results are bit for bit the same). On the finger with three muscles a step is about
11k SX instructions: ~50 us in the virtual machine, ~6 us compiled (2 s compilation),
measured by ``scripts/bench/bench_integrators.py``.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import casadi as ca

from ..checks import boolean, positive_int, positive_number
from ..codegen import (
    cached_function,
    compiled_function,
    definition_key,
    has_compiler,
    load_compiled,
)
from ..contact.geometry import ContactSet
from ..errors import ParameterError
from ..muscles.cc_state import force_balance_residual, trapezoidal_residual
from ..muscles.hill import sec_elongation, sec_force
from ..muscles.path import MuscleSet
from ..symbolic import SymbolicModel
from .discrete import ELASTIC_FORMS, DiscreteMechanics
from .wrenches import wrench_generalized_force_sx

__all__ = ["MUSCLE_RULES", "VariationalStep"]

#: Bracket ends of the muscle solve before any point is known [m/s].
_BIG = 1e6
#: Scaled force-balance residual at which a muscle's iteration stops moving (far below
#: any tolerance; above the round-off of the residual, ~1e-16).
_SETTLED = 1e-13
#: With contacts, the step fractions the deep fallback's damped Newton tries after the
#: whole step. Down to 1/32 and with four times the iterations, the same steps converged
#: (the finger pressing a ball, a fingertip coming to stick on a free ball) at five times
#: the cost (13.8 against 2.7 ms a fallback).
_DAMPING = (0.5, 0.25, 0.125)

#: Rules for the CC state between nodes: the paper's trapezoidal rule (22), and backward
#: Euler ``(dl_CC(n+1) - dl_CC(n)) / h = v_CC(n+1)`` (L-stable; the DMOCC default, see
#: :mod:`musclefinger.ocp.transcription`).
MUSCLE_RULES = ("trapezoid", "backward_euler")


def _lu_solver(mat):
    """Unrolled LU factorisation (no pivoting) of a square SX matrix; returns ``solve(rhs)``.

    For the DEL Jacobian ``-M/h + O(|v|)``, whose symmetric part is definite for the
    step sizes that converge at all, so pivoting is not needed; a singular or
    ill-conditioned case shows as a residual above tolerance and goes to the fallbacks.
    """
    n = mat.shape[0]
    a = [[mat[i, j] for j in range(n)] for i in range(n)]
    for k in range(n):
        for i in range(k + 1, n):
            a[i][k] = a[i][k] / a[k][k]
            for j in range(k + 1, n):
                a[i][j] = a[i][j] - a[i][k] * a[k][j]

    def solve(rhs):
        y = [rhs[i] for i in range(n)]
        for i in range(n):
            for k in range(i):
                y[i] = y[i] - a[i][k] * y[k]
        for i in reversed(range(n)):
            for k in range(i + 1, n):
                y[i] = y[i] - a[i][k] * y[k]
            y[i] = y[i] / a[i][i]
        return ca.vertcat(*y)

    return solve


def _ldl_solver(mat):
    """Unrolled LDL^T factorisation of a symmetric positive definite SX matrix.

    Returns ``solve(rhs)``; the factorisation is shared by every right-hand side.
    """
    n = mat.shape[0]
    low = [[None] * n for _ in range(n)]
    diag = [None] * n
    for j in range(n):
        d = mat[j, j]
        for k in range(j):
            d = d - low[j][k] * low[j][k] * diag[k]
        diag[j] = d
        for i in range(j + 1, n):
            s = mat[i, j]
            for k in range(j):
                s = s - low[i][k] * low[j][k] * diag[k]
            low[i][j] = s / d

    def solve(rhs):
        y = [rhs[i] for i in range(n)]
        for i in range(n):
            for k in range(i):
                y[i] = y[i] - low[i][k] * y[k]
        x = [y[i] / diag[i] for i in range(n)]
        for i in reversed(range(n)):
            for k in range(i + 1, n):
                x[i] = x[i] - low[k][i] * x[k]
        return ca.vertcat(*x)

    return solve


@dataclass(frozen=True)
class _Layout:
    """Where the parts of the carried state X and of the per-step output Y are."""

    nq: int
    nv: int
    nm: int
    tip: int
    mom: int
    nw: int = 0

    def x_slices(self) -> dict[str, slice]:
        out, i = {}, 0
        for name, n in (("q", self.nq), ("p", self.nv), ("dl", self.nm), ("v", self.nm),
                        ("u", self.nv), ("u_prev", self.nv), ("Q", self.nv),
                        ("v_prev", self.nm), ("a", self.nm), ("s", 1)):
            out[name] = slice(i, i + n)
            i += n
        return out

    def y_slices(self) -> dict[str, slice]:
        out, i = {}, 0
        for name, n in (("res", 1), ("res_sum", 1), ("vel", self.nv), ("kin", 1), ("pot", 1),
                        ("tip", self.tip), ("L", self.mom), ("l_mtc", self.nm),
                        ("f_mtc", self.nm), ("dW", 1), ("dI", self.mom)):
            out[name] = slice(i, i + n)
            i += n
        return out

    @property
    def nx(self) -> int:
        return self.nq + 4 * self.nv + 4 * self.nm + 1

    @property
    def na(self) -> int:
        """Size of the per-step input: activations, joint torques, wrenches at node n+1."""
        return self.nm + self.nv + 6 * self.nw

    @property
    def ny(self) -> int:
        return 5 + self.nv + self.tip + 2 * self.mom + 2 * self.nm


class VariationalStep:
    """The step functions of the variational integrator for one model, muscle set and step.

    Builds (on first use) and owns the CasADi functions of one step ``(X, A) -> (X_next,
    Y)`` (module docstring): the fast unrolled step :attr:`step` (compiled or in the
    virtual machine), the fallbacks :attr:`step_deep` and :attr:`step_robust`, the coupled
    :attr:`residual` and the node outputs;
    :class:`~musclefinger.dynamics.variational.VariationalIntegrator` runs them.

    Parameters
    ----------
    model:
        A :class:`musclefinger.Model` (never modified).
    muscles:
        Its :class:`MuscleSet`; None (or an empty set) for a run without muscles.
    dt_s:
        Time step h [s].
    gravity:
        Gravity vector of the simulation (world frame) [m/s^2], e.g. ``[0, 0, 0]``; None:
        the model's. The step works on a copy of the ``pinocchio.Model``.
    smooth:
        Use the C2 Hill curves instead of the published ones.
    max_iter:
        Iterations of the last-resort rootfinder.
    del_iterations, muscle_iterations:
        Fixed iteration counts of the fast step: DEL updates (one Newton step, then chord
        steps) and safeguarded scalar Newton steps per muscle.
    compile:
        ``True``: the compiled step function (C compiler needed; without one a warning and
        the virtual machine); ``False``: CasADi's virtual machine; ``"auto"``: compile if a
        compiler is present and either a compiled copy is cached on disk or the run has
        more than ``compile_threshold`` steps (:meth:`uses_compiled`).
    sym, mechanics:
        Reuse an existing :class:`~musclefinger.SymbolicModel` / :class:`DiscreteMechanics`.
    wrench_frames:
        Frames that external wrenches (:class:`~musclefinger.dynamics.wrenches.
        ExternalWrenchSchedule`) may act on (their generalised force is part of the step
        function, so the frames are fixed here).
    muscle_rule:
        The CC state between nodes: ``"trapezoid"`` (eq. 22, the paper's) or
        ``"backward_euler"`` (:data:`MUSCLE_RULES`); the ``"forcing"`` form's only (the
        ``"potential"`` form has its own, the midpoint rule).
    contacts:
        A :class:`~musclefinger.contact.ContactSet` of the model: contact forces as the
        discrete forcing of each step at its midpoint (:mod:`.discrete`, "Contact").
    elastic:
        How the SEC and PEC enter the step (:data:`~musclefinger.dynamics.discrete.
        ELASTIC_FORMS`): ``"forcing"`` (the default, the paper's: the MTC force at the
        nodes) or ``"potential"`` (springs inside the midpoint discrete Lagrangian, the CC
        force the forcing of the interval; stable at any step, see "Potential form" in
        the module docstring).
    """

    def __init__(self, model, muscles: MuscleSet | None, dt_s: float, *,
                 gravity=None, smooth: bool = False, max_iter: int = 50,
                 del_iterations: int = 3, muscle_iterations: int = 5,
                 compile: bool | str = "auto", compile_threshold: int = 50000, sym=None,
                 mechanics: DiscreteMechanics | None = None,
                 wrench_frames: Sequence[str] = (),
                 muscle_rule: str = "trapezoid", elastic: str = "forcing",
                 contacts: ContactSet | None = None) -> None:
        positive_number(dt_s, "dt_s", unit="s")
        if elastic not in ELASTIC_FORMS:
            raise ParameterError("unknown form of the muscles' elastic elements",
                                 field="elastic", value=elastic, valid=", ".join(ELASTIC_FORMS))
        self.elastic = elastic
        self.potential = elastic == "potential"
        boolean(smooth, "smooth")
        if compile not in (True, False, "auto") or not isinstance(compile, (bool, str)):
            raise ParameterError("compile must be True, False or 'auto'", field="compile",
                                 value=compile, valid="True, False, 'auto'")
        if muscle_rule not in MUSCLE_RULES:
            raise ParameterError("unknown rule for the CC state", field="muscle_rule",
                                 value=muscle_rule, valid=", ".join(MUSCLE_RULES))
        self.muscle_rule = muscle_rule
        if gravity is not None:
            if sym is not None or mechanics is not None:
                raise ParameterError("gravity cannot be combined with a given sym/mechanics "
                                     "(they carry the model's gravity)", field="gravity",
                                     value=gravity, valid="gravity=None, or no sym/mechanics")
            model = model.with_gravity(gravity)
        if muscles is None:
            muscles = MuscleSet(model, [])
        elif not isinstance(muscles, MuscleSet):
            raise ParameterError("muscles must be a MuscleSet or None", field="muscles",
                                 value=type(muscles).__name__,
                                 valid="load_muscles(model, ...), MuscleSet(model, [...]) or None")
        elif len(muscles) and muscles.model.nq != model.nq:
            raise ParameterError("the muscle set is bound to another model", field="muscles",
                                 value=muscles.model.name,
                                 valid=f"muscles loaded for model {model.name!r}")
        self.model = model
        self.muscles = muscles
        self.h = float(dt_s)
        self.compile = compile
        self.compile_threshold = positive_int(compile_threshold, "compile_threshold")
        self.sym = sym or SymbolicModel(model.pin)
        self.del_iterations = positive_int(del_iterations, "del_iterations")
        self.muscle_iterations = positive_int(muscle_iterations, "muscle_iterations")
        self.max_iter = positive_int(max_iter, "max_iter")
        if mechanics is not None and contacts is not None:
            raise ParameterError("contacts cannot be combined with a given mechanics (it "
                                 "carries its own)", field="contacts", value=len(contacts),
                                 valid="contacts=None, or DiscreteMechanics(..., contacts=)")
        if contacts is not None and (not isinstance(contacts, ContactSet)
                                     or not contacts.fits(model)):
            raise ParameterError("contacts must be a ContactSet of this model",
                                 field="contacts", value=type(contacts).__name__,
                                 valid=f"ContactSet(model, pairs) for model {model.name!r}")
        self.dm = mechanics or DiscreteMechanics(self.sym, muscles, smooth=smooth,
                                                 contacts=contacts)
        #: the contact pairs of the step (:class:`~musclefinger.contact.ContactSet`) or None
        self.contacts = self.dm.contacts
        self.smooth = self.dm.smooth  # a given DiscreteMechanics brings its own curves
        nq, nv, nm = self.dm.sizes.nq, self.dm.sizes.nv, self.dm.sizes.nm
        self.nq, self.nv, self.nm = nq, nv, nm
        if nv == 0:
            raise ParameterError("the model has no degrees of freedom to integrate",
                                 field="model", value=model.name, valid="nv >= 1")
        self._tip_frame = model.fingertip_frame or None
        self.wrench_frames = tuple(wrench_frames)
        for frame in self.wrench_frames:
            model.frame_id(frame)  # UnknownNameError with a suggestion
        self.layout = _Layout(nq, nv, nm, 3 if self._tip_frame else 0,
                              3 if self.dm.angular_momentum is not None else 0,
                              len(self.wrench_frames))
        self._build()
        self._chunks: dict[tuple[int, bool], ca.Function] = {}
        self._compiled_step: ca.Function | None = None
        self._cache_checked = False
        self.compile_time_s = 0.0

    # ----------------------------------------------------------------------------------
    def _build(self) -> None:
        h = self.h
        nq, nv, nm = self.nq, self.nv, self.nm
        lay = self.layout
        xs = lay.x_slices()
        X = ca.SX.sym("X", lay.nx)
        A = ca.SX.sym("A", lay.na)  # activations and joint torques at node n+1
        self._X, self._A = X, A
        q0, p0, dl0, v0 = X[xs["q"]], X[xs["p"]], X[xs["dl"]], X[xs["v"]]
        u_last, u_prev, q_f0, v_prev = X[xs["u"]], X[xs["u_prev"]], X[xs["Q"]], X[xs["v_prev"]]
        c = p0 + 0.5 * h * q_f0  # known part of the DEL residual

        # the coupled residual of the step (used by the rootfinder fallback)
        x = ca.SX.sym("x", nv + 2 * nm)
        par = ca.SX.sym("par", nq + nv + 4 * nm + 1)
        pq, pc = par[:nq], par[nq:nq + nv]
        pdl, pv, pa, pa0 = (par[nq + nv + k * nm:nq + nv + (k + 1) * nm] for k in range(4))
        self.residual = ca.Function("step_residual", [x, par], [
            self._residual_sx(pq, pc, pdl, pv, pa, x[:nv], x[nv:nv + nm], x[nv + nm:],
                              par[-1], pa0)],
            ["x", "par"], ["r"])
        self._pars = ca.Function("step_parameters", [X, A],
                                 [ca.vertcat(q0, c, dl0, v0, A[:nm], X[xs["a"]], X[xs["s"]])])
        v_guess = 2 * v0 - v_prev
        dl_guess = (dl0 + h * v_guess if self.potential
                    else dl0 + 0.5 * h * (3 * v0 - v_prev))
        guess = ca.vertcat(2 * u_last - u_prev, dl_guess, v_guess)
        self._guess = ca.Function("step_guess", [X], [guess])

        # the outputs of a step from its solution (u, dl1, v1), shared by all solvers
        su, sdl, sv = ca.SX.sym("u", nv), ca.SX.sym("dl1", nm), ca.SX.sym("v1", nm)
        self._finish = ca.Function("step_finish", [X, A, su, sdl, sv],
                                   list(self._finish_sx(X, A, su, sdl, sv)))
        self._node = self._node_function()

        def step_function(name, u, v1):
            dl1 = self._dl_next(dl0, v0, v1)
            xn, y = self._finish_sx(X, A, u, dl1, v1)
            xn, y = ca.cse([xn, y])
            return ca.Function(name, [X, A], [xn, y], ["X", "A"], ["X_next", "Y"])

        self._step_function = step_function

    @cached_property
    def definition_key(self) -> str:
        """What defines the step functions (:func:`musclefinger.codegen.definition_key`).

        The serialised small functions they are built from (the step's residual, its
        predictor and parameters, the outputs of a step and of a node: together the model,
        the muscle set, the curves, the CC rule and the step h), the unrolled iteration
        counts, and the code of this module, which builds the steps from them. The step
        functions are not built to form it, so a cached library or serialised function
        loads without them.
        """
        parts = [f.serialize() for f in (self.residual, self._pars, self._guess,
                                         self._finish, self._node)]
        return definition_key("variational-step", *parts, self.h, self.del_iterations,
                              self.muscle_iterations, self.muscle_rule, self.smooth,
                              self.elastic, code=(__name__,))

    @cached_property
    def step(self) -> ca.Function:
        """The step function ``(X, A) -> (X_next, Y)``, built on first use.

        Kept serialised in the disk cache under :attr:`definition_key`
        (:func:`musclefinger.codegen.cached_function`), so a later integrator of the same
        definition loads it instead of building it (a compiled run loads the library and
        needs neither).
        """
        def build() -> ca.Function:
            u, v1 = self._solve(self._X, self._A, exact=False, n_del=self.del_iterations,
                                n_mus=self.muscle_iterations)
            return self._step_function("vi_step", u, v1)

        return cached_function("vi_step", self.definition_key, build)

    @cached_property
    def step_deep(self) -> ca.Function:
        """First fallback, built on first use (and kept serialised as :attr:`step`).

        Exact Newton Jacobian for the DEL equation at every one of 10 iterations, and 40
        safeguarded Newton iterations per muscle: an MX function whose iterations call
        :attr:`_iteration_functions` (the fast step's pieces), built in tens of
        milliseconds. Inlined into one SX expression and merged, as the fast step is, it
        took 2-3 s to build (it is never compiled), a cost every run with an empty cache
        paid for the one to three steps of a run that need it; evaluated, it takes about
        1 ms either way.
        """
        def build() -> ca.Function:
            lay = self.layout
            xs = lay.x_slices()
            Xm, Am = ca.MX.sym("X", lay.nx), ca.MX.sym("A", lay.na)
            u, v1 = self._solve(Xm, Am, exact=True, n_del=10, n_mus=40)
            dl1 = self._dl_next(Xm[xs["dl"]], Xm[xs["v"]], v1)
            out = self._finish(Xm, Am, u, dl1, v1)
            return ca.Function("vi_step_deep", [Xm, Am], list(out), ["X", "A"],
                               ["X_next", "Y"])

        return cached_function("vi_step_deep", self.definition_key, build)

    @cached_property
    def step_robust(self) -> ca.Function:
        """Last resort, built on first use.

        CasADi's iterating Newton rootfinder on the coupled system of the step, from the
        same predictor.
        """
        nv, nm = self.nv, self.nm
        root = ca.rootfinder("vi_newton", "newton", self.residual, {
            "abstol": 1e-13, "abstolStep": 1e-17, "max_iter": self.max_iter,
            "line_search": False, "error_on_fail": False,
        })
        Xm, Am = ca.MX.sym("X", self.layout.nx), ca.MX.sym("A", self.layout.na)
        solm = root(self._guess(Xm), self._pars(Xm, Am))
        outm = self._finish(Xm, Am, solm[:nv], solm[nv:nv + nm], solm[nv + nm:])
        return ca.Function("vi_step_robust", [Xm, Am], list(outm), ["X", "A"], ["X_next", "Y"])

    def _residual_sx(self, q0, c, dl0, v0, a1, u, dl1, v1, p_scale, a0):
        """Scaled residual of one step: DEL (eq. 8), force balance (13), trapezoid (22).

        The potential form: the DEL with the springs inside ``L_d``, the force balance at
        the interval's midpoint and ``v1 = (dl1 - dl0)/h`` (module docstring).
        """
        dm, h = self.dm, self.h
        if self.potential:
            d1 = dm.increment_sx(q0, u, h, midpoint_force=self._spring_force(dl0, dl1))[0]
            qm = dm.midpoint_sx(q0, u)
            return ca.vertcat((c + d1) / p_scale,
                              dm.midpoint_balance_sx(qm, dl0, dl1, a0, a1, h),
                              self._trapezoid(dl0, dl1, v0, v1))
        d1 = dm.increment_sx(q0, u, h)[0]
        q1 = self.sym.integrate_sx(q0, u)
        l1 = dm.muscle_lengths(q1) if self.nm else ca.SX.zeros(0)
        return ca.vertcat((c + d1) / p_scale, self._force_balance(l1, dl1, v1, a1),
                          self._trapezoid(dl0, dl1, v0, v1))

    def _force_balance(self, l1, dl1, v1, a1):
        return ca.vertcat(*[
            force_balance_residual(l1[k], dl1[k], v1[k], a1[k], m.hill, self.smooth,
                                   regularize=True)
            for k, m in enumerate(self.muscles.muscles)]) if self.nm else ca.SX.zeros(0)

    def _spring_force(self, dl0, dl1):
        """``qm -> Q_m``: the springs' generalised force at a step's midpoint (or None)."""
        if not self.nm:
            return None
        return lambda qm: self.dm.midpoint_force_sx(qm, dl0, dl1)

    def _dl_next(self, dl0, v0, v1):
        """CC elongation at the next node from the rule: eq. (22) or backward Euler.

        The potential form's CC velocity is that of the interval: ``dl0 + h v1``.
        """
        if self.muscle_rule == "backward_euler" or self.potential:
            return dl0 + self.h * v1
        return dl0 + 0.5 * self.h * (v0 + v1)

    def _trapezoid(self, dl0, dl1, v0, v1):
        if (self.muscle_rule == "backward_euler" or self.potential) and self.nm:
            return ((dl1 - dl0) / self.h - v1) / ca.DM(
                [abs(m.hill.v_max_m_s) for m in self.muscles.muscles])
        return ca.vertcat(*[
            trapezoidal_residual(dl0[k], dl1[k], v0[k], v1[k], self.h,
                                 scale_m_s=abs(m.hill.v_max_m_s))
            for k, m in enumerate(self.muscles.muscles)]) if self.nm else ca.SX.zeros(0)

    @cached_property
    def _iteration_functions(self) -> tuple[ca.Function, ca.Function,
                                            ca.Function | None, ca.Function | None]:
        """The pieces of a step's iterations, each a function of its own inputs.

        ``del_newton(u, X) -> (r, dr/du)`` and ``del_residual(u, X) -> r`` (the DEL
        equation, eq. 8, for the increment u), ``lengths(u, X)`` (the muscles' MTC lengths
        at q(n+1)), and ``muscle_newton(v, lo, hi, dx, l1, X, A)``, one safeguarded Newton
        step of every muscle's force balance (13) at the MTC lengths ``l1``. A step calls
        them: in SX they are inlined (:meth:`_solve` with SX symbols, the fast step); in
        MX they stay calls (the deep fallback, cheap to build). Without muscles the last
        two are None.

        The potential form (with muscles): ``del_newton(u, dl1, X, A)`` and
        ``del_residual(u, dl1, X, A)`` take the next CC elongations too, and the Jacobian
        is the Schur complement of the coupled system in u (dl1 following u through the
        balance); ``lengths`` are those at the midpoint and ``muscle_newton`` solves the
        midpoint balance in the interval's CC velocity.
        """
        dm, h, nm = self.dm, self.h, self.nm
        xs = self.layout.x_slices()
        X, A = self._X, self._A
        q0, p0, dl0, v0 = X[xs["q"]], X[xs["p"]], X[xs["dl"]], X[xs["v"]]
        c = p0 + 0.5 * h * X[xs["Q"]]
        us = ca.SX.sym("us", self.nv)
        if not (self.potential and nm):
            r_u = c + dm.increment_sx(q0, us, h)[0]
            jac = ca.Function("del_newton", [us, X], [r_u, ca.jacobian(r_u, us)])
            res = ca.Function("del_residual", [us, X], [r_u])
        if not nm:
            return jac, res, None, None
        vs, l1 = ca.SX.sym("vs", nm), ca.SX.sym("l1", nm)
        if self.potential:
            # the midpoint balance at the midpoint's MTC lengths l1, in the interval's CC
            # velocity vs (dl1 = dl0 + h vs), activation the mean of the two nodes'
            dl1 = dl0 + h * vs
            lengths = ca.Function("muscle_lengths_mid", [us, X],
                                  [dm.muscle_lengths(dm.midpoint_sx(q0, us))])
            g = ca.vertcat(*[
                force_balance_residual(l1[k], 0.5 * (dl0[k] + dl1[k]), vs[k],
                                       0.5 * (X[xs["a"]][k] + A[k]), m.hill, self.smooth,
                                       regularize=True)
                for k, m in enumerate(self.muscles.muscles)])
            # the DEL residual at (u, dl1) and its Jacobian in u with dl1 = dl1(u) solving
            # the balance: the Schur complement r_u - r_dl diag(g_dl)^-1 g_u, with the
            # skeleton's part exact and the springs' by their stiffness (Gauss-Newton,
            # module docstring)
            dls = ca.SX.sym("dls", nm)
            d1 = dm.increment_sx(q0, us, h, midpoint_force=self._spring_force(dl0, dls))[0]
            r_u = c + d1
            qm = dm.midpoint_sx(q0, us)
            gu = dm.midpoint_balance_sx(qm, dl0, dls, X[xs["a"]], A[:nm], h)
            jac_l = dm.muscle_symbolic.length_jacobian(qm)  # nm x nv, tangent at qm
            k_sec = ca.vertcat(*[self._sec_stiffness(m.hill, dm.muscle_lengths(qm)[k],
                                                     0.5 * (dl0[k] + dls[k]))
                                 for k, m in enumerate(self.muscles.muscles)])
            f_im = ca.DM([m.hill.f_im_n for m in self.muscles.muscles])
            g_dl = ca.diag(ca.jacobian(gu, dls))
            # springs' stiffness in series with the CC's balance: F' (1 + F' / (2 F_im g_dl))
            k_eff = k_sec * (1 + k_sec / (2 * f_im * g_dl))
            schur = ca.jacobian(c + dm.increment_sx(q0, us, h)[0], us) - 0.25 * h * ca.mtimes(
                jac_l.T, ca.mtimes(ca.diag(k_eff), jac_l))
            jac = ca.Function("del_newton", [us, dls, X, A], [r_u, schur])
            res = ca.Function("del_residual", [us, dls, X, A], [r_u])
            # the exact Schur complement, for the deep fallback (exact Newton)
            exact = ca.jacobian(r_u, us) - ca.mtimes(
                ca.jacobian(r_u, dls), ca.mtimes(ca.diag(1 / g_dl), ca.jacobian(gu, us)))
            self._exact_newton = ca.Function("del_newton_exact", [us, dls, X, A],
                                             [r_u, exact])
        else:
            lengths = ca.Function("muscle_lengths_next", [us, X],
                                  [dm.muscle_lengths(self.sym.integrate_sx(q0, us))])
            g = self._force_balance(l1, self._dl_next(dl0, v0, vs), vs, A)
        return jac, res, lengths, self._rtsafe(g, vs, l1, X, A)

    def _sec_stiffness(self, hill, l_mtc, dl_cc):
        """``dF_SEC/d(dl_SEC)`` [N/m] at the SEC elongation of ``l_mtc``, ``dl_cc`` (SX)."""
        x = ca.SX.sym("x")
        slope = ca.Function("sec_slope", [x], [ca.jacobian(sec_force(x, hill, self.smooth), x)])
        return slope(sec_elongation(l_mtc, dl_cc, hill))

    def _rtsafe(self, g, vs, l1, X, A) -> ca.Function:
        """One safeguarded Newton step of every muscle's scalar equation ``g(v) = 0``.

        ``muscle_newton(v, lo, hi, dx, l1, X, A) -> (v, lo, hi, dx)``; ``g`` decreases in
        ``v`` and each of its entries depends on its own muscle's ``v`` only.
        """
        nm = self.nm
        lo, hi = ca.SX.sym("lo", nm), ca.SX.sym("hi", nm)
        # each residual depends on its own muscle's v only: the Jacobian is diagonal
        dg = ca.diag(ca.jacobian(g, vs))
        # safeguarded Newton ("rtsafe") for the decreasing scalar residual g(v): the
        # evaluated points bracket the root (g > 0: root to the right); a Newton step that
        # leaves the bracket, goes uphill or does not halve the previous step (Newton
        # bouncing across a kink of the published curves) is replaced by bisection once
        # the bracket is closed; steps are at most |v_max| + |v| long (g is flat where f_l
        # sits on its floor and f_v is concentric)
        dx = ca.SX.sym("dx", nm)
        dmax = ca.DM([abs(m.hill.v_max_m_s) for m in self.muscles.muscles])
        pos = g > 0
        lo_n = ca.if_else(pos, vs, lo)
        hi_n = ca.if_else(pos, hi, vs)
        # steps of at most |v_max| + |v|: bounded where g is flat, yet a CC at A0 stretched
        # fast (its root tens of v_max out on the flat eccentric branch) is reached in a
        # few doublings rather than in steps of v_max
        step = dmax + ca.fabs(vs)
        cand = vs + ca.fmin(ca.fmax(-g / dg, -step), step)
        inside = ca.logic_and(ca.logic_and(cand >= lo_n, cand <= hi_n), dg < 0)
        slow = ca.fabs(2 * g) > ca.fabs(dx * dg)
        both = ca.logic_and(lo_n > -0.5 * _BIG, hi_n < 0.5 * _BIG)
        bisect = ca.logic_and(both, ca.logic_or(ca.logic_not(inside), slow))
        # a settled muscle stays (its round-off steps would look "slow" and bisect)
        done = ca.fabs(g) <= _SETTLED
        v_n = ca.if_else(done, vs, ca.if_else(bisect, 0.5 * (lo_n + hi_n), cand))
        return ca.Function("muscle_newton", [vs, lo, hi, dx, l1, X, A],
                           [v_n, lo_n, hi_n, v_n - vs])

    def _solve(self, X, A, *, exact: bool, n_del: int, n_mus: int):
        """Unrolled iterations of one step (module docstring); returns (u, v_CC(n+1)).

        ``X``, ``A``: the carried state and the controls, SX (the iteration functions are
        inlined into one straight-line expression) or MX (they stay calls).
        """
        nm = self.nm
        xs = self.layout.x_slices()
        if self.potential and nm:
            return self._solve_potential(X, A, exact=exact, n_del=n_del, n_mus=n_mus)
        jac, res, lengths, newton = self._iteration_functions
        u = 2 * X[xs["u"]] - X[xs["u_prev"]]
        if exact and self.contacts is not None:  # damped Newton (module docstring)
            for _ in range(n_del):
                r, j = jac(u, X)
                u = self._damped(u, ca.solve(j, r), lambda w: res(w, X))
        elif exact:  # Newton with a fresh Jacobian every iteration
            for _ in range(n_del):
                r, j = jac(u, X)
                u = u - ca.solve(j, r)
        else:  # one Newton step, then chord steps with its factorised Jacobian
            r, j = jac(u, X)
            solve = _lu_solver(j)
            u = u - solve(r)
            for _ in range(n_del - 1):
                u = u - solve(res(u, X))
        if not nm:
            return u, X[:0]
        l1 = lengths(u, X)
        v1 = 2 * X[xs["v"]] - X[xs["v_prev"]]
        big = _BIG * ca.DM.ones(nm)
        lo_k, hi_k, dx_k = -big, big, big
        for _ in range(n_mus):
            v1, lo_k, hi_k, dx_k = newton(v1, lo_k, hi_k, dx_k, l1, X, A)
        return u, v1

    @staticmethod
    def _damped(u, du, residual):
        """The Newton step ``u - a du`` of the fractions ``a`` = 1, 1/2, 1/4, 1/8 with the
        smallest residual norm (a step that raises it everywhere is still taken whole, so
        a point at round-off stays)."""
        best = u - du
        first = ca.norm_2(residual(best))
        best_norm = ca.if_else(ca.logic_not(first == first), ca.inf, first)  # NaN: any
        for a in _DAMPING:
            cand = u - a * du
            norm = ca.norm_2(residual(cand))
            better = norm < best_norm
            best = ca.if_else(better, cand, best)
            best_norm = ca.if_else(better, norm, best_norm)
        return best

    def _solve_potential(self, X, A, *, exact: bool, n_del: int, n_mus: int):
        """Unrolled iterations of one step of the potential form; returns (u, v_CC).

        Newton in u on the DEL equation with the CC elongations following u: each
        iteration first solves every muscle's midpoint balance at the midpoint's MTC
        lengths (``n_mus`` safeguarded Newton steps in the interval's CC velocity, from the
        last iterate), then takes a step with the Schur complement of the coupled
        Jacobian (fresh every iteration with ``exact``, else factorised once and reused);
        after the last, the balance is solved once more at the final u.
        """
        nm, h = self.nm, self.h
        xs = self.layout.x_slices()
        jac, res, lengths, newton = self._iteration_functions
        dl0 = X[xs["dl"]]
        u = 2 * X[xs["u"]] - X[xs["u_prev"]]
        v1 = 2 * X[xs["v"]] - X[xs["v_prev"]]
        big = _BIG * ca.DM.ones(nm)

        def balance(u, v1):
            l_mid = lengths(u, X)
            lo_k, hi_k, dx_k = -big, big, big
            for _ in range(n_mus):
                v1, lo_k, hi_k, dx_k = newton(v1, lo_k, hi_k, dx_k, l_mid, X, A)
            return v1

        solve = None
        for _ in range(n_del):
            v1 = balance(u, v1)
            dl1 = dl0 + h * v1
            if exact:  # the exact Jacobian (the fast step's is Gauss-Newton in the springs)
                r, j = self._exact_newton(u, dl1, X, A)
                if self.contacts is not None:  # damped, as in the forcing form
                    u = self._damped(u, ca.solve(j, r),
                                     lambda w, dl1=dl1: res(w, dl1, X, A))
                else:
                    u = u - ca.solve(j, r)
            elif solve is None:
                r, j = jac(u, dl1, X, A)
                solve = _lu_solver(j)
                u = u - solve(r)
            else:
                u = u - solve(res(u, dl1, X, A))
        return u, balance(u, v1)

    def _finish_sx(self, X, A, u, dl1, v1):
        """Next state and per-step outputs Y (module docstring) from a step's solution."""
        dm, sym, h = self.dm, self.sym, self.h
        xs = self.layout.x_slices()
        q0, p0, dl0, v0 = X[xs["q"]], X[xs["p"]], X[xs["dl"]], X[xs["v"]]
        q_f0 = X[xs["Q"]]
        c = p0 + 0.5 * h * q_f0
        pot = self.potential and self.nm
        d1, d2, qm, _ = dm.increment_sx(q0, u, h, midpoint_force=(
            self._spring_force(dl0, dl1) if pot else None))
        q1 = sym.integrate_sx(q0, u)
        l1, f1, q_f1 = dm.muscle_state_sx(q1, dl1)
        # the generalised force at n+1: muscles (the forcing form's), joint torques and
        # wrenches on frames
        if pot:
            q_f1 = ca.SX.zeros(self.nv)
        q_f1 = q_f1 + A[self.nm:self.nm + self.nv]
        for k, frame in enumerate(self.wrench_frames):
            w = A[self.nm + self.nv + 6 * k:self.nm + self.nv + 6 * (k + 1)]
            q_f1 = q_f1 + wrench_generalized_force_sx(self.sym, q1, frame, w)
        p1 = d2 + 0.5 * h * q_f1
        if pot:
            balance = dm.midpoint_balance_sx(qm, dl0, dl1, X[xs["a"]], A[:self.nm], h)
        else:
            balance = self._force_balance(l1, dl1, v1, A)
        res = ca.vertcat((c + d1) / X[xs["s"]], balance, self._trapezoid(dl0, dl1, v0, v1))
        # the largest residual, and their sum: NaN if any is (max may drop a NaN)
        rmax, rsum = ca.mmax(ca.fabs(res)), ca.sum1(ca.fabs(res))
        x_next = ca.vertcat(q1, p1, dl1, v1, u, X[xs["u"]], q_f1, v0, A[:self.nm],
                            X[xs["s"]])
        node = self._node_sx(q1, p1, l1, f1, dl1)
        # work of the applied forces: trapezoidal muscle/torque/wrench forces and the
        # discrete damping forces, (f-_n + f+_n)/h . u = -u^T C u / h (passive damping);
        # in the potential form the muscles' is the CC's
        f_damp = dm.damping_force_sx(u)
        d_work = 0.5 * ca.dot(q_f0 + q_f1, u) + 2 * ca.dot(f_damp, u) / h
        q_c = None
        if dm.contact_force is not None:  # the contacts' work and impulse at the midpoint
            q_c = dm.contact_force_sx(q0, u, h)
            d_work = d_work + ca.dot(q_c, u)
        if pot:
            d_work = d_work + dm.cc_work_sx(qm, dl0, dl1)
        parts = [rmax, rsum, node, d_work]
        if self.layout.mom:
            d_imp = (h * dm.gravity_moment(qm)
                     + 0.5 * h * (dm.angular_momentum(q0, q_f0) + dm.angular_momentum(q1, q_f1))
                     + dm.angular_momentum(q0, f_damp) + dm.angular_momentum(q1, f_damp))
            if q_c is not None:
                d_imp = d_imp + h * dm.angular_momentum(qm, q_c)
            if pot:
                d_imp = d_imp + h * dm.muscle_moment(qm, 0.5 * (dl0 + dl1))
            parts.append(d_imp)
        return x_next, ca.vertcat(*parts)

    def _node_sx(self, q, p, l_mtc, f_mtc, dl):
        """Per-node outputs: v = M^-1 p, T, V, fingertip, angular momentum, l_MTC, F_MTC.

        V includes the springs' energy in the potential form.
        """
        sym = self.sym
        mass = self.dm.lagrangian_gradient(q, ca.DM.zeros(self.nv))[2]
        vel = _ldl_solver(mass)(p)
        pot = self.dm.potential_energy(q)
        if self.potential and self.nm:
            pot = pot + self.dm.elastic_energy_sx(q, dl)
        parts = [vel, 0.5 * ca.dot(p, vel), pot]
        if self.layout.tip:
            parts.append(sym.frame_position_sx(q, self._tip_frame))
        if self.layout.mom:
            parts.append(self.dm.angular_momentum(q, p))
        return ca.vertcat(*parts, l_mtc, f_mtc)

    def _node_function(self) -> ca.Function:
        q, p = ca.SX.sym("q", self.nq), ca.SX.sym("p", self.nv)
        dl = ca.SX.sym("dl", self.nm)
        l_mtc, f_mtc, q_f = self.dm.muscle_state_sx(q, dl)
        if self.potential:  # no nodal muscle force: the springs are in L_d
            q_f = ca.SX.zeros(self.nv)
        return ca.Function("vi_node", [q, p, dl], [self._node_sx(q, p, l_mtc, f_mtc, dl), q_f])

    # ----------------------------------------------------------------------------------
    def _step_fn(self, compiled: bool) -> ca.Function:
        if not compiled:
            return self.step
        if self._compiled_step is None:
            t = time.perf_counter()
            fn = load_compiled("vi_step", self.definition_key)
            if fn is None:
                fn = compiled_function(self.step, key=self.definition_key)
            self.compile_time_s = time.perf_counter() - t
            if fn is None:
                self.compile = False
                return self.step
            self._compiled_step = fn
        return self._compiled_step

    def _chunk_fn(self, n: int, compiled: bool) -> ca.Function:
        key = (n, compiled)
        if key not in self._chunks:
            self._chunks[key] = self._step_fn(compiled).mapaccum("vi_chunk", n, [0], [0])
        return self._chunks[key]

    def uses_compiled(self, n_steps: int) -> bool:
        """Whether a run of ``n_steps`` steps runs the compiled step function."""
        if self.compile is False:
            return False
        if not has_compiler():
            if self.compile is True:
                warnings.warn("compile=True but no C compiler was found; using CasADi's "
                              "virtual machine", RuntimeWarning, stacklevel=3)
            return False
        if self.compile is True or self._compiled_step is not None:
            return True
        if n_steps > self.compile_threshold:
            return True
        if not self._cache_checked:  # a compiled copy on disk costs nothing to load
            self._cache_checked = True
            self._compiled_step = load_compiled("vi_step", self.definition_key)
        return self._compiled_step is not None
