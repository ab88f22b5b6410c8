"""The paper's forward experiments, set up once for the command line and the scripts.

* ``arm`` (Maas et al. 2011, section 4, Fig. 2-4): the arm on a ball joint at the wall,
  horizontal and at rest at t = 0, lifted against gravity by one Table 1 muscle
  (F_im = 11.2 N) whose activation follows the step response of eq. (14); 1 s.
* ``finger`` (section 5, Fig. 5-7): the finger straight and at rest under gravity, the
  flexors MFDP and MFDS fully activated (A = 1), the extensor MED at A0 = 0.01; 0.05 s.

:func:`run_simulation` integrates one of them with a chosen integrator and writes
``trajectory.npz``, ``summary.json``, the plots and ``animation.html`` into a folder. A
run whose Newton solve fails keeps the trajectory up to the failing step on disk and says
so in ``summary.json`` (``converged: false``) before the error is raised; both integrator
families fail the same way (:class:`~musclefinger.errors.ConvergenceError` with
``exc.trajectory``).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .checks import check_output_dir, time_grid
from .dynamics.balance import balance
from .dynamics.classic import simulate_classic
from .dynamics.trajectory import ActivationSchedule, Trajectory
from .dynamics.variational import VariationalIntegrator
from .errors import ConvergenceError, ParameterError, UnknownNameError, ViewerError
from .fileio import atomic_write_json
from .model import Model, load_model, model_identity
from .muscles import MuscleSet, load_muscles, load_passive
from .viz import plots as pl
from .viz import write_animation_html

__all__ = ["Experiment", "EXPERIMENTS", "INTEGRATORS", "prepare_experiment", "simulate",
           "simulate_keeping_partial", "run_simulation", "ProgressBar"]

INTEGRATORS = ("variational", "rk45", "rk8")


@dataclass(frozen=True)
class Experiment:
    """A forward experiment: model, muscles, activation, duration and default step."""

    name: str
    model: Model
    muscles: MuscleSet
    schedule: ActivationSchedule
    t_end_s: float
    dt_s: float
    description: str


def prepare_experiment(name: str, *, activation: str | None = None,
                       passive: str | None = None, muscle_model: str = "maas2011",
                       ) -> Experiment:
    """Set up the ``arm`` or ``finger`` experiment of the paper.

    ``activation`` overrides the paper's choice: ``"constant"`` (flexors / the arm's muscle
    fully activated from t = 0) or ``"step"`` (eq. 14's step response). ``passive`` adds
    passive joint properties (a bundled name such as ``"finger"`` or a file, read by
    :func:`~musclefinger.muscles.load_passive`) or, as ``"none"``, removes the muscle set's
    own; None (the default) keeps the set as bundled (the paper's finger without them).
    ``muscle_model`` (:data:`~musclefinger.muscles.hill.MUSCLE_MODELS`): the paper's
    ``"maas2011"`` (the default) or ``"degroote2016"``, the set's muscles mapped
    (:meth:`~musclefinger.MuscleSet.with_muscle_model`).
    """
    if name not in EXPERIMENTS:
        raise UnknownNameError("experiment", name, EXPERIMENTS)
    model = load_model(name)
    muscles = load_muscles(model, name).with_muscle_model(muscle_model)
    if passive == "none":
        muscles = muscles.with_passive(None)
    elif passive is not None:
        muscles = muscles.with_passive(load_passive(model, passive))
    stimulated = STIMULATED[name]
    missing = [n for n in stimulated if n not in muscles.names]
    if missing:
        raise UnknownNameError("muscle", missing[0], muscles.names)
    on = np.array([m.name in stimulated for m in muscles.muscles])
    kind = activation or ("step" if name == "arm" else "constant")
    if kind == "step":
        schedule = ActivationSchedule.step_response(on, muscles.hill)
    elif kind == "constant":
        levels = np.where(on, 1.0, [m.hill.a0 for m in muscles.muscles])
        schedule = ActivationSchedule.constant(levels, muscles.hill)
    else:
        raise UnknownNameError("activation", kind, ("constant", "step"))
    t_end, desc = EXPERIMENTS[name]
    return Experiment(name, model, muscles, schedule, t_end, DEFAULT_DT_S.get(name, 1e-4), desc)


#: name -> the muscles the paper stimulates (the others stay at their pre-activation A0):
#: the finger's two flexors (section 5) and the arm's one muscle (section 4). An explicit
#: list, not the muscles' free-text ``role``, so a muscle file's wording cannot change a run.
STIMULATED = {"arm": ("M",), "finger": ("MFDP", "MFDS"),
              # MyoSuite's models (the myo extra): the finger's two flexors; the index
              # finger's long flexors of the hand
              "myofinger": ("mflx", "dflx"), "myohand": ("FDP2_r", "FDS2_r")}

#: name -> (duration [s], description)
EXPERIMENTS = {
    "arm": (1.0, "arm lifted by one Table 1 muscle, step activation (eq. 14), section 4"),
    "finger": (0.05, "finger from straight rest, flexors at A = 1, MED at A0, section 5"),
    "myofinger": (0.05, "MyoSuite's myoFinger from rest, mflx and dflx at A = 1, the others "
                  "at A0 (needs the myo extra)"),
    "myohand": (0.05, "MyoSuite's myoHand from rest, the index FDP and FDS at A = 1, the "
                "other 37 muscles at A0 (needs the myo extra)"),
}

#: name -> default step [s] (1e-4 s where not listed)
DEFAULT_DT_S = {"myofinger": 1e-3, "myohand": 1e-3}


class ProgressBar:
    """Progress on stderr, shown only for runs longer than a few seconds (``--quiet``: none).

    On a terminal one bar redrawn in place; otherwise (a log file, a pipe) one line per
    tenth of the run, so logs do not fill with carriage returns.
    """

    def __init__(self, label: str, delay_s: float = 2.0, stream=None,
                 lines: bool | None = None) -> None:
        self.label, self.delay, self.stream = label, delay_s, stream or sys.stderr
        self.t0 = time.perf_counter()
        self.drawn = False
        if lines is None:
            isatty = getattr(self.stream, "isatty", None)
            lines = not (isatty() if callable(isatty) else False)
        self.lines = lines
        self._next_tenth = 0

    def __call__(self, done: float, total: float) -> None:
        """Report ``done`` of ``total`` (simulated seconds)."""
        el = time.perf_counter() - self.t0
        if el < self.delay:  # also at the end: a short run draws nothing
            return
        frac = min(max(done / total if total else 1.0, 0.0), 1.0)
        eta = el / frac - el if frac > 0 else float("nan")
        if self.lines:
            if frac * 10 + 1e-9 < self._next_tenth:
                return
            self._next_tenth = int(frac * 10 + 1e-9) + 1
            self.stream.write(f"{self.label}: {100 * frac:5.1f}% of {total:g} s simulated, "
                              f"{el:.1f} s elapsed, {eta:.1f} s left\n")
        else:
            n = int(30 * frac)
            self.stream.write(f"\r{self.label} [{'#' * n}{'.' * (30 - n)}] {100 * frac:5.1f}% "
                              f"{el:6.1f} s, {eta:5.1f} s left ")
            self.drawn = True
        self.stream.flush()

    def close(self) -> None:
        """End the bar's line (if one was drawn)."""
        if self.drawn:
            self.stream.write("\n")
            self.stream.flush()


def simulate(exp: Experiment, integrator: str = "variational", *, dt_s: float | None = None,
             t_end_s: float | None = None, compile: bool | str = "auto",
             progress: Callable[[float, float], None] | None = None,
             **kw: Any) -> Trajectory:
    """Integrate an experiment with ``variational``, ``rk45`` or ``rk8``.

    ``elastic`` (in ``kw``): the variational integrator's form of the muscles' elastic
    elements (:data:`~musclefinger.dynamics.discrete.ELASTIC_FORMS`, default the paper's
    ``"forcing"``).

    Every integrator refuses an end time that is not a whole number of steps
    (:func:`musclefinger.checks.time_grid`) and raises
    :class:`~musclefinger.errors.ConvergenceError` (with ``exc.trajectory``) on failure.
    """
    if integrator not in INTEGRATORS:
        raise UnknownNameError("integrator", integrator, INTEGRATORS)
    dt = exp.dt_s if dt_s is None else dt_s
    t_end = exp.t_end_s if t_end_s is None else t_end_s
    time_grid(dt, t_end)
    if integrator == "variational":
        vi = VariationalIntegrator(exp.model, exp.muscles, dt, compile=compile,
                                   **{k: v for k, v in kw.items()
                                      if k in ("tol", "smooth", "elastic")})
        return vi.run(exp.schedule, t_end, progress=progress)
    if kw.pop("elastic", "forcing") != "forcing":
        raise ParameterError("the classic integrators have the muscles' elastic elements as "
                             "forces only", field="elastic", value="potential",
                             valid="'forcing' with rk45 or rk8; 'potential' with variational")

    return simulate_classic(exp.model, exp.muscles, exp.schedule, method=integrator,
                            t_end_s=t_end, dt_s=dt, progress=progress, **kw)


def simulate_keeping_partial(exp: Experiment, integrator: str, *, dt_s: float | None = None,
                             t_end_s: float | None = None, compile: bool | str = "auto",
                             progress: bool = True, elastic: str = "forcing") -> Trajectory:
    """:func:`simulate`, but a Newton failure returns its partial trajectory (converged
    False) instead of raising; ``info["wall_time_total_s"]`` includes the set-up."""
    bar = ProgressBar(f"{exp.name}/{integrator}") if progress else None
    t0 = time.perf_counter()
    try:
        tr = simulate(exp, integrator, dt_s=dt_s, t_end_s=t_end_s, compile=compile,
                      progress=bar, elastic=elastic)
    except ConvergenceError as exc:
        if exc.trajectory is None:
            raise
        tr = exc.trajectory
    finally:
        if bar:
            bar.close()
    tr.info["wall_time_total_s"] = time.perf_counter() - t0
    return tr


def summarize(exp: Experiment, traj: Trajectory) -> dict:
    """The numbers of ``summary.json`` for a forward run (see the module docstring)."""
    b = balance(traj)
    out = {
        "model": exp.name,
        "integrator": traj.integrator,
        "experiment": exp.description,
        "activation": exp.schedule.describe(),
        "dt": traj.dt_s,
        "steps": traj.steps,
        "t_end": float(traj.t_s[-1]),
        "wall_time_s": traj.wall_time_s,
        "converged": bool(traj.converged),
        "message": traj.message,
        **b.summary(),
        "energy_scale_definition": "max(max T, max |V - V0|, max |W|) over the run [J]",
        "momentum_scale_definition": "max(max |L|, max |I|) over the run [N m s], about the "
                                     "centre of the spherical base joint",
        "muscles": list(traj.muscle_names),
        "passive": exp.muscles.passive.as_tables() if exp.muscles.passive is not None else [],
        "f_mtc_max_n": [float(x) for x in np.max(traj.f_mtc_n, axis=0)],
        "info": {k: v for k, v in traj.info.items() if isinstance(v, (int, float, str, bool))},
    }
    if traj.fingertip_m is not None:
        out["fingertip_final"] = [float(x) for x in traj.fingertip_m[-1]]
    ident = model_identity(exp.model)
    out.update(model_file=ident["file"], model_sha256=ident["sha256"])
    return out


def write_outputs(exp: Experiment, traj: Trajectory, out: Path, *, html: bool = True,
                  plots: bool = True) -> dict:
    """trajectory.npz, summary.json, PNG plots and animation.html in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    traj.save(out / "trajectory.npz")
    summary = summarize(exp, traj)
    files = ["trajectory.npz", "summary.json"]
    if plots:
        pl.plot_muscles(traj, out / "muscles.png",
                        title=f"{exp.name}: muscle quantities ({traj.integrator})")
        pl.plot_balance(traj, out / "balance.png",
                        title=f"{exp.name}: energy and momentum balance ({traj.integrator})")
        files += ["muscles.png", "balance.png"]
        if traj.fingertip_m is not None:
            pl.plot_fingertip(traj, out / "fingertip.png",
                              title=f"{exp.name}: fingertip ({traj.integrator})")
            files.append("fingertip.png")
    if html:
        try:
            write_animation_html(exp.model, exp.muscles, traj, out / "animation.html")
            files.append("animation.html")
        except ViewerError as exc:  # e.g. a run that failed at its first step
            summary["animation_error"] = str(exc)
    summary["files"] = files
    atomic_write_json(out / "summary.json", summary)
    return summary


def run_simulation(name: str, integrator: str = "variational", *, dt_s: float | None = None,
                   t_end_s: float | None = None, out: Path | None = None,
                   activation: str | None = None, compile: bool | str = "auto",
                   html: bool = True, plots: bool = True, progress: bool = True,
                   passive: str | None = None, elastic: str = "forcing",
                   muscle_model: str = "maas2011") -> dict:
    """Run an experiment end to end; returns the summary (also written to ``out``);
    ``passive`` and ``muscle_model`` as in :func:`prepare_experiment`, ``elastic`` as in
    :func:`simulate`."""
    if out is not None:
        check_output_dir(out)
    exp = prepare_experiment(name, activation=activation, passive=passive,
                             muscle_model=muscle_model)
    time_grid(exp.dt_s if dt_s is None else dt_s, exp.t_end_s if t_end_s is None else t_end_s)
    bar = ProgressBar(f"{name}/{integrator}") if progress else None
    try:
        traj = simulate(exp, integrator, dt_s=dt_s, t_end_s=t_end_s, compile=compile,
                        progress=bar, elastic=elastic)
    except ConvergenceError as exc:
        if bar:
            bar.close()
        partial = exc.trajectory
        if out is not None and partial is not None:
            write_outputs(exp, partial, Path(out), html=False, plots=plots)
        raise
    if bar:
        bar.close()
    if out is None:
        return summarize(exp, traj)
    return write_outputs(exp, traj, Path(out), html=html, plots=plots)
