"""Benchmark battery of the DMOCC: status, iterations, restorations and times per problem.

Prints one JSON object (and writes it with ``--out``). Each problem of the battery is
built, solved and verified; per problem the record holds the solver's status, IPOPT
iterations, restoration-phase iterations, the iterations at which IPOPT had to regularise
the Lagrangian Hessian (``inertia_corrections``: it was not positive definite on the
constraints' null space), build / solve / verification wall times, the
time in function evaluations against the rest (linear algebra), the objective and the
verification numbers. Build times are measured cold (first build in this process, which
compiles the stage functions unless they are cached) and warm (a second build).

The battery (``--battery full``, the default; ``--battery quick`` for a short run):

* the grasp (the bundled ``grasp.toml``, T = 0.05 s) at N = 26, 51, 101, 201, 501 nodes
  (``--battery large`` adds N = 1001, started with zero constraint multipliers, see
  :data:`LARGE_GRASP_IPOPT`, and ``grasp_N1001_ipopt_default`` with IPOPT's own start,
  as a problem file gets it; the time per iteration against N: its growth exponent is
  reported), and at N = 51 and 101 with the paper's trapezoidal rule (22) for
  the CC state and with the CC velocities bounded by 1.5 v_max
  (``MuscleOptions.max_shortening``);
* a 5 x 5 grid of fingertip targets (2 mm boxes) across the finger's reachable workspace
  at N = 51 (:func:`target_grid`);
* each registered muscle objective on the grasp at N = 51 (the excitation terms with
  activation dynamics, the excitations as the controls);
* rest-to-rest on a four-muscle finger (the bundled finger plus a central-slip-like
  extensor inserting on the medial phalanx), where it is feasible (:func:`rest_to_rest`);
* torque-driven swing-ups: the cart-pole (T = 2 s) and the double pendulum (T = 1 s),
  rest to rest.

    python scripts/bench/bench_ocp.py                       # the whole battery
    python scripts/bench/bench_ocp.py --battery quick       # grasp N = 26, 51; swing-ups
    python scripts/bench/bench_ocp.py --only grasp_N51 --print-level 5
    # the finger's problems with passive joint properties (the grid's targets then come
    # from runs with them) and the objective scaled at the guess (grasp_passive.toml's
    # settings), every problem with the same solver settings:
    python scripts/bench/bench_ocp.py --passive finger \
        --solver objective_scaling=guess objective_scaling_target=3
    # every problem with the discrete momenta as variables (TranscriptionOptions), and
    # the grasp's time per iteration up to N = 1001 so (without --momenta each problem
    # has its own choice, "auto" by default: the momenta above 501 nodes, so the large
    # battery's N = 1001 has them; --momenta false forces the positions-only form):
    python scripts/bench/bench_ocp.py --momenta
    python scripts/bench/bench_ocp.py --momenta --battery large --only grasp_N26 \
        grasp_N51 grasp_N101 grasp_N201 grasp_N501 grasp_N1001
    python scripts/bench/bench_ocp.py --momenta false --battery large --only grasp_N1001 \
        grasp_N1001_ipopt_default   # the second fails (see LARGE_GRASP_IPOPT)
    # the muscle problems' forward guesses as given (the grasp's: the paper's guess, no
    # Guess.fit) and their objectives unscaled: grasp.toml's settings before the fit
    python scripts/bench/bench_ocp.py --paper-guess
    # the muscle problems with MuscleOptions fields over their own (here the muscles'
    # springs in the discrete Lagrangian), and the linear stability of the same-step
    # forward map along each optimum (forward_step_stability: step_* keys)
    python scripts/bench/bench_ocp.py --muscle elastic=potential --stability
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import platform
import re
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

import musclefinger as mf
from musclefinger.fileio import atomic_write_json
from musclefinger.model import bundled_path
from musclefinger.muscles import MuscleSet, PathPoint, read_muscle_file, save_muscles
from musclefinger.ocp.dmocc import DMOCC, load_problem_models
from musclefinger.ocp.grasp import grasp_problem
from musclefinger.ocp.objectives import EXCITATION_OBJECTIVES, objective_names
from musclefinger.ocp.problem import (
    AUTO_MOMENTA_NODES,
    FinalConfiguration,
    FinalRest,
    Guess,
    Horizon,
    JointBounds,
    Problem,
    TorqueActuator,
    TranscriptionOptions,
)
from musclefinger.ocp.verify import forward_step_stability

GRASP_T_S = 0.05

#: IPOPT options of the grasp at N = 1001 (``--battery large``): skip IPOPT's
#: least-squares estimate of the constraint multipliers (they start at zero). That
#: estimate factors ``[[I, J^T], [J, 0]]``, whose Schur complement ``J J^T`` has the
#: condition number of J squared; the DEL rows make J's condition grow as N^2 (their
#: derivatives in the configurations are ``M / (h^2 tau_scale)``, their slowest mode is
#: h-independent; scripts/diagnose/diagnose_kkt.py), 3.5e7 at N = 1001 with IPOPT's row scaling.
#: There MUMPS reallocates three times, reports the matrix singular, IPOPT falls back to
#: zero multipliers, and no regularisation of the first KKT matrix then gives a usable
#: factorisation; skipped, the same start and the same KKT matrix factor at once. At
#: N <= 501 the estimate succeeds and is kept (zero multipliers there change the
#: iterates and, at N = 26, the local optimum found). All this is the positions-only
#: form's (``--momenta false``); at N = 1001 the default ``momenta = "auto"`` has the
#: momenta as variables, whose first differences keep J's condition growing as N, and
#: the estimate succeeds (``grasp_N1001_ipopt_default``). ``grasp_N1001`` keeps these
#: options in either form, so that its runs compare with the committed ones.
LARGE_GRASP_IPOPT = {"constr_mult_init_max": 0.0}


def grasp(nodes: int, **changes) -> Problem:
    """The default grasp at ``nodes`` nodes over T = 0.05 s (``changes``: grasp_problem
    overrides)."""
    return replace(grasp_problem(nodes=nodes, dt_s=GRASP_T_S / (nodes - 1), **changes),
                   name=f"grasp_N{nodes}")


def target_grid(n: int = 5, passive: str | None = None) -> list[tuple[float, float]]:
    """Fingertip target centres (x, z) [m] across the reachable workspace at T = 0.05 s.

    The end points of forward simulations (the variational integrator at h = 0.5 ms, the
    default grasp's step) at constant activations, MFDP and MFDS each at n levels in
    [0.2, 0.8] and MED at A0, spread over the region the grasp can reach in its horizon.
    The solves start from the paper's guess (flexors fully on), not from the run that
    made the target. Levels up to 1 are left out: with both flexors near full activation
    the runs throw the DIP far past its -17 deg bound, and their end points lie outside
    what the finger reaches within its joint ranges (the earlier grid with levels in
    [0.2, 1] had two such targets, which IPOPT rightly reported infeasible).
    """
    model = mf.load_model("finger")
    muscles = mf.load_muscles(model, "finger")
    if passive is not None:
        muscles = muscles.with_passive(mf.load_passive(model, passive))
    vi = mf.VariationalIntegrator(model, muscles, GRASP_T_S / 100, smooth=True,
                                  muscle_rule="backward_euler", compile=False)
    out = []
    for a_fdp in np.linspace(0.2, 0.8, n):
        for a_fds in np.linspace(0.2, 0.8, n):
            sched = mf.ActivationSchedule.constant([a_fdp, a_fds, 0.01], muscles.hill)
            tip = vi.run(sched, GRASP_T_S).fingertip_m[-1]
            out.append((float(tip[0]), float(tip[2])))
    return out


def four_muscles(model) -> list:
    """The finger's bundled muscles and a fourth: a central-slip-like extensor (MEM) along
    MED's path that inserts on the medial phalanx, at its slack length in the start
    posture. With it the PIP and DIP can be stopped independently, so rest-to-rest is
    feasible (it is not with the bundled three muscles: see the README)."""
    base = read_muscle_file(bundled_path("finger", "_muscles.toml"))
    med = next(m for m in base if m.name == "MED")
    pts = med.points[:6] + (PathPoint("middle", (0.013, 0.0, med.points[5].position_m[2])),)
    mem = dataclasses.replace(med, name="MEM", points=pts, tendon_length_m=0.0,
                              description="central-slip-like extensor on the middle phalanx")
    length = MuscleSet(model, [mem]).lengths(model.neutral())[0]
    l_med = MuscleSet(model, [med]).lengths(model.neutral())[0]
    return list(base) + [dataclasses.replace(mem, tendon_length_m=float(length - l_med))]


def four_muscle_finger(folder: Path) -> Path:
    """:func:`four_muscles` as a muscle file in ``folder``."""
    return save_muscles(four_muscles(mf.load_model("finger")), folder / "finger4_muscles.toml",
                        model_name="finger")


def rest_to_rest(folder: Path, nodes: int = 41) -> Problem:
    """Rest-to-rest on the four-muscle finger: a 4 mm box about where a forward run at
    activations (0.3, 0.3, 0.2, 0.2) is at mid-horizon, T = 8 ms, ending at rest (in 4 and
    6 ms IPOPT reports it infeasible: stopping that fast would need CCs shortening past
    v_max against the regularised branch's damping)."""
    path = four_muscle_finger(folder)
    dt = 2e-4
    model = mf.load_model("finger")
    muscles = mf.load_muscles(model, path)
    ga = (0.3, 0.3, 0.2, 0.2)
    vi = mf.VariationalIntegrator(model, muscles, dt, smooth=True,
                                  muscle_rule="backward_euler", compile=False)
    tip = vi.run(mf.ActivationSchedule.constant(ga, muscles.hill),
                 dt * (nodes - 1)).fingertip_m[(nodes - 1) // 2]
    p = grasp_problem(nodes=nodes, dt_s=dt, guess_activation=ga, rest_to_rest=True,
                      target_box_m=(tip[0] - 2e-3, tip[0] + 2e-3, tip[2] - 2e-3, tip[2] + 2e-3))
    return replace(p, muscles=str(path), name=f"rest_to_rest_4muscles_N{nodes}")


def swingup(which: str, nodes: int | None = None) -> Problem:
    """Torque-driven rest-to-rest swing-up of the bundled cart-pole or double pendulum."""
    if which == "cartpole":
        nodes = nodes or 201
        return Problem(model="cartpole", torques=(TorqueActuator("slider", -20.0, 20.0),),
                       horizon=Horizon(nodes, 2.0 / (nodes - 1)),
                       terms=(FinalConfiguration((0.0, math.pi)), FinalRest(),
                              JointBounds("model")),
                       objective={"torques": 1.0}, guess=Guess("interpolate"),
                       name=f"cartpole_swingup_N{nodes}")
    nodes = nodes or 101
    return Problem(model="double_pendulum",
                   torques=(TorqueActuator("shoulder", -20.0, 20.0),
                            TorqueActuator("elbow", -20.0, 20.0)),
                   horizon=Horizon(nodes, 1.0 / (nodes - 1)),
                   terms=(FinalConfiguration((math.pi, 0.0)), FinalRest(), JointBounds("model")),
                   objective={"torques": 1.0}, guess=Guess("interpolate"),
                   name=f"double_pendulum_swingup_N{nodes}")


def battery(kind: str = "full", folder: Path | None = None,
            passive: str | None = None) -> list[Problem]:
    """The problems of the battery (``folder``: where the four-muscle file is written;
    ``passive``: passive joint properties for the three-muscle finger's problems, e.g.
    ``"finger"``, the grid's targets then made by runs with them)."""
    import tempfile

    folder = Path(folder or tempfile.mkdtemp(prefix="bench-ocp-"))
    pk = {"passive": passive}
    out = [grasp(26, **pk), grasp(51, **pk)]
    if kind in ("full", "large"):
        out += [grasp(101, **pk), grasp(201, **pk), grasp(501, **pk)]
        if kind == "large":
            p = grasp(1001, **pk)
            out.append(replace(p, solver=replace(p.solver, ipopt={**p.solver.ipopt,
                                                                  **LARGE_GRASP_IPOPT})))
            out.append(replace(p, name="grasp_N1001_ipopt_default"))
        for n in (51, 101):  # the paper's rule (22) beside the default backward Euler
            out.append(replace(grasp(n, muscle_rule="trapezoid", **pk),
                               name=f"grasp_N{n}_trapezoid"))
        for n in (51, 101):  # CC velocities bounded to 1.5 v_max (MuscleOptions)
            p = grasp(n, **pk)
            out.append(replace(p, muscle=replace(p.muscle, max_shortening=1.5),
                               name=f"grasp_N{n}_max_shortening"))
        for k, (x, z) in enumerate(target_grid(passive=passive)):
            p = grasp_problem(nodes=51, dt_s=GRASP_T_S / 50, passive=passive,
                              target_box_m=(x - 1e-3, x + 1e-3, z - 1e-3, z + 1e-3))
            out.append(replace(p, name=f"grid_{k // 5}{k % 5}"))
        for name in objective_names():
            if name in ("forces", "torques"):
                continue
            # the excitation terms weigh the controls of the activation dynamics
            dyn = {"activation_dynamics": True} if name in EXCITATION_OBJECTIVES else {}
            out.append(replace(grasp_problem(nodes=51, dt_s=GRASP_T_S / 50, objective=name,
                                             passive=passive, **dyn),
                               name=f"objective_{name}"))
    out += [rest_to_rest(folder), swingup("cartpole"), swingup("double_pendulum")]
    return out


def prepare(problem: Problem, print_level: int = 0, compile: bool | str = "auto"):
    """Model, muscles and the problem with the benchmark's solver settings."""
    solver = replace(problem.solver, print_level=print_level, compile=compile)
    problem = replace(problem, solver=solver)
    model, muscles = load_problem_models(problem)
    return model, muscles, problem


def run(problem: Problem, print_level: int = 0, compile: bool | str = "auto",
        stability: bool = False) -> dict:
    """Build (cold, then warm), solve and verify one problem; the record (``stability``:
    with the same-step forward map's spectral radii along the optimum)."""
    model, muscles, problem = prepare(problem, print_level, compile)
    t0 = time.perf_counter()
    DMOCC(model, muscles, problem)
    cold = time.perf_counter() - t0
    t0 = time.perf_counter()
    oc = DMOCC(model, muscles, problem)
    warm = time.perf_counter() - t0
    t0 = time.perf_counter()
    guess = oc.initial_guess()
    guess_time = time.perf_counter() - t0
    sol = oc.solve(guess)
    s = sol.summary()
    it = max(sol.iterations, 1)
    return {
        "problem": problem.name, "nodes": problem.horizon.nodes, "dt_s": problem.horizon.dt_s,
        "momenta_variables": oc.tr.momenta, "status": sol.status, "success": sol.success,
        "iterations": sol.iterations,
        "restoration_iterations": sol.report.restoration_iterations,
        "inertia_corrections": sol.report.inertia_corrections,
        "objective_scaling_factor": sol.report.objective_scaling_factor,
        "build_cold_s": cold, "build_warm_s": warm, "compiled": oc.compiled,
        "guess_s": guess_time, "solve_s": sol.report.solve_time_s,
        "time_per_iteration_s": sol.report.solve_time_s / it,
        "function_evaluations_s": sol.report.function_time_s,
        "linear_algebra_and_solver_s": max(sol.report.solve_time_s
                                           - sol.report.function_time_s, 0.0),
        "verify_s": sol.verify_time_s, "objective": sol.objective,
        "initial_objective": sol.initial_objective,
        "del_residual_max": s["del_residual_max"],
        "final_momentum_max_rel": s["final_momentum_max_rel"],
        "resim_gap": s.get("resim_gap_m"), "resim_fine_gap": s.get("resim_fine_gap_m"),
        "verification_ok": s["verification_ok"],
        "shortening_speed_ratio_max": s.get("shortening_speed_ratio_max"),
        "regularized_nodes": s.get("regularized_nodes"),
        "guess_fit": s.get("guess_fit"),
        "elastic": problem.muscle.elastic if muscles is not None and len(muscles) else None,
        **(_stability(oc, sol) if stability else {}),
    }


def _stability(oc, sol) -> dict:
    """The step map's largest spectral radius along the optimum and its growth rate."""
    try:
        st = forward_step_stability(oc.tr, sol.trajectory)
    except (np.linalg.LinAlgError, ValueError) as exc:
        return {"step_stability_error": str(exc)}
    return {k: st[k] for k in ("step_spectral_radius_max", "step_growth_rate_max_1_s",
                               "step_unstable_steps", "horizon_amplification_log10")}


def with_overrides(problem: Problem, ipopt: dict | None = None, solver: dict | None = None,
                   momenta: bool | str | None = None, guess_fit: bool = False,
                   paper_guess: bool = False, muscle: dict | None = None) -> Problem:
    """The problem with IPOPT options and SolverOptions fields over its own, with
    ``TranscriptionOptions(momenta=momenta)`` unless ``momenta`` is None (the problem's
    own, ``"auto"`` by default: the discrete momenta as variables above 501 nodes), and
    with ``guess_fit`` its forward guess fitted (``Guess.fit``) where it has muscles and
    a forward guess (the swing-ups keep their interpolated guesses). ``paper_guess``
    undoes ``grasp.toml``'s settings where the guess is a forward run of muscles:
    the guess's activations as given (no fit; for the grasp the paper's guess) and the
    objective unscaled (``SolverOptions`` fields in ``solver`` still apply over that)."""
    if paper_guess and fittable(problem):
        problem = replace(problem, guess=replace(problem.guess, fit=False),
                          solver=replace(problem.solver, objective_scaling=1.0,
                                         objective_scaling_target=1.0))
    if guess_fit and fittable(problem):
        problem = replace(problem, guess=replace(problem.guess, fit=True))
    if ipopt:
        problem = replace(problem, solver=replace(problem.solver,
                                                  ipopt={**problem.solver.ipopt, **ipopt}))
    if solver:
        problem = replace(problem, solver=replace(problem.solver, **solver))
    if momenta is not None:
        problem = replace(problem, transcription=TranscriptionOptions(momenta=momenta))
    if muscle and problem.muscles is not None:
        problem = replace(problem, muscle=replace(problem.muscle, **muscle))
    return problem


def fittable(problem: Problem) -> bool:
    """Whether ``problem``'s guess is a forward run of a muscle set (``Guess.fit`` applies)."""
    return problem.muscles is not None and problem.guess_kind == "forward"


def add_guess_arguments(ap) -> None:
    """The benchmarks' ``--guess-fit`` and ``--paper-guess`` (:func:`with_overrides`)."""
    ap.add_argument("--guess-fit", action="store_true",
                    help="fit the forward guesses' activations to the problems' terms "
                         "(Guess.fit; the grasp's problems have it by default)")
    ap.add_argument("--paper-guess", action="store_true",
                    help="the muscle problems' forward guesses as given (no Guess.fit; the "
                         "grasp's is the paper's) and their objectives unscaled")


#: ``--momenta`` of the benchmarks: the choice as given on the command line -> the value of
#: :class:`TranscriptionOptions` (``--momenta`` alone: true).
MOMENTA_CHOICES = {"auto": "auto", "true": True, "false": False}


def add_momenta_argument(ap) -> None:
    """The benchmarks' ``--momenta [auto|true|false]`` (absent: each problem's own)."""
    ap.add_argument("--momenta", nargs="?", const=True, default=None,
                    type=lambda text: MOMENTA_CHOICES.get(text, text),
                    choices=tuple(MOMENTA_CHOICES.values()), metavar="{auto,true,false}",
                    help="every problem with the discrete momenta as variables (true, or "
                         "no value), without them (false) or above "
                         f"{AUTO_MOMENTA_NODES} nodes (auto); absent: each problem's own "
                         "(auto)")


def growth_exponent(rows: list[dict], momenta: bool | None = None) -> float | None:
    """The slope of log(time per iteration) against log(N) over the plain grasp rows.

    The rows named ``grasp_N<nodes>`` alone (not the trapezoid or bounded-speed variants),
    of one form of the skeleton's constraints: ``momenta`` (their ``momenta_variables``;
    None: every row, for records without that field); None with fewer than two of them.
    """
    grasp_rows = [r for r in rows if re.fullmatch(r"grasp_N\d+", r["problem"])
                  and (momenta is None or r.get("momenta_variables", False) == momenta)]
    if len(grasp_rows) < 2:
        return None
    n = np.array([r["nodes"] for r in grasp_rows], dtype=float)
    t = np.array([r["time_per_iteration_s"] for r in grasp_rows])
    return float(np.polyfit(np.log(n), np.log(t), 1)[0])


def versions() -> dict:
    """The numerical libraries' versions: iteration counts move with their round-off (a
    rebuilt environment moved three grid targets' counts with the code unchanged)."""
    import casadi
    import pinocchio
    import scipy

    return {"numpy": np.__version__, "scipy": scipy.__version__,
            "casadi": casadi.__version__, "pinocchio": pinocchio.__version__}


def parse_options(items: list[str]) -> dict:
    """``KEY=VALUE`` items as a dict (integers and floats as numbers, the rest as text)."""
    out: dict = {}
    for item in items:
        key, _, value = item.partition("=")
        try:
            out[key] = int(value) if value.lstrip("-").isdigit() else float(value)
        except ValueError:
            out[key] = value
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--battery", choices=("full", "quick", "large"), default="full")
    ap.add_argument("--only", nargs="+", default=None, help="problem names to run")
    ap.add_argument("--print-level", type=int, default=0)
    ap.add_argument("--compile", choices=("auto", "true", "false"), default="auto")
    ap.add_argument("--out", type=Path, default=None, help="also write the JSON here")
    ap.add_argument("--ipopt", nargs="*", default=[], metavar="KEY=VALUE",
                    help="IPOPT options over the problems' own (numbers as numbers), to "
                         "compare settings on the whole battery")
    ap.add_argument("--solver", nargs="*", default=[], metavar="KEY=VALUE",
                    help="SolverOptions fields over the problems' own, e.g. "
                         "objective_scaling=guess")
    ap.add_argument("--passive", default=None,
                    help="passive joint properties for the finger's problems, e.g. finger")
    ap.add_argument("--muscle", nargs="*", default=[], metavar="KEY=VALUE",
                    help="MuscleOptions fields over the muscle problems' own, e.g. "
                         "elastic=potential")
    ap.add_argument("--stability", action="store_true",
                    help="add the same-step forward map's spectral radii (step_* keys)")
    add_momenta_argument(ap)
    add_guess_arguments(ap)
    args = ap.parse_args(argv)
    overrides, solver_fields = parse_options(args.ipopt), parse_options(args.solver)
    muscle_fields = parse_options(args.muscle)
    momenta = args.momenta
    comp = {"auto": "auto", "true": True, "false": False}[args.compile]
    problems = battery(args.battery, passive=args.passive)
    if args.only:
        problems = [p for p in problems if p.name in args.only]
    rows = []
    for p in problems:
        p = with_overrides(p, overrides, solver_fields, momenta, args.guess_fit,
                           args.paper_guess, muscle_fields)
        row = run(p, args.print_level, comp, args.stability)
        rows.append(row)
        print(json.dumps({k: row[k] for k in ("problem", "status", "iterations",
                                              "restoration_iterations", "inertia_corrections",
                                              "solve_s")}),
              flush=True)
    out = {"benchmark": "dmocc_battery", "machine": platform.machine(),
           "python": platform.python_version(), "versions": versions(),
           "ipopt_overrides": overrides,
           "solver_overrides": solver_fields, "muscle_overrides": muscle_fields,
           "passive": args.passive,
           "momenta": momenta, "guess_fit": args.guess_fit,
           "paper_guess": args.paper_guess, "runs": rows,
           "targets": {"iterations": "<= 80, no restoration", "N=50 grasp solve": "<= 1 s",
                       "build (warm)": "<= 0.3 s"}}
    forms = {r["momenta_variables"] for r in rows if re.fullmatch(r"grasp_N\d+", r["problem"])}
    if len(forms) <= 1:
        exponent = growth_exponent(rows)
        if exponent is not None:
            out["time_per_iteration_growth_exponent"] = exponent
    else:  # e.g. the large battery by default: positions up to 501 nodes, momenta above
        for form, label in ((False, "positions"), (True, "momenta")):
            exponent = growth_exponent(rows, form)
            if exponent is not None:
                out[f"time_per_iteration_growth_exponent_{label}"] = exponent
    text = json.dumps(out, indent=2)
    print(text)
    if args.out is not None:
        atomic_write_json(args.out, out)
    return out


if __name__ == "__main__":
    main()
