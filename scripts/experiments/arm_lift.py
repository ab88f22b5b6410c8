"""The arm lift of Maas et al. (2011), section 4 (Fig. 2-4); prints one JSON object.

What it runs
------------
The ``arm`` experiment of :mod:`musclefinger.experiments`: the arm on a ball joint at the
wall, horizontal and at rest at t = 0, lifted against gravity by one Table 1 muscle
(F_im = 11.2 N) whose activation follows the step response of eq. (14), for ``t_end``
(1 s), integrated with

* ``variational``: the symplectic momentum method at ``dt`` (1e-4 s);
* ``rk45``: adaptive Dormand-Prince 5(4), MATLAB ode45's default tolerances, read off
  its dense output on the ``dt`` grid;
* ``rk8``: fixed-step 8th-order Dormand-Prince at ``dt`` (Simulink ode8 analogue);

and a reference solution: the variational integrator at ``ref_dt`` (1e-6 s, compiled
when a C compiler is present). Before the reference run a short probe measures the cost
per step; if the whole run would take longer than ``--ref-budget`` seconds (or need more
memory than the machine has free) the finest step of ``1e-6, 2e-6, 5e-6, 1e-5, ...`` s
that fits is used instead, and ``summary.json`` says which one and why.

What it writes into ``--out``
-----------------------------
* ``trajectory_<integrator>.npz`` (:meth:`Trajectory.save`) for each integrator, and
  ``trajectory_reference.npz``: the reference at the nodes of the ``dt`` grid only
  (every ``dt/ref_dt``-th node; ``--full-reference`` keeps all of them, ~200 MB at 1e-6 s);
* ``fig3_muscle.png``: l_MTC, F_MTC, v_CC (and A) over time, all integrators and the
  reference overlaid (Fig. 3); ``fig3_deviation.png``: |F_MTC - F_ref|, |v_CC - v_ref|,
  |l_MTC - l_ref| of each integrator on a logarithmic scale (the curves of Fig. 3 lie on
  top of each other);
* ``fig4_balance.png``: energy and angular momentum and their per-step balance errors of
  each integrator (Fig. 4);
* ``summary.json``: per integrator the balance maxima of
  :func:`musclefinger.experiments.summarize` (per-step energy and angular-momentum
  balance, absolute and relative to the run's scales), the wall time, and the largest
  deviation of F_MTC (also v_CC, l_MTC) from the reference interpolated onto the ``dt``
  grid; the reference's step, cost and balance maxima.

A run that stops early (Newton failure of the variational integrator, a non-finite rate
of rk45/rk8) is kept up to where it stopped and reported with ``converged: false``; the
other integrators still run.

``--quick``: 0.2 s of the lift, reference at 1e-5 s, no compilation (a few seconds).
Usage: ``python scripts/experiments/arm_lift.py [--out DIR] [--dt 1e-4] [--ref-dt 1e-6] [--t-end 1]
[--quick]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import io
import json
import os
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from musclefinger.checks import check_output_dir
from musclefinger.codegen import has_compiler
from musclefinger.dynamics.trajectory import Trajectory
from musclefinger.dynamics.variational import VariationalIntegrator
from musclefinger.errors import MuscleFingerError, ParameterError
from musclefinger.experiments import (
    INTEGRATORS,
    Experiment,
    ProgressBar,
    prepare_experiment,
    simulate_keeping_partial,
    summarize,
)
from musclefinger.fileio import atomic_write_bytes, atomic_write_json, to_jsonable

warnings.filterwarnings("ignore", category=FutureWarning)  # casadi's numpy notice

#: Reference steps tried, finest first, when the requested one does not fit the budget.
REFERENCE_LADDER_S = (1e-6, 2e-6, 5e-6, 1e-5, 2e-5, 5e-5)
#: Steps of the cost probe before the reference run.
PROBE_STEPS = 20000
#: The balance numbers of summarize() (per-step maxima, totals, scales).
_BALANCE_KEYS = ("energy_balance_max_abs", "energy_balance_max_rel", "energy_balance_total",
                 "energy_scale_j", "momentum_balance_max_abs", "momentum_balance_max_rel",
                 "momentum_balance_total", "momentum_scale")
#: The numbers of summarize() kept per integrator in summary.json.
_SUMMARY_KEYS = ("integrator", "dt", "steps", "t_end", "converged", "message",
                 *_BALANCE_KEYS, "f_mtc_max_n")


@dataclass
class ArmLift:
    """What :func:`run` integrates (``prepare`` fills it)."""

    experiment: Experiment
    dt_s: float
    t_end_s: float
    ref_dt_s: float
    integrators: tuple[str, ...] = INTEGRATORS
    compile: bool | str = "auto"
    ref_compile: bool = True
    ref_budget_s: float = 180.0
    full_reference: bool = False
    quick: bool = False
    progress: bool = True
    notes: list[str] = field(default_factory=list)


def _whole_steps(dt: float, t_end: float, what: str) -> int:
    ratio = t_end / dt
    n = int(round(ratio))
    if n < 1 or abs(ratio - n) > 1e-9 * max(ratio, 1.0):
        raise ParameterError(f"{what}: t_end must be a whole number (>= 1) of steps",
                             field="t_end", value=t_end, valid=f"a multiple of {dt:g} s")
    return n


def prepare(dt: float = 1e-4, t_end: float = 1.0, ref_dt: float = 1e-6, *,
            integrators: tuple[str, ...] = INTEGRATORS, compile: bool | str = "auto",
            ref_budget_s: float = 180.0, full_reference: bool = False, quick: bool = False,
            progress: bool = True) -> ArmLift:
    """Load the arm experiment and check the steps (ParameterError if they do not fit)."""
    for name, val in (("dt", dt), ("t_end", t_end), ("ref_dt", ref_dt),
                      ("ref_budget_s", ref_budget_s)):
        if not (isinstance(val, (int, float)) and np.isfinite(val) and val > 0):
            raise ParameterError(f"{name} must be a finite positive number", field=name,
                                 value=val)
    if ref_dt > dt:
        raise ParameterError("the reference step must not be larger than the step",
                             field="ref_dt", value=ref_dt, valid=f"<= dt = {dt:g} s")
    _whole_steps(dt, t_end, "the integrators' grid")
    _whole_steps(ref_dt, t_end, "the reference grid")
    bad = [i for i in integrators if i not in INTEGRATORS]
    if bad:
        raise ParameterError("unknown integrator", field="integrators", value=bad[0],
                             valid=", ".join(INTEGRATORS))
    exp = prepare_experiment("arm")
    return ArmLift(exp, float(dt), float(t_end), float(ref_dt), tuple(integrators), compile,
                   has_compiler(), float(ref_budget_s), full_reference, quick, progress)


# ------------------------------------------------------------------------- reference
def _available_memory_bytes() -> int | None:
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def _node_bytes(tr: Trajectory) -> float:
    return sum(a.nbytes for a in tr.arrays().values()) / max(tr.t_s.size, 1)


def run_reference(setup: ArmLift) -> tuple[Trajectory, dict]:
    """The reference solution: the finest step of the ladder that fits the budget.

    A probe of ``PROBE_STEPS`` steps at the requested step measures the cost per step
    (compiled when a compiler is present; the compilation is not part of the estimate)
    and the stored bytes per node; the estimate for another step scales with its number
    of steps.
    """
    exp = setup.experiment
    t0 = time.perf_counter()
    vi = VariationalIntegrator(exp.model, exp.muscles, setup.ref_dt_s,
                               compile=setup.ref_compile)
    n_req = _whole_steps(setup.ref_dt_s, setup.t_end_s, "the reference grid")
    n_probe = min(PROBE_STEPS, n_req)
    probe = vi.run(exp.schedule, n_probe * setup.ref_dt_s)
    per_step = probe.info["step_wall_time_s"] / max(probe.steps, 1)
    # stored arrays plus the integrator's working copies and the balance diagnostics
    per_node = 3.0 * _node_bytes(probe)
    free = _available_memory_bytes()
    candidates = [setup.ref_dt_s] + [h for h in REFERENCE_LADDER_S if h > setup.ref_dt_s
                                     and h <= setup.dt_s]
    choice, rows = None, []
    for h in candidates:
        try:
            n = _whole_steps(h, setup.t_end_s, "reference")
        except ParameterError:
            continue
        est_s, est_b = 1.2 * per_step * n, per_node * (n + 1)
        fits_time = est_s <= setup.ref_budget_s
        fits_mem = free is None or est_b <= 0.5 * free
        rows.append({"dt_s": h, "steps": n, "estimated_s": est_s,
                     "estimated_memory_mb": est_b / 1e6, "fits": fits_time and fits_mem})
        if fits_time and fits_mem:
            choice = h
            break
    if choice is None:  # nothing fits: the coarsest candidate, and say so
        choice = rows[-1]["dt_s"] if rows else setup.ref_dt_s
    info: dict[str, Any] = {
        "integrator": "variational", "dt_requested_s": setup.ref_dt_s, "dt_s": choice,
        "budget_s": setup.ref_budget_s, "probe_steps": probe.steps,
        "probe_us_per_step": 1e6 * per_step, "available_memory_mb":
            None if free is None else free / 1e6, "candidates": rows,
    }
    if choice == setup.ref_dt_s:
        info["choice"] = f"the requested step {setup.ref_dt_s:g} s"
    else:
        info["choice"] = (f"{choice:g} s instead of the requested {setup.ref_dt_s:g} s: the "
                          f"requested run was estimated at {rows[0]['estimated_s']:.0f} s and "
                          f"{rows[0]['estimated_memory_mb']:.0f} MB, over the budget of "
                          f"{setup.ref_budget_s:g} s or half the free memory")
        vi = VariationalIntegrator(exp.model, exp.muscles, choice, compile=setup.ref_compile)
    if choice == setup.ref_dt_s and probe.steps == n_req:  # the probe was the whole run
        ref = probe
    else:
        bar = ProgressBar(f"arm/reference h={choice:g}") if setup.progress else None
        ref = vi.run(exp.schedule, setup.t_end_s, progress=bar)
        if bar:
            bar.close()
    info.update(steps=ref.steps, wall_time_s=ref.wall_time_s,
                wall_time_total_s=time.perf_counter() - t0,
                compiled=bool(ref.info.get("compiled")),
                fallback_steps=int(ref.info.get("fallback_steps", 0)),
                residual_max=float(ref.info.get("residual_max", np.nan)),
                f_mtc_peak_n=float(np.max(ref.f_mtc_n)),
                f_mtc_final_n=[float(x) for x in ref.f_mtc_n[-1]])
    return ref, info


def thin_out(traj: Trajectory, t_grid: np.ndarray) -> Trajectory:
    """The nodes of ``traj`` nearest to ``t_grid`` (a coarser grid of the same run)."""
    idx = np.unique(np.clip(np.searchsorted(traj.t_s, t_grid - 0.5 * traj.dt_s), 0,
                            traj.t_s.size - 1))
    every = int(round((t_grid[1] - t_grid[0]) / traj.dt_s)) if t_grid.size > 1 else 1
    return dataclasses.replace(
        traj.take(idx), info={**traj.info, "thinned_out_every": every},
        message=(traj.message + "; " if traj.message else "")
        + f"integrated at dt = {traj.dt_s:g} s, stored every {every}-th node")


# ---------------------------------------------------------------------- integrators
def run_integrator(setup: ArmLift, name: str) -> Trajectory:
    """One integrator at ``dt``; a Newton failure returns the partial trajectory."""
    return simulate_keeping_partial(setup.experiment, name, dt_s=setup.dt_s,
                                    t_end_s=setup.t_end_s, compile=setup.compile,
                                    progress=setup.progress)


def deviation(tr: Trajectory, ref: Trajectory) -> dict:
    """Largest deviations from the reference interpolated onto ``tr``'s nodes."""
    out: dict[str, Any] = {}
    peak = float(np.max(np.abs(ref.f_mtc_n)))
    for key, attr, scale in (("f_mtc", "f_mtc_n", 1.0), ("v_cc", "v_cc_m_s", 1.0),
                             ("l_mtc", "l_mtc_m", 1e3)):
        a, r = getattr(tr, attr), getattr(ref, attr)
        d = np.abs(np.column_stack([a[:, k] - np.interp(tr.t_s, ref.t_s, r[:, k])
                                    for k in range(a.shape[1])]))
        i = np.unravel_index(int(np.argmax(d)), d.shape)
        unit = {"f_mtc": "n", "v_cc": "m_s", "l_mtc": "mm"}[key]
        out[f"{key}_max_dev_{unit}"] = float(scale * d[i])
        out[f"{key}_max_dev_at_s"] = float(tr.t_s[i[0]])
    out["f_mtc_max_dev_rel"] = out["f_mtc_max_dev_n"] / peak if peak > 0 else float("nan")
    return out


def _deviation_plot(trajs: dict[str, Trajectory], ref: Trajectory, path: Path,
                    title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(9, 8.5), sharex=True)
    colors = ("tab:green", "tab:red", "tab:blue", "tab:orange")
    for s, (label, tr) in enumerate(trajs.items()):
        for ax, attr, scale in zip(axes, ("f_mtc_n", "v_cc_m_s", "l_mtc_m"),
                                   (1.0, 1.0, 1e3), strict=True):
            d = scale * np.abs(getattr(tr, attr)[:, 0]
                               - np.interp(tr.t_s, ref.t_s, getattr(ref, attr)[:, 0]))
            # exact agreement (t = 0) is left out: a log axis cannot show it
            ax.semilogy(tr.t_s, np.where(d > 0, d, np.nan), color=colors[s % len(colors)],
                        lw=0.9, label=label)
    for ax, lab in zip(axes, ("|F_MTC - F_ref| [N]", "|v_CC - v_ref| [m/s]",
                              "|l_MTC - l_ref| [mm]"), strict=True):
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())


def run(setup: ArmLift, out: Path) -> dict:
    """Run everything, write the files into ``out`` and return the summary."""
    from musclefinger.viz import plots

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    exp = setup.experiment
    t_start = time.perf_counter()
    ref, ref_info = run_reference(setup)
    ref_summary = summarize(exp, ref)
    ref_info.update({k: ref_summary[k] for k in _BALANCE_KEYS})
    t_grid = setup.dt_s * np.arange(_whole_steps(setup.dt_s, setup.t_end_s, "grid") + 1)
    ref_small = ref if setup.full_reference else thin_out(ref, t_grid)
    ref_small.save(out / "trajectory_reference.npz")
    ref_info["stored_nodes"] = int(ref_small.t_s.size)
    files = ["trajectory_reference.npz"]
    del ref_summary

    trajs: dict[str, Trajectory] = {}
    per: dict[str, dict] = {}
    for name in setup.integrators:
        tr = run_integrator(setup, name)
        trajs[name] = tr
        s = summarize(exp, tr)
        row = {k: s[k] for k in _SUMMARY_KEYS if k in s}
        row["wall_time_s"] = tr.wall_time_s
        row["wall_time_total_s"] = tr.info["wall_time_total_s"]
        row.update(deviation(tr, ref))
        row["info"] = s["info"]
        per[name] = row
        tr.save(out / f"trajectory_{name}.npz")
        files.append(f"trajectory_{name}.npz")

    ref_label = f"reference h = {ref_info['dt_s']:g} s"
    plots.plot_muscles({ref_label: ref_small, **trajs}, out / "fig3_muscle.png",
                       title=f"arm lift: muscle quantities, h = {setup.dt_s:g} s (Fig. 3)")
    _deviation_plot(trajs, ref, out / "fig3_deviation.png",
                    f"arm lift: deviation from the {ref_label}")
    plots.plot_balance(trajs, out / "fig4_balance.png",
                       title=f"arm lift: energy and angular momentum balance, "
                       f"h = {setup.dt_s:g} s (Fig. 4)")
    files += ["fig3_muscle.png", "fig3_deviation.png", "fig4_balance.png", "summary.json"]
    del ref

    summary: dict[str, Any] = {
        "experiment": "arm lift, Maas et al. 2011 section 4, Fig. 2-4",
        "description": exp.description,
        "activation": exp.schedule.describe(),
        "muscles": list(exp.muscles.names),
        "f_im_n": [m.hill.f_im_n for m in exp.muscles.muscles],
        "quick": setup.quick,
        "dt_s": setup.dt_s,
        "t_end_s": setup.t_end_s,
        "reference": ref_info,
        "integrators": per,
        "deviation_definition": "max over the dt-grid nodes of |x - x_ref| with x_ref the "
                                "reference linearly interpolated onto those nodes; "
                                "f_mtc_max_dev_rel divides by the reference's peak F_MTC",
        "balance_definition": "per-step balances of musclefinger.dynamics.balance (eq. 3, "
                              "4, 23): max abs and max relative to the run's scales",
        "wall_time_total_s": time.perf_counter() - t_start,
        "files": files,
    }
    atomic_write_json(out / "summary.json", summary)
    return summary


def main(argv: list[str] | None = None) -> dict:
    """Parse the arguments, run, print the summary JSON and return it."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=Path("results") / "arm-lift",
                    help="output folder (default results/arm-lift)")
    ap.add_argument("--dt", type=float, default=None, help="step of the integrators [s] "
                    "(default 1e-4)")
    ap.add_argument("--ref-dt", type=float, default=None,
                    help="step of the reference solution [s] (default 1e-6; quick 1e-5)")
    ap.add_argument("--t-end", type=float, default=None,
                    help="duration [s] (default 1.0; quick 0.2)")
    ap.add_argument("--ref-budget", type=float, default=180.0,
                    help="wall-time budget of the reference run [s] (default 180)")
    ap.add_argument("--integrators", default=",".join(INTEGRATORS),
                    help="comma-separated subset of " + ", ".join(INTEGRATORS))
    ap.add_argument("--full-reference", action="store_true",
                    help="store every node of the reference (large), not only the dt grid")
    ap.add_argument("--quick", action="store_true",
                    help="small run: 0.2 s, reference at 1e-5 s, no compilation")
    ap.add_argument("--quiet", action="store_true", help="no progress bars")
    args = ap.parse_args(argv)
    dt = args.dt if args.dt is not None else 1e-4
    t_end = args.t_end if args.t_end is not None else (0.2 if args.quick else 1.0)
    ref_dt = args.ref_dt if args.ref_dt is not None else (1e-5 if args.quick else 1e-6)
    try:
        check_output_dir(args.out)  # a file or an unwritable folder: before any run
        setup = prepare(dt, t_end, ref_dt,
                        integrators=tuple(x.strip() for x in args.integrators.split(",")
                                          if x.strip()),
                        compile=False if args.quick else "auto",
                        ref_budget_s=args.ref_budget, full_reference=args.full_reference,
                        quick=args.quick, progress=not args.quiet)
        if args.quick:
            setup.ref_compile = False
        summary = run(setup, args.out)
    except MuscleFingerError as exc:
        ap.exit(2, f"{ap.prog}: error: {exc}\n")
    print(json.dumps(to_jsonable(summary), indent=2, allow_nan=False))
    return summary


if __name__ == "__main__":
    main()
