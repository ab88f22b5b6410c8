"""Benchmark sweeps on Dask distributed: tasks per minute with 1 and 2 workers; prints JSON.

Two workloads, each run as a sweep (``musclefinger.batch.sweep``) on a local cluster of 1 and then
2 worker processes (one thread each) started here, so that the workers can be asked for
their memory afterwards:

* ``grasp``: the bundled grasp at 51 nodes (dt = 1 ms, T = 50 ms), uncompiled, over 8
  fingertip targets around the paper's box (about 10 s a solve: the solver dominates);
* ``cartpole``: the torque-driven cart-pole swing-up at 41 nodes, uncompiled, 24 tasks
  (about 0.3 s a task, 0.04 s of it in IPOPT: the per-task costs show).

Measured: the cluster's start-up, tasks per minute (the workers already warm: musclefinger
imported), the speed-up from 1 to 2 workers (target >= 1.8 on 2 cores), the per-task
overhead (the sweep's wall time times the workers, less the time the tasks spent in
``run_task``, per task; and the round trip of an empty Dask task), and the peak resident
memory of each worker process. The load average before and after is recorded, and the
share of a core each worker got (its CPU time over the wall time): on a shared machine
other work competes for the two cores, and the speed-up is bounded by the cores the
workers get, which ``worker_cpu_s_per_task`` (unchanged from 1 to 2 workers when Dask adds
no contention of its own) separates from the scheduling.

    python scripts/bench/bench_sweep.py [--out docs/bench/sweep.json] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path


def _noop(x):
    return x


def _warm():
    import musclefinger.runs  # noqa: F401 - the imports a task pays for once

    return os.getpid()


def _peak_rss_mb():
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _cpu_s():
    import resource

    u = resource.getrusage(resource.RUSAGE_SELF)
    return u.ru_utime + u.ru_stime


def _rss_mb():
    with open("/proc/self/status", encoding="ascii") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def prepare(folder: Path, quick: bool = False) -> dict[str, dict]:
    """The workloads: a problem file each (written under ``folder``) and its grid."""
    from musclefinger.ocp.problem_file import bundled_problem_path

    def edit(name: str, nodes: int, dt: float, max_iter: int) -> Path:
        lines = []
        for line in bundled_problem_path(name).read_text(encoding="utf-8").splitlines():
            if line.startswith("nodes ="):
                line = f"nodes = {nodes}"
            elif line.startswith("dt_s ="):
                line = f"dt_s = {dt}"
            elif line.startswith(("compile =", "max_iter =")):
                continue
            elif line.startswith("[solver]"):
                line = f"[solver]\ncompile = false\nmax_iter = {max_iter}"
            lines.append(line)
        path = folder / f"{name}.toml"
        path.write_text("\n".join(lines) + "\n", encoding="utf-8")
        return path

    xs = [[0.070, 0.076], [0.068, 0.074], [0.072, 0.078], [0.066, 0.072]]
    zs = [[-0.046, -0.040], [-0.044, -0.038]]
    return {
        "grasp": {"problem": edit("grasp", 51, 1e-3, 300),
                  "grid": {"target.0.box_m.x": xs[:2] if quick else xs,
                           "target.0.box_m.z": zs}},
        "cartpole": {"problem": edit("cartpole_swingup", 41, 0.05, 1000),
                     "grid": {"torque.0.upper": [20.0, 19.0, 18.0, 17.0, 16.0, 15.0],
                              "torque.0.lower": [-20.0, -19.0] if quick else
                              [-20.0, -19.0, -18.0, -17.0]}},
    }


def run_workload(work: dict, workers: int, folder: Path) -> dict:
    """One workload as a sweep on a fresh local cluster of ``workers`` processes."""
    from distributed import Client, LocalCluster

    from musclefinger.batch import THREAD_ENV, sweep

    t0 = time.perf_counter()
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           dashboard_address="127.0.0.1:0", env=dict(THREAD_ENV), silence_logs=40)
    client = Client(cluster)
    start_s = time.perf_counter() - t0
    try:
        pids = client.run(_warm)
        cpu0 = client.run(_cpu_s)
        t1 = time.perf_counter()
        res = sweep(work["problem"], folder, grid=work["grid"],
                    scheduler=cluster.scheduler_address, progress=False)
        elapsed = time.perf_counter() - t1
        cpu1 = client.run(_cpu_s)
        cpu = sum(cpu1[k] - cpu0[k] for k in cpu1)
        n = len(res.ran)
        in_tasks = sum(r.get("task_time_s") or 0.0 for r in res.rows)
        solve = sum((r.get("wall_time_s") or 0.0) for r in res.rows)
        # an empty task's round trip on this cluster (submit -> result), 100 times
        t2 = time.perf_counter()
        for i in range(100):
            client.submit(_noop, i, pure=False).result()
        roundtrip_ms = (time.perf_counter() - t2) / 100 * 1e3
        peak = client.run(_peak_rss_mb)
        now = client.run(_rss_mb)
    finally:
        client.close()
        cluster.close()
    return {
        "workers": workers, "tasks": n, "cluster_start_s": start_s, "elapsed_s": elapsed,
        "tasks_per_min": n / elapsed * 60.0,
        "mean_task_s": in_tasks / n, "mean_ipopt_s": solve / n,
        "overhead_per_task_s": (elapsed * workers - in_tasks) / n,
        "empty_task_roundtrip_ms": roundtrip_ms,
        "worker_cpu_s_per_task": cpu / n,
        "core_share_per_worker": cpu / (elapsed * workers),
        "worker_peak_rss_mb": sorted(peak.values()),
        "worker_rss_after_mb": sorted(now.values()),
        "succeeded": sum(bool(r.get("success")) for r in res.rows),
        "statuses": sorted({str(r.get("status")) for r in res.rows}),
        "worker_pids": len(pids),
    }


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None, help="also write the JSON here")
    ap.add_argument("--quick", action="store_true", help="fewer tasks (a smoke run)")
    args = ap.parse_args(argv)
    load_before = os.getloadavg()
    result: dict = {"benchmark": "musclefinger sweep on Dask distributed",
                    "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                                "load_average_before": load_before},
                    "workloads": {}}
    import dask
    import distributed

    result["machine"]["dask"] = dask.__version__
    result["machine"]["distributed"] = distributed.__version__
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        folder = Path(tmp)
        works = prepare(folder, args.quick)
        for name, work in works.items():
            runs = [run_workload(work, w, folder / f"{name}-{w}") for w in (1, 2)]
            result["workloads"][name] = {
                "grid": work["grid"], "runs": runs,
                "speedup_2_over_1": runs[1]["tasks_per_min"] / runs[0]["tasks_per_min"]}
    result["machine"]["load_average_after"] = os.getloadavg()
    result["targets"] = {"speedup_2_over_1": ">= 1.8 (grasp workload)"}
    print(json.dumps(result, indent=2))
    if args.out is not None:
        from musclefinger.fileio import atomic_write_json

        atomic_write_json(args.out, result)
    return result


if __name__ == "__main__":
    main()
