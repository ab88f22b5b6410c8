"""The NLP solver driver: IPOPT on assembled DMOCC functions.

:func:`solve_nlp` runs the solver and returns a typed :class:`SolveReport`: the status as
IPOPT gives it, iterations, restoration-phase iterations, the time in function
evaluations against the rest (linear algebra), and the final iterate with its multipliers.
Nothing here changes process-wide state for longer than a solve: a SIGINT handler is
installed only while IPOPT runs, in the main thread, and restored after it (Ctrl-C then
ends the solve after the current iteration, the last iterate kept, with the status
``Interrupted_By_User``).

Hessian strategies (:attr:`~.problem.SolverOptions.hessian`): ``exact`` (the Lagrangian
Hessian), ``gauss-newton`` (the objective's alone: positive semidefinite, robust far from
a solution, linearly convergent near it) and ``hybrid`` (Gauss-Newton to a loose
tolerance, then the exact Hessian warm-started from there).
"""

from __future__ import annotations

import os
import re
import signal
import tempfile
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from ..errors import OCPError
from .assembly import NLPFunctions
from .problem import SolverOptions

__all__ = ["SolveReport", "solve_nlp", "objective_scaling_factor", "log_counts"]


@dataclass
class SolveReport:
    """What the solver did.

    Attributes
    ----------
    status:
        IPOPT's return status (e.g. ``Solve_Succeeded``) or ``Interrupted_By_User``.
    solved:
        True only for ``Solve_Succeeded`` (or ``Solved_To_Acceptable_Level``) without an
        interrupt.
    iterations:
        Iterations in all (both phases of ``hybrid``).
    restoration_iterations:
        Iterations spent in IPOPT's restoration phase.
    inertia_corrections:
        Iterations at which IPOPT regularised the Lagrangian Hessian (:func:`log_counts`).
    phases:
        Per phase: hessian, status, iterations, restoration iterations.
    solve_time_s, function_time_s:
        Wall time of the solver call(s), and the part of it in function evaluations (the
        rest is linear algebra and IPOPT's own work).
    x, lam_g, lam_x:
        Final iterate and multipliers.
    objective_scaled:
        The NLP's objective at the final iterate (before IPOPT's own scaling).
    objective_scaling_factor:
        IPOPT's ``obj_scaling_factor`` in the solve (:func:`objective_scaling_factor`).
    """

    status: str
    solved: bool
    iterations: int
    restoration_iterations: int
    solve_time_s: float
    function_time_s: float
    x: np.ndarray
    lam_g: np.ndarray
    lam_x: np.ndarray
    objective_scaled: float
    phases: list[dict] = field(default_factory=list)
    objective_scaling_factor: float = 1.0
    inertia_corrections: int = 0

    def summary(self) -> dict:
        """JSON-ready numbers."""
        return {"status": self.status, "solved": self.solved, "iterations": self.iterations,
                "restoration_iterations": self.restoration_iterations,
                "inertia_corrections": self.inertia_corrections,
                "solve_time_s": self.solve_time_s, "function_time_s": self.function_time_s,
                "linear_algebra_time_s": max(self.solve_time_s - self.function_time_s, 0.0),
                "objective_scaled": self.objective_scaled,
                "objective_scaling_factor": self.objective_scaling_factor,
                "phases": self.phases}


class _IterationCallback(ca.Callback):
    """Records IPOPT's iterates and stops the solve when asked (Ctrl-C)."""

    def __init__(self, nx: int, ng: int) -> None:
        ca.Callback.__init__(self)
        self.nx, self.ng = nx, ng
        self.last_x: np.ndarray | None = None
        self.iterations = 0
        self.stop = False
        self.construct("dmocc_iterations", {})

    def request_stop(self, signum=None, frame=None) -> None:
        self.stop = True

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        n = ca.nlpsol_out(i)
        if n == "f":
            return ca.Sparsity.scalar()
        if n in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if n in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        self.last_x = np.asarray(arg[0]).reshape(-1).copy()
        self.iterations += 1
        return [1 if self.stop else 0]


#: An iteration line of IPOPT's log: the iteration (``r`` in the restoration phase), the
#: objective, inf_pr, inf_du, lg(mu), ||d||, lg(rg) (``-`` when the Hessian was not
#: regularised), alpha_du, alpha_pr, ls, and IPOPT's info string where it prints one.
_ITERATION = re.compile(
    r"^\s*\d+(r?)\s+(?:\S+\s+){5}(\S+)\s+\S+\s+\S+\s+\d+(?:\s+\S+)?\s*$", re.MULTILINE)


def log_counts(text: str) -> tuple[int, int]:
    """(restoration-phase iterations, inertia-corrected iterations) in an IPOPT log.

    An iteration is inertia-corrected where IPOPT had to add ``delta_w I`` to the
    Lagrangian Hessian (its ``lg(rg)`` column is a number): the KKT matrix had the wrong
    inertia, so the Hessian was not positive definite on the constraints' null space, and
    each such iteration costs two or more factorisations.
    """
    resto = corrected = 0
    for m in _ITERATION.finditer(text):
        resto += m.group(1) == "r"
        corrected += m.group(2) != "-"
    return resto, corrected


def objective_scaling_factor(fns: NLPFunctions, x0: np.ndarray, p: np.ndarray,
                             opts: SolverOptions) -> float:
    """IPOPT's ``obj_scaling_factor`` for :attr:`~.problem.SolverOptions.objective_scaling`:
    the number given, or for ``"guess"`` the target magnitude over ``|J(x0)|`` (1 when the
    objective vanishes at the guess or is not finite there); an ``obj_scaling_factor`` in
    ``opts.ipopt`` wins."""
    if "obj_scaling_factor" in opts.ipopt:
        return float(opts.ipopt["obj_scaling_factor"])
    if opts.objective_scaling != "guess":
        return float(opts.objective_scaling)
    f0 = abs(float(fns.f(x0, p)))
    if not np.isfinite(f0) or f0 <= 1e-300:
        return 1.0
    return float(opts.objective_scaling_target / f0)


def _ipopt(fns: NLPFunctions, hessian: str, opts: SolverOptions, cb, log: str,
           warm: bool, tol: float, obj_scale: float) -> ca.Function:
    nlp = {"x": fns.x, "p": fns.p, "f": fns.f(fns.x, fns.p), "g": fns.g(fns.x, fns.p)}
    o: dict[str, Any] = {
        "ipopt.print_level": opts.print_level,
        "ipopt.file_print_level": 5,
        "ipopt.output_file": log,
        "print_time": False,
        "calc_lam_p": False,  # no sensitivities w.r.t. the parameters (references, step)
        # the derivatives are given (assembled stage by stage): CasADi must not
        # differentiate the oracle, whose compiled functions carry no derivatives
        "no_nlp_grad": True,
        "ipopt.max_iter": int(opts.max_iter),
        "ipopt.tol": tol,
        "ipopt.constr_viol_tol": min(tol, 1e-9) if hessian != "gauss-newton-phase" else tol,
        "ipopt.linear_solver": "mumps",
        "ipopt.hessian_approximation": "exact",
        "ipopt.mu_strategy": "monotone",
        # the guesses satisfy the dynamics: start the barrier low, or its log terms
        # (bounds on activations and torques) outweigh the objective by orders of
        # magnitude and the first iterations leave the feasible region
        "ipopt.mu_init": 1e-3,
        "ipopt.obj_scaling_factor": obj_scale,
        "ipopt.sb": "yes",
        "iteration_callback": cb,
        "grad_f": fns.grad_f,
        "jac_g": fns.jac_g,
        "hess_lag": fns.hess_objective if hessian.startswith("gauss-newton") else fns.hess_lag,
    }
    if warm:
        o.update({"ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-4,
                  "ipopt.warm_start_bound_push": 1e-6, "ipopt.warm_start_mult_bound_push": 1e-6,
                  "ipopt.warm_start_bound_frac": 1e-6, "ipopt.warm_start_slack_bound_push": 1e-6,
                  "ipopt.warm_start_slack_bound_frac": 1e-6})
    o.update({f"ipopt.{k}": v for k, v in opts.ipopt.items()})
    if opts.print_level == 0:
        o["ipopt.print_level"] = 0
    try:
        return ca.nlpsol("dmocc", "ipopt", nlp, o)
    except RuntimeError as exc:  # an option IPOPT refuses (value out of range, ...)
        raise OCPError(f"IPOPT refused its options: {exc}", field="solver.ipopt",
                       value=dict(opts.ipopt)) from exc


def _run_phase(solver, args: dict, cb, log: str) -> tuple[dict, dict, float, int, int]:
    handler_set = False
    old = None
    if threading.current_thread() is threading.main_thread():
        try:
            old = signal.signal(signal.SIGINT, cb.request_stop)
            handler_set = True
        except ValueError:
            handler_set = False
    t0 = time.perf_counter()
    try:
        res = solver(**args)
        out = {k: np.asarray(v).reshape(-1) for k, v in res.items()}
    except RuntimeError as exc:  # a CasADi evaluation error inside the solve
        if cb.last_x is None:
            raise OCPError(f"the solver failed before its first iterate: {exc}") from exc
        out = {"x": cb.last_x, "lam_g": np.zeros(cb.ng), "lam_x": np.zeros(cb.nx),
               "f": np.array([np.nan])}
    finally:
        if handler_set:
            signal.signal(signal.SIGINT, old)
    wall = time.perf_counter() - t0
    stats = solver.stats()
    try:
        with open(log, encoding="utf-8", errors="replace") as fh:
            text = fh.read()
        resto, corrected = log_counts(text)
    except OSError:
        resto = corrected = -1
    return out, stats, wall, resto, corrected


def _function_time(stats: dict) -> float:
    total = 0.0
    for key, val in stats.items():
        if key.startswith("t_wall_nlp_") and isinstance(val, (int, float)):
            total += float(val)
    return total


def solve_nlp(fns: NLPFunctions, x0: np.ndarray, p: np.ndarray, lbx, ubx, lbg, ubg,
              opts: SolverOptions) -> SolveReport:
    """Solve the NLP from ``x0`` with parameters ``p``; see :class:`SolveReport`."""
    cb = _IterationCallback(fns.nx, fns.ng)
    phases = []
    if opts.hessian == "hybrid":
        plan = [("gauss-newton-phase", max(opts.hybrid_tol, opts.tol), False),
                ("exact", opts.tol, True)]
    elif opts.hessian == "gauss-newton":
        plan = [("gauss-newton", opts.tol, False)]
    else:
        plan = [("exact", opts.tol, False)]
    x, lam_g, lam_x = np.asarray(x0, dtype=float), None, None
    total_iter = total_resto = total_corrected = 0
    wall = ftime = 0.0
    status = "Not_Started"
    fval = float("nan")
    obj_scale = objective_scaling_factor(fns, x, p, opts)
    fd, log = tempfile.mkstemp(prefix="dmocc-ipopt-", suffix=".log")
    os.close(fd)
    try:
        for hessian, tol, warm in plan:
            solver = _ipopt(fns, hessian, opts, cb, log, warm and lam_g is not None, tol,
                            obj_scale)
            args = {"x0": x, "p": p, "lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}
            if warm and lam_g is not None:
                args.update(lam_g0=lam_g, lam_x0=lam_x)
            out, stats, w, resto, corrected = _run_phase(solver, args, cb, log)
            status = str(stats.get("return_status", "unknown"))
            it = int(stats.get("iter_count", 0))
            phases.append({"hessian": hessian.replace("-phase", ""), "status": status,
                           "iterations": it, "restoration_iterations": resto,
                           "inertia_corrections": corrected,
                           "solve_time_s": w})
            total_iter += it
            total_resto += max(resto, 0)
            total_corrected += max(corrected, 0)
            wall += w
            ftime += _function_time(stats)
            x, lam_g, lam_x = out["x"], out.get("lam_g"), out.get("lam_x")
            fval = float(out.get("f", [np.nan])[0])
            if cb.stop:
                status = "Interrupted_By_User"
                if cb.last_x is not None:
                    x = cb.last_x
                break
            if hessian == "gauss-newton-phase" and status not in (
                    "Solve_Succeeded", "Solved_To_Acceptable_Level", "Maximum_Iterations_Exceeded"):
                break
    finally:
        try:
            os.unlink(log)
        except OSError:
            pass
    solved = status in ("Solve_Succeeded", "Solved_To_Acceptable_Level") and not cb.stop
    return SolveReport(status=status, solved=solved, iterations=total_iter,
                       restoration_iterations=total_resto,
                       inertia_corrections=total_corrected, solve_time_s=wall,
                       function_time_s=ftime, x=np.asarray(x), lam_g=np.asarray(lam_g),
                       lam_x=np.asarray(lam_x), objective_scaled=fval, phases=phases,
                       objective_scaling_factor=obj_scale)
