"""Benchmark the DMOCC stage functions in CasADi's virtual machine, block by block; prints JSON.

Per stage function of the default grasp (:func:`musclefinger.ocp.assembly.stage_derivatives`:
each constraint family's values and Jacobian, the Lagrangian Hessians of the node windows
and of the families outside them, the objective's): its SX instruction count, how many
times one NLP evaluation maps it (its stages or windows at N + 1 nodes), and the virtual
machine's time for that mapped evaluation (the best of ``--repeat``, at seeded random
points near the guess; the machine may be shared). Per IPOPT iteration one Hessian and one
Jacobian are evaluated, and the values about 1.5 times (line search): the totals by kind
are reported.

    python scripts/bench/bench_stages.py [--nodes 101] [--repeat 20] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_ocp  # noqa: E402

from musclefinger.fileio import atomic_write_json
from musclefinger.ocp.assembly import lagrangian_windows, stage_derivatives  # noqa: E402
from musclefinger.ocp.transcription import Transcription  # noqa: E402


def counts(tr) -> dict[str, int]:
    """How many stages (or windows) of each stage function one NLP evaluation maps."""
    out: dict[str, int] = {}
    for b in tr.blocks:
        for suffix in ("", "_jac", "_hess"):
            out[b.name + suffix] = b.count
    for span in lagrangian_windows(tr):
        out[f"lagrangian{span}_hess"] = tr.N + 2 - span
    for name in ("objective_node", "objective_grad", "objective_hess"):
        out[name] = tr.N + 1
    for span, fn in getattr(tr, "windows", {}).items():
        for suffix in ("", "_grad", "_hess"):
            out[fn.name() + suffix] = tr.N + 2 - span
    return out


def kind(name: str) -> str:
    if name.endswith("_hess"):
        return "hessian"
    if name.endswith(("_jac", "_grad")):
        return "jacobian_and_gradient"
    return "values"


def vm_time(fn: ca.Function, count: int, repeat: int, rng) -> float:
    """Best wall time [s] of one evaluation of ``fn`` mapped ``count`` times."""
    fm = fn.map(count) if count > 1 else fn
    args = [ca.DM(0.05 * rng.standard_normal(fm.sparsity_in(i).shape))
            for i in range(fm.n_in())]
    fm.call(args)
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fm.call(args)
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, default=101)
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--out", type=Path, default=None, help="also write the JSON here")
    args = ap.parse_args(argv)
    model, muscles, problem = bench_ocp.prepare(bench_ocp.grasp(args.nodes), compile=False)
    tr = Transcription(problem, model, muscles)
    t0 = time.perf_counter()
    fns, _ = stage_derivatives(tr)
    build = time.perf_counter() - t0
    n = counts(tr)
    rng = np.random.default_rng(2026)
    rows, totals = [], {}
    for f in fns:
        name = f.name()
        t = vm_time(f, n[name], args.repeat, rng)
        rows.append({"function": name, "instructions": f.n_instructions(), "count": n[name],
                     "instructions_per_evaluation": f.n_instructions() * n[name],
                     "vm_ms": 1e3 * t, "vm_us_per_stage": 1e6 * t / max(n[name], 1)})
        k = kind(name)
        totals.setdefault(k, {"instructions": 0, "vm_ms": 0.0})
        totals[k]["instructions"] += f.n_instructions() * n[name]
        totals[k]["vm_ms"] += 1e3 * t
    out = {"benchmark": "dmocc_stage_functions_vm", "problem": problem.name,
           "nodes": args.nodes, "differentiation_s": build, "functions": rows,
           "per_nlp_evaluation": totals}
    text = json.dumps(out, indent=2)
    print(text)
    if args.out is not None:
        atomic_write_json(args.out, out)
    return out


if __name__ == "__main__":
    main()
