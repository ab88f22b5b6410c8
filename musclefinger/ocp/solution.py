"""A solved DMOCC problem: :class:`Solution` and the numbers of its ``summary.json``.

:meth:`~.dmocc.DMOCC.solve` returns a :class:`Solution`: the optimum and the guess as
trajectories, the solver's report, the verification, the objective's terms and the
fingertip path's logarithmic spirals (:func:`spiral_summary`, :mod:`.spiral`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..dynamics.trajectory import Trajectory
from ..errors import MuscleFingerError
from ..muscles.activation_dynamics import ActivationDynamics
from .problem import FrameTarget, Problem
from .solver import SolveReport
from .spiral import fit_spiral, spiral_through_endpoints
from .verify import Verification

__all__ = ["Solution", "spiral_summary", "dof_name"]


@dataclass
class Solution:
    """A solved (or failed) problem, verified; SI units unless named otherwise.

    Attributes
    ----------
    problem:
        The problem solved.
    status, success:
        The solver's status, and whether it succeeded *and* every verification check
        holds.
    report:
        The solver's :class:`~.solver.SolveReport`.
    verification:
        The :class:`~.verify.Verification`.
    trajectory, guess:
        The optimum and the initial guess, node by node.
    torques, guess_torques:
        Actuator torques (N + 1, nu) [N m or N] of the optimum and of the guess.
    objective, initial_objective:
        The weighted sum of the objective terms' integrals in their own units,
        ``sum_k w_k J_k`` (e.g. N^2 s for ``forces``), at the optimum and at the guess.
    objective_terms:
        Each objective term's integral in its own unit, e.g. ``forces`` [N^2 s].
    objective_normalized, initial_objective_normalized:
        What the solver minimises: ``sum_k w_k J_k / (T scale_k)``, each term over its
        nominal scale and the duration (:mod:`.objectives`; dimensionless), at the
        optimum and at the guess. Its ratio to ``objective`` depends on the weights, so
        the two change by different factors between two solutions; IPOPT's objective
        scaling (``"guess"``) sets the scaled form of this one.
    build_time_s:
        Building the transcription and its functions (compilation included).
    muscles_omitted:
        Muscles of the problem's set left out because they cross no free joint (a problem
        with locked joints, :meth:`~musclefinger.muscles.MuscleSet.acting`).
    guess_fit:
        With ``guess.fit``, the fitted guess's record (its activations, term violation,
        forward runs and time [s]; ``summary.json``'s ``guess_fit``); empty otherwise.
    activation_constants, activation_constant_sources:
        With activation dynamics, the constants the transcription used
        (``MuscleOptions.activation_constants(muscles)``) and where each came from
        (``"problem"``, ``"muscles"``, ``"default"``); ``summary.json``'s
        ``activation_constants``. None and empty otherwise.
    """

    problem: Problem
    status: str
    success: bool
    report: SolveReport
    verification: Verification
    trajectory: Trajectory
    guess: Trajectory
    torques: np.ndarray
    guess_torques: np.ndarray
    actuated_dofs: tuple[str, ...]
    objective: float
    initial_objective: float
    objective_terms: dict[str, float]
    objective_normalized: float = math.nan
    initial_objective_normalized: float = math.nan
    build_time_s: float = 0.0
    verify_time_s: float = 0.0
    spiral: dict = field(default_factory=dict)
    muscles_omitted: tuple[str, ...] = ()
    guess_fit: dict = field(default_factory=dict)
    activation_constants: ActivationDynamics | None = None
    activation_constant_sources: dict = field(default_factory=dict)

    @property
    def iterations(self) -> int:
        """Solver iterations."""
        return self.report.iterations

    @property
    def wall_time_s(self) -> float:
        """Solver wall time [s]."""
        return self.report.solve_time_s

    def summary(self) -> dict:
        """The numbers of ``summary.json``."""
        p = self.problem
        out = {
            "problem": p.name, "status": self.status, "success": bool(self.success),
            "objective": self.objective, "initial_objective": self.initial_objective,
            "objective_normalized": self.objective_normalized,
            "initial_objective_normalized": self.initial_objective_normalized,
            "objective_weights": dict(p.objective),
            "objective_terms": self.objective_terms,
            "iterations": self.report.iterations,
            "restoration_iterations": self.report.restoration_iterations,
            "inertia_corrections": self.report.inertia_corrections,
            "objective_scaling_factor": self.report.objective_scaling_factor,
            "wall_time_s": self.report.solve_time_s, "build_time_s": self.build_time_s,
            "verify_time_s": self.verify_time_s,
            "function_time_s": self.report.function_time_s,
            "solver_phases": self.report.phases,
            "model": p.model, "muscles": p.muscles, "passive": p.passive,
            "nodes": p.horizon.nodes,
            "dt": p.horizon.dt_s, "horizon_s": p.horizon.duration_s,
            "rest_to_rest": p.final_rest, "smooth_curves": p.muscle.smooth,
            "momenta_variables": p.transcription.uses_momenta(p.horizon.nodes),
            "actuated_dofs": list(self.actuated_dofs),
        }
        if p.muscle.activation_dynamics:
            out["activation_dynamics"] = True
            used = self.activation_constants or p.muscle.activation_constants()
            out["activation_constants"] = {
                "activation_rule": p.muscle.activation_rule,
                "tau_activation_s": used.tau_activation_s,
                "tau_deactivation_s": used.tau_deactivation_s,
                "activation_smoothing": used.smoothing,
                "sources": dict(self.activation_constant_sources)}
        if p.locked:
            out["locked_joints"] = {k: list(v) if isinstance(v, tuple) else v
                                    for k, v in p.locked.items()}
            out["muscles_omitted"] = list(self.muscles_omitted)
        targets = p.terms_of(FrameTarget)
        if targets:
            t = targets[0]
            out["target"] = {"frame": t.frame, "components": t.components,
                             "lower_m": list(t.lower_m), "upper_m": list(t.upper_m)}
            if t.frame == "fingertip" and t.components == "xz":
                out["target_box"] = [t.lower_m[0], t.upper_m[0], t.lower_m[1], t.upper_m[1]]
        if self.trajectory.fingertip_m is not None:
            out["fingertip_final"] = [float(x) for x in self.trajectory.fingertip_m[-1]]
        out.update(contact_summary(self.trajectory, p.objects))
        if self.guess_fit:
            out["guess_fit"] = dict(self.guess_fit)
        out.update(self.verification.summary())
        out.update(self.spiral)
        return out


#: Normal force [N] above which a node counts as in contact (the smooth law is never 0).
IN_CONTACT_N = 1e-6


def contact_summary(traj: Trajectory, objects=()) -> dict:
    """``summary.json``'s contact entries of a trajectory with contacts (empty without):
    per pair the peak normal and friction forces [N], the largest indentation [m], the
    largest slip speed at the nodes in contact (normal force above
    :data:`IN_CONTACT_N`) [m/s] and those nodes' count; per object its displacement from
    the start to the end [m]. The forces are the nodes' (at ``(q_n, v_n)``), not the
    midpoint forces of the steps. ``objects``: the problem's, the model's last joints in
    order (:func:`~.problem.check_against_model` holds the model to that)."""
    out: dict = {}
    if traj.contact_names and traj.contact_normal_force_n is not None:
        friction = np.linalg.norm(traj.contact_friction_force_n, axis=2)
        touching = traj.contact_normal_force_n > IN_CONTACT_N
        out["contacts"] = {name: {
            "peak_normal_force_n": float(traj.contact_normal_force_n[:, k].max()),
            "peak_friction_force_n": float(friction[:, k].max()),
            "max_indentation_m": float(traj.contact_indentation_m[:, k].max()),
            "nodes_in_contact": int(touching[:, k].sum()),
            "max_slip_speed_in_contact_m_s": float(
                traj.contact_slip_speed_m_s[touching[:, k], k].max()) if touching[:, k].any()
            else None,
        } for k, name in enumerate(traj.contact_names)}
    nq = traj.q.shape[1]
    displaced = {}
    for i, o in enumerate(objects):  # objects' free flyers close the configuration, in order
        start = nq - 7 * (len(objects) - i)
        displaced[o.name] = [float(x) for x in traj.q[-1, start:start + 3]
                             - traj.q[0, start:start + 3]]
    if displaced:
        out["object_displacement_m"] = displaced
    return out


def dof_name(model, idx_v: int) -> str:
    """The name of the velocity coordinate ``idx_v``: its joint's, indexed for a joint of
    several degrees of freedom."""
    mdl = model.pin
    for i in range(1, mdl.njoints):
        j = mdl.joints[i]
        if j.idx_v <= idx_v < j.idx_v + j.nv:
            return mdl.names[i] if j.nv == 1 else f"{mdl.names[i]}[{idx_v - j.idx_v}]"
    return str(idx_v)


def spiral_summary(tip: np.ndarray) -> dict:
    """The logarithmic spirals of a fingertip path (summary.json's ``spiral*`` entries): the
    one through its endpoints and the least-squares fit from it [mm]; None and the
    message where no spiral fits."""
    try:
        through = spiral_through_endpoints(tip)
        free = fit_spiral(tip, start=through)
    except MuscleFingerError as exc:
        return {"spiral_rms_mm": None, "spiral_fit_rms_mm": None, "spiral_message": str(exc)}
    return {
        "spiral_rms_mm": through.rms_mm,
        "spiral_max_mm": through.max_mm,
        "spiral_fit_rms_mm": free.rms_mm,
        "spiral_fit_max_mm": free.max_mm,
        "spiral": through.summary(),
        "spiral_fit": free.summary(),
    }
