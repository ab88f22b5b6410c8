"""The cost-function study: which objective predicts a finger flexion like the measured ones?

The paper (Maas et al. 2011) solves the grasp at the least squared muscle forces (eq. 24)
and names other physiologically motivated cost functions as the next question. This
script solves the grasp for each of them over a grid of fingertip targets across the
reachable workspace, as one sweep on Dask (``musclefinger.batch.sweep``), and compares each
predicted movement with measured free finger flexion (``musclefinger.coordination``):
the fingertip path's deviation from a fitted logarithmic spiral (Kamper et al. 2003), the
order of the joints' onsets and peak velocities (PIP leads, DIP last), the DIP/PIP
coupling and a single-peaked fingertip speed.

``prepare(config)`` writes the study's problem file and returns it with the sweep's grid;
``main()`` runs the sweep (resumable: a rerun solves only what is missing), measures every
solution and writes the report (``docs/study/``: README.md with the table objective x
measure, results.csv with a row per solve, paths.png, coordination.png).

    python scripts/studies/study_objectives.py --out results/study --docs docs/study
    python scripts/studies/study_objectives.py --model index7 --docs docs/study/index7

The model is a parameter: the bundled paper finger by default, any model with the joints
``mcp`` (spherical or revolute), ``pip``, ``dip`` and a ``fingertip`` frame. A model may
bring its own settings (:data:`PRESETS`, applied by ``--model`` unless overridden): for
``index7`` the guess of its bundled problem files (flexors at 5 %: its PCSA-scaled 144 N
flexors fully on throw the finger about) and the fingertip held within 1 mm of the
sagittal plane (its spherical MCP ab/adducts, and a target in x and z alone leaves the
lateral position and the axial rotation to a nearly flat objective). Without them, 7
objectives x 2 targets at 51 nodes ended at the iteration limit; with them they converge
(``docs/study/index7/``).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

#: The objectives compared: a label and the weighted terms. Every term but the activation
#: ones carries the grasp's regularisation (1 % activations), which leaves activations that
#: hardly change the main term determined.
OBJECTIVES: dict[str, dict[str, float]] = {
    "squared forces (eq. 24)": {"forces": 1.0, "activations": 0.01},
    "squared activations": {"activations": 1.0},
    "cubed activations": {"activations_cubed": 1.0},
    "squared stress": {"stress": 1.0, "activations": 0.01},
    "metabolic energy": {"metabolic": 1.0, "activations": 0.01},
    "fingertip jerk": {"jerk": 1.0, "activations": 0.01},
    "joint torque change": {"torque_change": 1.0, "activations": 0.01},
}

#: Measured free flexion, for the table's reference row (sources in hand-data notes:
#: Kamper, Cruz & Siegel 2003; Nimbarte, Kaz & Li 2008; Friedman & Flash 2009).
MEASURED = {"spiral fit RMS [mm]": "2.3 +- 2.5 (Kamper 2003)", "PIP leads": "yes",
            "DIP last": "yes", "PIP fastest": "yes",
            "DIP/PIP ratio": "about 0.70 (FDP loading, Nimbarte 2008)",
            "DIP/PIP slope": "-", "single-peaked speed": "yes (rapid, ~90 ms)"}


#: Per-model settings of the study (Config fields), applied by ``--model``.
PRESETS: dict[str, dict] = {
    "index7": {"guess_activation": {"FDP": 0.05, "FDS": 0.05}, "lateral_half_width_m": 0.001},
}


@dataclass
class Config:
    """The study's settings (the defaults are the committed run)."""

    model: str = "finger"
    muscles: str = "finger"
    nodes: int = 51
    dt_s: float = 1e-3
    objectives: tuple[str, ...] = tuple(OBJECTIVES)
    #: target box centres (x, z) [m] and the boxes' half-width [m]
    centres_m: tuple[tuple[float, float], ...] = tuple(
        (x, z) for z in (-0.049, -0.043, -0.037) for x in (0.067, 0.073, 0.079))
    half_width_m: float = 0.003
    #: the forward guess's activations (muscle -> A, the others at A0); None: the paper's
    #: (its flexors fully on, the others at A0)
    guess_activation: dict[str, float] | None = None
    #: fit the forward guess to each target (``Guess.fit``) and scale the objective at it,
    #: as the bundled grasp.toml does; False (the committed run's setting, made before
    #: grasp.toml had them): the guess's activations as given and the objective unscaled
    fitted_guess: bool = False
    #: the fingertip's box in y [m] around the sagittal plane, y = 0; None: y free
    lateral_half_width_m: float | None = None
    compile: bool | str = "auto"
    max_iter: int = 1000
    workers: int = 2
    out: Path = Path("results/study_objectives")
    docs: Path = Path("docs/study")
    extra: dict = field(default_factory=dict)


def reachable(model, centre_xz: tuple[float, float], tol_m: float = 5e-4) -> bool:
    """Whether a flexion posture within the joint ranges puts the fingertip at the point.

    A least-squares inverse kinematics over the flexion angles of ``mcp``, ``pip``, ``dip``
    (scipy.optimize.least_squares, bounded by the URDF ranges).
    """
    import pinocchio as pin
    from scipy.optimize import least_squares

    mdl = model.pin
    data = mdl.createData()
    fid = mdl.getFrameId("fingertip")
    joints = [mdl.joints[mdl.getJointId(n)] for n in ("mcp", "pip", "dip")]
    lo, hi = [], []
    unf = getattr(model, "unfused", None)
    for name, j in zip(("mcp", "pip", "dip"), joints, strict=True):
        if j.nq == 4:  # a fused ball: the range of its flexion (y) revolute
            rev = unf.joints[unf.getJointId(name + "_y")]
            lo.append(float(unf.lowerPositionLimit[rev.idx_q]))
            hi.append(float(unf.upperPositionLimit[rev.idx_q]))
        else:
            lo.append(float(mdl.lowerPositionLimit[j.idx_q]))
            hi.append(float(mdl.upperPositionLimit[j.idx_q]))

    def q_of(a):
        q = model.neutral().copy()
        for ang, j in zip(a, joints, strict=True):
            if j.nq == 4:
                c, s = math.cos(ang / 2), math.sin(ang / 2)
                q[j.idx_q:j.idx_q + 4] = (0.0, s, 0.0, c)  # about y, (x, y, z, w)
            else:
                q[j.idx_q] = ang
        return q

    def res(a):
        pin.framesForwardKinematics(mdl, data, q_of(a))
        p = data.oMf[fid].translation
        return np.array([p[0] - centre_xz[0], p[2] - centre_xz[1]])

    best = min((least_squares(res, x0, bounds=(lo, hi)) for x0 in
                (np.array(lo) + 0.3 * (np.array(hi) - np.array(lo)),
                 np.array(lo) + 0.6 * (np.array(hi) - np.array(lo)))),
               key=lambda r: r.cost)
    return bool(np.linalg.norm(best.fun) <= tol_m)


def prepare(config: Config | None = None) -> tuple[Path, dict, list[tuple[float, float]]]:
    """The study's problem file (written under ``config.out``), the grid, the targets."""
    import musclefinger as mf
    from musclefinger.ocp.problem_file import save_problem

    c = config or Config()
    base = mf.load_problem("grasp")
    guess = replace(base.guess, fit=bool(c.fitted_guess))
    solver = base.solver if c.fitted_guess else replace(
        base.solver, objective_scaling=1.0, objective_scaling_target=1.0)
    if c.guess_activation is not None:
        guess = replace(guess, activation=dict(c.guess_activation))
    elif c.muscles != "finger":  # the paper's guess on another set: flexors on, the rest at A0
        from musclefinger.ocp.problem_file import _muscle_set_file

        path = _muscle_set_file(c.muscles, None)
        if path is not None:
            ms = mf.muscles.read_muscle_file(path)
            guess = replace(guess, activation=tuple(
                1.0 if m.role == "flexor" else m.hill.a0 for m in ms))
        else:
            guess = replace(guess, activation=None)
    problem = base.replace(
        name="study_objectives", model=c.model, muscles=c.muscles,
        horizon=mf.Horizon(c.nodes, c.dt_s), guess=guess,
        solver=replace(solver, compile=c.compile, max_iter=c.max_iter, print_level=0))
    model = mf.load_model(c.model)
    targets = [tuple(p) for p in c.centres_m if reachable(model, p)]
    if not targets:
        raise mf.errors.ParameterError("no target of the grid is reachable", field="centres_m",
                                       value=c.centres_m, valid="fingertip points the finger "
                                       "reaches within its joint ranges")
    c.out.mkdir(parents=True, exist_ok=True)
    path = save_problem(problem, c.out / "problem.toml")
    h = c.half_width_m
    boxes = [{"x": [x - h, x + h], "z": [z - h, z + h]} for x, z in targets]
    if c.lateral_half_width_m is not None:
        y = c.lateral_half_width_m
        boxes = [{"x": b["x"], "y": [-y, y], "z": b["z"]} for b in boxes]
    grid = {"objective": [OBJECTIVES[k] for k in c.objectives], "target.0.box_m": boxes}
    return path, grid, targets


def _label(objective_cell: str) -> str:
    table = json.loads(objective_cell) if isinstance(objective_cell, str) else objective_cell
    for k, v in OBJECTIVES.items():
        if v == table:
            return k
    return json.dumps(table)


def measure(config: Config, rows: list[dict]) -> list[dict]:
    """A row per task: the objective, the target, the sweep's numbers and the measures."""
    import musclefinger as mf
    from musclefinger.batch import TASKS_DIR
    from musclefinger.coordination import coordination

    model = mf.load_model(config.model)
    out = []
    for r in rows:
        box = r["in.target.0.box_m"]
        box = json.loads(box) if isinstance(box, str) else box
        rec = {"objective": _label(r["in.objective"]), "task": r["task"],
               "target_x_m": 0.5 * sum(box["x"]), "target_z_m": 0.5 * sum(box["z"]),
               "status": r.get("status"), "success": bool(r.get("success")),
               "iterations": r.get("iterations"), "wall_time_s": r.get("wall_time_s"),
               "task_time_s": r.get("task_time_s"),
               "resim_converged": r.get("resim_converged"), "resim_gap_m": r.get("resim_gap_m"),
               "step_spectral_radius_max": r.get("step_spectral_radius_max"),
               "horizon_amplification_log10": r.get("horizon_amplification_log10")}
        sol = config.out / TASKS_DIR / r["task"] / "solution.npz"
        if rec["success"] and sol.is_file():
            traj = mf.Trajectory.load(sol)
            rec.update(coordination(model, traj.t_s, traj.q, traj.fingertip_m).summary())
        out.append(rec)
    return out


def _mean_sd(vals: list[float]) -> str:
    v = np.array([x for x in vals if x is not None and np.isfinite(x)], dtype=float)
    if not v.size:
        return "-"
    return f"{np.mean(v):.2f} +- {np.std(v):.2f}" if v.size > 1 else f"{v[0]:.2f}"


def _fraction(vals: list) -> str:
    v = [bool(x) for x in vals if x is not None]
    return f"{sum(v)}/{len(v)}" if v else "-"


def table(config: Config, recs: list[dict]) -> list[dict]:
    """One row per objective: the measures over its converged solves."""
    rows = []
    for label in config.objectives:
        mine = [r for r in recs if r["objective"] == label]
        ok = [r for r in mine if r["success"] and "speed_peaks" in r]
        rows.append({
            "objective": label,
            "converged": f"{len(ok)}/{len(mine)}",
            "spiral fit RMS [mm]": _mean_sd([r["spiral_fit_rms_mm"] for r in ok]),
            "PIP leads": _fraction([r["pip_leads"] for r in ok]),
            "DIP last": _fraction([r["dip_last"] for r in ok]),
            "PIP fastest": _fraction([r["pip_fastest"] for r in ok]),
            "DIP/PIP ratio": _mean_sd([r["dip_pip_ratio"] for r in ok]),
            "DIP/PIP slope": _mean_sd([r["dip_pip_slope"] for r in ok]),
            "single-peaked speed": _fraction([r["speed_peaks"] == 1 for r in ok]),
            "onset order (most common)": _most_common([r["onset_order"] for r in ok]),
        })
    return rows


def _most_common(vals: list[str]) -> str:
    if not vals:
        return "-"
    u, n = np.unique(vals, return_counts=True)
    k = int(np.argmax(n))
    return f"{u[k]} ({n[k]}/{len(vals)})"


def figures(config: Config, recs: list[dict], docs: Path) -> list[str]:
    """paths.png (fingertip paths over their fitted spirals) and coordination.png (DIP
    against PIP flexion), one panel per objective."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import musclefinger as mf
    from musclefinger.batch import TASKS_DIR
    from musclefinger.coordination import flexion_angles
    from musclefinger.fileio import atomic_write_bytes
    from musclefinger.ocp.spiral import fit_spiral

    model = mf.load_model(config.model)
    labels = list(config.objectives)
    ncol = min(4, len(labels))
    nrow = math.ceil(len(labels) / ncol)
    written = []
    for name in ("paths", "coordination"):
        size = (2.1 * ncol, 3.6 * nrow) if name == "paths" else (3.4 * ncol, 3.2 * nrow)
        fig, axes = plt.subplots(nrow, ncol, figsize=size, squeeze=False, sharex=True,
                                 sharey=True)
        for ax, label in zip(axes.flat, labels, strict=False):
            for r in recs:
                if r["objective"] != label or not r["success"]:
                    continue
                traj = mf.Trajectory.load(config.out / TASKS_DIR / r["task"] / "solution.npz")
                if name == "paths":
                    tip = traj.fingertip_m * 1e3
                    ax.plot(tip[:, 0], tip[:, 2], lw=1.2)
                    try:
                        pts = fit_spiral(traj.fingertip_m).points(100) * 1e3
                        ax.plot(pts[:, 0], pts[:, 1], "k--", lw=0.6)
                    except mf.errors.ParameterError:
                        pass
                else:
                    ang = flexion_angles(model, traj.q)
                    ax.plot(np.degrees(ang["pip"]), np.degrees(ang["dip"]), lw=1.2)
            if name == "coordination":
                x = np.linspace(0, 100, 2)
                ax.plot(x, 0.70 * x, "k:", lw=0.8, label="DIP = 0.70 PIP")
                ax.legend(fontsize=7, loc="upper left")
            ax.set_title(label, fontsize=9)
            ax.set_aspect("equal" if name == "paths" else "auto")
        for ax in axes.flat[len(labels):]:
            ax.set_visible(False)
        for ax in axes[-1]:
            ax.set_xlabel("x [mm]" if name == "paths" else "PIP flexion [deg]")
        for ax in axes[:, 0]:
            ax.set_ylabel("z [mm]" if name == "paths" else "DIP flexion [deg]")
        fig.suptitle("fingertip paths (lines) and fitted logarithmic spirals (dashed)"
                     if name == "paths" else "DIP against PIP flexion over the movement",
                     fontsize=10)
        fig.tight_layout()
        import io

        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=110)
        plt.close(fig)
        docs.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(docs / f"{name}.png", buf.getvalue())
        written.append(f"{name}.png")
    return written


def _markdown(rows: list[dict]) -> str:
    cols = list(rows[0])
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        lines.append("| " + " | ".join(str(r.get(c, "")) for c in cols) + " |")
    return "\n".join(lines)


def report(config: Config, recs: list[dict], targets, docs: Path) -> Path:
    """Write docs: README.md (the table and the set-up), results.csv, the figures."""
    import musclefinger as mf
    from musclefinger.fileio import atomic_write_text

    docs.mkdir(parents=True, exist_ok=True)
    rows = table(config, recs)
    ref = {"objective": "measured free flexion", "converged": "-", **MEASURED,
           "onset order (most common)": "pip first, dip last"}
    figures(config, recs, docs)
    cols = list(dict.fromkeys(k for r in recs for k in r))
    import io

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for r in recs:
        w.writerow({k: r.get(k, "") for k in cols})
    atomic_write_text(docs / "results.csv", buf.getvalue())
    n_ok = sum(r["success"] for r in recs)
    if config.guess_activation is None:
        start = "the paper's activations"
        guess = "the paper's forward-simulation guess"
    else:
        start = ("constant activations (" + ", ".join(
            f"{k} {v:g}" for k, v in config.guess_activation.items()) + ", the others at A0)")
        guess = "a forward-simulation guess at " + start
    if config.fitted_guess:
        guess = (f"a forward-simulation guess fitted to each target from {start}, the "
                 "objective scaled at it")
    lateral = ("" if config.lateral_half_width_m is None else
               f", each within {1e3 * config.lateral_half_width_m:g} mm of the sagittal "
               "plane (|y| bounded)")
    ok = [r for r in recs if r["success"]]
    radii = [r["step_spectral_radius_max"] for r in ok
             if isinstance(r.get("step_spectral_radius_max"), (int, float))]
    resim = (f"The same-step re-simulation of the optimal activations reaches the end in "
             f"{sum(bool(r.get('resim_converged')) for r in ok)}/{len(ok)} converged solves"
             + (f"; the largest spectral radius of a forward step along the optima lies in "
                f"[{min(radii):.3g}, {max(radii):.3g}] (above 1: open-loop growth, a real "
                "negative eigenvalue: the step is too long for the stiffest mode; see "
                "musclefinger.ocp.verify)." if radii else "."))
    pcsa = {m.hill.pcsa_m2 for m in mf.load_muscles(mf.load_model(config.model),
                                                   config.muscles).muscles}
    same_pcsa = (" All muscles of this set have the same cross-section, so squared stress is "
                 "squared force scaled, and the two rows coincide." if len(pcsa) == 1 else "")
    text = f"""# Cost-function study: predicted finger flexion against measured movements

Generated by `scripts/studies/study_objectives.py` from a sweep of {len(recs)} solves
({n_ok} converged and verified); do not edit by hand.

Set-up: the grasp of Maas et al. (2011) on the model `{config.model}` with the muscle set
`{config.muscles}`, {config.nodes} nodes, dt = {config.dt_s:g} s (T = {(config.nodes - 1) *
config.dt_s * 1e3:g} ms), solved from {guess}, for each
objective (the rows) and each of {len(targets)} fingertip target boxes of
{2e3 * config.half_width_m:g} mm side centred at (x, z) [mm] =
{", ".join(f"({1e3 * x:g}, {1e3 * z:g})" for x, z in targets)} (the grid points the finger
reaches within its joint ranges){lateral}. Terms other than the activation terms carry the grasp's
1 % activation regularisation. Measures are over the converged solves (`converged`); a
fraction `k/n` counts the solves where the property holds. Solver time, summed over the
solves: {sum(r["task_time_s"] or 0.0 for r in recs) / 60:.1f} min. {resim}

{_markdown(rows + [ref])}

Measures (musclefinger.coordination): the RMS distance of the fingertip path from its
least-squares logarithmic spiral; onsets (speed above 5 % of the joint's peak) and peak
angular speeds of MCP flexion, PIP and DIP; the DIP/PIP excursion ratio and the slope of
DIP on PIP flexion; the number of fingertip speed peaks.{same_pcsa}

![fingertip paths](paths.png)

![coordination](coordination.png)

Per-solve numbers: `results.csv`.
"""
    return atomic_write_text(docs / "README.md", text)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="finger")
    ap.add_argument("--muscles", default=None, help="the muscle set (default: the model's)")
    ap.add_argument("--nodes", type=int, default=Config.nodes)
    ap.add_argument("--dt", type=float, default=Config.dt_s)
    ap.add_argument("--objectives", default=None,
                    help="comma-separated labels of OBJECTIVES (default: all)")
    ap.add_argument("--centres", default=None, metavar="X,Z;X,Z;...",
                    help="target box centres [m] (default: a 3 x 3 grid around the paper's "
                    "box, 6 mm apart)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scheduler", default=None)
    ap.add_argument("--no-compile", action="store_true")
    ap.add_argument("--fitted-guess", action="store_true",
                    help="fit each solve's forward guess and scale its objective, as "
                    "grasp.toml does (Config.fitted_guess; the committed run did not)")
    ap.add_argument("--out", type=Path, default=None,
                    help="the sweep's folder (default results/study_objectives, with the "
                    "model's name appended for another model than finger)")
    ap.add_argument("--docs", type=Path, default=None,
                    help="the report's folder (default docs/study, docs/study/MODEL for "
                    "another model than finger)")
    args = ap.parse_args(argv)
    sub = "" if args.model == "finger" else Path(args.model).stem
    out = args.out or (Config.out.with_name(f"{Config.out.name}_{sub}") if sub else Config.out)
    docs = args.docs or (Config.docs / sub if sub else Config.docs)
    c = Config(model=args.model, muscles=args.muscles or args.model, nodes=args.nodes,
               dt_s=args.dt, workers=args.workers, out=out, docs=docs,
               compile=False if args.no_compile else "auto",
               fitted_guess=args.fitted_guess, **PRESETS.get(args.model, {}))
    if args.objectives:
        c.objectives = tuple(s.strip() for s in args.objectives.split(","))
        for s in c.objectives:
            if s not in OBJECTIVES:
                ap.error(f"unknown objective {s!r}; choose from {', '.join(OBJECTIVES)}")
    if args.centres:
        try:
            c.centres_m = tuple(tuple(float(v) for v in p.split(",")) for p in
                                args.centres.split(";"))
        except ValueError:
            ap.error(f"--centres takes X,Z;X,Z;... in metres, not {args.centres!r}")
        if any(len(p) != 2 for p in c.centres_m):
            ap.error("--centres takes pairs X,Z")
    summary = run(c, scheduler=args.scheduler)
    print(json.dumps(summary, indent=2))
    return summary


def run(config: Config, scheduler: str | None = None, progress: bool = True) -> dict:
    """Prepare, sweep (resuming), measure and write the report; a summary."""
    from musclefinger.batch import sweep

    path, grid, targets = prepare(config)
    res = sweep(path, config.out, grid=grid, workers=config.workers, scheduler=scheduler,
                progress=progress)
    recs = measure(config, res.rows)
    report(config, recs, targets, config.docs)
    return {"solves": len(recs), "converged": sum(r["success"] for r in recs),
            "docs": str(config.docs), "table": table(config, recs)}


if __name__ == "__main__":
    main()
