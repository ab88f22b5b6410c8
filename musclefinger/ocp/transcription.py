"""DMOCC transcription: a :class:`~.problem.Problem` as a sparse NLP (paper section 6).

The constraints are the equations of the forward variational integrator, from the same
:class:`~musclefinger.dynamics.discrete.DiscreteMechanics` (discrete Lagrangian, forces and
muscle model), so the optimum is a trajectory of the discrete forced mechanics.

Decision variables, node by node (``w_n``, each scaled to order one):

* ``d_n`` (nv): the configuration on the Lie group, ``q_n = integrate(r_n, d_n)`` in a
  local chart about a reference ``r_n`` (the initial guess), so every iterate is on the
  group and quaternions stay unit to round-off; ``d_0 = 0`` with ``r_0`` the start;
* per muscle: the SEC elongation ``dl_SEC / 1 mm`` (the CC elongation follows from eq. 20,
  ``dl_CC = l_MTC(q) - dl_SEC - l_m``; with the SEC elongation as the variable the muscle
  force depends on that variable alone), the CC velocity ``v_CC / |v_max|`` and the
  activation ``A in [A0, 1]``;
* per actuated degree of freedom: the torque over its larger bound;
* with ``TranscriptionOptions(momenta=True)`` (and with the default ``"auto"`` above
  :data:`~.problem.AUTO_MOMENTA_NODES` nodes; :attr:`Transcription.momenta` is the form
  resolved for the horizon): the discrete momentum ``p_n / P`` (nv), P
  the momentum scale (:meth:`Transcription._momentum_unit`);
* with ``MuscleOptions(activation_dynamics=True)``, last: per muscle the excitation
  ``e in [A0, 1]``, the control the activation follows (:mod:`.excitation`).

The references ``r_n`` and the step h are parameters of the NLP, not constants, so one
built NLP serves every guess, warm start and step.

Constraints (stage functions of one to three consecutive nodes, mapped over the horizon):

* start: the discrete Legendre transform ``p-_0 = -D1 L_d(q_0, q_1) - h/2 (Q_0 + tau_0)``
  equals ``M(q_0) v(0)`` (zero at rest);
* the forced discrete Euler-Lagrange equations (eq. 8) at every interior node,
  ``D2 L_d(q_{n-1}, q_n) + D1 L_d(q_n, q_{n+1}) + h (Q_n + tau_n) = 0``, with the trapezoidal
  discrete forces ``f-_n = f+_n = h/2 (Q_n + tau_n)`` (eq. 6) of muscles and actuators;
* the muscle force balance (13) at every node and the trapezoidal rule (22) on every
  interval, the muscle starting isometric (``v_CC(0) = 0``); activations changing no faster
  than eq. (14) allows (optional); with activation dynamics, their step on every interval
  and the start at rest, ``a_0 = e_0`` (:mod:`.excitation`);
* the terms of the problem: frame targets at the final node, final rest ``p+_N = 0``, a
  final configuration, joint bounds and frame path bounds at every node after the first.

With the momenta as variables the start, eq. (8) and the final rest are written as first
differences instead: on every step the left discrete Legendre transform
``p_n = -D1 L_d(q_n, q_{n+1}) - h/2 (Q_n + tau_n)`` (rows scaled by P) and the momentum
balance ``p_{n+1} - p_n = D1 L_d + D2 L_d + h/2 (Q_n + tau_n + Q_{n+1} + tau_{n+1})``
(scaled by ``h tau_scale``), whose difference at each interior node is eq. (8); the start
momentum and final rest are bounds on ``p_0`` and ``p_N``. ``D1 L_d + D2 L_d`` has no
``1/h`` term (the kinetic parts ``-M v`` and ``+M v`` cancel), so neither family mixes the
large kinematic entries (``M / (h P)``) with the small forces; the constraint Jacobian's
condition number then grows as N instead of N^2 (``tests/ocp/test_momenta.py``). Written as
the two Legendre transforms of each step, both with the kinetic term, it would grow as N^2
again.

Scaling: the DEL rows by ``h tau_scale`` (:func:`ocp_force_scale`), the muscle rows
by F_im and |v_max|, frame positions by a length of the model (1 % of the frame's reach,
at least 1 mm), so that constraint violations and multipliers are of order one.

The derivatives IPOPT needs are assembled from per-stage sparse Jacobians and Hessians
(:mod:`.assembly`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
import pinocchio as pin

from ..contact.geometry import ContactSet
from ..dynamics.discrete import DiscreteMechanics
from ..dynamics.scales import generalized_force_scale
from ..dynamics.variational import VariationalIntegrator
from ..errors import OCPError
from ..joints import ONE_DOF_KINDS, JointKind, joint_kind
from ..muscles.cc_state import force_balance_residual, trapezoidal_residual
from ..muscles.hill import sec_force
from ..symbolic import SymbolicModel
from .excitation import add_activation_dynamics
from .objectives import Node, Scales, Window, get_objective
from .problem import (
    ContactHold,
    FinalConfiguration,
    FramePathBounds,
    FrameTarget,
    JointBounds,
    Problem,
    check_against_model,
)

__all__ = ["Transcription", "Block", "Part", "ocp_force_scale", "SEC_SCALE_M"]

#: Scale of the SEC elongation variable [m] (the SEC works over about 1 mm).
SEC_SCALE_M = 1e-3


def ocp_force_scale(model, muscles, torque_bounds: np.ndarray | None = None) -> float:
    """The generalised-force scale of a problem [N m]: the model's and its actuators'.

    :func:`musclefinger.dynamics.scales.generalized_force_scale` (gravity and the muscles'
    reach at the neutral posture) plus the largest torque bound; 1 N m when all are zero.
    The DEL rows are divided by ``h`` times this scale, as the integrator's residuals.
    """
    total = generalized_force_scale(model, muscles)
    if torque_bounds is not None and np.size(torque_bounds):
        total += float(np.max(np.abs(torque_bounds)))
    return total if total > 0 and math.isfinite(total) else 1.0


@dataclass(frozen=True)
class Part:
    """One term of a constraint family's rows, a function of fewer consecutive nodes.

    ``fn(w_0, ..., w_{span-1}, r_0, ..., r_{span-1}, h)`` (node symbols local to the part)
    gives ``m`` rows; within a stage of its family the part starts at node ``offset``.
    """

    offset: int
    span: int
    fn: ca.Function


@dataclass(frozen=True)
class Block:
    """A family of constraint rows: one stage function mapped over consecutive nodes.

    ``fn(w_first, ..., w_first+span-1, r_first, ..., r_first+span-1, h)`` gives ``m`` rows
    for each of ``count`` stages starting at node ``first``; rows ``row0 ..``.

    ``term``: the rows of a problem term (target, path bounds, final configuration or
    rest, joint bounds), not of the discrete dynamics.

    ``over_horizon``: the family is mapped over the horizon (its count grows with the
    nodes), so :mod:`.assembly` sums its multiplier-weighted Hessian with those of the
    other such families, node window by node window. ``parts``: the rows as a sum of
    terms of fewer nodes (:class:`Part`), mathematically the same function as ``fn``
    (equal to round-off) and cheaper to differentiate: the Jacobian and Hessian are taken
    of them, the values are ``fn``'s (empty: ``fn`` itself, one part of ``span`` nodes).
    """

    name: str
    fn: ca.Function
    first: int
    span: int
    count: int
    row0: int
    m: int
    lower: np.ndarray
    upper: np.ndarray
    linear: bool = False
    over_horizon: bool = False
    parts: tuple[Part, ...] = ()
    term: bool = False

    def hessian_parts(self) -> tuple[Part, ...]:
        """The terms whose second derivatives make the family's (``fn`` if none)."""
        return self.parts or (Part(0, self.span, self.fn),)


class Transcription:
    """The NLP of one problem on one model and muscle set, built once.

    Attributes
    ----------
    nw:
        Variables per node; the NLP has ``nw (N + 1)`` variables, ordered node by node.
    blocks:
        The constraint families (:class:`Block`), in row order.
    layout:
        Slices of a node's variables: ``d``, ``sec``, ``vcc``, ``act``, ``tau``, ``p``
        (the momenta, empty unless ``momenta``) and ``exc`` (the excitations, empty
        unless ``activation_dynamics``).
    ne:
        Excitation variables per node: the number of muscles with
        ``MuscleOptions.activation_dynamics``, else 0.
    momenta:
        Whether the discrete momenta are variables: the problem's
        ``TranscriptionOptions.momenta`` resolved for its horizon (a bool, never
        ``"auto"``; :meth:`~.problem.TranscriptionOptions.uses_momenta`).
    momentum_unit:
        The momentum variables' unit P [N m s] (:meth:`_momentum_unit`; 1 without them;
        not the verification's ``momentum_scale``, which is ``h tau_scale``).
    """

    def __init__(self, problem: Problem, model, muscles, *, sym=None) -> None:
        nm = len(muscles) if muscles is not None else 0
        check_against_model(problem, model, muscles if nm else None)
        self.problem, self.model = problem, model
        self.muscles = muscles if nm else None
        self.sym = sym or SymbolicModel(model.pin)
        #: the problem's contact pairs on the model (None without)
        self.contacts = ContactSet(model, problem.contacts) if problem.contacts else None
        self.dm = DiscreteMechanics(self.sym, self.muscles, smooth=problem.muscle.smooth,
                                    contacts=self.contacts)
        self.nq, self.nv, self.nm = model.nq, model.nv, nm
        self.N = problem.horizon.nodes - 1
        self.h = problem.horizon.dt_s
        self._actuators()
        self.tau_scale = ocp_force_scale(model, self.muscles, self.tau_unit)
        hills = [m.hill for m in self.muscles.muscles] if nm else []
        self.v_max = np.array([p.v_max_m_s for p in hills])
        self.v_scale = np.abs(self.v_max)
        self.a0 = np.array([p.a0 for p in hills])
        self.l_m = np.array([p.l_m_m for p in hills])
        self.f_im = np.array([p.f_im_n for p in hills])
        self.pcsa = np.array([p.pcsa_m2 for p in hills])
        self.tau_s = np.array([p.tau_s for p in hills])
        nv, nu = self.nv, self.nu
        #: the muscles' elastic elements as springs in L_d (MuscleOptions.elastic)
        self.potential = problem.muscle.elastic == "potential" and nm > 0
        self.momenta = problem.transcription.uses_momenta(problem.horizon.nodes)
        npv = nv if self.momenta else 0
        base = nv + 3 * nm + nu
        self.ne = nm if problem.muscle.activation_dynamics else 0
        self.layout = {"d": slice(0, nv), "sec": slice(nv, nv + nm),
                       "vcc": slice(nv + nm, nv + 2 * nm), "act": slice(nv + 2 * nm, nv + 3 * nm),
                       "tau": slice(nv + 3 * nm, base), "p": slice(base, base + npv),
                       "exc": slice(base + npv, base + npv + self.ne)}
        self.nw = base + npv + self.ne
        self.q_start = self._start_configuration()
        self.momentum_unit = self._momentum_unit() if self.momenta else 1.0
        self._integrators: dict = {}
        self._mechanics: dict[bool, DiscreteMechanics] = {self.dm.smooth: self.dm}
        self._symbols()
        self.blocks = self._blocks()
        self.ng = sum(b.m * b.count for b in self.blocks)
        self._objective()

    # ----------------------------------------------------------------------------------
    def _actuators(self) -> None:
        mdl = self.model.pin
        dofs, lo, hi = [], [], []
        for act in self.problem.torques:
            jid = self.model.joint_id(act.joint)
            j = mdl.joints[jid]
            a, b = act.bounds(j.nv)
            dofs.extend(range(j.idx_v, j.idx_v + j.nv))
            lo.extend(a)
            hi.extend(b)
        self.actuated_dofs = np.array(dofs, dtype=int)
        self.nu = len(dofs)
        self.tau_lower, self.tau_upper = np.array(lo), np.array(hi)
        self.tau_unit = np.maximum(np.abs(self.tau_lower), np.abs(self.tau_upper)) \
            if self.nu else np.zeros(0)
        self.tau_unit = np.where(self.tau_unit > 0, self.tau_unit, 1.0)
        sel = np.zeros((self.nv, self.nu))
        sel[self.actuated_dofs, np.arange(self.nu)] = 1.0
        self.selection = sel

    def _momentum_unit(self) -> float:
        """Unit of the discrete momentum variables [N m s]: ``sqrt(I tau_scale)``.

        ``I`` is the largest eigenvalue of the mass matrix at the start and ``tau_scale``
        the generalised-force scale (:func:`ocp_force_scale`): the momentum of the model
        turning through one radian in its own time ``sqrt(I / tau_scale)``. Independent of
        the step, so that one built NLP serves every step.
        """
        mdl = self.model.pin
        mass = pin.crba(mdl, mdl.createData(), self.q_start)
        mass = np.triu(mass) + np.triu(mass, 1).T
        inertia = float(np.max(np.linalg.eigvalsh(mass))) if mass.size else 0.0
        scale = math.sqrt(max(inertia, 0.0) * self.tau_scale)
        return scale if scale > 0 and math.isfinite(scale) else 1.0

    def _start_configuration(self) -> np.ndarray:
        st = self.problem.start
        if st.configuration is None:
            return self.model.neutral()
        q = np.asarray(st.configuration, dtype=float)
        if not pin.isNormalized(self.model.pin, q, 1e-9):
            raise OCPError("the start configuration is not on the configuration group (a "
                           "quaternion is not of unit norm)", file=self.problem.source,
                           field="start.configuration", value=list(q),
                           valid="unit quaternions for spherical and free-flyer joints")
        return q

    def length_scale(self, frame: str) -> float:
        """Scale of a frame's position rows [m]: 1 % of its reach, at least 1 mm."""
        mdl = self.model.pin
        data = mdl.createData()
        q = self.model.neutral()
        pin.framesForwardKinematics(mdl, data, q)
        fid = self.model.frame_id(frame)
        parent = mdl.frames[fid].parentJoint
        root = parent
        while root and mdl.parents[root] != 0:
            root = mdl.parents[root]
        origin = data.oMi[root].translation if root else np.zeros(3)
        reach = float(np.linalg.norm(data.oMf[fid].translation - origin))
        return max(1e-3, 0.01 * reach)

    # ----------------------------------------------------------------------------------
    def _symbols(self) -> None:
        """Node symbols and the node unpacking shared by every stage function."""
        self.h_sym = ca.SX.sym("h")
        self._w = [ca.SX.sym(f"w{a}", self.nw) for a in range(3)]
        self._r = [ca.SX.sym(f"r{a}", self.nq) for a in range(3)]
        self._nodes = [self._unpack(w, r) for w, r in zip(self._w, self._r, strict=True)]

    def _unpack(self, w, r) -> dict[str, Any]:
        lay, dm = self.layout, self.dm
        q = self.sym.integrate(r, w[lay["d"]])
        out = {"q": q, "act": w[lay["act"]],
               "tau": ca.DM(self.tau_unit) * w[lay["tau"]] if self.nu else ca.SX.zeros(0)}
        if self.nm:
            dl_sec = SEC_SCALE_M * w[lay["sec"]]
            hills = [m.hill for m in self.muscles.muscles]
            smooth = self.problem.muscle.smooth
            force = ca.vertcat(*[sec_force(dl_sec[k], p, smooth) for k, p in enumerate(hills)])
            l_mtc = dm.muscle_lengths(q)
            out.update(dl_sec=dl_sec, force=force, l_mtc=l_mtc,
                       dl_cc=l_mtc - dl_sec - ca.DM(self.l_m),
                       vcc=ca.DM(self.v_scale) * w[lay["vcc"]])
            out["Q"] = dm.muscle_force_map(q, force)
        else:
            out.update(dl_sec=ca.SX.zeros(0), force=ca.SX.zeros(0), l_mtc=ca.SX.zeros(0),
                       dl_cc=ca.SX.zeros(0), vcc=ca.SX.zeros(0), Q=ca.SX.zeros(self.nv))
        out["p"] = self.momentum_unit * w[lay["p"]]
        out["exc"] = w[lay["exc"]]
        # Q: the nodal generalised force of the discrete forcing (eq. 6), the muscles'
        # (forcing form only) and the actuators'; Q_joint: muscles' and actuators' at the
        # node, whatever the form (what the objectives see)
        out["Q_joint"] = out["Q"]
        if self.potential:
            out["Q"] = ca.SX.zeros(self.nv)
        if self.nu:
            gen = ca.mtimes(ca.DM(self.selection), out["tau"])
            out["Q"] = out["Q"] + gen
            out["Q_joint"] = out["Q_joint"] + gen
        return out

    def _stage(self, name: str, span: int, expr) -> ca.Function:
        return ca.Function(name, [*self._w[:span], *self._r[:span], self.h_sym], [expr])

    def _blocks(self) -> list[Block]:
        p, dm, h, N = self.problem, self.dm, self.h_sym, self.N
        a, b, c = self._nodes
        ps = h * self.tau_scale
        rows: list[Block] = []

        def add(name, span, expr, count, first, lo, hi, linear=False, over_horizon=False,
                parts=(), term=False):
            fn = self._stage(name, span, expr)
            m = fn.size1_out(0)
            lo = np.broadcast_to(np.asarray(lo, dtype=float), (m,)).copy()
            hi = np.broadcast_to(np.asarray(hi, dtype=float), (m,)).copy()
            row0 = sum(x.m * x.count for x in rows)
            parts = tuple(Part(o, s, self._stage(f"{name}_part{k}", s, e))
                          for k, (o, s, e) in enumerate(parts))
            rows.append(Block(name, fn, first, span, count, row0, m, lo, hi, linear,
                              over_horizon, parts, term))

        # start: p-_0 = M(q_0) v(0)
        p_start = np.zeros(self.nv)
        if p.start.velocity is not None:
            mdl = self.model.pin
            mass = pin.crba(mdl, mdl.createData(), self.q_start)
            mass = np.triu(mass) + np.triu(mass, 1).T
            p_start = mass @ np.asarray(p.start.velocity)
        self.p_start = p_start
        d1_step, d2_step = self._slot_derivatives(a, b)
        if self.potential:  # the literal forms are the increment forms with the springs
            d1_lit, d2_lit = d1_step, d2_step
        else:
            d1_lit, d2_lit = dm.d1(a["q"], b["q"], h), dm.d2(a["q"], b["q"], h)
        if self.momenta:
            # per step, its left discrete Legendre transform p_n = p-_n (the kinematic
            # rows, by the momentum scale) and the momentum balance p_{n+1} - p_n =
            # D1 L_d + D2 L_d + h/2 (Q_n + Q_{n+1}) (the right transform minus the left,
            # by h tau_scale as the DEL rows): with p_{n+1} = p+_{n+1} so implied, eq. 8
            # holds at every interior node. D1 L_d + D2 L_d has no 1/h term, so neither
            # family mixes a large kinematic term with the small forces (module docstring);
            # the start and final rest are bounds on p_0 and p_N
            pm = self.momentum_unit
            leg = (a["p"] + d1_lit + 0.5 * h * a["Q"]) / pm
            add("legendre", 2, leg, N, 0, 0.0, 0.0, over_horizon=True,
                parts=((0, 2, (a["p"] + d1_step) / pm), (0, 1, 0.5 * h * a["Q"] / pm)))
            bal = (b["p"] - a["p"] - d1_lit - d2_lit - 0.5 * h * (a["Q"] + b["Q"])) / ps
            add("momentum_balance", 2, bal, N, 0, 0.0, 0.0, over_horizon=True,
                parts=((0, 2, (b["p"] - a["p"] - d1_step - d2_step) / ps),
                       (0, 1, -0.5 * h * a["Q"] / ps), (1, 1, -0.5 * h * a["Q"] / ps)))
        else:
            p0 = -d1_lit - 0.5 * h * a["Q"]
            add("start_momentum", 2, p0 / ps, 1, 0, p_start / (self.h * self.tau_scale),
                p_start / (self.h * self.tau_scale))
            if self.potential:
                r8 = d2_step + self._slot_derivatives(b, c)[0] + h * b["Q"]
            else:
                r8 = dm.d2(a["q"], b["q"], h) + dm.d1(b["q"], c["q"], h) + h * b["Q"]
            # its derivatives from three terms: the slot derivatives of one step (in
            # the parts' local nodes 0, 1), D2 L_d of the step into the node and D1 L_d of
            # the step out of it, summed by the assembly with the other stages' over each
            # step, and the muscles' generalised force at the node (with the other node
            # terms)
            add("del", 3, r8 / ps, N - 1, 0, 0.0, 0.0, over_horizon=True,
                parts=((0, 2, d2_step / ps), (1, 2, d1_step / ps),
                       (1, 1, h * a["Q"] / ps)))
        if self.nm:
            hills = [m.hill for m in self.muscles.muscles]
            smooth = p.muscle.smooth
            vs = ca.DM(self.v_scale)
            if p.muscle.rule == "trapezoid" and not self.potential:
                tr = ca.vertcat(*[trapezoidal_residual(a["dl_cc"][k], b["dl_cc"][k],
                                                       a["vcc"][k], b["vcc"][k], h,
                                                       scale_m_s=self.v_scale[k])
                                  for k in range(self.nm)])
                v_weights = (0.5, 0.5)
            else:  # backward Euler: (dl1 - dl0) / h = v1
                tr = ((b["dl_cc"] - a["dl_cc"]) / h - b["vcc"]) / vs
                v_weights = (0.0, 1.0)
            # both rules are linear in dl_CC and v_CC: a term of each node
            # ((dl1 - dl0)/h - c0 v0 - c1 v1) / |v_max|, in the parts' local node 0
            ends = ((0, (-a["dl_cc"] / h - v_weights[0] * a["vcc"]) / vs),
                    (1, (a["dl_cc"] / h - v_weights[1] * a["vcc"]) / vs))
            add("trapezoid", 2, tr, N, 0, 0.0, 0.0, over_horizon=True,
                parts=tuple((o, 1, e) for o, e in ends))
            fb = ca.vertcat(*[force_balance_residual(a["l_mtc"][k], a["dl_cc"][k], a["vcc"][k],
                                                     a["act"][k], hp, smooth, regularize=True)
                              for k, hp in enumerate(hills)])
            if self.potential:
                # the start isometric (v_CC(0) = 0, a bound), then the balance at every
                # interval's midpoint with the interval's CC velocity v_CC(n+1)
                add("force_balance", 1, fb, 1, 0, 0.0, 0.0)
                qm = self.sym.interpolate(a["q"], b["q"], 0.5)
                fbm = dm.midpoint_balance_sx(qm, a["dl_cc"], b["dl_cc"], a["act"], b["act"],
                                             h, velocity=b["vcc"])
                add("midpoint_balance", 2, fbm, N, 0, 0.0, 0.0, over_horizon=True)
            else:
                add("force_balance", 1, fb, N + 1, 0, 0.0, 0.0, over_horizon=True)
            if p.muscle.rate_limit:
                # |A(n+1) - A(n)| tau / h <= 1: scaled so that the slack of a constant
                # activation is 1 (unscaled, a slack of h/tau ~ 3e-3 makes IPOPT's barrier
                # term dominate the objective by orders of magnitude)
                lay = self.layout["act"]
                rate = (self._w[1][lay] - self._w[0][lay]) * ca.DM(self.tau_s) / h
                add("activation_rate", 2, rate, N, 0, -1.0, 1.0, linear=True,
                    over_horizon=True)
            if self.ne:
                add_activation_dynamics(self, add, a, b)
        if p.final_rest and not self.momenta:
            pn = d2_lit + 0.5 * h * b["Q"]
            add("final_rest", 2, pn / ps, 1, N - 1, 0.0, 0.0, term=True)
        for k, t in enumerate(p.terms_of(FrameTarget)):
            scale = self.length_scale(t.frame)
            pos = self.sym.frame_position(t.frame)(a["q"])
            expr = ca.vertcat(*[pos[i] for i in t.indices]) / scale
            add(f"target_{k}_{t.frame}", 1, expr, 1, N, np.array(t.lower_m) / scale,
                np.array(t.upper_m) / scale, term=True)
        for k, t in enumerate(p.terms_of(FramePathBounds)):
            scale = self.length_scale(t.frame)
            pos = self.sym.frame_position(t.frame)(a["q"])
            expr = ca.vertcat(*[pos[i] for i in t.indices]) / scale
            first = self._first(t)
            add(f"path_{k}_{t.frame}", 1, expr, N + 1 - first, first,
                np.array(t.lower_m) / scale, np.array(t.upper_m) / scale, over_horizon=True,
                term=True)
        for k, t in enumerate(p.terms_of(ContactHold)):
            add(f"hold_{k}", 2, self._hold_rows(t, a["q"], b["q"], h), N + 1 - self._first(t),
                self._first(t) - 1, [t.min_normal_force_n, -np.inf], [np.inf, 0.0],
                over_horizon=True, term=True)
        for t in p.terms_of(FinalConfiguration):
            expr, idx = self._final_configuration(t, a["q"])
            tol = t.tolerance
            add("final_configuration", 1, expr, 1, N, -tol * np.ones(idx), tol * np.ones(idx),
                term=True)
        bounds = p.terms_of(JointBounds)
        #: ``q -> the bounded joint angles`` (None without joint bounds), their joints
        self.angle_function, self.bounded_joints = None, []
        if bounds:
            f, lo, hi, names = self._joint_angles(bounds[0])
            if names:
                self.angle_function, self.bounded_joints = f, names
                add("joint_bounds", 1, f(a["q"]), N, 1, lo, hi, over_horizon=True, term=True)
        return rows

    def _first(self, term) -> int:
        """The first node at or after a term's ``from_s`` (at least node 1)."""
        return max(1, math.ceil(term.from_s / self.h - 1e-9))

    def _hold_rows(self, t, q0, q1, h):
        """A :class:`~.problem.ContactHold`'s rows at the step ``q0 -> q1``: the normal force
        [N] at the midpoint with the step's velocity, and ``|F_f|^2 - ((1 - m) mu_s F_n)^2``
        scaled by the normal force's bound (or 1 N)."""
        k = self.contacts.names.index(t.pair)
        qm = self.sym.interpolate(q0, q1, 0.5)
        rep = self.contacts.generalized_force_sx(self.sym, qm, self.sym.difference(q0, q1) / h)[1]
        f_n, f_f = rep[2, k], rep[3:6, k]
        cone = (1.0 - t.friction_margin) * self.contacts.pairs[k].parameters.static_friction
        unit = max(t.min_normal_force_n, 1.0)
        return ca.vertcat(f_n, (ca.dot(f_f, f_f) - (cone * f_n) ** 2) / unit**2)

    def _slot_derivatives(self, a, b):
        """``(D1, D2)`` of ``L_d(q0, q1)`` (with the step's damping forces) to differentiate.

        ``a``, ``b``: the two nodes (:meth:`_unpack`). The same functions as ``dm.d1`` and
        ``dm.d2``, in the increment form
        (:attr:`~musclefinger.dynamics.discrete.DiscreteMechanics.d12_increment` at
        ``u = difference(q0, q1)``, ``|u| <= pi`` per spherical joint) where the model's
        joints have it: one kinematic pass at the midpoint for both, whose second
        derivatives cost less than half of the literal forms' (module :mod:`.assembly`).
        In the potential form, those of ``L_d`` with the muscles' springs
        (``dm.elastic["d12"]``, also in the increment form where the joints have it).
        """
        dm, h = self.dm, self.h_sym
        q0, q1 = a["q"], b["q"]
        if self.potential:
            return dm.elastic["d12"](q0, q1, a["dl_cc"], b["dl_cc"], h)
        if dm.increment_form:
            return dm.d12_increment(q0, self.sym.difference(q0, q1), h)
        return dm.d1(q0, q1, h), dm.d2(q0, q1, h)

    def _final_configuration(self, t: FinalConfiguration, q):
        target = np.asarray(t.configuration, dtype=float)
        if not pin.isNormalized(self.model.pin, target, 1e-9):
            raise OCPError("the final configuration is not on the configuration group",
                           file=self.problem.source, field="final.configuration",
                           value=list(target), valid="unit quaternions")
        diff = self.sym.difference(ca.DM(target), q)
        if t.joints is None:
            return diff, self.nv
        idx = []
        for name in t.joints:
            sl = self.model.joint_tangent_slices()[name]
            idx.extend(range(sl.start, sl.stop))
        return ca.vertcat(*[diff[i] for i in idx]), len(idx)

    def _joint_angles(self, jb: JointBounds):
        """(function q -> bounded angles, lower, upper, joint names)."""
        q = ca.SX.sym("q", self.nq)
        mdl = self.model.pin
        bounds: dict[str, tuple[float, float]] = {}
        if jb.source == "model":
            for i in range(1, mdl.njoints):
                j = mdl.joints[i]
                if joint_kind(j) in ONE_DOF_KINDS:  # revolute (bounded) and prismatic
                    lo_i = float(mdl.lowerPositionLimit[j.idx_q])
                    hi_i = float(mdl.upperPositionLimit[j.idx_q])
                    if math.isfinite(lo_i) and math.isfinite(hi_i) and lo_i < hi_i \
                            and abs(lo_i) < 1e10 and abs(hi_i) < 1e10:
                        bounds[mdl.names[i]] = (lo_i, hi_i)
            for ball in self.model.fused:
                rev = self.model.unfused
                jid = rev.getJointId(ball.revolute_joints[1])
                iq = rev.joints[jid].idx_q
                bounds[ball.name] = (float(rev.lowerPositionLimit[iq]),
                                     float(rev.upperPositionLimit[iq]))
        bounds.update(jb.ranges)
        exprs, lo, hi, names = [], [], [], []
        for name, (lo_i, hi_i) in bounds.items():
            jid = self.model.joint_id(name)
            j = mdl.joints[jid]
            kind = joint_kind(j)
            if kind is JointKind.SPHERICAL:
                if mdl.parents[jid] != 0:
                    raise OCPError("angle bounds on a spherical joint need it on the base",
                                   field=f"joint_bounds.{name}", value=name,
                                   valid="a spherical joint whose parent is the universe")
                rot = self.sym.joint_placement(name)(q)[0]
                rel = ca.mtimes(mdl.jointPlacements[jid].rotation.T, rot)
                exprs.append(ca.atan2(rel[0, 2], rel[0, 0]))  # flexion about y
            elif kind in ONE_DOF_KINDS:
                exprs.append(q[j.idx_q])
            else:
                raise OCPError("joint bounds are supported on revolute, prismatic and base "
                               "spherical joints", field=f"joint_bounds.{name}",
                               value=j.shortname(), valid="revolute, prismatic, spherical")
            lo.append(lo_i)
            hi.append(hi_i)
            names.append(name)
        if not exprs:
            return None, np.zeros(0), np.zeros(0), []
        f = ca.Function("joint_angles", [q], [ca.vertcat(*exprs)])
        return f, np.array(lo), np.array(hi), names

    # ----------------------------------------------------------------------------------
    def integrator(self, k: int = 1, smooth: bool | None = None):
        """The forward variational integrator of this problem at the step h / k (cached).

        The same discrete equations as the NLP (model, muscles, CC rule; the problem's
        smooth curves unless ``smooth`` says otherwise), for the guess and the
        re-simulations: built once per step and curves, and shared by both.
        """
        smooth = self.problem.muscle.smooth if smooth is None else bool(smooth)
        key = (int(k), smooth)
        if key not in self._integrators:
            # the discrete mechanics do not depend on the step: the NLP's own serves the
            # integrators with its curves, one more is built for the other curves
            if smooth not in self._mechanics:
                self._mechanics[smooth] = DiscreteMechanics(self.sym, self.muscles,
                                                            smooth=smooth,
                                                            contacts=self.contacts)
            self._integrators[key] = VariationalIntegrator(
                self.model, self.muscles, self.h / k, smooth=smooth,
                compile=self.problem.solver.compiles(), sym=self.sym,
                mechanics=self._mechanics[smooth], muscle_rule=self.problem.muscle.rule,
                elastic=self.problem.muscle.elastic)
        return self._integrators[key]

    def scales(self) -> Scales:
        """Constants for the objectives' nominal scales."""
        return Scales(self.f_im, self.pcsa, self.tau_unit, v_max_m_s=self.v_scale,
                      duration_s=self.problem.horizon.duration_s, torque_n_m=self.tau_scale,
                      frame_reach_m=lambda f: 100.0 * self.length_scale(f))

    def _objective_node(self, a: dict[str, Any]) -> Node:
        sym = self.sym

        def frame_position(frame: str):
            if frame not in self.model.frame_names:
                raise OCPError("the model has no such frame", field="objective", value=frame,
                               valid="a frame of the model")
            return sym.frame_position(frame)(a["q"])

        return Node(a["q"], a["dl_cc"], a["vcc"], a["act"], a["force"], ca.DM(self.f_im),
                    ca.DM(self.pcsa), a["tau"], joint_torque=a["Q_joint"],
                    v_max_m_s=-ca.DM(self.v_scale), frame_position=frame_position,
                    exc=a["exc"] if self.ne else None)

    def _objective(self) -> None:
        """The objective ``sum_k w_k J_k / (T scale_k)`` as stage functions.

        Node terms (span 1) make one node integrand, ``self.phi``, weighted by the
        trapezoidal rule (``self.quadrature``); terms of consecutive nodes (span s > 1)
        make one window function per span, ``self.windows[s]``, summed with weight h over
        the N + 2 - s windows. ``objective_terms[name]`` evaluates one unscaled term
        (of ``w_0 .. w_{s-1}, r_0 .. r_{s-1}, h``), its span in ``objective_spans``.
        """
        T = self.problem.horizon.duration_s
        totals: dict[int, Any] = {}
        self.objective_terms: dict[str, ca.Function] = {}
        self.objective_scales: dict[str, float] = {}
        self.objective_spans: dict[str, int] = {}
        scales = self.scales()
        # node symbols for the longest window (the first three are the constraints')
        spans = [get_objective(k).span for k in self.problem.objective]
        w_syms, r_syms = list(self._w), list(self._r)
        nodes = list(self._nodes)
        for k in range(len(w_syms), max(spans + [1])):
            w_syms.append(ca.SX.sym(f"w{k}", self.nw))
            r_syms.append(ca.SX.sym(f"r{k}", self.nq))
            nodes.append(self._unpack(w_syms[k], r_syms[k]))
        for name, weight in self.problem.objective.items():
            obj = get_objective(name)
            s = obj.span
            try:
                if s == 1:
                    phi = obj.integrand(self._objective_node(nodes[0]))
                else:
                    phi = obj.integrand(Window(tuple(self._objective_node(nodes[i])
                                                     for i in range(s)), self.h_sym))
            except OCPError:
                raise
            except (RuntimeError, TypeError, ValueError, AttributeError, IndexError) as exc:
                raise OCPError(f"objective {name!r} could not be built: {exc}",
                               field="objective", value=name) from exc
            phi = ca.SX(phi) if not isinstance(phi, ca.SX) else phi
            if phi.numel() != 1:
                raise OCPError("an objective's integrand must be a scalar", field="objective",
                               value=name, valid="an expression of one value")
            scale = obj.nominal(scales)
            self.objective_scales[name] = scale
            self.objective_spans[name] = s
            args = [*w_syms[:s], *r_syms[:s]] + ([self.h_sym] if s > 1 else [])
            self.objective_terms[name] = ca.Function(f"phi_{name}", args, [phi])
            if weight > 0:
                totals[s] = totals.get(s, 0) + (weight / (T * scale)) * phi
        self.phi = self._stage("objective", 1, ca.SX(totals.pop(1, 0)))
        #: span -> the weighted, scaled window function (w_0.., r_0.., h) of that span
        self.windows: dict[int, ca.Function] = {
            s: ca.Function(f"objective_window{s}", [*w_syms[:s], *r_syms[:s], self.h_sym],
                           [ca.SX(expr)]) for s, expr in sorted(totals.items())}
        # trapezoidal weights of the node integrand
        wq = np.ones(self.N + 1)
        wq[0] = wq[-1] = 0.5
        self.quadrature = wq

    # ----------------------------------------------------------------------------------
    def unpack_function(self) -> ca.Function:
        """(w, r) -> (q, dl_CC, v_CC, A, tau, F_MTC, l_MTC) at one node."""
        a = self._nodes[0]
        return ca.Function("unpack_node", [self._w[0], self._r[0]],
                           [a["q"], a["dl_cc"], a["vcc"], a["act"], a["tau"], a["force"],
                            a["l_mtc"]])

    def variable_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lbx, ubx) of the node-major variable vector."""
        N, lay = self.N, self.layout
        lbx = np.full((self.nw, N + 1), -np.inf)
        ubx = np.full((self.nw, N + 1), np.inf)
        lbx[lay["d"], 0] = ubx[lay["d"], 0] = 0.0
        if self.nm:
            lbx[lay["vcc"], 0] = ubx[lay["vcc"], 0] = 0.0
            c = self.problem.muscle.max_shortening
            if c is not None:  # v_CC >= c v_max (v_max < 0: shortening), scaled by |v_max|
                lbx[lay["vcc"], 1:] = (c * self.v_max / self.v_scale)[:, None]
            lbx[lay["act"], :] = self.a0[:, None]
            ubx[lay["act"], :] = 1.0
            if self.ne:
                lbx[lay["exc"], :] = self.a0[:, None]
                ubx[lay["exc"], :] = 1.0
        if self.nu:
            lbx[lay["tau"], :] = (self.tau_lower / self.tau_unit)[:, None]
            ubx[lay["tau"], :] = (self.tau_upper / self.tau_unit)[:, None]
        if self.momenta:
            lbx[lay["p"], 0] = ubx[lay["p"], 0] = self.p_start / self.momentum_unit
            if self.problem.final_rest:
                lbx[lay["p"], N] = ubx[lay["p"], N] = 0.0
        return lbx.ravel("F"), ubx.ravel("F")

    def constraint_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lbg, ubg) in row order."""
        lo = [np.tile(b.lower, b.count) for b in self.blocks]
        hi = [np.tile(b.upper, b.count) for b in self.blocks]
        return np.concatenate(lo), np.concatenate(hi)

    def start_point(self, q: np.ndarray, dl_cc: np.ndarray, v_cc: np.ndarray,
                    act: np.ndarray, tau: np.ndarray, exc: np.ndarray | None = None
                    ) -> tuple[np.ndarray, np.ndarray]:
        """(x0, references) of a guess given node by node (rows are nodes; ``exc``: the
        excitations, with activation dynamics)."""
        N, lay = self.N, self.layout
        x0 = np.zeros((self.nw, N + 1))
        ref = np.array(q, dtype=float).T.copy()  # nq x (N+1)
        ref[:, 0] = self.q_start
        if self.nm:
            l_mtc = np.asarray(self.dm.muscle_lengths.map(N + 1)(ca.DM(ref)))
            x0[lay["sec"]] = (l_mtc - dl_cc.T - self.l_m[:, None]) / SEC_SCALE_M
            x0[lay["vcc"]] = v_cc.T / self.v_scale[:, None]
            x0[lay["vcc"], 0] = 0.0
            x0[lay["act"]] = np.clip(act.T, self.a0[:, None], 1.0)
            if self.ne:
                if exc is None:
                    raise OCPError("the start point of a problem with activation dynamics "
                                   "needs its excitations", field="exc", value=None,
                                   valid="(N + 1, n_muscles) excitations")
                x0[lay["exc"]] = np.clip(np.asarray(exc).T, self.a0[:, None], 1.0)
        if self.nu:
            x0[lay["tau"]] = np.clip(tau.T / self.tau_unit[:, None],
                                     (self.tau_lower / self.tau_unit)[:, None],
                                     (self.tau_upper / self.tau_unit)[:, None])
        if self.momenta:
            # the guess's momenta: p-_n on every step (p_0 the start's), p+_N at the end
            torques = (self.tau_unit[:, None] * x0[lay["tau"]]).T
            left, right = self.legendre_transforms(ref, np.asarray(dl_cc).T, torques)
            x0[lay["p"], 1:N] = left[:, 1:] / self.momentum_unit
            x0[lay["p"], 0] = self.p_start / self.momentum_unit
            x0[lay["p"], N] = right[:, -1] / self.momentum_unit
        return x0.ravel("F"), ref

    def legendre_transforms(self, q: np.ndarray, dl_cc: np.ndarray, tau: np.ndarray
                            ) -> tuple[np.ndarray, np.ndarray]:
        """The discrete momenta of a path on both sides of its nodes [N m s].

        ``q`` (nq x (N + 1)) and ``dl_cc`` (nm x (N + 1)) column by node, ``tau`` the
        actuators' torques ((N + 1) x nu). Returns ``p-_n`` for n = 0 .. N - 1 and ``p+_n``
        for n = 1 .. N (nv x N each; equal at the interior nodes where eq. 8 holds), with
        the trapezoidal discrete forces of muscles and actuators (eq. 6).
        """
        N, h, dm = self.N, self.h, self.dm
        gen = self.selection @ np.asarray(tau).T if self.nu else np.zeros((self.nv, N + 1))
        if self.potential:  # springs in L_d: no nodal muscle force
            args = (q[:, :-1], q[:, 1:], dl_cc[:, :-1], dl_cc[:, 1:], h)
            left = np.asarray(dm.elastic["left"].map(N)(*args))
            right = np.asarray(dm.elastic["right"].map(N)(*args))
        else:
            left = np.asarray(dm.momentum_left.map(N)(q[:, :-1], q[:, 1:], dl_cc[:, :-1], h))
            right = np.asarray(dm.momentum_right.map(N)(q[:, :-1], q[:, 1:], dl_cc[:, 1:], h))
        return (left.reshape(self.nv, N) - 0.5 * h * gen[:, :-1],
                right.reshape(self.nv, N) + 0.5 * h * gen[:, 1:])
