"""The bundled index7 problems: status, iterations, times and the re-simulation's stability.

Prints one JSON object (and writes it with ``--out``, e.g. ``docs/bench/index7.json``).
Each problem is built, solved and verified; per problem the record holds IPOPT's status,
iterations, restoration iterations, the build / solve / verification times, the final
momentum relative to its scale, the DEL residual, the re-simulation gaps (same step with
the smooth curves; ten times finer with the published ones) and the linear stability of
the same-step forward map along the optimum (``musclefinger.ocp.verify.
forward_step_stability``: the largest spectral radius of a step Jacobian, its dominant
eigenvalue, the number of unstable steps and log10 of the amplification over the horizon),
and the moment-arm cone at the final posture (:func:`moment_arm_cone`): whether the
seven muscles, pulling only, can produce a generalised force in every direction.

The problems: the three bundled files as they are (``index7_grasp_rest``, rest to rest in
the sagittal plane, and ``index7_reach_ulnar``, a 3-D target 10-12 mm ulnar, rest to rest,
both at 201 nodes, h = 0.25 ms; ``index7_reach_radial``, 10-12 mm radial, without rest);
the radial target with rest as well (it ends in local infeasibility) and half as far out
(4-6 mm, rest to rest); and, to show why the rest-to-rest files use h = 0.25 ms, the grasp
at 101 nodes (h = 0.5 ms), whose optimum is open-loop unstable in the step map.

The tangent order of the moment arms and directions is the model's: for index7 the MCP's
local x (axial rotation), y (flexion), z (abduction), then PIP and DIP flexion.

    python scripts/bench/bench_index7.py --out docs/bench/index7.json
    python scripts/bench/bench_index7.py --only index7_grasp_rest_N101
    python scripts/bench/bench_index7.py --guess-fit     # the guesses fitted to the terms
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

import musclefinger as mf
from musclefinger.fileio import atomic_write_json
from musclefinger.ocp.dmocc import DMOCC, load_problem_models
from musclefinger.ocp.verify import forward_step_stability

KEYS = ("final_momentum_max_rel", "del_residual_max", "in_target", "joint_bounds_ok",
        "resim_converged", "resim_gap_m", "resim_message", "resim_fine_converged",
        "resim_fine_gap_m", "step_spectral_radius_max", "step_spectral_radius_step",
        "step_dominant_eigenvalue", "step_growth_rate_max_1_s", "step_unstable_steps",
        "step_first_unstable_step", "horizon_amplification_log10", "fingertip_final",
        "shortening_speed_ratio_max", "regularized_nodes")


def problems() -> list[mf.Problem]:
    """The bundled index7 files and the variants of the module docstring (T = 0.05 s)."""
    rest = mf.load_problem("index7_grasp_rest")
    ulnar = mf.load_problem("index7_reach_ulnar")
    radial = mf.load_problem("index7_reach_radial")
    radial_rest = ulnar.replace(name="index7_reach_radial_rest", terms=tuple(
        radial.terms_of(mf.FrameTarget)[0] if isinstance(t, mf.FrameTarget) else t
        for t in ulnar.terms))
    radial5_rest = ulnar.replace(name="index7_reach_radial5_rest", terms=tuple(
        mf.FrameTarget.box("fingertip", {"x": (0.070, 0.076), "y": (0.004, 0.006),
                                         "z": (-0.046, -0.040)})
        if isinstance(t, mf.FrameTarget) else t for t in ulnar.terms))
    coarse = rest.replace(name="index7_grasp_rest_N101",
                          horizon=mf.Horizon(nodes=101, dt_s=rest.horizon.duration_s / 100))
    return [rest, ulnar, radial, radial_rest, radial5_rest, coarse]


def moment_arm_cone(muscles, q) -> dict:
    """Whether the muscles' moment-arm vectors r_k(q) (generalised force per newton of
    tension, [m]) positively span the tangent space at q.

    A linear programme finds w with |w_i| <= 1 and w . r_k >= 0 for every muscle that
    maximises sum_k w . r_k (the ``margin``): a positive margin means every muscle
    combination F >= 0 gives w . Q >= 0, so the direction -w of generalised force is out
    of the muscles' reach (only gravity and the passive joints act in it). Also the
    residual of the best F >= 0 for each unit generalised force +-e_i (non-negative least
    squares; 0: reachable, 1: nothing of it).
    """
    from scipy.optimize import linprog, nnls

    arms = muscles.moment_arms(q).T  # (nv, n_muscles)
    nv = arms.shape[0]
    lp = linprog(-arms.sum(axis=1), A_ub=-arms.T, b_ub=np.zeros(arms.shape[1]),
                 bounds=[(-1.0, 1.0)] * nv)
    unit = {}
    for i in range(nv):
        for sign in (1.0, -1.0):
            target = np.zeros(nv)
            target[i] = sign * 1e-3
            unit[f"{'+' if sign > 0 else '-'}{i}"] = float(nnls(arms, target)[1] / 1e-3)
    return {"margin": float(-lp.fun), "unreachable_direction": [float(-x) for x in lp.x],
            "unit_residuals": unit, "moment_arms_m": arms.tolist()}


def run(problem: mf.Problem, print_level: int = 0, guess_fit: bool = False) -> dict:
    """Build, solve and verify one problem (``guess_fit``: its forward guess fitted to its
    terms, ``Guess.fit``); its record."""
    problem = replace(problem, solver=replace(problem.solver, print_level=print_level))
    if guess_fit:
        problem = replace(problem, guess=replace(problem.guess, fit=True))
    model, muscles = load_problem_models(problem)
    t0 = time.perf_counter()
    oc = DMOCC(model, muscles, problem)
    build = time.perf_counter() - t0
    t0 = time.perf_counter()
    guess = oc.initial_guess()
    guess_s = time.perf_counter() - t0
    sol = oc.solve(guess)
    s = sol.summary()
    if "step_spectral_radius_max" not in s:  # the verification linearises only where the
        s.update(forward_step_stability(oc.tr, sol.trajectory))  # replay departs
    row = {"problem": problem.name, "nodes": problem.horizon.nodes,
           "dt_s": problem.horizon.dt_s, "status": sol.status, "success": bool(sol.success),
           "iterations": sol.iterations,
           "restoration_iterations": sol.report.restoration_iterations,
           "build_s": build, "guess_s": guess_s, "solve_s": sol.report.solve_time_s,
           "verify_s": sol.verify_time_s, "objective": sol.objective}
    row.update({k: s.get(k) for k in KEYS})
    row["guess_fit"] = s.get("guess_fit")
    row["final_angles_rad"] = [float(x) for x in muscles.passive.angles(sol.trajectory.q[-1])]
    row["passive_dofs"] = [f"{d.joint}.{d.dof}" for d in muscles.passive.dofs]
    row["moment_arm_cone_final"] = moment_arm_cone(muscles, sol.trajectory.q[-1])
    return row


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="+", default=None, help="problem names to run")
    ap.add_argument("--print-level", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None, help="also write the JSON here")
    ap.add_argument("--guess-fit", action="store_true",
                    help="fit the forward guesses' activations to the terms (Guess.fit)")
    args = ap.parse_args(argv)

    rows: list[dict] = []
    out = {"benchmark": "index7_problems", "machine": platform.machine(),
           "python": platform.python_version(), "guess_fit": args.guess_fit, "runs": rows}
    for p in problems():
        if args.only and p.name not in args.only:
            continue
        row = run(p, args.print_level, args.guess_fit)
        rows.append(row)
        print(json.dumps({k: row[k] for k in ("problem", "status", "iterations", "solve_s",
                                              "resim_gap_m", "step_spectral_radius_max")}),
              flush=True)
        if args.out is not None:  # after every problem: a long run keeps what it did
            atomic_write_json(args.out, out)
    print(json.dumps(out, indent=2))
    return out


if __name__ == "__main__":
    main()
