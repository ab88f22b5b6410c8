"""Verification of a DMOCC solution, recomputed from the solution alone.

After every solve: the largest scaled residual of the start condition and of the forced
discrete Euler-Lagrange equations (eq. 8), the final momentum, the muscle force balance
(13) and trapezoidal rule (22), the unit norm of every quaternion, the joint bounds, each
frame target and final configuration, and a forward re-simulation of the optimal controls
(activations and torques) with the variational integrator: at the same step and curves
(the consistency gap: round-off where the solution satisfies the discrete equations), and
ten times finer with the published, non-smooth curves (the discretisation and smoothing
error). Every check is a number in :class:`Verification`; ``ok`` says whether all hold.
With activation dynamics (``MuscleOptions.activation_dynamics``) the re-simulations are
driven by the solved excitations, the activation integrated from them on the node grid
by the problem's rule, and the verification adds the activation dynamics' residual and
the largest difference of that activation from the solved one
(:func:`~.excitation.activation_dynamics_check`).

The same-step re-simulation replays the optimal controls open loop, so it reaches the
optimum's end only where the forward step map is stable along the trajectory: round-off
is amplified by the product of the step Jacobians. :func:`forward_step_stability`
linearises the step ``(q, p, dl_CC, v_CC)(n) -> (n+1)`` at every node of the solution
(implicit function theorem on the step's equations: the forced DEL (8), the force
balance (13) and the CC rule) and reports its spectral radii; the verification carries
them beside the gap (``step_*`` keys of ``resim``) wherever the same-step replay does not
reproduce the solution (or when asked), so an open-loop instability is a measured
number, never a silent failure. A dominant eigenvalue that is real and negative
(the perturbation alternates in sign from node to node) is the signature of a step too
long for the stiffest muscle-skeleton mode (the muscle forces enter the DEL as the
explicit trapezoidal forces ``h/2 Q_n``, stable only for ``omega h < 2``, as for
Stormer-Verlet); a positive one close to 1 is an instability of the continuous dynamics,
with the growth rate ``ln(rho)/h`` [1/s] independent of h.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import casadi as ca
import numpy as np
import pinocchio as pin

from ..dynamics import JointTorqueSchedule
from ..dynamics.trajectory import ActivationSchedule, Trajectory
from ..errors import ConvergenceError, MuscleFingerError
from ..joints import quaternion_slice
from ..muscles.cc_state import regularization_active
from ..muscles.wrapping import wrap_state_changes
from .excitation import activation_dynamics_check, resimulated_activation
from .problem import FinalConfiguration, FrameTarget
from .transcription import Transcription

__all__ = ["Verification", "forward_step_stability", "verify_solution"]

#: Tolerance on targets and bounds (their units: m, rad).
BOUND_TOL = 1e-8


@dataclass
class Verification:
    """The post-solve checks (SI units; residuals scaled as in the NLP unless ``_abs``).

    ``resim_gap_m`` is the distance between the final positions of the problem's first
    target frame (or, without a target, the largest configuration difference [rad]) of the
    solution and of its re-simulation. ``shortening_speed_ratio_max`` is the largest
    ``v_CC / v_max`` of any muscle at any node (above 1: shortening faster than v_max, on
    the regularised branch of the force balance; None without muscles) and
    ``regularized_nodes`` counts the (node, muscle) pairs after the first node where that
    branch or the force-length floor acted
    (:func:`musclefinger.muscles.cc_state.regularization_active`). Neither fails ``ok``: they
    say where the optimum left the published model's domain. ``wrap_state_changes``
    counts the node-to-node changes of conditional (MuJoCo-style) wraps engaging or
    letting go (:func:`musclefinger.muscles.wrapping.wrap_state_changes`): where one
    changes, a path length has a kink (or, with a side site, a jump) between two nodes
    that the smooth NLP did not see; 0 for paths without such wraps.
    ``activation_dynamics``: with activation dynamics, their numbers
    (:func:`~.excitation.activation_dynamics_check`: the rows' largest residual, which
    ``ok`` requires below 1e-6 as the DEL's, and the re-integrated activation's largest
    difference from the solved one); empty otherwise.
    """

    del_residual_max: float
    del_residual_max_abs: float
    momentum_scale: float
    final_momentum_max_abs: float
    final_momentum_max_rel: float
    force_balance_residual_max: float
    trapezoid_residual_max: float
    unit_norm_error: float
    joint_bounds_ok: bool
    joint_bounds_violation_max: float
    in_target: bool
    target_violation_max_m: float
    final_configuration_error: float | None
    shortening_speed_ratio_max: float | None = None
    regularized_nodes: int = 0
    wrap_state_changes: int = 0
    resim: dict = field(default_factory=dict)
    activation_dynamics: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """Every check holds, the same-step re-simulation's too where it ran (it converged:
        a solution whose own forward replay fails is not verified, however small its
        residuals; the gaps are reported, not judged: an open-loop unstable optimum
        amplifies the solver's tolerance)."""
        return bool(self.in_target and self.joint_bounds_ok and self.unit_norm_error < 1e-9
                    and self.resim.get("resim_converged", True)
                    and self.del_residual_max < 1e-6
                    and (self.final_configuration_error is None
                         or self.final_configuration_error < 1e-6)
                    and self.activation_dynamics.get("activation_dynamics_residual_max",
                                                     0.0) < 1e-6)

    def summary(self) -> dict:
        """Flat JSON-ready numbers."""
        d = asdict(self)
        resim = d.pop("resim")
        d.update(d.pop("activation_dynamics"))
        d.update(resim)
        d["verification_ok"] = self.ok
        return d


def verify_solution(tr: Transcription, traj: Trajectory, tau: np.ndarray,
                    *, resimulate: bool = True, stability: bool | None = None
                    ) -> Verification:
    """Check a solution trajectory (``tau``: torques (N + 1, nu)).

    ``stability``: add :func:`forward_step_stability` to the re-simulation's numbers
    (``step_*`` keys): always (True), never (False), or (None, the default) where it
    explains something: when the same-step re-simulation does not reach the end or its
    gap exceeds :data:`STABILITY_GAP`. Linearising every step costs about as much as the
    rest of the verification (0.2 s on the grasp at 101 nodes, 1 s on index7), so a
    solution whose replay reproduces it is not linearised by default.
    """
    dm, h, N = tr.dm, tr.h, tr.N
    Q, L = traj.q.T, traj.dl_cc_m.T
    S = tr.selection
    gen = np.zeros((tr.nv, N + 1)) if not tr.nu else S @ tau.T
    ps = h * tr.tau_scale
    if tr.potential:  # springs in L_d: the Legendre transforms of every step
        args = (Q[:, :-1], Q[:, 1:], L[:, :-1], L[:, 1:], h)
        left = np.asarray(dm.elastic["left"].map(N)(*args)) - 0.5 * h * gen[:, :-1]
        right = np.asarray(dm.elastic["right"].map(N)(*args)) + 0.5 * h * gen[:, 1:]
        p0, pn = left[:, 0], right[:, -1]
        r_del = right[:, :-1] - left[:, 1:]
    else:
        p0 = np.asarray(dm.momentum_left(Q[:, 0], Q[:, 1], L[:, 0], h)).ravel() \
            - 0.5 * h * gen[:, 0]
        r_del = np.asarray(dm.del_residual.map(N - 1)(Q[:, :-2], Q[:, 1:-1], Q[:, 2:],
                                                      L[:, 1:-1], h)) + h * gen[:, 1:-1]
        pn = np.asarray(dm.momentum_right(Q[:, -2], Q[:, -1], L[:, -1], h)).ravel() \
            + 0.5 * h * gen[:, -1]
    r_start = p0 - tr.p_start
    del_max = float(max(np.max(np.abs(r_del), initial=0.0), np.max(np.abs(r_start))))
    if tr.nm:
        fb = np.asarray(dm.force_balance.map(N + 1)(Q, L, traj.v_cc_m_s.T, traj.activation.T))
        if tr.potential:  # the start's node balance, then the intervals' midpoint ones
            act = traj.activation.T
            fbm = np.asarray(dm.elastic["balance"].map(N)(Q[:, :-1], Q[:, 1:], L[:, :-1],
                                                          L[:, 1:], act[:, :-1], act[:, 1:], h))
            fb = np.hstack([fb[:, :1], fbm])
        if tr.problem.muscle.rule == "trapezoid" and not tr.potential:
            trz = np.asarray(dm.trapezoid.map(N)(L[:, :-1], L[:, 1:], traj.v_cc_m_s.T[:, :-1],
                                                  traj.v_cc_m_s.T[:, 1:], h))
        else:
            trz = ((L[:, 1:] - L[:, :-1]) / h - traj.v_cc_m_s.T[:, 1:]) / tr.v_scale[:, None]
        fb_max, tr_max = float(np.max(np.abs(fb))), float(np.max(np.abs(trz), initial=0.0))
        ratio = float(np.max(traj.v_cc_m_s[1:] / tr.v_max[None, :], initial=0.0))
        hills = [m.hill for m in tr.muscles.muscles]
        reg = int(sum(np.count_nonzero(regularization_active(traj.dl_cc_m[1:, k],
                                                             traj.v_cc_m_s[1:, k], p))
                      for k, p in enumerate(hills)))
    else:
        fb_max = tr_max = 0.0
        ratio, reg = None, 0
    wraps = len(wrap_state_changes(tr.muscles, traj.q)) if tr.nm else 0
    mdl = tr.model.pin
    quat_err = 0.0
    for i in range(1, mdl.njoints):
        sl = quaternion_slice(mdl.joints[i])
        if sl is not None:
            quat_err = max(quat_err, float(np.max(np.abs(
                np.linalg.norm(traj.q[:, sl], axis=1) - 1.0))))
    # bounds
    bounds_violation = 0.0
    if tr.angle_function is not None:
        lo = np.concatenate([b.lower for b in tr.blocks if b.name == "joint_bounds"])
        hi = np.concatenate([b.upper for b in tr.blocks if b.name == "joint_bounds"])
        ang = np.asarray(tr.angle_function.map(N + 1)(Q))
        viol = np.maximum(lo[:, None] - ang, ang - hi[:, None])[:, 1:]
        bounds_violation = float(max(np.max(viol), 0.0))
    # targets
    data = mdl.createData()
    pin.framesForwardKinematics(mdl, data, traj.q[-1])
    tviol = 0.0
    for t in tr.problem.terms_of(FrameTarget):
        pos = data.oMf[tr.model.frame_id(t.frame)].translation
        for i, lo_i, hi_i in zip(t.indices, t.lower_m, t.upper_m, strict=True):
            tviol = max(tviol, lo_i - pos[i], pos[i] - hi_i)
    fc_err = None
    for t in tr.problem.terms_of(FinalConfiguration):
        d = pin.difference(mdl, np.asarray(t.configuration), traj.q[-1])
        if t.joints is not None:
            sl = tr.model.joint_tangent_slices()
            d = np.concatenate([d[sl[n]] for n in t.joints])
        fc_err = float(max(np.max(np.abs(d)) - t.tolerance, 0.0))
    out = Verification(
        del_residual_max=del_max / ps, del_residual_max_abs=del_max, momentum_scale=ps,
        final_momentum_max_abs=float(np.max(np.abs(pn))),
        final_momentum_max_rel=float(np.max(np.abs(pn)) / ps),
        force_balance_residual_max=fb_max, trapezoid_residual_max=tr_max,
        unit_norm_error=quat_err, joint_bounds_ok=bool(bounds_violation <= BOUND_TOL),
        joint_bounds_violation_max=bounds_violation,
        in_target=bool(tviol <= BOUND_TOL), target_violation_max_m=float(max(tviol, 0.0)),
        final_configuration_error=fc_err, shortening_speed_ratio_max=ratio,
        regularized_nodes=reg, wrap_state_changes=wraps)
    if tr.ne:
        out.activation_dynamics = activation_dynamics_check(tr, traj)
    if resimulate:
        out.resim = resimulate_solution(tr, traj, tau)
        if stability is None:
            gap = out.resim.get("resim_gap_m")
            stability = not out.resim.get("resim_converged") or gap is None \
                or gap > STABILITY_GAP
    if resimulate and stability:
        try:
            out.resim.update(forward_step_stability(tr, traj))
        except (np.linalg.LinAlgError, ValueError) as exc:  # e.g. a singular step (a
            # failed solve's iterate): said, not raised, as the re-simulation's failures
            out.resim["step_stability_error"] = str(exc)
    return out


#: A same-step re-simulation gap above this [m, or rad without a target] has the
#: verification linearise the steps (:func:`verify_solution`'s ``stability``).
STABILITY_GAP = 1e-8

#: A step's spectral radius above 1 + this counts as unstable (``step_unstable_steps``).
UNSTABLE_TOL = 1e-6


def _step_jacobian_function(tr: Transcription) -> ca.Function:
    """``(q0, dl0, v0, u, v1, a0, a1, q1) -> (R_z, R_x, O_z, O_x)``: the step's linearisation.

    The step's equations R(x; z) = 0 in the unknowns x = (u, v_CC(n+1)) and the state
    z = (e, p, dl_CC, v_CC)(n) at q(n) = q0 (+) e: the forced DEL (8) with the trapezoidal
    forces at node n and the force balance (13) at n+1 with the CC rule; the next state
    O = (q(n+1) (-) q1, p(n+1), dl_CC(n+1), v_CC(n+1)). Joint torques are given functions
    of time, so they drop out of the derivatives (and so does the value of p). In the
    potential form: the DEL with the springs in ``L_d`` and the midpoint balance of the
    interval, ``dl_CC(n+1) = dl_CC(n) + h v_CC(n+1)`` (``v_CC(n)`` does not enter).
    """
    dm, sym, h = tr.dm, tr.sym, tr.h
    nq, nv, nm = tr.model.pin.nq, tr.nv, tr.nm
    q0, q1b = ca.SX.sym("q0", nq), ca.SX.sym("q1", nq)
    e, p = ca.SX.sym("e", nv), ca.SX.sym("p", nv)
    dl0, v0, v1, a0, a1 = (ca.SX.sym(n, nm) for n in ("dl0", "v0", "v1", "a0", "a1"))
    u = ca.SX.sym("u", nv)
    qa = sym.integrate_sx(q0, e)
    qb = sym.integrate_sx(qa, u)
    if tr.potential:
        dl1 = dl0 + h * v1
        d1, d2, qm, _ = dm.increment_sx(
            qa, u, h, midpoint_force=lambda qm: dm.midpoint_force_sx(qm, dl0, dl1))
        res = [p + d1, dm.midpoint_balance_sx(qm, dl0, dl1, a0, a1, h)]
        o = ca.vertcat(sym.difference_sx(q1b, qb), d2, dl1, v1)
    else:
        d1, d2, _, _ = dm.increment_sx(qa, u, h)
        if tr.problem.muscle.rule == "backward_euler":
            dl1 = dl0 + h * v1
        else:
            dl1 = dl0 + 0.5 * h * (v0 + v1)
        res = [p + 0.5 * h * dm.generalized_force(qa, dl0) + d1]
        if nm:
            res.append(dm.force_balance(qb, dl1, v1, a1))
        o = ca.vertcat(sym.difference_sx(q1b, qb),
                       d2 + 0.5 * h * dm.generalized_force(qb, dl1), dl1, v1)
    r = ca.vertcat(*res)
    z, x = ca.vertcat(e, p, dl0, v0), ca.vertcat(u, v1)
    outs = [ca.jacobian(r, z), ca.jacobian(r, x), ca.jacobian(o, z), ca.jacobian(o, x)]
    outs = [ca.substitute(m, e, ca.DM.zeros(nv)) for m in outs]
    return ca.Function("step_linearisation", [q0, dl0, v0, u, v1, a0, a1, q1b], outs)


def forward_step_stability(tr: Transcription, traj: Trajectory) -> dict:
    """Spectral radii of the same-step forward map along a solution (module docstring).

    Returns JSON-ready numbers: ``step_spectral_radius_max`` (the largest spectral radius
    of a step Jacobian J_n) and the step where it occurs (``step_spectral_radius_step``,
    1-based as :class:`~musclefinger.errors.ConvergenceError`'s step),
    ``step_dominant_eigenvalue`` ([re, im] of that eigenvalue),
    ``step_growth_rate_max_1_s`` (``ln(rho)/h`` there [1/s]),
    ``step_unstable_steps`` (steps with ``rho > 1 + UNSTABLE_TOL``),
    ``step_first_unstable_step`` (or None), ``step_spectral_radii`` (every step's), and
    ``horizon_amplification_log10``: log10 of the spectral radius of the product
    ``J_{N-1} ... J_0``, the growth of the dominant perturbation over the horizon (a
    round-off perturbation of 1e-16 reaches about ``10**(amplification - 16)``).
    """
    mdl = tr.model.pin
    N = tr.N
    act = (np.clip(traj.activation, tr.a0[None, :], 1.0) if tr.nm
           else np.zeros((N + 1, 0)))
    u = np.array([pin.difference(mdl, traj.q[n], traj.q[n + 1]) for n in range(N)])
    fn = _step_jacobian_function(tr).map(N)
    rz, rx, oz, ox = (np.asarray(m) for m in fn(
        traj.q[:-1].T, traj.dl_cc_m[:-1].T, traj.v_cc_m_s[:-1].T, u.T,
        traj.v_cc_m_s[1:].T, act[:-1].T, act[1:].T, traj.q[1:].T))
    nz, nx = rz.shape[1] // N, rx.shape[1] // N
    if not all(np.all(np.isfinite(m)) for m in (rz, rx, oz, ox)):
        raise ValueError("the step's linearisation is not finite along the trajectory")
    radii, eigs = [], []
    prod, log_scale = np.eye(nz), 0.0
    for n in range(N):
        jz = oz[:, n * nz:(n + 1) * nz] - ox[:, n * nx:(n + 1) * nx] @ np.linalg.solve(
            rx[:, n * nx:(n + 1) * nx], rz[:, n * nz:(n + 1) * nz])
        ev = np.linalg.eigvals(jz)
        k = int(np.argmax(np.abs(ev)))
        radii.append(float(abs(ev[k])))
        eigs.append(ev[k])
        prod = jz @ prod
        scale = float(np.max(np.abs(prod)))
        if scale > 0.0:  # keep the product representable: its size goes into log_scale
            prod /= scale
            log_scale += math.log10(scale)
    radii_a = np.array(radii)
    k = int(np.argmax(radii_a))
    unstable = np.nonzero(radii_a > 1.0 + UNSTABLE_TOL)[0]
    rho_prod = float(np.max(np.abs(np.linalg.eigvals(prod))))
    amp = log_scale + math.log10(rho_prod) if rho_prod > 0.0 else float("-inf")
    return {
        "step_spectral_radius_max": radii[k], "step_spectral_radius_step": k + 1,
        "step_dominant_eigenvalue": [float(eigs[k].real), float(eigs[k].imag)],
        "step_growth_rate_max_1_s": float(np.log(radii[k]) / tr.h),
        "step_unstable_steps": int(unstable.size),
        "step_first_unstable_step": int(unstable[0]) + 1 if unstable.size else None,
        "step_spectral_radii": [float(x) for x in radii],
        "horizon_amplification_log10": float(amp),
    }


def _gap(tr: Transcription, a: np.ndarray, b: np.ndarray) -> float:
    """Distance of the final states: first target frame [m], else configuration [rad]."""
    targets = tr.problem.terms_of(FrameTarget)
    mdl = tr.model.pin
    if targets:
        data = mdl.createData()
        fid = tr.model.frame_id(targets[0].frame)
        pin.framesForwardKinematics(mdl, data, a)
        pa = data.oMf[fid].translation.copy()
        pin.framesForwardKinematics(mdl, data, b)
        return float(np.linalg.norm(pa - data.oMf[fid].translation))
    return float(np.max(np.abs(pin.difference(mdl, a, b))))


def resimulate_solution(tr: Transcription, traj: Trajectory, tau: np.ndarray) -> dict:
    """Forward re-simulation of the optimal controls (same step, and ten times finer)."""
    out: dict[str, Any] = {"resim_dt": tr.h, "resim_fine_dt": tr.h / 10}
    muscles = tr.muscles
    sched = None
    if tr.ne:  # from the excitations, as a forward simulation is driven by them
        try:
            sched = resimulated_activation(tr, traj)
        except MuscleFingerError as exc:
            return {**out, "resim_converged": False, "resim_fine_converged": False,
                    "resim_gap_m": None, "resim_fine_gap_m": None, "resim_message": str(exc)}
    elif tr.nm:
        sched = ActivationSchedule.sampled(traj.t_s, np.clip(
            traj.activation, tr.a0[None, :], 1.0), muscles.hill)
    kw: dict[str, Any] = {}
    if tr.nu:
        full = np.zeros((traj.t_s.size, tr.nv))
        full[:, tr.actuated_dofs] = tau
        kw["joint_torques"] = JointTorqueSchedule.sampled(traj.t_s, full)
    if tr.problem.start.velocity is not None:
        kw["v0"] = np.asarray(tr.problem.start.velocity)
    for key, k, smooth in (("resim", 1, tr.problem.muscle.smooth), ("resim_fine", 10, False)):
        try:
            vi = tr.integrator(k, smooth)
            run_kw = dict(kw)
            if tr.nm:
                run_kw["dl_cc0_m"] = traj.dl_cc_m[0]
            sim = vi.run(sched, traj.t_s[-1], q0=traj.q[0], **run_kw)
            out[f"{key}_gap_m"] = _gap(tr, sim.q[-1], traj.q[-1])
            if sim.fingertip_m is not None:
                out[f"{key}_fingertip_final"] = [float(x) for x in sim.fingertip_m[-1]]
            out[f"{key}_converged"] = True
        except (ConvergenceError, MuscleFingerError) as exc:
            out[f"{key}_gap_m"] = None
            out[f"{key}_converged"] = False
            out[f"{key}_message"] = str(exc)
    return out

