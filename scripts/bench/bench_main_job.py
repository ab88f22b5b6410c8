"""Benchmark the README's main job, ``musclefinger solve grasp``, end to end; prints JSON.

Runs the command as a user does (a fresh process, verification, plots and the HTML page
included) twice with an empty compiled-function cache of its own: the first run compiles
the stage functions and the integrator steps (``cold``), the second loads them
(``warm``). ``--no-compiler`` runs the same pair with no C compiler to be found (an empty
``PATH`` and no ``CC``): everything then runs in CasADi's virtual machine, and the second
run loads the cached serialised functions. Each record holds the wall time of the whole
command, its CPU time and the phases the summary reports (build, solve, verification) and IPOPT's
status and iterations; ``--repeat`` runs the warm command several times and reports the
median (the machine may be shared). ``calibration_loop_s`` times a fixed pure-Python loop
before and after the runs, to compare runs made while the machine was faster or slower.

    python scripts/bench/bench_main_job.py [--no-compiler] [--repeat 3] [--out FILE]
    python scripts/bench/bench_main_job.py --problem examples/grasp_paper_guess.toml
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from musclefinger.fileio import atomic_write_json


def prepare(folder: Path, *, no_compiler: bool = False, problem: str = "grasp"
            ) -> tuple[list[str], dict[str, str]]:
    """The command and the environment (a private, empty cache under ``folder``).

    ``no_compiler``: ``PATH`` is an empty folder and ``CC`` unset, so no C compiler is
    found (the command itself is called by its absolute path). ``problem``: what
    ``solve`` is given, the main job's ``grasp`` by default (or a problem file, to time
    the main job with other settings).
    """
    env = dict(os.environ, MUSCLEFINGER_CACHE_DIR=str(folder / "cache"))
    # Python may write the package's bytecode, as ``pip install .`` does at installation
    # for the README's user (a development machine's PYTHONDONTWRITEBYTECODE would make
    # every run of an editable install compile the package's sources again); "cold" is
    # the functions' cache, not the bytecode, which an earlier run or the installation
    # may have written
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    exe = shutil.which("musclefinger", path=str(Path(sys.executable).parent)) or "musclefinger"
    if no_compiler:
        empty = folder / "empty-path"
        empty.mkdir(exist_ok=True)
        env["PATH"] = str(empty)
        env.pop("CC", None)
    return [exe, "solve", problem, "--quiet", "--out", str(folder / "grasp")], env


def _children_cpu_s() -> float:
    use = resource.getrusage(resource.RUSAGE_CHILDREN)
    return use.ru_utime + use.ru_stime


def run(cmd: list[str], env: dict[str, str], out: Path) -> dict:
    """One run: its wall time, the CPU time of the command (user + system, which a
    machine shared with other work inflates far less than the wall time) and the
    summary's phases."""
    t0, c0 = time.perf_counter(), _children_cpu_s()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    wall, cpu = time.perf_counter() - t0, _children_cpu_s() - c0
    s = json.loads((out / "summary.json").read_text())
    return {"wall_s": wall, "cpu_s": cpu, "returncode": proc.returncode, "status": s["status"],
            "success": s["success"], "iterations": s["iterations"],
            "build_s": s["build_time_s"], "solve_s": s["wall_time_s"],
            "verify_s": s["verify_time_s"]}


def calibration_s() -> float:
    """The best of five times of a fixed pure-Python loop [s]: how fast the machine was
    during the run (a shared or throttled machine makes every wall time longer alike)."""
    best = math.inf
    for _ in range(5):
        t0 = time.perf_counter()
        sum(i * i for i in range(1_000_000))
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None, help="also write the JSON here")
    ap.add_argument("--no-compiler", action="store_true",
                    help="run with no C compiler on the PATH")
    ap.add_argument("--repeat", type=int, default=1,
                    help="warm runs (the median of each number is reported)")
    ap.add_argument("--problem", default="grasp",
                    help="a bundled problem or a problem file (default: the main job's grasp)")
    args = ap.parse_args(argv)
    # a file by its absolute path (the command runs in a temporary folder), else a name
    problem = str(Path(args.problem).resolve()) if Path(args.problem).is_file() else args.problem
    speed = [calibration_s()]
    with tempfile.TemporaryDirectory(prefix="bench-main-") as tmp:
        folder = Path(tmp)
        cmd, env = prepare(folder, no_compiler=args.no_compiler, problem=problem)
        cold = run(cmd, env, folder / "grasp")
        warms = [run(cmd, env, folder / "grasp") for _ in range(max(1, args.repeat))]
    speed.append(calibration_s())
    warm = dict(warms[0])
    for key in ("wall_s", "cpu_s", "build_s", "solve_s", "verify_s"):
        warm[key] = statistics.median(w[key] for w in warms)
    warm["runs"] = len(warms)
    warm["wall_s_all"] = [w["wall_s"] for w in warms]
    targets = ({"warm": "<= 15 s without a compiler"} if args.no_compiler else
               {"warm": "<= 5 s", "cold (with compilation)": "<= 60 s"})
    result = {"benchmark": f"musclefinger solve {args.problem}", "compiler": not args.no_compiler,
              "cold": cold, "warm": warm, "targets": targets,
              "calibration_loop_s": {"before": speed[0], "after": speed[1]}}
    text = json.dumps(result, indent=2)
    print(text)
    if args.out is not None:
        atomic_write_json(args.out, result)
    return result


if __name__ == "__main__":
    main()
