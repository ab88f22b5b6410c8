"""An optimal control problem end to end: solve, verify, write results and views.

:func:`run_problem` is what ``musclefinger solve PROBLEM`` runs (``musclefinger solve
grasp`` is the bundled ``grasp.toml``). It writes into one folder:

* ``solution.npz``: the optimal trajectory (the arrays of a simulation's trajectory.npz,
  so ``musclefinger view`` and :meth:`Trajectory.load` read it), written also as
  ``trajectory.npz`` for the viewer; ``guess.npz``: the initial guess;
* ``controls.npz`` (torque actuators only): ``t_s``, ``tau`` (N + 1, nu) [N m or N] and
  ``dofs`` (the actuated degrees of freedom), of the optimum and of the guess;
* ``problem.toml``: the problem solved, as a problem file (solve it again with
  ``musclefinger solve problem.toml``);
* ``summary.json``: status, iterations, times, objective terms and every verification
  number (:meth:`~.dmocc.Solution.summary`), and the model file's identity;
* ``fingertip.png`` (Fig. 8, where the problem targets the fingertip), ``muscles.png``
  (Fig. 9: l_MTC, F_MTC, v_CC and A of each muscle), ``joints.png`` (coordinates and
  torques, for torque-driven problems);
* ``animation.html``: the motion in the browser, self-contained.

The output folder is checked before the solve starts; every file is written atomically
and the summary last, after the files it lists, so an interrupted run (Ctrl-C) still
writes its last iterate with ``status`` saying so. On Linux, in a process with one
thread, the figures are drawn by a forked child process: :func:`run_problem` starts it
before the solve (it imports matplotlib meanwhile, on the other core) and it draws while
this process writes the page. Should the child fail, the figures are drawn here, and
raise what they would raise without it.
"""

from __future__ import annotations

import signal
import sys
import threading
from pathlib import Path
from typing import Any

import numpy as np

from ..checks import check_output_dir
from ..errors import OCPError, ViewerError
from ..results import atomic_save_npz, atomic_write_bytes, atomic_write_json, model_identity
from .dmocc import DMOCC, GraspProblem, Solution, load_problem_models
from .problem import FrameTarget, Problem
from .spiral import Spiral

__all__ = ["run_problem", "run_grasp", "write_solution"]


def _spiral_points(d: dict | None) -> np.ndarray | None:
    if not d:
        return None
    sp = Spiral(tuple(d["centre_m"]), d["a_m"], d["b"], tuple(d["theta_range_rad"]),
                d["rms_mm"], d["max_mm"])
    return sp.points(200)


def _fingertip_box(problem: Problem) -> tuple[float, float, float, float] | None:
    for t in problem.terms_of(FrameTarget):
        if t.frame == "fingertip" and t.components == "xz":
            return (t.lower_m[0], t.upper_m[0], t.lower_m[1], t.upper_m[1])
    return None


def _can_fork() -> bool:
    """Whether work can go to a forked child: Linux, and no other Python thread (a fork
    copies only the calling thread, and locks another thread holds stay held)."""
    return (sys.platform.startswith("linux")
            and threading.current_thread() is threading.main_thread()
            and threading.active_count() == 1)


def _figure_worker(conn: Any, other_end: Any) -> None:
    """The child of :class:`_FigureWorker`: import matplotlib, then draw the one job sent."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    other_end.close()  # so that the parent's exit ends the recv below
    try:
        from ..viz import plots  # noqa: F401 - imported now, while the parent solves
    except Exception:  # noqa: BLE001 - the parent draws the figures itself and raises
        pass
    try:
        job = conn.recv()
        if job is None:
            return
        try:
            files = _draw_plots(**job)
        except Exception:  # noqa: BLE001 - reported; the parent draws them and raises
            conn.send((False, None))
        else:
            conn.send((True, files))
    except (EOFError, OSError):  # the parent is gone
        pass
    finally:
        conn.close()


class _FigureWorker:
    """A forked child process that draws a solution's figures (:func:`_draw_plots`).

    Started before the solve, it imports matplotlib (about half a second) on the other
    core meanwhile; sent the figures' data after the solve, it draws them while this
    process writes the page. :meth:`result` is None if the child failed or died (the
    caller then draws the figures itself, so errors are raised as without a worker).
    """

    def __init__(self) -> None:
        import multiprocessing as mp

        ctx = mp.get_context("fork")
        self._conn, end = ctx.Pipe()
        self._proc = ctx.Process(target=_figure_worker, args=(end, self._conn), daemon=True)
        self._proc.start()
        end.close()
        self._sent = False

    def draw(self, job: dict) -> bool:
        """Send the job (:func:`_draw_plots` arguments); False if the child is gone."""
        try:
            self._conn.send(job)
        except (OSError, ValueError):
            return False
        self._sent = True
        return True

    def result(self) -> list[str] | None:
        """The files the child wrote, or None if it failed; ends the child."""
        try:
            ok, files = self._conn.recv() if self._sent else (False, None)
        except (EOFError, OSError):
            ok, files = False, None
        self.close()
        return files if ok else None

    def close(self) -> None:
        """End the child: it stops when told there is no job, or after its job (waited
        for up to 5 s), else it is terminated."""
        if self._proc is None:
            return
        if not self._sent:
            try:
                self._conn.send(None)
            except (OSError, ValueError):
                pass
        self._proc.join(timeout=5.0)
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join()
        self._conn.close()
        self._proc = None


def _figure_job(sol: Solution, summary: dict, box, out: Path) -> dict:
    """What :func:`_draw_plots` needs of a solution (plain data, for a child process)."""
    spirals = {}
    for key, label in (("spiral", "log spiral through start and end"),
                       ("spiral_fit", "log spiral, least squares")):
        pts = _spiral_points(summary.get(key))
        if pts is not None:
            spirals[f"{label} ({summary[key]['rms_mm']:.2f} mm RMS)"] = pts
    return {"traj": sol.trajectory, "guess": sol.guess, "torques": sol.torques,
            "guess_torques": sol.guess_torques, "dof_names": tuple(sol.actuated_dofs),
            "name": sol.problem.name, "status": sol.status,
            "objective": dict(sol.problem.objective), "spirals": spirals, "box": box,
            "out": Path(out)}


def _draw_plots(*, traj, guess, torques, guess_torques, dof_names, name, status, objective,
                spirals, box, out: Path) -> list[str]:
    """The figures of a solution (:func:`_figure_job`) in ``out``; the files written."""
    from ..viz import plots as pl

    files = []
    if box is not None and traj.fingertip_m is not None:
        pl.plot_fingertip({"optimal": traj, "initial guess": guess},
                          out / "fingertip.png", spirals=spirals, target_box=box,
                          title=f"DMOCC {name}: fingertip ({status})")
        files.append("fingertip.png")
    if traj.activation.shape[1]:
        pl.plot_muscles({"optimal": traj, "guess": guess}, out / "muscles.png",
                        title=f"DMOCC {name}, objective "
                        + ", ".join(f"{k} x {w:g}" for k, w in objective.items()))
        files.append("muscles.png")
    if torques.shape[1]:
        pl.plot_joints({"optimal": traj, "guess": guess}, out / "joints.png",
                       torques={"optimal": torques, "guess": guess_torques},
                       dof_names=dof_names, title=f"DMOCC {name} ({status})")
        files.append("joints.png")
    return files


def write_solution(sol: Solution, model, muscles, out: Path, *, html: bool = True,
                   plots: bool = True) -> dict:
    """Write the files of a solved (or failed, or interrupted) problem into ``out``."""
    worker = _FigureWorker() if plots and html and _can_fork() else None
    try:
        return _write_solution(sol, model, muscles, out, html=html, plots=plots,
                               worker=worker)
    finally:
        if worker is not None:
            worker.close()


def _write_solution(sol: Solution, model, muscles, out: Path, *, html: bool, plots: bool,
                    worker: _FigureWorker | None) -> dict:
    from .problem_file import dump_problem

    out = check_output_dir(out)
    out.mkdir(parents=True, exist_ok=True)
    traj = sol.trajectory
    traj.save(out / "solution.npz")
    traj.save(out / "trajectory.npz")
    sol.guess.save(out / "guess.npz")
    summary = sol.summary()
    summary["model_identity"] = model_identity(model)
    files = ["solution.npz", "trajectory.npz", "guess.npz"]
    if sol.torques.shape[1]:
        atomic_save_npz(out / "controls.npz", t_s=traj.t_s, tau=sol.torques,
                        tau_guess=sol.guess_torques,
                        dofs=np.array(sol.actuated_dofs, dtype=str))
        files.append("controls.npz")
    try:
        atomic_write_bytes(out / "problem.toml", dump_problem(sol.problem).encode("utf-8"))
        files.append("problem.toml")
    except OCPError as exc:  # a problem that has no file form (e.g. a Python objective)
        summary["problem_file_error"] = str(exc)
    box = _fingertip_box(sol.problem)
    job = _figure_job(sol, summary, box, out) if plots else None
    # the figures in the child while this process writes the page
    in_child = job is not None and html and worker is not None and worker.draw(job)
    if job is not None and not in_child:
        files += _draw_plots(**job)
    if html:
        from ..viz import write_animation_html

        try:
            write_animation_html(model, muscles, traj, out / "animation.html", target_box=box)
            page = ["animation.html"]
        except ViewerError as exc:
            summary["animation_error"] = str(exc)
            page = []
        if in_child:
            drawn = worker.result()
            files += _draw_plots(**job) if drawn is None else drawn
        files += page
    files.append("summary.json")
    summary["files"] = files
    atomic_write_json(out / "summary.json", summary)
    return summary


def run_problem(problem: Problem, out: Path | None = None, *, html: bool = True,
                plots: bool = True, model=None, muscles=None) -> tuple[Solution, dict]:
    """Build, solve and verify a problem; write its results to ``out`` (if given)."""
    if out is not None:
        check_output_dir(out)
    # started first: the child imports matplotlib while this process solves
    worker = _FigureWorker() if out is not None and plots and html and _can_fork() else None
    try:
        if model is None:
            model, loaded = load_problem_models(problem)
            muscles = loaded if muscles is None else muscles
        sol = DMOCC(model, muscles, problem).solve()
        summary = sol.summary() if out is None else _write_solution(
            sol, model, muscles, out, html=html, plots=plots, worker=worker)
    finally:
        if worker is not None:
            worker.close()
    return sol, summary


def run_grasp(problem: GraspProblem | Problem | None = None, out: Path | None = None, *,
              html: bool = True, plots: bool = True) -> tuple[Solution, dict]:
    """The grasp (default: the bundled ``grasp.toml``) end to end."""
    if problem is None:
        from .problem_file import load_problem

        problem = load_problem("grasp")
    if isinstance(problem, GraspProblem):
        problem = problem.to_problem()
    return run_problem(problem, out, html=html, plots=plots)
