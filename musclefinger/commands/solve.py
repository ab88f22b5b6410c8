"""``musclefinger solve PROBLEM``: a DMOCC optimal control problem, the package's main job.

``PROBLEM`` is a bundled problem name (``grasp``, the paper's section 6, and the others
``musclefinger problem --list`` shows) or a problem file (TOML). Options override the
problem's own settings; the results go to ``--out`` (see :mod:`musclefinger.runs`).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

from ..checks import check_output_dir
from ..errors import OCPError
from ..ocp.problem import FinalRest, FrameTarget, Guess, Horizon, JointBounds
from ..ocp.problem_file import load_problem
from ..runs import run_problem

__all__ = ["add_parser", "apply_overrides"]


def add_parser(sub: argparse._SubParsersAction):
    """Add the ``solve`` sub-command; returns its runner."""
    p = sub.add_parser(
        "solve", help="optimal control (DMOCC) of a problem file or a bundled problem",
        description="Solve a DMOCC optimal control problem (a bundled name such as 'grasp', "
        "or a problem TOML file) with IPOPT, verify the solution and write solution.npz, "
        "summary.json, plots and animation.html.")
    p.add_argument("problem", help="a bundled problem name (e.g. grasp) or a problem file")
    p.add_argument("--nodes", type=int, default=None, help="time nodes (>= 3)")
    p.add_argument("--dt", type=float, default=None, help="time step [s]")
    p.add_argument("--objective", default=None,
                   help="replace the problem's main objective term by this registered one "
                   "(or give NAME=W,NAME=W for the whole weighted sum)")
    p.add_argument("--rest-to-rest", action="store_true",
                   help="zero final momentum too (the bundled three-muscle finger cannot "
                   "stop every joint: see the README)")
    p.add_argument("--target", type=float, nargs=4, metavar=("XMIN", "XMAX", "ZMIN", "ZMAX"),
                   default=None, help="the fingertip target box at the final node [m]")
    p.add_argument("--no-joint-bounds", action="store_true", help="drop the joint bounds")
    p.add_argument("--guess", default=None,
                   help="'forward', 'interpolate' or a previous solution.npz")
    p.add_argument("--fit-guess", action=argparse.BooleanOptionalAction, default=None,
                   help="search the forward guess's constant activations for the run that "
                   "best meets the target and joint bounds (Guess.fit; grasp.toml does); "
                   "--no-fit-guess: take the guess's activations as they are (for the "
                   "grasp the paper's guess)")
    p.add_argument("--passive", default=None, metavar="NAME|FILE|none",
                   help="passive joint properties for the problem's muscle set: a bundled "
                   "set (e.g. finger, kamper2002), a passive or muscle file, or none")
    p.add_argument("--max-iter", type=int, default=None)
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default results/<problem name>)")
    p.add_argument("--quiet", action="store_true", help="no IPOPT iteration log")
    p.add_argument("--no-html", action="store_true", help="skip animation.html")
    return _run


def _objective(spec: str, current: dict) -> dict:
    if "=" not in spec:
        first = next(iter(current))
        out = {spec if k == first else k: w for k, w in current.items()}
        out.setdefault(spec, current[first])
        return out
    out = {}
    for part in spec.split(","):
        name, _, w = part.partition("=")
        try:
            out[name.strip()] = float(w)
        except ValueError as exc:
            raise OCPError("an objective weight must be a number", field="--objective",
                           value=part, valid="NAME=WEIGHT[,NAME=WEIGHT...]") from exc
    return out


def apply_overrides(problem, args: argparse.Namespace):
    """The problem with the command line's options applied (each validated as it is set)."""
    changes = {}
    if args.nodes is not None or args.dt is not None:
        h = problem.horizon
        changes["horizon"] = Horizon(h.nodes if args.nodes is None else args.nodes,
                                     h.dt_s if args.dt is None else args.dt)
    terms = list(problem.terms)
    if args.target is not None:
        idx = [i for i, t in enumerate(terms) if isinstance(t, FrameTarget)
               and t.components == "xz"]
        if not idx:
            raise OCPError("the problem has no x-z frame target to replace", field="--target",
                           value=args.target, valid="a problem with an x-z frame target")
        x0, x1, z0, z1 = args.target
        if not (x0 < x1 and z0 < z1):
            raise OCPError("the target box is empty", field="--target", value=args.target,
                           valid="XMIN < XMAX and ZMIN < ZMAX")
        terms[idx[0]] = FrameTarget.box(terms[idx[0]].frame, {"x": (x0, x1), "z": (z0, z1)})
    if args.rest_to_rest and not problem.final_rest:
        terms.append(FinalRest())
    if args.no_joint_bounds:
        terms = [t for t in terms if not isinstance(t, JointBounds)]
    changes["terms"] = tuple(terms)
    if args.objective is not None:
        changes["objective"] = _objective(args.objective, dict(problem.objective))
    if getattr(args, "passive", None) is not None:
        changes["passive"] = args.passive
    g = problem.guess
    if args.guess is not None:  # a problem file's fit stays with a forward guess
        keep = args.guess in ("forward", "auto")
        if g.fit and not keep:
            print(f"note: --guess {args.guess} replaces the problem's fitted forward guess "
                  "(guess.fit applies to a forward guess only)", file=sys.stderr)
        g = Guess(args.guess, g.activation, g.torque, g.fit and keep)
    fit = getattr(args, "fit_guess", None)
    if fit is not None:
        g = Guess(g.kind, g.activation, g.torque, fit)  # fit: typed error unless forward
    changes["guess"] = g
    solver = problem.solver
    if args.max_iter is not None:
        solver = replace(solver, max_iter=args.max_iter)  # validated by SolverOptions
    if args.quiet:
        solver = replace(solver, print_level=0)
    elif solver.print_level == 0:
        solver = replace(solver, print_level=5)
    changes["solver"] = solver
    return problem.replace(**changes)


def _run(args: argparse.Namespace) -> int:
    problem = apply_overrides(load_problem(args.problem), args)
    out = args.out if args.out is not None else Path("results") / problem.name
    check_output_dir(out)
    h = problem.horizon
    print(f"solving {problem.name}: {h.nodes} nodes, dt = {h.dt_s:g} s (T = {h.duration_s:g} "
          f"s), objective {problem.objective}; Ctrl-C stops after the current iteration")
    sol, summary = run_problem(problem, out, html=not args.no_html)
    keys = ("status", "success", "objective", "initial_objective", "iterations",
            "restoration_iterations", "wall_time_s", "build_time_s", "fingertip_final",
            "in_target", "del_residual_max", "final_momentum_max_rel", "unit_norm_error",
            "resim_gap_m", "resim_fine_gap_m", "spiral_rms_mm", "spiral_fit_rms_mm")
    print(json.dumps({k: summary.get(k) for k in keys if k in summary}, indent=2))
    print(f"wrote {out}/: " + ", ".join(summary.get("files", [])))
    return 0 if summary["success"] else 1
