"""Effect of the passive joint properties on the paper's finger: forward run and grasp.

For the forward experiment of section 5 (flexors at A = 1, the extensor at A0, 50 ms,
variational integrator) and the default grasp (``musclefinger solve grasp``), each without
and with a passive set (default the bundled ``load_passive(model, "finger")``; ``--passive
kamper2002`` the published one, see models/README.md), prints one JSON
object with the final joint angles [deg] (MCP flexion in the chart of
:mod:`musclefinger.passive`), the onset order (the time each joint's angular velocity first
exceeds 10 % of its peak), the peak velocities and the DIP/PIP ratio of the final angles
(Nimbarte et al. 2008 measured about 0.70 under FDP loading).

    python scripts/studies/passive_effect.py [--nodes 101] [--skip-grasp] [--passive NAME|FILE]
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import numpy as np

import musclefinger as mf

#: Onset threshold: a fraction of each joint's peak angular speed.
ONSET_FRACTION = 0.1
JOINTS = ("mcp", "pip", "dip")


def joint_motion(traj: mf.Trajectory, passive: mf.PassiveJoints) -> dict:
    """Final angles, onsets and peak speeds of MCP flexion, PIP and DIP of a trajectory."""
    names = [(d.joint, d.dof) for d in passive.dofs]
    cols = [names.index((j, "flexion")) for j in JOINTS]
    ang = np.array([passive.angles(q)[cols] for q in traj.q])  # (N+1, 3) [rad]
    vel = np.gradient(ang, traj.t_s, axis=0)
    peak = np.abs(vel).max(axis=0)
    onset = [float(traj.t_s[np.argmax(np.abs(vel[:, k]) > ONSET_FRACTION * peak[k])])
             for k in range(3)]
    final = np.degrees(ang[-1])
    return {
        "final_deg": dict(zip(JOINTS, [round(float(x), 2) for x in final], strict=True)),
        "onset_s": dict(zip(JOINTS, [round(x, 5) for x in onset], strict=True)),
        "onset_order": [JOINTS[k] for k in np.argsort(onset, kind="stable")],
        "peak_speed_rad_s": dict(zip(JOINTS, [round(float(x), 2) for x in peak],
                                     strict=True)),
        "dip_pip_ratio": round(float(final[2] / final[1]), 3) if final[1] else None,
        "in_range": bool(np.all([(passive.angles(q) >= [d.lower_rad for d in passive.dofs])
                                 & (passive.angles(q) <= [d.upper_rad for d in passive.dofs])
                                 for q in traj.q])),
    }


def prepare(passive_on: bool, name: str = "finger"):
    """The finger, its muscles (with or without the passive set ``name``), the passive set."""
    model = mf.load_model("finger")
    muscles = mf.load_muscles(model, "finger")
    passive = mf.load_passive(model, name)
    return model, muscles.with_passive(passive if passive_on else None), passive


def forward(passive_on: bool, name: str = "finger") -> dict:
    from musclefinger.experiments import prepare_experiment, simulate

    model, muscles, passive = prepare(passive_on, name)
    exp = dataclasses.replace(prepare_experiment("finger"), model=model, muscles=muscles)
    traj = simulate(exp, "variational")
    b = mf.balance(traj)
    return {**joint_motion(traj, passive), "energy_balance_max_rel": b.energy_max_rel,
            "momentum_balance_max_rel": b.momentum_max_rel}


def grasp(passive_on: bool, nodes: int | None, name: str = "finger") -> dict:
    model, muscles, passive = prepare(passive_on, name)
    problem = mf.grasp_problem(print_level=0, **({"nodes": nodes} if nodes else {}))
    sol = mf.solve_problem(problem, model=model, muscles=muscles)
    s = sol.summary()
    return {**joint_motion(sol.trajectory, passive), "status": sol.status,
            "iterations": sol.iterations, "objective": sol.objective,
            "resim_gap_m": s.get("resim_gap_m")}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, default=None)
    ap.add_argument("--skip-grasp", action="store_true")
    ap.add_argument("--passive", default="finger", metavar="NAME|FILE",
                    help="the passive set of the 'with' runs (default: finger)")
    args = ap.parse_args(argv)
    cases = (("without", False), ("with", True))
    out = {"passive": args.passive,
           "forward": {k: forward(on, args.passive) for k, on in cases}}
    if not args.skip_grasp:
        out["grasp"] = {k: grasp(on, args.nodes, args.passive) for k, on in cases}
    print(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
