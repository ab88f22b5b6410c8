"""Benchmark the README's main job, ``musclefinger solve grasp``, end to end; prints JSON.

Runs the command as a user does (a fresh process, verification, plots and the HTML page
included) twice with an empty compiled-function cache of its own: the first run compiles
the stage functions and the integrator steps (``cold``), the second loads them
(``warm``). Each record holds the wall time of the whole command and the phases the
summary reports (build, solve, verification) and IPOPT's status and iterations.

    python scripts/bench/bench_main_job.py [--out docs/bench/main_job.json]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def prepare(folder: Path) -> tuple[list[str], dict[str, str]]:
    """The command and the environment (a private, empty cache under ``folder``)."""
    env = dict(os.environ, MUSCLEFINGER_CACHE_DIR=str(folder / "cache"))
    exe = shutil.which("musclefinger", path=str(Path(sys.executable).parent)) or "musclefinger"
    return [exe, "solve", "grasp", "--quiet", "--out", str(folder / "grasp")], env


def run(cmd: list[str], env: dict[str, str], out: Path) -> dict:
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    s = json.loads((out / "summary.json").read_text())
    return {"wall_s": wall, "returncode": proc.returncode, "status": s["status"],
            "success": s["success"], "iterations": s["iterations"],
            "build_s": s["build_time_s"], "solve_s": s["wall_time_s"],
            "verify_s": s["verify_time_s"]}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None, help="also write the JSON here")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench-main-") as tmp:
        folder = Path(tmp)
        cmd, env = prepare(folder)
        cold = run(cmd, env, folder / "grasp")
        warm = run(cmd, env, folder / "grasp")
    result = {"benchmark": "musclefinger solve grasp", "cold": cold, "warm": warm,
              "targets": {"warm": "<= 5 s", "cold (with compilation)": "<= 60 s"}}
    text = json.dumps(result, indent=2)
    print(text)
    if args.out is not None:
        from musclefinger.results import atomic_write_json

        atomic_write_json(args.out, result)
    return result


if __name__ == "__main__":
    main()
