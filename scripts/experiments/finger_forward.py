"""Finger forward dynamics of Maas et al. (2011), section 5 (Fig. 5-7); prints one JSON object.

What it runs
------------
The ``finger`` experiment of :mod:`musclefinger.experiments`: proximal and medial
phalanx as cylinders, the distal one as a cone, MCP spherical, PIP and DIP revolute;
the three Table 1 muscles with F_im = 2.4 N (the bundled muscle file), the flexors MFDP
and MFDS fully activated (A = 1), the extensor MED at A0 = 0.01; from the straight
horizontal posture at rest under gravity for ``t_end`` (0.05 s) with step ``dt``
(1e-4 s), integrated with the variational integrator and, for comparison, rk45 (ode45
analogue, default tolerances); ``--integrators`` chooses others (rk8).

What it writes into ``--out``
-----------------------------
* ``trajectory_<integrator>.npz`` (:meth:`Trajectory.save`);
* ``fig6_fingertip.png``: the fingertip paths in the sagittal x-z plane with the
  logarithmic spiral through the start and end point of the first integrator's path
  (:func:`musclefinger.ocp.spiral.spiral_through_endpoints`) and the least-squares
  spiral (:func:`~musclefinger.ocp.spiral.fit_spiral`) (Fig. 6 left);
* ``fig6_balance.png``: angular momentum and energy, and their per-step balance errors,
  of each integrator (Fig. 6 right: the balance (4) holds to round-off for the
  variational integrator);
* ``fig7_muscle.png``: l_MTC, F_MTC, v_CC and A of the three muscles (Fig. 7);
* ``summary.json``: per integrator the balance maxima of
  :func:`musclefinger.experiments.summarize`, the wall time, the fingertip's start and
  end, and the RMS / largest deviation [mm] of its path from both spirals (with the time
  of the largest deviation, the "small peak"); the largest distance between the
  fingertip paths of the integrators [mm].

``--quick``: the same 0.05 s run (it is small already) without compiling the step
function. Usage: ``python scripts/experiments/finger_forward.py [--out DIR] [--dt 1e-4]
[--t-end 0.05] [--quick]``.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from musclefinger.checks import check_output_dir
from musclefinger.dynamics.trajectory import Trajectory
from musclefinger.errors import MuscleFingerError, ParameterError
from musclefinger.experiments import (
    INTEGRATORS,
    STIMULATED,
    Experiment,
    prepare_experiment,
    simulate_keeping_partial,
    summarize,
)
from musclefinger.fileio import atomic_write_json, to_jsonable
from musclefinger.ocp.spiral import (
    Spiral,
    fit_spiral,
    path_distances_mm,
    spiral_through_endpoints,
)

warnings.filterwarnings("ignore", category=FutureWarning)  # casadi's numpy notice

#: The paper's setting (section 5).
PAPER_F_IM_N = 2.4
_BALANCE_KEYS = ("energy_balance_max_abs", "energy_balance_max_rel", "energy_balance_total",
                 "energy_scale_j", "momentum_balance_max_abs", "momentum_balance_max_rel",
                 "momentum_balance_total", "momentum_scale")
_SUMMARY_KEYS = ("integrator", "dt", "steps", "t_end", "converged", "message",
                 *_BALANCE_KEYS, "f_mtc_max_n")


@dataclass
class FingerForward:
    """What :func:`run` integrates (``prepare`` fills it)."""

    experiment: Experiment
    dt_s: float
    t_end_s: float
    integrators: tuple[str, ...] = ("variational", "rk45")
    compile: bool | str = "auto"
    quick: bool = False
    progress: bool = True


def prepare(dt: float = 1e-4, t_end: float = 0.05, *,
            integrators: tuple[str, ...] = ("variational", "rk45"),
            compile: bool | str = "auto", quick: bool = False,
            progress: bool = True) -> FingerForward:
    """Load the finger experiment (ParameterError for bad steps or integrator names)."""
    for name, val in (("dt", dt), ("t_end", t_end)):
        if not (isinstance(val, (int, float)) and np.isfinite(val) and val > 0):
            raise ParameterError(f"{name} must be a finite positive number", field=name,
                                 value=val)
    bad = [i for i in integrators if i not in INTEGRATORS]
    if bad or not integrators:
        raise ParameterError("unknown integrator", field="integrators",
                             value=bad[0] if bad else "", valid=", ".join(INTEGRATORS))
    exp = prepare_experiment("finger")
    return FingerForward(exp, float(dt), float(t_end), tuple(integrators), compile, quick,
                         progress)


def paper_setting(exp: Experiment) -> dict:
    """F_im and activation of each muscle, and whether they are the paper's."""
    levels = exp.schedule(0.0)
    rows, ok = [], True
    for m, a in zip(exp.muscles.muscles, levels, strict=True):
        want = 1.0 if m.name in STIMULATED["finger"] else m.hill.a0
        ok &= bool(np.isclose(m.hill.f_im_n, PAPER_F_IM_N) and np.isclose(a, want))
        rows.append({"name": m.name, "role": m.role, "f_im_n": m.hill.f_im_n,
                     "activation": float(a)})
    return {"muscles": rows, "matches_paper": ok,
            "paper": f"F_im = {PAPER_F_IM_N} N; flexors A = 1, extensor A = A0"}


def spirals(tr: Trajectory) -> tuple[dict, dict[str, Spiral]]:
    """Both spirals of a fingertip path and their deviations (JSON part, spirals)."""
    tip = tr.fingertip_m
    xz = tip[:, [0, 2]]
    out, sps = {}, {}
    for key, fn in (("through_endpoints", spiral_through_endpoints),
                    ("least_squares", fit_spiral)):
        try:
            sp = fn(tip)
        except MuscleFingerError as exc:
            out[key] = {"error": str(exc)}
            continue
        d = path_distances_mm(xz, sp)
        k = int(np.argmax(d))
        out[key] = {**sp.summary(), "max_at_s": float(tr.t_s[k])}
        sps[key] = sp
    return out, sps


def run_integrator(setup: FingerForward, name: str) -> Trajectory:
    """One integrator at ``dt``; a Newton failure returns the partial trajectory."""
    return simulate_keeping_partial(setup.experiment, name, dt_s=setup.dt_s,
                                    t_end_s=setup.t_end_s, compile=setup.compile,
                                    progress=setup.progress)


def run(setup: FingerForward, out: Path) -> dict:
    """Run the integrators, write the files into ``out`` and return the summary."""
    from musclefinger.viz import plots

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    exp = setup.experiment
    t_start = time.perf_counter()
    trajs: dict[str, Trajectory] = {}
    per: dict[str, dict] = {}
    curves: dict[str, np.ndarray] = {}
    files = []
    for name in setup.integrators:
        tr = run_integrator(setup, name)
        trajs[name] = tr
        s = summarize(exp, tr)
        row = {k: s[k] for k in _SUMMARY_KEYS if k in s}
        row["wall_time_s"] = tr.wall_time_s
        row["wall_time_total_s"] = tr.info["wall_time_total_s"]
        tip = tr.fingertip_m
        row["fingertip_start_m"] = [float(x) for x in tip[0]]
        row["fingertip_final_m"] = [float(x) for x in tip[-1]]
        row["fingertip_path_length_mm"] = float(1e3 * np.sum(np.linalg.norm(np.diff(tip, axis=0),
                                                                          axis=1)))
        if tr.steps >= 2:
            row["spiral"], sps = spirals(tr)
            if not curves:  # the first integrator's spirals go into the figure
                for key, label in (("through_endpoints", "log spiral through start and end"),
                                   ("least_squares", "least-squares log spiral")):
                    if key in sps:
                        curves[f"{label} ({name}), RMS {sps[key].rms_mm:.2f} mm"] = \
                            sps[key].points(300)
        row["info"] = s["info"]
        per[name] = row
        tr.save(out / f"trajectory_{name}.npz")
        files.append(f"trajectory_{name}.npz")

    names = list(trajs)
    between = {}
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            n = min(trajs[a].t_s.size, trajs[b].t_s.size)
            d = np.linalg.norm(trajs[a].fingertip_m[:n] - trajs[b].fingertip_m[:n], axis=1)
            between[f"{a}-{b}"] = {"fingertip_max_distance_mm": float(1e3 * d.max()),
                                   "fingertip_final_distance_mm": float(1e3 * d[-1])}

    plots.plot_fingertip(trajs, out / "fig6_fingertip.png", spirals=curves,
                         title=f"finger: fingertip path, {setup.t_end_s:g} s, "
                         f"h = {setup.dt_s:g} s (Fig. 6 left)")
    plots.plot_balance(trajs, out / "fig6_balance.png",
                       title="finger: angular momentum and energy balance (Fig. 6 right)")
    plots.plot_muscles(trajs, out / "fig7_muscle.png",
                       title="finger: muscle quantities (Fig. 7)")
    files += ["fig6_fingertip.png", "fig6_balance.png", "fig7_muscle.png", "summary.json"]
    summary: dict[str, Any] = {
        "experiment": "finger forward dynamics, Maas et al. 2011 section 5, Fig. 5-7",
        "description": exp.description,
        "activation": exp.schedule.describe(),
        "setting": paper_setting(exp),
        "quick": setup.quick,
        "dt_s": setup.dt_s,
        "t_end_s": setup.t_end_s,
        "integrators": per,
        "between_integrators": between,
        "spiral_definition": "logarithmic spiral r = a exp(b theta) in the x-z plane; "
                             "deviation = distance from each fingertip node to the curve "
                             "[mm] (musclefinger.ocp.spiral)",
        "balance_definition": "per-step balances of musclefinger.dynamics.balance (eq. 3, "
                              "4): max abs and max relative to the run's scales",
        "wall_time_total_s": time.perf_counter() - t_start,
        "files": files,
    }
    atomic_write_json(out / "summary.json", summary)
    return summary


def main(argv: list[str] | None = None) -> dict:
    """Parse the arguments, run, print the summary JSON and return it."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=Path("results") / "finger-forward",
                    help="output folder (default results/finger-forward)")
    ap.add_argument("--dt", type=float, default=1e-4, help="time step [s] (default 1e-4)")
    ap.add_argument("--t-end", type=float, default=0.05, help="duration [s] (default 0.05)")
    ap.add_argument("--integrators", default="variational,rk45",
                    help="comma-separated subset of " + ", ".join(INTEGRATORS)
                    + " (default variational,rk45)")
    ap.add_argument("--quick", action="store_true",
                    help="the same small run without compiling the step function")
    ap.add_argument("--quiet", action="store_true", help="no progress bars")
    args = ap.parse_args(argv)
    try:
        check_output_dir(args.out)  # a file or an unwritable folder: before any run
        setup = prepare(args.dt, args.t_end,
                        integrators=tuple(x.strip() for x in args.integrators.split(",")
                                          if x.strip()),
                        compile=False if args.quick else "auto", quick=args.quick,
                        progress=not args.quiet)
        summary = run(setup, args.out)
    except MuscleFingerError as exc:
        ap.exit(2, f"{ap.prog}: error: {exc}\n")
    print(json.dumps(to_jsonable(summary), indent=2, allow_nan=False))
    return summary


if __name__ == "__main__":
    main()
