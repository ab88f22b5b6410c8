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
  number (:meth:`~musclefinger.ocp.solution.Solution.summary`), and the model file's identity;
* ``fingertip.png`` (Fig. 8, where the problem targets the fingertip), ``muscles.png``
  (Fig. 9: l_MTC, F_MTC, v_CC and A of each muscle, with the excitations beside the
  activations when the problem has activation dynamics), ``joints.png`` (coordinates and
  torques, for torque-driven problems);
* ``animation.html``: the motion in the browser, self-contained.

The output folder is checked before the solve starts; every file is written atomically
and the summary last, after the files it lists, so an interrupted run (Ctrl-C) still
writes its last iterate with ``status`` saying so.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .checks import check_output_dir
from .errors import OCPError, ViewerError
from .fileio import atomic_save_npz, atomic_write_bytes, atomic_write_json
from .model import model_identity
from .ocp.dmocc import DMOCC, load_problem_models
from .ocp.grasp import grasp_problem
from .ocp.problem import FrameTarget, Problem
from .ocp.problem_file import dump_problem
from .ocp.solution import Solution
from .ocp.spiral import Spiral
from .viz import plots as pl
from .viz import write_animation_html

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


def write_solution(sol: Solution, model, muscles, out: Path, *, html: bool = True,
                   plots: bool = True) -> dict:
    """Write the files of a solved (or failed, or interrupted) problem into ``out``."""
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
    if plots:
        if box is not None and traj.fingertip_m is not None:
            spirals = {}
            for key, label in (("spiral", "log spiral through start and end"),
                               ("spiral_fit", "log spiral, least squares")):
                pts = _spiral_points(summary.get(key))
                if pts is not None:
                    spirals[f"{label} ({summary[key]['rms_mm']:.2f} mm RMS)"] = pts
            pl.plot_fingertip({"optimal": traj, "initial guess": sol.guess},
                              out / "fingertip.png", spirals=spirals, target_box=box,
                              title=f"DMOCC {sol.problem.name}: fingertip ({sol.status})")
            files.append("fingertip.png")
        if traj.activation.shape[1]:
            pl.plot_muscles({"optimal": traj, "guess": sol.guess}, out / "muscles.png",
                            title=f"DMOCC {sol.problem.name}, objective "
                            + ", ".join(f"{k} x {w:g}" for k, w in sol.problem.objective.items()))
            files.append("muscles.png")
        if sol.torques.shape[1]:
            pl.plot_joints({"optimal": traj, "guess": sol.guess}, out / "joints.png",
                           torques={"optimal": sol.torques, "guess": sol.guess_torques},
                           dof_names=sol.actuated_dofs,
                           title=f"DMOCC {sol.problem.name} ({sol.status})")
            files.append("joints.png")
        if traj.contact_names:
            pl.plot_contacts(traj, out / "contacts.png",
                             title=f"DMOCC {sol.problem.name}: contact forces ({sol.status})")
            files.append("contacts.png")
    if html:
        try:
            write_animation_html(model, muscles, traj, out / "animation.html", target_box=box)
            files.append("animation.html")
        except ViewerError as exc:
            summary["animation_error"] = str(exc)
    files.append("summary.json")
    summary["files"] = files
    atomic_write_json(out / "summary.json", summary)
    return summary


def run_problem(problem: Problem, out: Path | None = None, *, html: bool = True,
                plots: bool = True, model=None, muscles=None) -> tuple[Solution, dict]:
    """Build, solve and verify a problem; write its results to ``out`` (if given)."""
    if out is not None:
        check_output_dir(out)
    if model is None:
        model, loaded = load_problem_models(problem)
        muscles = loaded if muscles is None else muscles
    sol = DMOCC(model, muscles, problem).solve()
    summary = sol.summary() if out is None else write_solution(sol, model, muscles, out,
                                                               html=html, plots=plots)
    return sol, summary


def run_grasp(problem: Problem | None = None, out: Path | None = None, *,
              html: bool = True, plots: bool = True) -> tuple[Solution, dict]:
    """The grasp (default: the bundled ``grasp.toml``, :func:`~.ocp.grasp.grasp_problem`)
    end to end."""
    return run_problem(grasp_problem() if problem is None else problem, out, html=html,
                       plots=plots)
