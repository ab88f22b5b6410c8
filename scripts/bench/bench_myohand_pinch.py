"""Benchmark the myoHand pinch (``examples/myohand_pinch.toml``); prints one JSON object.

What it measures
----------------
The example problem (the ``myo`` extra): myoHand with the wrist and the middle, ring and
little fingers locked (:mod:`musclefinger.model.locking`), the index finger and the thumb free,
their tips to two boxes about a common pinch point, least activation, 20 nodes. Reported:

* ``free_dofs``, ``locked_joints``, ``muscles`` (the set of the problem) and
  ``muscles_omitted`` (those crossing no free joint);
* ``load_s``: loading the model, locking it and loading and reducing the muscle set;
  ``build_s``: the transcription and its functions (``compiled``: whether the stage
  functions were compiled to C; the file's choice is CasADi's virtual machine, which
  ``--compile`` overrides); ``solve_s``: IPOPT's wall time; ``verify_s``: the
  verification (DEL residual, bounds, re-simulation at the step and at a tenth of it);
* ``status``, ``iterations``, ``restoration_iterations``, the objective, and the
  verification numbers of ``summary.json``; the machine's load average (the times are
  wall-clock times).

Compiling the stage functions (``--compile``) is not practical here: with the twelve
muscles' wraps one stage function's Hessian alone kept gcc busy for more than 14 minutes
at 9.4 GB (the run was stopped at 15 minutes), so the file uses CasADi's virtual machine.

Usage: ``python scripts/bench/bench_myohand_pinch.py [--compile]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
import time
import warnings
from pathlib import Path

from musclefinger.model.myo import myo_available
from musclefinger.ocp.dmocc import DMOCC, load_checked_problem

ROOT = Path(__file__).resolve().parents[2]
PROBLEM = ROOT / "examples" / "myohand_pinch.toml"

VERIFICATION = ("verification_ok", "in_target", "target_violation_max_m", "joint_bounds_ok",
                "joint_bounds_violation_max", "del_residual_max", "del_residual_max_abs",
                "force_balance_residual_max", "resim_gap_m", "resim_fine_gap_m",
                "final_momentum_max_rel", "wrap_state_changes", "regularized_nodes",
                "shortening_speed_ratio_max")


def run(compile_stages: bool) -> dict:
    """Load, build, solve and verify the pinch once; the numbers as a dict."""
    import importlib.metadata as md

    load_before = os.getloadavg()[0]
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # myo-sim's empty attach prefix
        problem, model, muscles = load_checked_problem(PROBLEM)
    load_s = time.perf_counter() - t0
    if compile_stages:
        problem = problem.replace(solver=dataclasses.replace(problem.solver, compile=True))
    dm = DMOCC(model, muscles, problem)
    sol = dm.solve()
    s = sol.summary()
    out = {
        "python": platform.python_version(), "machine": platform.machine(),
        "pinocchio": md.version("pin"), "casadi": md.version("casadi"),
        "myo_sim": md.version("myo-sim"),
        "problem": str(PROBLEM.relative_to(ROOT)),
        "nodes": problem.horizon.nodes, "dt_s": problem.horizon.dt_s,
        "free_dofs": model.nv, "free_joints": list(model.joint_names),
        "locked_joints": len(model.locked_joints),
        "muscles": len(muscles), "muscle_names": list(muscles.names),
        "muscles_omitted": list(muscles.omitted),
        "compiled": dm.compiled,
        "status": s["status"], "success": s["success"], "iterations": s["iterations"],
        "restoration_iterations": s["restoration_iterations"],
        "objective": s["objective"],
        "load_s": load_s, "build_s": s["build_time_s"], "solve_s": s["wall_time_s"],
        "verify_s": s["verify_time_s"], "function_time_s": s["function_time_s"],
        # the machine's 1-minute load average before and after (the times scale with it)
        "load_average": [load_before, os.getloadavg()[0]], "cpus": os.cpu_count(),
    }
    out.update({k: s[k] for k in VERIFICATION if k in s})
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--compile", action="store_true",
                    help="compile the stage functions to C (the file uses the VM)")
    args = ap.parse_args(argv)
    if not myo_available():
        print(json.dumps({"skipped": "needs the myo extra: pip install 'musclefinger[myo]'"}))
        return 0
    print(json.dumps(run(args.compile), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
