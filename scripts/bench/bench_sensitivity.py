"""How much the DMOCC's iteration counts move when the start point moves by round-off.

IPOPT is deterministic: the same start gives the same iterates. But the path it takes is
not continuous in the start: a change in the last digits of the guess (a rebuilt
integrator whose operations run in another order moved the default grasp's guess by
6e-13 of its largest entry) can change a solve's iteration count by tens of per cent,
and the battery's count of problems within a bound with it. A single battery run
therefore says little about a bound such as "<= 80 iterations"; this benchmark says how
robust it is.

Per problem of the battery (``scripts/bench/bench_ocp.py``; by default those with at
most 101 nodes), the NLP is built and its start point made from the problem's guess as
a solve makes it, then clipped to the variable bounds (IPOPT would project it there
too; a guess may leave them, e.g. CC velocities past a ``max_shortening`` bound, and
``start_outside_bounds_max`` records by how much). IPOPT then solves from that start and
from ``--seeds`` seeded perturbations of it, ``x0 (1 + eps z)`` with ``z`` standard
normal per entry (``--eps``, 1e-12 by default), clipped to the bounds: relative, as
round-off is (an entry that is zero stays zero, so an all-zero interpolated guess is not
perturbed at all). Only IPOPT runs (no verification).

Per problem the record holds every start's status, iterations, restoration iterations
and objective; the iterations' minimum, median and maximum (failed starts included);
and the spread of the successful solves' objectives (their range over the largest
magnitude: starts that differ by round-off can end in different local optima). The
summary counts the problems within the target (``Solve_Succeeded`` in at most 80
iterations without restoration) from the unperturbed start, from every start, and from
at least half of the starts, and gives the largest ratio of the median counts of two
neighbouring grid targets (the issue's "neighbours within 2x", on medians).

    python scripts/bench/bench_sensitivity.py [--seeds 4] [--eps 1e-12] [--max-nodes 101]
        [--only grid_00 grid_01] [--passive finger --solver objective_scaling=guess
        objective_scaling_target=3] [--ipopt mu_init=1e-5] [--guess-fit] [--paper-guess]
        [--out docs/bench/sensitivity.json]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_ocp  # noqa: E402  (the battery's problems, from this folder)

from musclefinger.fileio import atomic_write_json
from musclefinger.ocp.dmocc import DMOCC  # noqa: E402
from musclefinger.ocp.solver import solve_nlp  # noqa: E402

#: The target of the battery's problems (issue's bound): iterations and no restoration.
MAX_ITERATIONS = 80


def within_target(start: dict) -> bool:
    """Whether one solve meets the target: succeeded, <= 80 iterations, no restoration."""
    return (start["status"] == "Solve_Succeeded" and start["iterations"] <= MAX_ITERATIONS
            and start["restoration_iterations"] == 0)


def perturbed(x0: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, eps: float,
              seed: int) -> np.ndarray:
    """``x0 (1 + eps z)``, z standard normal from ``seed``, clipped to [lbx, ubx]."""
    rng = np.random.default_rng(seed)
    return np.clip(x0 * (1.0 + eps * rng.standard_normal(x0.size)), lbx, ubx)


def prepare(problem, compile: bool | str = "auto"):
    """The built OCP and its start point: (oc, x0, NLP parameters, lbx, ubx)."""
    model, muscles, problem = bench_ocp.prepare(problem, 0, compile)
    oc = DMOCC(model, muscles, problem)
    guess, tau = oc.initial_guess()
    x0, par = oc.start_point(guess, tau)
    lbx = np.asarray(oc.lbx, dtype=float).ravel()
    ubx = np.asarray(oc.ubx, dtype=float).ravel()
    return oc, np.asarray(x0, dtype=float).ravel(), par, lbx, ubx


def outside_bounds(x: np.ndarray, lbx: np.ndarray, ubx: np.ndarray) -> float:
    """The largest distance of an entry of ``x`` outside [lbx, ubx] (0 inside)."""
    return float(np.max(np.maximum(lbx - x, x - ubx), initial=0.0))


def objective_spread(objectives: list[float]) -> float:
    """Range of the objectives over their largest magnitude (0 for fewer than two, or all
    zero)."""
    if len(objectives) < 2:
        return 0.0
    scale = max(abs(v) for v in objectives)
    return (max(objectives) - min(objectives)) / scale if scale > 0 else 0.0


def run(problem, seeds: list[int], eps: float, compile: bool | str = "auto") -> dict:
    """Solve one problem from its start and from each seed's perturbation; the record."""
    oc, raw, par, lbx, ubx = prepare(problem, compile)
    x0 = np.clip(raw, lbx, ubx)
    starts = []
    for seed in [None, *seeds]:
        x = x0 if seed is None else perturbed(x0, lbx, ubx, eps, seed)
        rep = solve_nlp(oc.nlp, x, par, lbx, ubx, oc.lbg, oc.ubg, oc.problem.solver)
        starts.append({"seed": seed, "status": rep.status, "iterations": rep.iterations,
                       "restoration_iterations": rep.restoration_iterations,
                       "start_change_max": float(np.max(np.abs(x - x0))),
                       "objective": float(rep.objective_scaled),
                       "solve_s": rep.solve_time_s})
    its = [s["iterations"] for s in starts]
    ok = [s["objective"] for s in starts if s["status"] == "Solve_Succeeded"]
    return {"problem": problem.name, "nodes": problem.horizon.nodes,
            "momenta_variables": oc.tr.momenta,
            "start_outside_bounds_max": outside_bounds(raw, lbx, ubx), "starts": starts,
            "iterations_min": min(its), "iterations_median": statistics.median(its),
            "iterations_max": max(its),
            # different local optima from starts that differ by round-off
            "objective_spread_rel": objective_spread(ok),
            "within_target_unperturbed": within_target(starts[0]),
            "within_target_all": all(within_target(s) for s in starts),
            "within_target_count": sum(within_target(s) for s in starts),
            # Guess.fit's choice (levels, term violation, forward runs), else None
            "guess_fit": None if oc.guess_fit is None
            else {k: v for k, v in oc.guess_fit.items() if k != "trajectory"}}


def grid_neighbour_ratio(rows: list[dict]) -> dict:
    """The largest ratio of the median iteration counts of two neighbouring targets of the
    battery's 5 x 5 grid (``grid_ij``, neighbours differing by one in i or j), and the
    pair; empty without two neighbours among ``rows``."""
    med = {r["problem"]: r["iterations_median"] for r in rows
           if r["problem"].startswith("grid_")}
    worst: dict = {}
    for name, its in med.items():
        i, j = int(name[5]), int(name[6])
        for other in (f"grid_{i + 1}{j}", f"grid_{i}{j + 1}"):
            if other in med:
                ratio = max(its, med[other]) / max(min(its, med[other]), 1)
                if ratio > worst.get("ratio", 0.0):
                    worst = {"ratio": ratio, "pair": [name, other],
                             "medians": [its, med[other]]}
    return worst


def summary(rows: list[dict]) -> dict:
    """Problems within the target: from the unperturbed start, from every start, and from
    at least half of the starts; the largest ratio of a problem's most to fewest
    iterations (failed starts included), and the largest objective spread."""
    return {"problems": len(rows),
            "starts": sum(len(r["starts"]) for r in rows),
            "within_target_unperturbed": sum(r["within_target_unperturbed"] for r in rows),
            "within_target_every_start": sum(r["within_target_all"] for r in rows),
            "within_target_median_start": sum(2 * r["within_target_count"] >= len(r["starts"])
                                              for r in rows),
            "iterations_spread_max": max((r["iterations_max"] / max(r["iterations_min"], 1)
                                          for r in rows), default=1.0),
            "objective_spread_rel_max": max((r["objective_spread_rel"] for r in rows),
                                            default=0.0),
            "grid_neighbour_ratio_max": grid_neighbour_ratio(rows)}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=4, help="perturbed starts per problem")
    ap.add_argument("--eps", type=float, default=1e-12, help="relative perturbation size")
    ap.add_argument("--max-nodes", type=int, default=101)
    ap.add_argument("--only", nargs="+", default=None, help="problem names to run")
    ap.add_argument("--passive", default=None,
                    help="passive joint properties for the finger's problems, e.g. finger")
    ap.add_argument("--solver", nargs="*", default=[], metavar="KEY=VALUE",
                    help="SolverOptions fields over the problems' own")
    ap.add_argument("--ipopt", nargs="*", default=[], metavar="KEY=VALUE",
                    help="IPOPT options over the problems' own, to compare settings")
    bench_ocp.add_momenta_argument(ap)
    bench_ocp.add_guess_arguments(ap)
    ap.add_argument("--compile", choices=("auto", "true", "false"), default="auto")
    ap.add_argument("--out", type=Path, default=None, help="also write the JSON here")
    args = ap.parse_args(argv)
    fields = bench_ocp.parse_options(args.solver)
    ipopt = bench_ocp.parse_options(args.ipopt)
    momenta = args.momenta
    comp = {"auto": "auto", "true": True, "false": False}[args.compile]
    problems = [p for p in bench_ocp.battery("full", passive=args.passive)
                if p.horizon.nodes <= args.max_nodes
                and (args.only is None or p.name in args.only)]
    seeds = list(range(args.seeds))
    rows = []
    for p in problems:
        p = bench_ocp.with_overrides(p, ipopt, fields, momenta, args.guess_fit,
                                     args.paper_guess)
        row = run(p, seeds, args.eps, comp)
        rows.append(row)
        print(json.dumps({"problem": row["problem"],
                          "iterations": [s["iterations"] for s in row["starts"]],
                          "restoration": [s["restoration_iterations"] for s in row["starts"]],
                          "status": sorted({s["status"] for s in row["starts"]})}), flush=True)
    out = {"benchmark": "dmocc_start_sensitivity", "machine": platform.machine(),
           "python": platform.python_version(), "versions": bench_ocp.versions(),
           "eps": args.eps, "seeds": seeds,
           "passive": args.passive, "solver_overrides": fields, "ipopt_overrides": ipopt,
           "momenta": momenta, "guess_fit": args.guess_fit, "paper_guess": args.paper_guess,
           "target": f"Solve_Succeeded, <= {MAX_ITERATIONS} iterations, no restoration",
           "summary": summary(rows), "runs": rows}
    print(json.dumps(out["summary"], indent=2))
    if args.out is not None:
        atomic_write_json(args.out, out)
    return out


if __name__ == "__main__":
    main()
