"""The muscles' elastic elements as forces at the nodes or as springs in L_d, side by side.

Prints one JSON object (and writes it with ``--out``, e.g. ``docs/bench/elastic.json``).
The two forms (``MuscleOptions.elastic`` / ``VariationalIntegrator(elastic=...)``):
``"forcing"``, the paper's (the MTC force at the nodes, stable only for ``omega h < 2``),
and ``"potential"`` (the SEC and PEC inside the midpoint discrete Lagrangian, the CC force
the interval's forcing). Three sections:

* ``forward``: the paper's finger experiment (flexors at A = 1, the extensor at A0) and
  index7 (FDP and FDS at A = 0.1, the others at A0: :data:`INDEX7_FLEXORS`), 50 ms from
  rest, in both forms at steps
  from 20 us to 5 ms: converged or not, the fingertip's largest distance over the run from
  a fine reference (the potential form at 10 us; the forcing form's own 10 us run is
  reported beside it, their distance the forms' first-order difference), the final
  distance, the energy and momentum balances, fallback steps and the wall time per step;
  per form the largest step whose run converges within 1 mm of the reference
  (``largest_step_within_1mm_s``);
* ``energy_drift``: the finger with its passive joint properties (``finger_passive.toml``)
  in the potential form at h = 2 ms for ``--drift-steps`` steps (1e5 by default: 200 s),
  its flexors and extensor driven in antiphase at 2.5 Hz so that it keeps moving: the
  per-step energy balance (``T + V + V_SEC + V_PEC`` against the CCs' and the damping's
  work) and its running sum over the first and the last tenth
  of the run (a drift would grow from one to the other), over the run's energy scale;
* ``ocp``: the bundled muscle problems (``grasp``, ``grasp_passive``, ``arm_lift`` and the
  three index7 files) in both forms at their own step and at h = 2 ms (nodes
  ``T / 2 ms + 1``), and the grasp at 501 nodes: IPOPT's status, iterations, restoration
  iterations, objective, solve time, the verification (re-simulation gaps at the same step
  and ten times finer) and the largest spectral radius of the same-step forward map along
  the optimum with its growth rate ``ln(rho)/h`` (a rate that stays as h shrinks is the
  motion's own, one that grows as h grows is the discretisation's);
  ``grasp_objective_26_vs_501`` compares the grasp's optimum at 26 nodes with 501.

``--muscle-model degroote2016`` runs every section with De Groote et al. (2016)'s muscles
(the sets' [CC] muscles mapped, :meth:`musclefinger.MuscleSet.with_muscle_model`; in the
problems ``[muscle] model``), e.g. into ``docs/bench/elastic_degroote2016.json``.

    python scripts/bench/bench_elastic.py --out docs/bench/elastic.json
    python scripts/bench/bench_elastic.py --sections forward --quick
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_ocp import versions  # noqa: E402  (a sibling script)

import musclefinger as mf  # noqa: E402
from musclefinger.dynamics.balance import balance
from musclefinger.dynamics.discrete import ELASTIC_FORMS
from musclefinger.dynamics.trajectory import ActivationSchedule
from musclefinger.dynamics.variational import VariationalIntegrator
from musclefinger.errors import ConvergenceError
from musclefinger.experiments import prepare_experiment
from musclefinger.fileio import atomic_write_json
from musclefinger.muscles import MUSCLE_MODELS
from musclefinger.ocp.dmocc import DMOCC, load_problem_models
from musclefinger.ocp.verify import forward_step_stability

T_END_S = 0.05
REFERENCE_STEP_S = 1e-5
STEPS_S = (2e-5, 5e-5, 1e-4, 2e-4, 5e-4, 1e-3, 2e-3, 5e-3)
QUICK_STEPS_S = (1e-4, 1e-3, 2e-3)
PROBLEMS = ("grasp", "grasp_passive", "arm_lift", "index7_grasp_rest", "index7_reach_ulnar",
            "index7_reach_radial")
OCP_STEP_S = 2e-3
#: index7's FDP and FDS activation in the forward runs: at A = 1 (144 N each) the finger
#: is thrown against its passive limits and the motion is so sensitive that runs at 10 and
#: 25 us differ by 24 mm (either form): no reference to measure accuracy against
INDEX7_FLEXORS = 0.1


def prepare(name: str, muscle_model: str = "maas2011"):
    """Model, muscles and activation schedule of a forward run (``finger`` or ``index7``)."""
    if name == "finger":
        exp = prepare_experiment("finger", muscle_model=muscle_model)
        return exp.model, exp.muscles, exp.schedule
    model = mf.load_model(name)
    muscles = mf.load_muscles(model, name).with_muscle_model(muscle_model)
    levels = [INDEX7_FLEXORS if m.name in ("FDP", "FDS") else m.hill.a0
              for m in muscles.muscles]
    return model, muscles, ActivationSchedule.constant(levels, muscles.hill)


def forward_run(model, muscles, schedule, h: float, form: str, t_end: float = T_END_S):
    """One run; (trajectory or None, record)."""
    t0 = time.perf_counter()
    vi = VariationalIntegrator(model, muscles, h, elastic=form)
    try:
        traj = vi.run(schedule, t_end)
    except ConvergenceError as exc:
        return None, {"converged": False, "failed_at_s": exc.time, "message": str(exc)}
    b = balance(traj)
    return traj, {"converged": True, "energy_balance_max_rel": b.energy_max_rel,
                  "momentum_balance_max_rel": b.momentum_max_rel,
                  "fallback_steps": vi.fallback_steps,
                  "residual_max": traj.info["residual_max"],
                  "compiled": traj.info["compiled"],
                  "step_wall_time_us": 1e6 * traj.info["step_wall_time_s"] / traj.steps,
                  "wall_s": time.perf_counter() - t0}


def tip_distance(traj, ref, h: float) -> tuple[float, float]:
    """Largest and final fingertip distance [m] of ``traj`` from ``ref`` at its nodes."""
    k = int(round(h / ref.dt_s))
    if abs(k * ref.dt_s - h) > 1e-9 * h:
        raise ValueError(f"the step {h} s is not a multiple of the reference's {ref.dt_s} s")
    d = np.linalg.norm(traj.fingertip_m - ref.fingertip_m[::k][:traj.t_s.size], axis=1)
    return float(d.max()), float(d[-1])


def forward_section(models, steps, muscle_model: str = "maas2011") -> list[dict]:
    out = []
    for name in models:
        model, muscles, schedule = prepare(name, muscle_model)
        refs = {form: forward_run(model, muscles, schedule, REFERENCE_STEP_S, form)
                for form in ELASTIC_FORMS}
        ref = refs["potential"][0]
        rec = {"model": name, "reference_step_s": REFERENCE_STEP_S,
               "reference": {f: r[1] for f, r in refs.items()}, "runs": []}
        if refs["forcing"][0] is not None:
            rec["forms_difference_at_reference_m"] = tip_distance(
                refs["forcing"][0], ref, REFERENCE_STEP_S)[0]
        for form in ELASTIC_FORMS:
            good = []
            for h in steps:
                traj, row = forward_run(model, muscles, schedule, h, form)
                if traj is not None:
                    row["tip_error_max_m"], row["tip_error_final_m"] = tip_distance(traj, ref, h)
                    if row["tip_error_max_m"] <= 1e-3:
                        good.append(h)
                rec["runs"].append({"form": form, "dt_s": h, **row})
                print(json.dumps({"model": name, "form": form, "dt_s": h,
                                  **{k: row.get(k) for k in ("converged", "tip_error_max_m",
                                                             "fallback_steps")}}), flush=True)
            rec[f"largest_step_within_1mm_s_{form}"] = max(good) if good else None
        out.append(rec)
    return out


def drift_section(n_steps: int, h: float = 2e-3, muscle_model: str = "maas2011") -> dict:
    # with its passive joint properties (the bundled finger_passive.toml): the paper's
    # finger has no joint limits, and driven for minutes it swings into hyperextension
    exp = prepare_experiment("finger", passive="finger", muscle_model=muscle_model)
    model, muscles = exp.model, exp.muscles
    t = h * np.arange(n_steps + 1)
    drive = 0.5 + 0.45 * np.sin(2 * np.pi * 2.5 * t)
    flexor = np.array([m.role == "flexor" for m in muscles.muscles])
    acts = np.where(flexor[None, :], drive[:, None], 1.0 - drive[:, None])
    acts = np.clip(acts, [m.hill.a0 for m in muscles.muscles], 1.0)
    schedule = ActivationSchedule.sampled(t, acts, muscles.hill)
    vi = VariationalIntegrator(model, muscles, h, elastic="potential")
    t0 = time.perf_counter()
    traj = vi.run(schedule, t[-1])
    wall = time.perf_counter() - t0
    b = balance(traj)
    err = np.concatenate([[0.0], np.cumsum(b.energy_per_step_j)])
    tenth = max(1, err.size // 10)
    scale = b.energy_scale_j
    return {"dt_s": h, "steps": n_steps, "wall_s": wall, "compiled": traj.info["compiled"],
            "fallback_steps": vi.fallback_steps, "energy_scale_j": scale,
            "energy_balance_per_step_max_rel": b.energy_max_rel,
            "running_sum_max_abs_rel_first_tenth": float(np.abs(err[:tenth]).max() / scale),
            "running_sum_max_abs_rel_last_tenth": float(np.abs(err[-tenth:]).max() / scale),
            "running_sum_final_rel": float(err[-1] / scale),
            "momentum_balance_max_rel": b.momentum_max_rel}


def solve_record(problem) -> dict:

    model, muscles = load_problem_models(problem)
    t0 = time.perf_counter()
    oc = DMOCC(model, muscles, problem)
    build = time.perf_counter() - t0
    sol = oc.solve()
    s = sol.summary()
    rec = {"nodes": problem.horizon.nodes, "dt_s": problem.horizon.dt_s,
           "status": sol.status, "iterations": sol.iterations,
           "restoration_iterations": sol.report.restoration_iterations,
           "objective": sol.objective, "build_s": build, "solve_s": sol.report.solve_time_s,
           "verification_ok": s["verification_ok"], "del_residual_max": s["del_residual_max"],
           "force_balance_residual_max": s["force_balance_residual_max"],
           "resim_gap_m": s.get("resim_gap_m"), "resim_fine_gap_m": s.get("resim_fine_gap_m")}
    try:
        st = forward_step_stability(oc.tr, sol.trajectory)
        rec.update({k: st[k] for k in ("step_spectral_radius_max", "step_growth_rate_max_1_s",
                                       "step_unstable_steps", "horizon_amplification_log10")})
    except (np.linalg.LinAlgError, ValueError) as exc:
        rec["step_stability_error"] = str(exc)
    return rec


def at_step(problem, h: float):
    """The problem over its own duration on the grid nearest to the step ``h``."""
    duration = problem.horizon.duration_s
    nodes = int(round(duration / h)) + 1
    return problem.replace(horizon=mf.Horizon(nodes, duration / (nodes - 1)))


def ocp_section(names, quick: bool, muscle_model: str = "maas2011") -> dict:
    rows = []
    for name in names:
        base = mf.load_problem(name)
        base = base.replace(solver=replace(base.solver, print_level=0),
                            muscle=replace(base.muscle, model=muscle_model))
        grids = [("own", base)] + ([] if quick else [("2ms", at_step(base, OCP_STEP_S))])
        if quick:
            grids = [("2ms", at_step(base, OCP_STEP_S))]
        for grid, prob in grids:
            for form in ELASTIC_FORMS:
                p = prob.replace(muscle=replace(prob.muscle, elastic=form))
                rec = {"problem": name, "grid": grid, "form": form, **solve_record(p)}
                rows.append(rec)
                print(json.dumps({k: rec.get(k) for k in (
                    "problem", "grid", "form", "nodes", "status", "iterations",
                    "restoration_iterations", "resim_gap_m", "step_spectral_radius_max")}),
                    flush=True)
    out = {"runs": rows}
    if not quick:
        grasp = mf.load_problem("grasp")
        grasp = grasp.replace(solver=replace(grasp.solver, print_level=0),
                              muscle=replace(grasp.muscle, model=muscle_model))
        fine = {}
        for form in ELASTIC_FORMS:
            p = at_step(grasp, grasp.horizon.duration_s / 500)
            rec = {"problem": "grasp", "grid": "N501", "form": form,
                   **solve_record(p.replace(muscle=replace(p.muscle, elastic=form)))}
            rows.append(rec)
            fine[form] = rec["objective"]
        coarse = {r["form"]: r["objective"] for r in rows
                  if r["problem"] == "grasp" and r["grid"] == "2ms"}
        out["grasp_objective_26_vs_501"] = {
            form: {"N26": coarse.get(form), "N501": fine[form],
                   "relative_difference": (coarse[form] / fine[form] - 1.0)
                   if coarse.get(form) is not None else None}
            for form in ELASTIC_FORMS}
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sections", nargs="+", default=["forward", "energy_drift", "ocp"],
                    choices=["forward", "energy_drift", "ocp"])
    ap.add_argument("--models", nargs="+", default=["finger", "index7"])
    ap.add_argument("--problems", nargs="+", default=list(PROBLEMS))
    ap.add_argument("--drift-steps", type=int, default=100_000)
    ap.add_argument("--quick", action="store_true", help="three steps, 2 ms grids only")
    ap.add_argument("--muscle-model", default="maas2011", choices=MUSCLE_MODELS)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    mm = args.muscle_model
    out = {"benchmark": "elastic_forms", "muscle_model": mm, "machine": platform.machine(),
           "python": platform.python_version(), "versions": versions()}
    if "forward" in args.sections:
        out["forward"] = forward_section(args.models, QUICK_STEPS_S if args.quick else STEPS_S,
                                         mm)
    if "energy_drift" in args.sections:
        out["energy_drift"] = drift_section(min(args.drift_steps, 2000) if args.quick
                                            else args.drift_steps, muscle_model=mm)
    if "ocp" in args.sections:
        out["ocp"] = ocp_section(args.problems, args.quick, mm)
    text = json.dumps(out, indent=2)
    print(text)
    if args.out is not None:

        atomic_write_json(args.out, out)
    return out


if __name__ == "__main__":
    main()
