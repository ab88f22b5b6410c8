"""DMOCC: build, solve and verify an optimal control problem (paper section 6).

:class:`DMOCC` takes a :class:`~.problem.Problem` with its model and muscle set, builds
the transcription (:mod:`.transcription`) and its sparse derivatives (:mod:`.assembly`)
once, and :meth:`DMOCC.solve` runs the solver (:mod:`.solver`) from an initial guess
(:mod:`.guess`), turns the optimum into a
:class:`~musclefinger.dynamics.trajectory.Trajectory`, verifies it (:mod:`.verify`) and
returns a :class:`~.solution.Solution`. :func:`solve_problem` does all of it from a
problem alone; :func:`load_problem_models` loads the model and muscle set a problem names
(:func:`load_checked_problem`: a problem file's, its names checked against them).

``success`` is true only when the solver reports ``Solve_Succeeded`` (or the acceptable
level) *and* every verification check holds (targets reached, bounds kept, discrete
equations at round-off); the solver's status is reported as it is.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin

from ..dynamics.trajectory import Trajectory
from ..errors import MuscleFingerError, OCPError, ProblemFileError
from ..model import add_objects, load_model, lock_joints
from ..muscles import load_muscles, load_passive
from .assembly import NLPFunctions, assemble
from .compile import compiled_stages
from .guess import initial_guess, start_point
from .problem import FrameTarget, Problem, check_against_model
from .problem_file import load_problem
from .solution import Solution, dof_name, spiral_summary
from .solver import solve_nlp
from .transcription import Transcription
from .verify import verify_solution

__all__ = ["DMOCC", "solve_problem", "load_problem_models", "load_checked_problem",
           "with_problem_muscles"]


def _resolve_path(problem: Problem, name: str) -> str:
    """A URDF or TOML name relative to the problem's file, where that file exists."""
    if problem.source and (name.endswith(".urdf") or name.endswith(".toml")):
        cand = Path(problem.source).parent / name
        if cand.exists():
            return str(cand)
    return name


def load_problem_models(problem: Problem):
    """The model and muscle set a problem names (paths relative to its file), the set with
    the muscle model and passive joint properties the problem names
    (:func:`with_problem_muscles`).

    With ``problem.locked`` the model has those joints locked and the muscle set keeps
    the muscles that cross a free joint (:meth:`musclefinger.MuscleSet.acting`;
    the others are named in its ``omitted``); with ``problem.objects`` the model has them
    added (:func:`musclefinger.model.add_objects`) and the muscles act on it
    (:meth:`musclefinger.MuscleSet.in_scene`)."""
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
        muscles = with_problem_muscles(problem, model, muscles)
        if problem.locked:
            muscles = muscles.acting()
    if problem.gravity_m_s2 is not None:
        model = model.with_gravity(problem.gravity_m_s2)  # the muscle set fits the copy
    if problem.objects:
        model = add_objects(model, problem.objects)
        muscles = None if muscles is None else muscles.in_scene(model)
    return model, muscles


def load_checked_problem(path_or_bundled_name: str | os.PathLike):
    """Read a problem file, load its model and muscle set and check the names against them.

    Returns ``(problem, model, muscles)`` (``muscles`` None for a torque-driven problem),
    ready for ``DMOCC(model, muscles, problem)``; a joint, frame or muscle the model lacks is
    a :class:`~musclefinger.errors.ProblemFileError` naming the file.
    """
    problem = load_problem(path_or_bundled_name)
    model, muscles = load_problem_models(problem)
    try:
        check_against_model(problem, model, muscles)
    except ProblemFileError:
        raise
    except MuscleFingerError as exc:
        raise ProblemFileError(exc.message, file=problem.source, field=exc.field,
                               value=exc.value, valid=exc.valid, hint=exc.hint) from exc
    return problem, model, muscles


def with_problem_muscles(problem: Problem, model, muscles):
    """``muscles`` in the problem's muscle model (``problem.muscle.model``,
    :meth:`musclefinger.MuscleSet.with_muscle_model`) and with the passive joint properties
    ``problem.passive`` names: unchanged when it names none, without any for ``"none"``,
    else those of the file or bundled name (:func:`musclefinger.load_passive`, a path
    relative to the problem's file)."""
    if muscles is None:
        return None
    try:
        muscles = muscles.with_muscle_model(problem.muscle.model)
    except MuscleFingerError as exc:
        raise ProblemFileError(f"the muscle set has no {problem.muscle.model} form: "
                               f"{exc.message}", file=problem.source, field="muscle.model",
                               value=problem.muscle.model, valid=exc.valid) from exc
    name = problem.passive
    if name is None:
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
        A :class:`Problem` (the grasp's: :func:`~.grasp.grasp_problem`).
    """

    def __init__(self, model, muscles, problem: Problem, *, sym=None) -> None:
        if not isinstance(problem, Problem):
            raise OCPError("expects a Problem", field="problem",
                           value=type(problem).__name__,
                           valid="a Problem (the grasp's: grasp_problem())")
        t0 = time.perf_counter()
        self.problem = problem
        self.model = model
        self.compiled = False
        muscles = with_problem_muscles(problem, model, muscles)
        self.tr = Transcription(problem, model, muscles, sym=sym)
        self.muscles = self.tr.muscles
        self.sym = self.tr.sym
        stages = None
        if problem.solver.compile is not False:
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
        """The guess trajectory on the nodes, and its torques (N + 1, nu)
        (:func:`~.guess.initial_guess`; a fitted guess's record in :attr:`guess_fit`)."""
        guess, record = initial_guess(self.model, self.tr, self.nlp)
        if record is not None:
            self.guess_fit = record
        return guess

    # ----------------------------------------------------------------------------------
    def start_point(self, guess: Trajectory, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(x0, NLP parameters) of a guess."""
        return start_point(self.tr, guess, tau)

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
        spiral = spiral_summary(traj.fingertip_m) if traj.fingertip_m is not None \
            and self.problem.terms_of(FrameTarget) else {}
        dof_names = tuple(dof_name(self.model, i) for i in self.tr.actuated_dofs)
        return Solution(problem=self.problem, status=report.status, success=success,
                        report=report, verification=ver, trajectory=traj, guess=gtraj,
                        torques=tau, guess_torques=gtau, actuated_dofs=dof_names,
                        objective=obj, initial_objective=j0, objective_terms=terms,
                        objective_normalized=report.objective_scaled,
                        initial_objective_normalized=f0,
                        build_time_s=self.build_time_s,
                        verify_time_s=time.perf_counter() - t0, spiral=spiral,
                        muscles_omitted=tuple(getattr(self.muscles, "omitted", ()) or ()),
                        guess_fit=self._fit_record(gtraj), **self._activation_record())

    def _activation_record(self) -> dict:
        """The activation constants used and their sources (with activation dynamics)."""
        m = self.problem.muscle
        if not m.activation_dynamics:
            return {}
        return {"activation_constants": m.activation_constants(self.muscles),
                "activation_constant_sources": m.activation_constant_sources(self.muscles)}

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
            if tr.potential:  # + the muscles' springs
                pot[i] += float(dm.elastic["energy"](Q[:, i], L[:, i]))
            if fid is not None:
                pin.framesForwardKinematics(mdl, data, Q[:, i])
                tip[i] = data.oMf[fid].translation
        u = np.asarray(self.sym.difference.map(N)(Q[:, :-1], Q[:, 1:]))
        if tr.potential:  # the actuators' nodal forces and the CCs' work
            qf = np.asarray(gen, dtype=float).reshape(self.sym.nv, N + 1)
        else:
            qf = np.asarray(dm.generalized_force.map(N + 1)(Q, L)) + gen
        work = np.zeros(N + 1)
        dw = np.sum(0.5 * (qf[:, :-1] + qf[:, 1:]) * u, axis=0)
        if tr.potential and tr.nm:
            dw = dw + np.asarray(dm.elastic["work"].map(N)(Q[:, :-1], Q[:, 1:], L[:, :-1],
                                                           L[:, 1:])).ravel()
        if dm.damping is not None:  # work of the discrete damping forces, -u^T C u / h
            dw = dw - np.sum(u * (np.asarray(dm.damping) @ u), axis=0) / h
        if dm.contact_force is not None:  # the contacts' at the midpoints, Q_c . u
            qm = np.asarray(self.sym.interpolate.map(N)(Q[:, :-1], Q[:, 1:], 0.5))
            dw = dw + np.sum(np.asarray(dm.contact_force.map(N)(qm, u / h)) * u, axis=0)
        work[1:] = np.cumsum(dw)
        ang = imp = None
        if dm.angular_momentum is not None and not tr.nu:
            ang = np.asarray(dm.angular_momentum.map(N + 1)(Q, pm.T)).T
            impulse = dm.elastic["impulse"] if tr.potential else dm.moment_increment
            inc = np.asarray(impulse.map(N)(Q[:, :-1], Q[:, 1:], L[:, :-1], L[:, 1:], h)).T
            imp = np.vstack([np.zeros(3), np.cumsum(inc, axis=0)])
        nm = tr.nm
        traj = Trajectory(
            model=self.model.name, integrator="dmocc", t_s=h * np.arange(N + 1), q=Q.T.copy(),
            v=v, activation=A.T.reshape(N + 1, nm), dl_cc_m=L.T.reshape(N + 1, nm),
            v_cc_m_s=V.T.reshape(N + 1, nm), l_mtc_m=LM.T.reshape(N + 1, nm),
            f_mtc_n=F.T.reshape(N + 1, nm), kinetic_j=kin, potential_j=pot, work_j=work,
            muscle_names=self.muscles.names if nm else (), fingertip_m=tip, p=pm,
            angular_momentum=ang, angular_impulse=imp, dt_s=h,
            excitation=np.asarray(W)[tr.layout["exc"]].T.copy() if tr.ne else None)
        traj.add_contact_report(tr.contacts, self.sym)
        return traj, tau


def solve_problem(problem: Problem, *, model=None, muscles=None) -> Solution:
    """Load the problem's model and muscles (unless given), build, solve and verify."""
    if model is None:
        model, loaded = load_problem_models(problem)
        muscles = loaded if muscles is None else muscles
    return DMOCC(model, muscles, problem).solve()
