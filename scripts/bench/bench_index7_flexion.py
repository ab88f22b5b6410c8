"""Free flexion of index7 (activation dynamics, springs in L_d): the optimum and its coordination.

Prints one JSON object (and writes it with ``--out``, e.g. ``docs/bench/index7_flexion.json``).
For each bundled flexion file (``index7_flexion``, 0.15 s, and ``index7_flexion_slow``,
0.40 s) the record holds IPOPT's status, iterations, restoration iterations, the solve time
and objective, the verification (re-simulation gaps at the same step and ten times finer),
the largest spectral radius of the same-step forward map along the optimum with its growth
rate ``ln(rho)/h`` (``musclefinger.ocp.verify.forward_step_stability``), and the movement's
coordination (``musclefinger.coordination``: onset order, peak angular speeds per joint,
DIP/PIP ratio at the end, fingertip speed peaks, spiral fit error) beside the measured
facts of free flexion (``MEASURED``).

    python scripts/bench/bench_index7_flexion.py --out docs/bench/index7_flexion.json
"""

from __future__ import annotations

import argparse
import json
import platform
from dataclasses import replace
from pathlib import Path

import musclefinger as mf
from musclefinger.coordination import coordination
from musclefinger.fileio import atomic_write_json
from musclefinger.ocp.dmocc import DMOCC, load_problem_models
from musclefinger.ocp.verify import forward_step_stability

PROBLEMS = ("index7_flexion", "index7_flexion_slow")
#: Measured free flexion (Kamper, Cruz & Siegel 2003; Nimbarte, Kaz & Li 2008; Friedman &
#: Flash 2009).
MEASURED = {"onset": "the PIP leads with the highest peak velocity, the DIP moves last",
            "dip_pip_ratio": 0.70, "speed_peaks_rapid": 1,
            "speed_peaks_slow_200_400_ms": [2, 4], "spiral_fit_error_mm": [2.3, 2.5]}
KEYS = ("verification_ok", "final_momentum_max_rel", "del_residual_max",
        "final_configuration_error", "resim_converged", "resim_gap_m",
        "resim_activation_gap", "resim_fine_converged", "resim_fine_gap_m")


def prepare(name: str, print_level: int = 0):
    """The problem (its solver's print level set), model, muscles and DMOCC of one file."""
    problem = mf.load_problem(name)
    problem = replace(problem, solver=replace(problem.solver, print_level=print_level))
    model, muscles = load_problem_models(problem)
    return problem, model, DMOCC(model, muscles, problem)


def run(name: str, print_level: int = 0) -> dict:
    """Solve, verify and measure one file; its record."""
    problem, model, oc = prepare(name, print_level)
    sol = oc.solve()
    s = sol.summary()
    stab = forward_step_stability(oc.tr, sol.trajectory)
    traj = sol.trajectory
    c = coordination(model, traj.t_s, traj.q, traj.fingertip_m)
    row = {"problem": name, "nodes": problem.horizon.nodes, "dt_s": problem.horizon.dt_s,
           "duration_s": problem.horizon.duration_s, "status": sol.status,
           "success": bool(sol.success), "iterations": sol.iterations,
           "restoration_iterations": sol.report.restoration_iterations,
           "solve_s": sol.report.solve_time_s, "objective": sol.objective}
    row.update({k: s.get(k) for k in KEYS})
    row.update({k: stab[k] for k in ("step_spectral_radius_max", "step_spectral_radius_step",
                                     "step_growth_rate_max_1_s", "step_unstable_steps",
                                     "horizon_amplification_log10")})
    row["coordination"] = {
        "onset_order": c.onset_order, "peak_order": c.peak_order,
        "onset_s": c.onset_s, "peak_velocity_s": c.peak_velocity_s,
        "peak_velocity_rad_s": c.peak_velocity_rad_s, "excursion_rad": c.excursion_rad,
        "pip_leads": c.pip_leads, "dip_last": c.dip_last, "pip_fastest": c.pip_fastest,
        "dip_pip_ratio": c.dip_pip_ratio, "dip_pip_slope": c.dip_pip_slope,
        "speed_peaks": c.speed_peaks, "spiral_fit_rms_mm": c.spiral_fit_rms_mm,
        "spiral_fit_max_mm": c.spiral_fit_max_mm}
    row["activation_max"] = dict(zip(oc.tr.muscles.names,
                                     (float(x) for x in traj.activation.max(axis=0)),
                                     strict=True))
    row["activation_start"] = dict(zip(oc.tr.muscles.names,
                                       (float(x) for x in traj.activation[0]), strict=True))
    return row


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="+", default=None, help="problem names to run")
    ap.add_argument("--print-level", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None, help="also write the JSON here")
    args = ap.parse_args(argv)

    rows: list[dict] = []
    out = {"benchmark": "index7_flexion", "machine": platform.machine(),
           "python": platform.python_version(), "measured": MEASURED, "runs": rows}
    for name in PROBLEMS:
        if args.only and name not in args.only:
            continue
        rows.append(run(name, args.print_level))
        if args.out is not None:
            atomic_write_json(args.out, out)
    print(json.dumps(out, indent=2))
    return out


if __name__ == "__main__":
    main()
