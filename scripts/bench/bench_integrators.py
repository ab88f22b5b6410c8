"""Benchmark the integrators; prints one JSON object.

What it measures
----------------
* ``step_cost``: wall time per step of each integrator on the finger with its three
  muscles (paper section 5: flexors at A = 1, MED at A0, from rest, horizontal), median
  over repetitions of whole runs (``per_step_us``: the run's wall time over its steps,
  set-up and post-processing included; ``loop_us``: the stepping alone where the
  integrator reports it). The variational integrator is measured on CasADi's virtual
  machine and compiled; ``compile_s`` is a cold compilation into an empty cache folder,
  ``cache_load_s`` the time a new integrator needs to load that library.
  rk45/rk8 come from :func:`musclefinger.dynamics.classic.simulate_classic`
  (``per_step_us`` per output node of the same grid; rk45 also per accepted step).
* ``largest_step``: the arm lift (eq. 14 step response of the one muscle, start
  horizontal at rest): for each integrator the largest step of a ladder at which the run
  completes with F_MTC within 1 % (of the reference's peak force, at every node) of a
  fine reference solution (the variational integrator at ``reference_dt_s``, compiled
  when a compiler is present). For rk45 (adaptive) the ladder is the output grid, and
  the mean accepted step is reported.
* ``memory``: peak RSS (``resource.getrusage``; and ``VmHWM`` where /proc exists) of
  fresh processes that run 0.1 s of the finger with an increasing number of steps;
  ``bytes_per_node`` is the slope, to compare with the trajectory arrays the run stores
  (``stored_bytes_per_node``). Measured first: on Linux a child's ``ru_maxrss`` starts
  at its parent's peak, so a parent grown by the reference run would mask it.

``--quick`` runs a small version (short horizons, reference at 1e-5 s, fewer repeats).
Usage: ``python scripts/bench/bench_integrators.py [--quick]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

import musclefinger as mf
from musclefinger.codegen import has_compiler
from musclefinger.dynamics.trajectory import ActivationSchedule
from musclefinger.dynamics.variational import VariationalIntegrator
from musclefinger.errors import MuscleFingerError
from musclefinger.experiments import STIMULATED
from musclefinger.muscles import load_muscles

try:  # the classic comparators (musclefinger.dynamics.classic)
    from musclefinger.dynamics.classic import simulate_classic
except ImportError:  # pragma: no cover - HOOK: classic integrators not available yet
    simulate_classic = None

warnings.filterwarnings("ignore", category=FutureWarning)  # casadi's numpy notice


@dataclass
class Config:
    """What the benchmark runs (``prepare`` fills it)."""

    quick: bool
    finger_dt_s: float = 1e-4
    finger_t_end_s: float = 0.1
    repeats: int = 7
    classic_repeats: int = 3
    arm_t_end_s: float = 0.8
    reference_dt_s: float = 1e-6
    # whole divisors of the arm's 0.8 s (the classic integrators need a whole number)
    ladder_s: tuple[float, ...] = (1e-4, 2e-4, 5e-4, 1e-3, 2e-3, 4e-3, 5e-3, 8e-3, 1e-2, 2e-2,
                                   4e-2, 5e-2)
    classic_budget_s: float = 120.0
    memory_steps: tuple[int, ...] = (50000, 500000)
    tolerance: float = 0.01
    models: dict[str, Any] = field(default_factory=dict)


def prepare(quick: bool = False) -> Config:
    """Load the models, muscles and schedules; choose the sizes (``quick``: small)."""
    cfg = Config(quick=quick)
    if quick:
        cfg.finger_t_end_s = 0.05
        cfg.repeats = 3
        cfg.classic_repeats = 1
        cfg.reference_dt_s = 1e-5
        cfg.ladder_s = (1e-4, 1e-3, 4e-3, 1e-2, 4e-2)
        cfg.classic_budget_s = 30.0
        cfg.memory_steps = (10000, 100000)
    finger = mf.load_model("finger")
    fm = load_muscles(finger, "finger")
    arm = mf.load_model("arm")
    am = load_muscles(arm, "arm")
    cfg.models = {
        "finger": finger, "finger_muscles": fm,
        "finger_schedule": ActivationSchedule.constant(
            [1.0 if m.name in STIMULATED["finger"] else m.hill.a0 for m in fm.muscles], fm.hill),
        "arm": arm, "arm_muscles": am,
        "arm_schedule": ActivationSchedule.step_response([True], am.hill),
    }
    return cfg


# ------------------------------------------------------------------------ step cost
def _median(xs: list[float]) -> float:
    return float(np.median(xs)) if xs else float("nan")


def _variational_cost(cfg: Config, compiled: bool) -> dict:
    m = cfg.models
    out: dict[str, Any] = {"dt_s": cfg.finger_dt_s, "t_end_s": cfg.finger_t_end_s}
    with tempfile.TemporaryDirectory() as cache:
        old = os.environ.get("MUSCLEFINGER_CACHE_DIR")
        os.environ["MUSCLEFINGER_CACHE_DIR"] = cache  # a cold compilation, then a cache hit
        try:
            t = time.perf_counter()
            vi = VariationalIntegrator(m["finger"], m["finger_muscles"], cfg.finger_dt_s,
                                       compile=compiled)
            out["build_s"] = time.perf_counter() - t
            out["instructions"] = int(vi.step.n_instructions())
            tr = vi.run(m["finger_schedule"], cfg.finger_t_end_s)  # warm-up (and compile)
            out["compiled"] = bool(tr.info["compiled"])
            if compiled:
                out["compile_s"] = tr.info["compile_time_s"]
                t = time.perf_counter()
                again = VariationalIntegrator(m["finger"], m["finger_muscles"],
                                              cfg.finger_dt_s, compile="auto")
                again.run(m["finger_schedule"], 10 * cfg.finger_dt_s)
                out["cache_load_s"] = time.perf_counter() - t
            per, loop = [], []
            for _ in range(cfg.repeats):
                t = time.perf_counter()
                tr = vi.run(m["finger_schedule"], cfg.finger_t_end_s)
                wall = time.perf_counter() - t
                per.append(1e6 * wall / tr.steps)
                loop.append(1e6 * tr.info["step_wall_time_s"] / tr.steps)
        finally:
            if old is None:
                os.environ.pop("MUSCLEFINGER_CACHE_DIR", None)
            else:
                os.environ["MUSCLEFINGER_CACHE_DIR"] = old
    out.update(per_step_us=_median(per), loop_us=_median(loop), min_per_step_us=min(per),
               fallback_steps=int(tr.info["fallback_steps"]), steps=int(tr.steps))
    return out


def _classic_cost(cfg: Config, method: str) -> dict:
    if simulate_classic is None:  # HOOK: fill in once musclefinger.dynamics.classic exists
        return {"available": False}
    m = cfg.models
    per, per_acc, info = [], [], {}
    for _ in range(cfg.classic_repeats):
        t = time.perf_counter()
        tr = simulate_classic(m["finger"], m["finger_muscles"], m["finger_schedule"],
                              method=method, t_end_s=cfg.finger_t_end_s,
                              dt_s=cfg.finger_dt_s)
        wall = time.perf_counter() - t
        per.append(1e6 * wall / tr.steps)
        info = tr.info
        per_acc.append(1e6 * wall / max(int(info.get("n_steps", tr.steps)), 1))
    return {"available": True, "dt_s": cfg.finger_dt_s, "t_end_s": cfg.finger_t_end_s,
            "per_step_us": _median(per), "per_accepted_step_us": _median(per_acc),
            "accepted_steps": info.get("n_steps"), "rejected_steps": info.get("n_rejected"),
            "rhs_evaluations": info.get("n_rhs"), "rhs_mean_us": info.get("rhs_mean_us")}


# --------------------------------------------------------------------- largest step
class _Budget(Exception):
    pass


def _arm_run(cfg: Config, name: str, dt: float, compiled: bool = False):
    m = cfg.models
    if name == "variational":
        vi = VariationalIntegrator(m["arm"], m["arm_muscles"], dt, compile=compiled)
        return vi.run(m["arm_schedule"], cfg.arm_t_end_s)
    start = time.perf_counter()

    def guard(done, total):
        if time.perf_counter() - start > cfg.classic_budget_s:
            raise _Budget

    return simulate_classic(m["arm"], m["arm_muscles"], m["arm_schedule"], method=name,
                            t_end_s=cfg.arm_t_end_s, dt_s=dt, progress=guard)


def _force_error(tr, ref) -> float:
    f_ref = np.interp(tr.t_s, ref.t_s, ref.f_mtc_n[:, 0])
    return float(np.max(np.abs(tr.f_mtc_n[:, 0] - f_ref)) / np.max(np.abs(ref.f_mtc_n[:, 0])))


def largest_steps(cfg: Config) -> dict:
    """The arm lift at every step of the ladder, against the fine reference."""
    t = time.perf_counter()
    ref = _arm_run(cfg, "variational", cfg.reference_dt_s, compiled=has_compiler())
    out: dict[str, Any] = {
        "t_end_s": cfg.arm_t_end_s, "reference": {
            "integrator": "variational", "dt_s": cfg.reference_dt_s, "steps": ref.steps,
            "wall_s": time.perf_counter() - t, "compiled": ref.info["compiled"],
            "f_mtc_peak_n": float(ref.f_mtc_n.max()),
            "f_mtc_final_n": float(ref.f_mtc_n[-1, 0])},
        "criterion": f"max |F_MTC - F_ref| <= {cfg.tolerance:g} max F_ref at every node",
    }
    names = ["variational"] + (["rk8", "rk45"] if simulate_classic is not None else [])
    for name in names:
        rows = []
        for dt in cfg.ladder_s:
            row: dict[str, Any] = {"dt_s": dt}
            t = time.perf_counter()
            try:
                tr = _arm_run(cfg, name, dt)
                row["completed"] = bool(tr.converged)
                row["f_error_rel"] = _force_error(tr, ref)
                if name == "rk45":
                    row["mean_accepted_step_s"] = cfg.arm_t_end_s / max(tr.info["n_steps"], 1)
                if name == "variational":
                    row["fallback_steps"] = int(tr.info["fallback_steps"])
            except _Budget:
                row.update(completed=False, reason=f"over {cfg.classic_budget_s:g} s")
            except (MuscleFingerError, FloatingPointError, ValueError) as exc:
                row.update(completed=False, reason=type(exc).__name__ + ": " + str(exc)[:160])
            row["wall_s"] = time.perf_counter() - t
            row["ok"] = bool(row.get("completed") and row.get("f_error_rel", 1) <= cfg.tolerance)
            rows.append(row)
        ok = [r["dt_s"] for r in rows if r["ok"]]
        contiguous = None
        for r in rows:  # the ladder is increasing: the last ok before the first failure
            if not r["ok"]:
                break
            contiguous = r["dt_s"]
        out[name] = {"largest_dt_s": contiguous, "largest_passing_dt_s": max(ok) if ok else None,
                     "ladder": rows}
    if simulate_classic is None:
        out["classic"] = "HOOK: musclefinger.dynamics.classic.simulate_classic not available"
    return out


# --------------------------------------------------------------------------- memory
_CHILD = """
import resource, sys, warnings
warnings.filterwarnings("ignore")
import musclefinger as mf
from musclefinger.muscles import load_muscles
from musclefinger.dynamics.trajectory import ActivationSchedule
from musclefinger.dynamics.variational import VariationalIntegrator
m = mf.load_model("finger"); ms = load_muscles(m, "finger")
sch = ActivationSchedule.constant([1.0, 1.0, 0.01], ms.hill)
n = int(sys.argv[1]); h = 0.1 / n
vi = VariationalIntegrator(m, ms, h, compile=sys.argv[2] == "1")
vi.run(sch, 10 * h)  # compile or load the step function before measuring
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
def status(key):  # this process's own values (ru_maxrss starts at the parent's peak)
    try:
        with open("/proc/self/status") as f:
            return next(int(x.split()[1]) for x in f if x.startswith(key))
    except (OSError, StopIteration):
        return -1
current = status("VmRSS:")
tr = vi.run(sch, n * h)
after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
hwm = status("VmHWM:")
stored = sum(a.nbytes for a in tr.arrays().values())
print(before, current, after, hwm, stored, tr.steps)
"""


def memory(cfg: Config) -> dict:
    """Peak RSS of fresh processes running 0.1 s of the finger with more and more steps."""
    rows = []
    comp = "1" if has_compiler() else "0"
    for n in cfg.memory_steps:
        proc = subprocess.run([sys.executable, "-c", _CHILD, str(n), comp],
                              capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            rows.append({"steps": n, "error": proc.stderr.strip()[-300:]})
            continue
        before, current, after, hwm, stored, steps = (int(x) for x in proc.stdout.split())
        rows.append({"steps": steps, "ru_maxrss_before_run_kib": before,
                     "rss_before_run_kib": current, "ru_maxrss_kib": after,
                     "vm_hwm_kib": hwm, "stored_trajectory_bytes": stored})
    out: dict[str, Any] = {"runs": rows, "compiled": comp == "1"}
    ok = [r for r in rows if "ru_maxrss_kib" in r]
    if len(ok) >= 2:
        a, b = ok[0], ok[-1]
        dn = b["steps"] - a["steps"]
        out["bytes_per_node"] = 1024 * (b["ru_maxrss_kib"] - a["ru_maxrss_kib"]) / dn
        if a["vm_hwm_kib"] > 0:
            out["bytes_per_node_vm_hwm"] = 1024 * (b["vm_hwm_kib"] - a["vm_hwm_kib"]) / dn
        out["stored_bytes_per_node"] = (b["stored_trajectory_bytes"]
                                        - a["stored_trajectory_bytes"]) / dn
    return out


# ----------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> dict:
    """Run everything and print the JSON object."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="a small, fast run")
    args = ap.parse_args(argv)
    cfg = prepare(args.quick)
    t0 = time.perf_counter()
    result: dict[str, Any] = {
        "benchmark": "integrators", "quick": cfg.quick,
        "machine": {"python": platform.python_version(), "casadi": ca.__version__,
                    "processor": platform.machine(), "cpus": os.cpu_count(),
                    "c_compiler": has_compiler()},
        "step_cost": {"model": "finger, 3 muscles (MFDP, MFDS at A = 1; MED at A0)"},
    }
    result["memory"] = memory(cfg)
    sc = result["step_cost"]
    sc["variational_vm"] = _variational_cost(cfg, compiled=False)
    sc["variational_compiled"] = (_variational_cost(cfg, compiled=True) if has_compiler()
                                  else {"available": False, "reason": "no C compiler"})
    sc["rk45"] = _classic_cost(cfg, "rk45")
    sc["rk8"] = _classic_cost(cfg, "rk8")
    result["largest_step"] = largest_steps(cfg)
    result["wall_s"] = time.perf_counter() - t0
    print(json.dumps(result, indent=1, default=float))
    return result


if __name__ == "__main__":
    main()
