"""The DMOCC grasp of Maas et al. 2011, section 6 (Fig. 8 and 9), as a script.

``prepare(...)`` builds the problem (model, muscles,
:func:`~musclefinger.ocp.grasp.grasp_problem`) without solving; ``main()`` solves it,
verifies it and writes the results, plots and animation. Tests call both with small
settings. The same job is ``musclefinger solve grasp``.

    python scripts/experiments/grasp_ocp.py --out results/grasp
    python scripts/experiments/grasp_ocp.py --nodes 41 --objective activations --rest-to-rest
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path

import musclefinger as mf
from musclefinger.ocp import DMOCC, Problem, grasp_problem
from musclefinger.runs import write_solution


@dataclass
class Prepared:
    model: mf.Model
    muscles: mf.MuscleSet
    problem: Problem

    def solver(self) -> DMOCC:
        return DMOCC(self.model, self.muscles, self.problem)


def prepare(nodes: int | None = None, dt_s: float | None = None, *,
            objective: str | None = None, rest_to_rest: bool = False, target=None,
            print_level: int = 5, **changes) -> Prepared:
    """The bundled finger, its muscles and the grasp problem (``grasp.toml`` with the
    settings given; ``changes``: further :func:`~musclefinger.ocp.grasp.grasp_problem`
    overrides)."""
    model = mf.load_model("finger")
    muscles = mf.load_muscles(model, "finger")
    kw = dict(rest_to_rest=rest_to_rest, print_level=print_level, **changes)
    for key, value in (("nodes", nodes), ("dt_s", dt_s), ("objective", objective)):
        if value is not None:
            kw[key] = value
    if target is not None:
        kw["target_box_m"] = tuple(target)
    return Prepared(model, muscles, grasp_problem(**kw))


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, default=None)
    ap.add_argument("--dt", type=float, default=None)
    ap.add_argument("--objective", default=None, help="default: grasp.toml's (forces)")
    ap.add_argument("--rest-to-rest", action="store_true")
    ap.add_argument("--target", type=float, nargs=4, default=None,
                    help="XMIN XMAX ZMIN ZMAX [m] (default: grasp.toml's box)")
    ap.add_argument("--out", type=Path, default=Path("results") / "grasp")
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("--no-html", action="store_true")
    args = ap.parse_args(argv)
    prep = prepare(args.nodes, args.dt, objective=args.objective,
                   rest_to_rest=args.rest_to_rest, target=args.target,
                   print_level=0 if args.quiet else 5)
    sol = prep.solver().solve()
    summary = write_solution(sol, prep.model, prep.muscles, args.out, html=not args.no_html)
    print(json.dumps({k: v for k, v in summary.items() if not isinstance(v, (dict, list))
                      or k == "fingertip_final"}, indent=2))
    return summary


if __name__ == "__main__":
    main()
