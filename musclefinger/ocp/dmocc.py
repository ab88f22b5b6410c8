"""DMOCC: build, solve and verify an optimal control problem (paper section 6).

:class:`DMOCC` takes a :class:`~.problem.Problem` (or the grasp's short form,
:class:`GraspProblem`) with its model and muscle set, builds the transcription
(:mod:`.transcription`) and its sparse derivatives (:mod:`.assembly`) once, and
:meth:`DMOCC.solve` runs the solver (:mod:`.solver`) from an initial guess, turns the
optimum into a :class:`~musclefinger.dynamics.trajectory.Trajectory` and verifies it
(:mod:`.verify`). :func:`solve_problem` does all of it from a problem alone.

``success`` is true only when the solver reports ``Solve_Succeeded`` (or the acceptable
level) *and* every verification check holds (targets reached, bounds kept, discrete
equations at round-off); the solver's status is reported as it is.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
import pinocchio as pin

from ..dynamics.trajectory import ActivationSchedule, Trajectory
from ..errors import ConvergenceError, MuscleFingerError, OCPError, ProblemFileError
from ..muscles.hill import isometric_cc_state
from .assembly import NLPFunctions, assemble, parameters
from .objectives import Objective, get_objective, register_objective
from .problem import (
    FIT_LEVELS,
    FIT_SWEEPS,
    FinalConfiguration,
    FinalRest,
    FrameTarget,
    Guess,
    Horizon,
    JointBounds,
    MuscleOptions,
    Problem,
    SolverOptions,
    TranscriptionOptions,
    _bool,
)
from .solver import SolveReport, solve_nlp
from .spiral import fit_spiral, spiral_through_endpoints
from .transcription import Transcription
from .verify import Verification, verify_solution

__all__ = ["GraspProblem", "Solution", "GraspSolution", "DMOCC", "solve_grasp", "solve_problem",
           "DEFAULT_TARGET_BOX_M", "load_problem_models", "with_problem_passive"]

#: Default target for the fingertip at the final node, (x_min, x_max, z_min, z_max) [m]:
#: 6 mm squares below and in front of the straight fingertip (0.0946, 0, 0), reached by
#: flexing all three joints within the default 0.05 s. The horizon matters: the CC shortens
#: at most at |v_max| = 0.18 m/s, about 9 mm of tendon excursion in 0.05 s, which with the
#: flexors' moment arms (26 mm/rad for MFDP over three joints) bounds how far the finger
#: can curl in that time; the paper's forward experiment (flexors fully on) ends near
#: (0.068, -0.045) m.
DEFAULT_TARGET_BOX_M = (0.070, 0.076, -0.046, -0.040)

#: The paper's guess on the bundled finger (MFDP, MFDS, MED): flexors fully activated, the
#: extensor at A0 (section 5).
PAPER_GUESS_ACTIVATION = (1.0, 1.0, 0.01)


@dataclass(frozen=True)
class GraspProblem:
    """The grasp of the paper in short form (see :meth:`to_problem`).

    Attributes
    ----------
    nodes, dt_s:
        Time nodes and step [s]; the horizon is ``(nodes - 1) dt_s``.
    target_box_m:
        (x_min, x_max, z_min, z_max) of the fingertip at the final node [m].
    objective:
        A registered objective name or an :class:`Objective`.
    rest_to_rest:
        Also require zero discrete momentum at the final node.
    activation_rate_limit:
        ``|A(n+1) - A(n)| <= h / tau`` per muscle (eq. 14's fastest rise).
    activation_regularization:
        Weight of the ``activations`` term beside the objective (each term normalised by
        its nominal scale, see :mod:`.objectives`): 1e-2 makes a fully active muscle cost
        1 % of a muscle pulling with F_im. Eq. (24) alone leaves activations undetermined
        where they hardly change the forces; 0 gives the bare objective.
    joint_bounds:
        ``"model"`` (the URDF ranges), a mapping ``joint -> (lo, hi)`` [rad], or None.
    smooth:
        The C2 Hill curves (IPOPT's exact Hessian needs them).
    muscle_rule:
        The CC state between nodes (:class:`~.problem.MuscleOptions`): ``backward_euler``
        (default) or the paper's ``trapezoid`` (eq. 22).
    guess, guess_activation:
        ``"forward"`` or a previous ``solution.npz``; the forward guess's constant
        activations, or with ``guess_fit`` where its search starts (default: the paper's,
        flexors fully on and the extensor at A0).
    guess_fit:
        Search the forward guess's constant activations for the run that best meets the
        target and the joint bounds (:attr:`~.problem.Guess.fit`; the default). False keeps
        ``guess_activation`` as it is: the paper's guess, which overshoots the box and drives
        the DIP past its bound. Applies to a forward guess only (a ``solution.npz`` guess
        is taken as it is).
    passive:
        Passive joint properties (:attr:`~.problem.Problem.passive`): None (the default,
        the paper's finger without them) or e.g. ``"finger"`` (``finger_passive.toml``).
    max_shortening:
        :attr:`~.problem.MuscleOptions.max_shortening` (None: CC velocities unbounded).
    momenta:
        The discrete momenta as variables: ``True``, ``False`` or ``"auto"`` (the default:
        above 501 nodes; :class:`~.problem.TranscriptionOptions`).
    max_iter, tol, print_level, hessian, compile, ipopt_options:
        Solver settings (:class:`~.problem.SolverOptions`).
    objective_scaling, objective_scaling_target:
        IPOPT's objective scaling (:class:`~.problem.SolverOptions`): by default scaled to
        magnitude 2 at the guess (``"guess"``, 2.0). The grasp's weighted objective is of
        order 1e-3, far below the barrier terms of the first barrier problems. With the
        fitted guess and this scaling the benchmark battery's finger problems take fewest
        iterations of the settings measured (``docs/bench/ocp.json``; targets 1, 1.5, 3
        and 10 in ``docs/bench/ocp_target_*.json``; scaled without the fit, the weighted
        objective ended in a false infeasibility, ``docs/bench/ocp_scaled.json``). 1.0
        leaves the objective as it is (with ``guess_fit=False``: the defaults before the
        fit, ``docs/bench/ocp_paper_guess.json``).
    """

    nodes: int = 101
    dt_s: float = 5e-4
    target_box_m: tuple[float, float, float, float] = DEFAULT_TARGET_BOX_M
    objective: str | Objective = "forces"
    rest_to_rest: bool = False
    activation_rate_limit: bool = True
    activation_regularization: float = 1e-2
    joint_bounds: str | Mapping[str, tuple[float, float]] | None = "model"
    smooth: bool = True
    muscle_rule: str = "backward_euler"
    guess: str | Path = "forward"
    guess_activation: tuple[float, ...] | None = PAPER_GUESS_ACTIVATION
    guess_fit: bool = True
    passive: str | None = None
    max_shortening: float | None = None
    momenta: bool | str = "auto"
    max_iter: int = 1000
    tol: float = 1e-9
    print_level: int = 0
    hessian: str = "exact"
    objective_scaling: float | str = "guess"
    objective_scaling_target: float = 2.0
    compile: bool | str = "auto"
    ipopt_options: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        box = self.target_box_m
        if isinstance(box, (str, bytes)) or not hasattr(box, "__len__") or len(box) != 4:
            raise OCPError("the target box needs four numbers", field="target",
                           value=box, valid="XMIN XMAX ZMIN ZMAX in metres")
        self.to_problem()  # every field validated once, here

    @property
    def horizon_s(self) -> float:
        """Duration T = (nodes - 1) h [s]."""
        return (self.nodes - 1) * self.dt_s

    def to_problem(self) -> Problem:
        """The general :class:`Problem` this short form stands for."""
        b = self.target_box_m
        target = FrameTarget.box("fingertip", {"x": (b[0], b[1]), "z": (b[2], b[3])})
        if target.lower_m[0] >= target.upper_m[0] or target.lower_m[1] >= target.upper_m[1]:
            raise OCPError("the target box is empty", field="target", value=tuple(b),
                           valid="XMIN < XMAX and ZMIN < ZMAX")
        terms: list = [target]
        if self.rest_to_rest:
            terms.append(FinalRest())
        jb = self.joint_bounds
        if jb == "model":
            terms.append(JointBounds("model"))
        elif isinstance(jb, Mapping):
            terms.append(JointBounds(None, dict(jb)))
        elif jb is not None:
            raise OCPError("joint_bounds must be 'model', a mapping or None",
                           field="joint_bounds", value=jb, valid="'model', a mapping, None")
        obj = self.objective
        if isinstance(obj, Objective):
            register_objective(obj.name, obj.integrand, obj.description, replace=True,
                               scale=obj.scale)
            obj = obj.name
        get_objective(obj)
        reg = self.activation_regularization
        if isinstance(reg, bool) or not isinstance(reg, (int, float)) or not math.isfinite(reg) \
                or reg < 0:
            raise OCPError("must be a finite number >= 0", field="activation_regularization",
                           value=reg, valid=">= 0")
        weights = {obj: 1.0}
        if reg > 0 and obj != "activations":
            weights["activations"] = float(reg)
        return Problem(
            model="finger", muscles="finger", passive=self.passive,
            horizon=Horizon(self.nodes, self.dt_s), terms=tuple(terms), objective=weights,
            muscle=MuscleOptions(smooth=self.smooth, rate_limit=self.activation_rate_limit,
                                 rule=self.muscle_rule, max_shortening=self.max_shortening),
            transcription=TranscriptionOptions(momenta=self.momenta),
            guess=Guess(kind=str(self.guess), activation=self.guess_activation,
                        fit=_bool(self.guess_fit, "guess_fit")
                        and str(self.guess) == "forward"),
            solver=SolverOptions(max_iter=self.max_iter, tol=self.tol,
                                 print_level=self.print_level, hessian=self.hessian,
                                 objective_scaling=self.objective_scaling,
                                 objective_scaling_target=self.objective_scaling_target,
                                 compile=self.compile, ipopt=dict(self.ipopt_options)),
            name="grasp")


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
        with locked joints, :meth:`~musclefinger.MuscleSet.acting`).
    guess_fit:
        With ``guess.fit``, the fitted guess's record (its activations, term violation,
        forward runs and time [s]; ``summary.json``'s ``guess_fit``); empty otherwise.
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
        if self.guess_fit:
            out["guess_fit"] = dict(self.guess_fit)
        out.update(self.verification.summary())
        out.update(self.spiral)
        return out


#: Former name of :class:`Solution`.
GraspSolution = Solution


def _resolve_path(problem: Problem, name: str) -> str:
    """A URDF or TOML name relative to the problem's file, where that file exists."""
    if problem.source and (name.endswith(".urdf") or name.endswith(".toml")):
        cand = Path(problem.source).parent / name
        if cand.exists():
            return str(cand)
    return name


def load_problem_models(problem: Problem):
    """The model and muscle set a problem names (paths relative to its file), the set with
    the passive joint properties the problem names (:func:`with_problem_passive`).

    With ``problem.locked`` the model has those joints locked and the muscle set keeps
    the muscles that cross a free joint (:meth:`musclefinger.MuscleSet.acting`;
    the others are named in its ``omitted``)."""
    from ..model import load_model, lock_joints
    from ..muscles import load_muscles

    model = load_model(_resolve_path(problem, problem.model))
    if problem.locked:
        try:
            model = lock_joints(model, problem.locked)
        except MuscleFingerError as exc:
            field = exc.field if isinstance(exc.field, str) and exc.field.startswith("locked") \
                else "locked"
            raise ProblemFileError(exc.message, file=problem.source, field=f"model.{field}",
                                   value=exc.value, valid=exc.valid, hint=exc.hint) from exc
    muscles = None
    if problem.muscles is not None:
        muscles = load_muscles(model, _resolve_path(problem, problem.muscles))
        muscles = with_problem_passive(problem, model, muscles)
        if problem.locked:
            muscles = muscles.acting()
    return model, muscles


def with_problem_passive(problem: Problem, model, muscles):
    """``muscles`` with the passive joint properties ``problem.passive`` names: unchanged
    when it names none, without any for ``"none"``, else those of the file or bundled name
    (:func:`musclefinger.load_passive`, a path relative to the problem's file)."""
    from ..muscles import load_passive

    name = problem.passive
    if name is None or muscles is None:
        return muscles
    if name == "none":
        return muscles.with_passive(None)
    return muscles.with_passive(load_passive(model, _resolve_path(problem, name)))


class DMOCC:
    """Builds the NLP once for a model, muscle set and problem; :meth:`solve` runs it.

    Parameters
    ----------
    model, muscles:
        The :class:`~musclefinger.Model` and :class:`~musclefinger.MuscleSet` (None for
        a torque-driven problem).
    problem:
        A :class:`Problem` or :class:`GraspProblem`.
    """

    def __init__(self, model, muscles, problem: Problem | GraspProblem, *, sym=None) -> None:
        if isinstance(problem, GraspProblem):
            problem = problem.to_problem()
        if not isinstance(problem, Problem):
            raise OCPError("expects a Problem or GraspProblem", field="problem",
                           value=type(problem).__name__, valid="Problem, GraspProblem")
        t0 = time.perf_counter()
        self.problem = problem
        self.model = model
        self.compiled = False
        muscles = with_problem_passive(problem, model, muscles)
        self.tr = Transcription(problem, model, muscles, sym=sym)
        self.muscles = self.tr.muscles
        self.sym = self.tr.sym
        stages = None
        if problem.solver.compile is not False:
            from .compile import compiled_stages

            stages = compiled_stages(self.tr)
            self.compiled = stages is not None
        self.nlp: NLPFunctions = assemble(self.tr, stages=stages)
        self._unpack = self.tr.unpack_function().map(self.tr.N + 1)
        self.lbx, self.ubx = self.tr.variable_bounds()
        self.lbg, self.ubg = self.tr.constraint_bounds()
        self.build_time_s = time.perf_counter() - t0
        #: the last fitted guess's record (``guess.fit``): its activations, term
        #: violation, forward runs and time; None before one is made
        self.guess_fit: dict | None = None

    # ----------------------------------------------------------------------------------
    def initial_guess(self) -> tuple[Trajectory, np.ndarray]:
        """The guess trajectory on the nodes, and its torques (N + 1, nu)."""
        g = self.problem.guess
        kind = self.problem.guess_kind
        if g.fit and kind != "forward":
            raise OCPError("only a forward guess is fitted, and guess.kind 'auto' is "
                           "'interpolate' for a problem with a final configuration",
                           file=self.problem.source, field="guess.fit", value=True,
                           valid="false, or guess.kind 'forward'")
        if kind == "forward":
            return self._forward_guess()
        if kind == "interpolate":
            return self._interpolated_guess()
        return self._previous_guess(Path(kind))

    def _guess_levels(self) -> tuple[np.ndarray, np.ndarray]:
        tr, g = self.tr, self.problem.guess
        if tr.nm:
            act = g.activation
            if act is None:
                levels = tr.a0.copy()
            elif isinstance(act, dict):
                levels = tr.a0.copy()
                for k, v in act.items():
                    levels[self.muscles.names.index(k)] = v
            else:
                levels = np.asarray(act, dtype=float)
            levels = np.clip(levels, tr.a0, 1.0)
        else:
            levels = np.zeros(0)
        tau = np.zeros(tr.nu)
        if g.torque is not None:
            if len(g.torque) != tr.nu:
                raise OCPError(f"the problem has {tr.nu} actuated degrees of freedom",
                               file=self.problem.source, field="guess.torque",
                               value=list(g.torque), valid=f"{tr.nu} numbers")
            tau = np.clip(np.asarray(g.torque), tr.tau_lower, tr.tau_upper)
        return levels, tau

    def _forward_guess(self) -> tuple[Trajectory, np.ndarray]:
        """A forward simulation at constant controls, sampled on the nodes (their
        activations fitted to the problem's terms with ``guess.fit``)."""
        levels, tau = self._guess_levels()
        if self.problem.guess.fit:
            return self._fitted_guess(levels, tau)
        return self._forward_run(levels, tau)

    def _term_violation(self, guess: tuple[Trajectory, np.ndarray]) -> tuple[float, float]:
        """(summed violation of the term rows, the target rows' distance from their boxes'
        centres) at a guess, in the rows' scaled units. Rows at every node (joint and
        path bounds) are summed over the nodes, so their weight grows with N against the
        final node's target; the search prefers zero violation of both, which the
        grasp's fitted guesses reach at every N of the benchmark."""
        x0, par = self.start_point(*guess)
        g = np.asarray(self.nlp.g(x0, par)).ravel()
        viol = off = 0.0
        for b in self.tr.blocks:
            if not b.term:
                continue
            v = g[b.row0:b.row0 + b.m * b.count]
            lo, hi = np.tile(b.lower, b.count), np.tile(b.upper, b.count)
            viol += float(np.sum(np.maximum(lo - v, 0.0) + np.maximum(v - hi, 0.0)))
            if b.name.startswith("target_"):
                off += float(np.sum(np.abs(v - 0.5 * (lo + hi))))
        return viol, off

    def _fitted_guess(self, levels: np.ndarray, tau: np.ndarray
                      ) -> tuple[Trajectory, np.ndarray]:
        """:attr:`~.problem.Guess.fit`: a coordinate search over each muscle's constant
        activation on :data:`~.problem.FIT_LEVELS`, from ``levels``, for the forward run
        that violates the problem's terms least (ties: nearest the targets' centres)."""
        tr = self.tr
        if not tr.nm:
            raise OCPError("a fitted guess chooses the muscles' activations, and the "
                           "problem has no muscles", file=self.problem.source,
                           field="guess.fit", value=True, valid="false")
        t0 = time.perf_counter()
        runs: dict[tuple[float, ...], tuple[tuple[float, float], Any]] = {}
        # the start's isometric CC states (a Brent solve each), per muscle and level: one
        # muscle's depends on its own activation alone, and the search moves one at a time
        lengths = self.muscles.lengths(tr.q_start)
        iso: dict[tuple[int, float], float] = {}

        def start_states(key: tuple[float, ...]) -> np.ndarray:
            for j, a in enumerate(key):
                if (j, a) not in iso:
                    iso[(j, a)] = isometric_cc_state(float(lengths[j]), a,
                                                     self.muscles.muscles[j].hill,
                                                     self.problem.muscle.smooth)
            return np.array([iso[(j, a)] for j, a in enumerate(key)])

        def score(lv: np.ndarray) -> tuple[float, float]:
            key = tuple(float(a) for a in lv)
            if key not in runs:
                try:
                    guess = self._forward_run(np.array(key), tau, start_states(key))
                except OCPError:  # this level's forward run failed: not a candidate
                    runs[key] = ((math.inf, math.inf), None)
                else:
                    viol, off = self._term_violation(guess)
                    if not (math.isfinite(viol) and math.isfinite(off)):
                        runs[key] = ((math.inf, math.inf), None)  # a run gone non-finite
                    else:  # round-off in the violation must not decide between two levels
                        runs[key] = ((round(viol, 9), off), guess)
            return runs[key][0]

        best_lv = np.array(levels, dtype=float)
        best = score(best_lv)
        for _ in range(FIT_SWEEPS):
            moved = False
            for j in range(tr.nm):
                for a in FIT_LEVELS:
                    trial = best_lv.copy()
                    trial[j] = max(a, tr.a0[j])
                    sc = score(trial)
                    if sc < best:
                        best, best_lv, moved = sc, trial, True
            if not moved:
                break
        guess = runs[tuple(float(a) for a in best_lv)][1]
        if guess is None:
            raise OCPError("no forward simulation for the fitted guess succeeded",
                           file=self.problem.source, field="guess.fit", value=True,
                           valid="false, or another guess.kind")
        self.guess_fit = {"activation": [float(a) for a in best_lv],
                          "term_violation": best[0], "forward_runs": len(runs),
                          "time_s": time.perf_counter() - t0, "trajectory": guess[0]}
        return guess

    def _forward_run(self, levels: np.ndarray, tau: np.ndarray,
                     dl_cc0_m: np.ndarray | None = None) -> tuple[Trajectory, np.ndarray]:
        """A forward simulation at constant activations ``levels`` and torques ``tau``
        (from the CC states ``dl_cc0_m`` [m]; None: isometric at the start)."""
        from ..dynamics import JointTorqueSchedule, tendon_frequency

        tr = self.tr
        muscles = self.muscles
        sched = ActivationSchedule.constant(levels, muscles.hill) if tr.nm else None
        kw: dict[str, Any] = {"q0": tr.q_start, "dl_cc0_m": dl_cc0_m}
        if self.problem.start.velocity is not None:
            kw["v0"] = np.asarray(self.problem.start.velocity)
        if tr.nu and np.any(tau != 0):
            full = np.zeros(tr.nv)
            full[tr.actuated_dofs] = tau
            kw["joint_torques"] = JointTorqueSchedule.constant(full)
        last: Exception | None = None
        T = self.problem.horizon.duration_s
        # the run's step h / k is within the undamped stability limit of the tendon
        # oscillation, h omega < 2 (dynamics.scales.tendon_frequency): the DEL at the
        # problem's own step is the optimiser's to satisfy, but a forward run beyond
        # the limit at constant activation may blow up and make a useless guess
        omega = tendon_frequency(self.model, muscles, tr.q_start) if tr.nm else 0.0
        k0 = max(1, math.ceil(tr.h * omega / 2.0 - 1e-9))
        for k in (k0, 2 * k0, 5 * k0, 10 * k0, 20 * k0):
            vi = tr.integrator(k)
            try:
                traj = vi.run(sched, T, **kw)
                return traj.subsample(k), np.tile(tau, (tr.N + 1, 1))
            except ConvergenceError as exc:
                last = exc
        raise OCPError(f"the forward simulation for the initial guess failed: {last}",
                       field="guess.kind", value="forward",
                       valid="'interpolate' or a previous solution")

    def _interpolated_guess(self) -> tuple[Trajectory, np.ndarray]:
        """The geodesic from the start to the final configuration; muscles isometric."""
        tr = self.tr
        finals = self.problem.terms_of(FinalConfiguration)
        if not finals:
            raise OCPError("an interpolated guess needs a final configuration term",
                           file=self.problem.source, field="guess.kind", value="interpolate",
                           valid="'forward', or add a final configuration")
        q1 = np.asarray(finals[0].configuration, dtype=float)
        s = np.linspace(0.0, 1.0, tr.N + 1)
        q = np.array([pin.interpolate(self.model.pin, tr.q_start, q1, float(si)) for si in s])
        levels, tau = self._guess_levels()
        n = tr.N + 1
        if tr.nm:
            dl = np.array([self.muscles.isometric_states(qi, levels,
                                                         self.problem.muscle.smooth)
                           for qi in q])
            act = np.tile(levels, (n, 1))
        else:
            dl = act = np.zeros((n, 0))
        return _guess_trajectory(self.model, tr, q, dl, np.zeros_like(dl), act), \
            np.tile(tau, (n, 1))

    def _previous_guess(self, path: Path) -> tuple[Trajectory, np.ndarray]:
        """A previous solution.npz (and its controls.npz), resampled onto the nodes."""
        from ..fileio import load_npz

        tr = self.tr
        z = load_npz(path, ("t_s", "q", "dl_cc_m", "v_cc_m_s", "activation"))
        t_old = np.asarray(z["t_s"], dtype=float)
        if z["q"].ndim != 2 or z["q"].shape[1] != tr.nq or z["q"].shape[0] != t_old.size:
            raise OCPError("the previous result does not match the model", file=path,
                           field="q", value=z["q"].shape, valid=f"(n, {tr.nq})")
        for k in ("dl_cc_m", "v_cc_m_s", "activation"):
            if z[k].ndim != 2 or z[k].shape != (t_old.size, tr.nm):
                raise OCPError("the previous result does not match the muscle set", file=path,
                               field=k, value=z[k].shape, valid=f"({t_old.size}, {tr.nm})")
        if t_old.size < 2 or not np.all(np.diff(t_old) > 0):
            raise OCPError("the previous result's times do not increase", file=path,
                           field="t_s", value=t_old[:5].tolist(), valid="increasing times")
        for k in ("t_s", "q", "dl_cc_m", "v_cc_m_s", "activation"):
            if not np.all(np.isfinite(z[k])):
                raise OCPError("the previous result holds non-finite values", file=path,
                               field=k, value="NaN/inf", valid="finite numbers")
        tau_old = np.zeros((t_old.size, tr.nu))
        ctrl = path.with_name("controls.npz")
        if tr.nu and ctrl.is_file():
            c = load_npz(ctrl, ("tau",))
            if c["tau"].shape == (t_old.size, tr.nu):
                tau_old = c["tau"]
        t_new = np.clip(tr.h * np.arange(tr.N + 1), t_old[0], t_old[-1])
        idx = np.clip(np.searchsorted(t_old, t_new, side="right") - 1, 0, t_old.size - 2)
        s = (t_new - t_old[idx]) / (t_old[idx + 1] - t_old[idx])
        q = np.array([pin.interpolate(self.model.pin, z["q"][i], z["q"][i + 1], float(si))
                      for i, si in zip(idx, s, strict=True)])

        def lin(a):
            return a[idx] + (a[idx + 1] - a[idx]) * s[:, None]

        return _guess_trajectory(self.model, tr, q, lin(z["dl_cc_m"]), lin(z["v_cc_m_s"]),
                                 lin(z["activation"])), lin(tau_old)

    # ----------------------------------------------------------------------------------
    def start_point(self, guess: Trajectory, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(x0, NLP parameters) of a guess."""
        x0, ref = self.tr.start_point(guess.q, guess.dl_cc_m, guess.v_cc_m_s,
                                      guess.activation, tau)
        return x0, parameters(self.tr, ref)

    def objective_value(self, x: np.ndarray, p: np.ndarray) -> tuple[float, dict[str, float]]:
        """The objective in its own units, and each term's integral (unweighted)."""
        tr = self.tr
        N = tr.N
        W = np.asarray(x).reshape(tr.nw, N + 1, order="F")
        R = np.asarray(p[:-1]).reshape(tr.nq, N + 1, order="F")
        terms = {}
        total = 0.0
        for name, fn in tr.objective_terms.items():
            s = tr.objective_spans.get(name, 1)
            if s == 1:
                vals = np.asarray(fn.map(N + 1)(W, R)).ravel()
                terms[name] = float(tr.h * vals @ tr.quadrature)
            else:  # h times the sum over the N + 2 - s windows
                n = N + 2 - s
                args = [W[:, a:a + n] for a in range(s)] + [R[:, a:a + n] for a in range(s)]
                vals = np.asarray(fn.map(n)(*args, tr.h)).ravel()
                terms[name] = float(tr.h * np.sum(vals))
            total += tr.problem.objective[name] * terms[name]
        return total, terms

    def solve(self, guess: tuple[Trajectory, np.ndarray] | Trajectory | None = None) -> Solution:
        """Solve from ``guess`` (default :meth:`initial_guess`), verify, and return."""
        if guess is None:
            guess = self.initial_guess()
        if isinstance(guess, Trajectory):
            guess = (guess, np.zeros((guess.t_s.size, self.tr.nu)))
        gtraj, gtau = guess
        if gtraj.q.shape != (self.tr.N + 1, self.tr.nq):
            raise OCPError("the guess does not match the problem's nodes", field="guess",
                           value=gtraj.q.shape, valid=f"({self.tr.N + 1}, {self.tr.nq})")
        x0, par = self.start_point(gtraj, gtau)
        j0, _ = self.objective_value(x0, par)
        f0 = float(self.nlp.f(x0, par))
        report = solve_nlp(self.nlp, x0, par, self.lbx, self.ubx, self.lbg, self.ubg,
                           self.problem.solver)
        t0 = time.perf_counter()
        traj, tau = self.trajectory(report.x, par)
        ver = verify_solution(self.tr, traj, tau)
        obj, terms = self.objective_value(report.x, par)
        success = report.solved and ver.ok
        spiral = _spiral_summary(traj.fingertip_m) if traj.fingertip_m is not None \
            and self.problem.terms_of(FrameTarget) else {}
        dof_names = tuple(_dof_name(self.model, i) for i in self.tr.actuated_dofs)
        return Solution(problem=self.problem, status=report.status, success=success,
                        report=report, verification=ver, trajectory=traj, guess=gtraj,
                        torques=tau, guess_torques=gtau, actuated_dofs=dof_names,
                        objective=obj, initial_objective=j0, objective_terms=terms,
                        objective_normalized=report.objective_scaled,
                        initial_objective_normalized=f0,
                        build_time_s=self.build_time_s,
                        verify_time_s=time.perf_counter() - t0, spiral=spiral,
                        muscles_omitted=tuple(getattr(self.muscles, "omitted", ()) or ()),
                        guess_fit=self._fit_record(gtraj))

    def _fit_record(self, guess: Trajectory) -> dict:
        """The fitted guess's record if ``guess`` is the last fitted guess, else empty."""
        fit = self.guess_fit
        if fit is None or fit["trajectory"] is not guess:
            return {}
        return {k: v for k, v in fit.items() if k != "trajectory"}

    # ----------------------------------------------------------------------------------
    def trajectory(self, x: np.ndarray, p: np.ndarray) -> tuple[Trajectory, np.ndarray]:
        """The trajectory and torques of an NLP point."""
        tr = self.tr
        N, h, dm = tr.N, tr.h, tr.dm
        W = ca.DM(np.asarray(x).reshape(tr.nw, N + 1, order="F"))
        R = ca.DM(np.asarray(p[:-1]).reshape(tr.nq, N + 1, order="F"))
        Q, L, V, A, U, F, LM = (np.asarray(m) for m in self._unpack(W, R))
        Q = Q.reshape(tr.nq, -1)
        tau = U.T.reshape(N + 1, tr.nu) if tr.nu else np.zeros((N + 1, 0))
        gen = tr.selection @ tau.T if tr.nu else np.zeros((tr.nv, N + 1))
        mdl = self.model.pin
        data = mdl.createData()
        left, right = tr.legendre_transforms(Q, L.reshape(tr.nm, N + 1), tau)
        pm = np.zeros((N + 1, tr.nv))
        pm[0], pm[1:] = left[:, 0], right.T
        v = np.empty_like(pm)
        kin, pot = np.empty(N + 1), np.empty(N + 1)
        fid = self.model.frame_id(self.model.fingertip_frame) if self.model.fingertip_frame \
            else None
        tip = np.empty((N + 1, 3)) if fid is not None else None
        for i in range(N + 1):
            m = pin.crba(mdl, data, Q[:, i])
            m = np.triu(m) + np.triu(m, 1).T
            v[i] = np.linalg.solve(m, pm[i])
            kin[i] = 0.5 * pm[i] @ v[i]
            pot[i] = float(dm.potential_energy(Q[:, i]))  # gravity + passive elastic
            if fid is not None:
                pin.framesForwardKinematics(mdl, data, Q[:, i])
                tip[i] = data.oMf[fid].translation
        u = np.asarray(self.sym.difference.map(N)(Q[:, :-1], Q[:, 1:]))
        qf = np.asarray(dm.generalized_force.map(N + 1)(Q, L)) + gen
        work = np.zeros(N + 1)
        dw = np.sum(0.5 * (qf[:, :-1] + qf[:, 1:]) * u, axis=0)
        if dm.damping is not None:  # work of the discrete damping forces, -u^T C u / h
            dw = dw - np.sum(u * (np.asarray(dm.damping) @ u), axis=0) / h
        work[1:] = np.cumsum(dw)
        ang = imp = None
        if dm.angular_momentum is not None and not tr.nu:
            ang = np.asarray(dm.angular_momentum.map(N + 1)(Q, pm.T)).T
            inc = np.asarray(dm.moment_increment.map(N)(Q[:, :-1], Q[:, 1:], L[:, :-1],
                                                        L[:, 1:], h)).T
            imp = np.vstack([np.zeros(3), np.cumsum(inc, axis=0)])
        nm = tr.nm
        traj = Trajectory(
            model=self.model.name, integrator="dmocc", t_s=h * np.arange(N + 1), q=Q.T.copy(),
            v=v, activation=A.T.reshape(N + 1, nm), dl_cc_m=L.T.reshape(N + 1, nm),
            v_cc_m_s=V.T.reshape(N + 1, nm), l_mtc_m=LM.T.reshape(N + 1, nm),
            f_mtc_n=F.T.reshape(N + 1, nm), kinetic_j=kin, potential_j=pot, work_j=work,
            muscle_names=self.muscles.names if nm else (), fingertip_m=tip, p=pm,
            angular_momentum=ang, angular_impulse=imp, dt_s=h)
        return traj, tau


def _dof_name(model, idx_v: int) -> str:
    mdl = model.pin
    for i in range(1, mdl.njoints):
        j = mdl.joints[i]
        if j.idx_v <= idx_v < j.idx_v + j.nv:
            return mdl.names[i] if j.nv == 1 else f"{mdl.names[i]}[{idx_v - j.idx_v}]"
    return str(idx_v)


def _guess_trajectory(model, tr: Transcription, q, dl, vcc, act) -> Trajectory:
    n = q.shape[0]
    zeros = np.zeros(n)
    tip = None
    if model.fingertip_frame:
        mdl = model.pin
        data = mdl.createData()
        fid = model.frame_id(model.fingertip_frame)
        tip = np.empty((n, 3))
        for i in range(n):
            pin.framesForwardKinematics(mdl, data, q[i])
            tip[i] = data.oMf[fid].translation
    nm = tr.nm
    return Trajectory(model=model.name, integrator="guess", t_s=tr.h * np.arange(n), q=q,
                      v=np.zeros((n, model.nv)), activation=act, dl_cc_m=dl, v_cc_m_s=vcc,
                      l_mtc_m=np.zeros((n, nm)), f_mtc_n=np.zeros((n, nm)), kinetic_j=zeros,
                      potential_j=zeros, work_j=zeros, fingertip_m=tip,
                      muscle_names=tr.muscles.names if nm else (), dt_s=tr.h)


def _spiral_summary(tip: np.ndarray) -> dict:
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


def solve_problem(problem: Problem, *, model=None, muscles=None) -> Solution:
    """Load the problem's model and muscles (unless given), build, solve and verify."""
    if model is None:
        model, loaded = load_problem_models(problem)
        muscles = loaded if muscles is None else muscles
    return DMOCC(model, muscles, problem).solve()


def solve_grasp(model, muscles, problem: GraspProblem | None = None,
                **changes: Any) -> Solution:
    """Build and solve the grasp (``changes`` override ``problem``'s fields)."""
    problem = problem or GraspProblem()
    if changes:
        problem = replace(problem, **changes)
    return DMOCC(model, muscles, problem).solve()
