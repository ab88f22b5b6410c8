"""The target boxes of ``examples/myohand_pinch.toml``: a pinch posture of myoHand.

On myoHand with the problem file's joints locked, a bounded least-squares search over the
eight free joints (thumb CMC flexion and abduction, MP, IP; index MCP flexion and
abduction, PIP, DIP), started at the file's start configuration, finds a posture within
the joint ranges where the index fingertip site ``IFtip_r`` and the thumb tip site
``THtip_r`` are ``--gap`` apart (the pads touch; the sites sit at the tips' ends), with a
small pull towards the start. The boxes are the two sites' positions there, rounded to
the millimetre, +-2.5 mm per axis. Prints JSON: the posture [rad], both tip positions [m]
and the boxes.

``prepare(gap_m)`` returns the numbers; ``main()`` prints them (needs the myo extra).
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
from scipy.optimize import minimize

from musclefinger.ocp.dmocc import load_problem_models
from musclefinger.ocp.problem_file import load_problem

PROBLEM = Path(__file__).resolve().parents[2] / "examples" / "myohand_pinch.toml"
HALF_WIDTH_M = 0.0025


def prepare(gap_m: float = 0.01) -> dict:
    """The pinch posture and the target boxes (see the module docstring)."""
    problem = load_problem(PROBLEM)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # myo-sim's empty attach prefix
        model, _ = load_problem_models(problem)
    data = model.create_data()
    tips = [model.frame_id("IFtip_r"), model.frame_id("THtip_r")]
    q0 = np.asarray(problem.start.configuration, dtype=float)

    def positions(q):
        pin.framesForwardKinematics(model.pin, data, q)
        return [data.oMf[f].translation.copy() for f in tips]

    def cost(q):
        a, b = positions(q)
        return 1e4 * (np.linalg.norm(a - b) - gap_m) ** 2 + 1e-3 * np.sum((q - q0) ** 2)

    bounds = list(zip(model.pin.lowerPositionLimit, model.pin.upperPositionLimit, strict=True))
    res = minimize(cost, q0, bounds=bounds)
    index, thumb = positions(res.x)

    def box(x):
        c = np.round(x, 3)
        return {ax: [round(float(v - HALF_WIDTH_M), 4), round(float(v + HALF_WIDTH_M), 4)]
                for ax, v in zip("xyz", c, strict=True)}

    return {"free_joints": list(model.joint_names), "posture_rad": [float(x) for x in res.x],
            "converged": bool(res.success), "gap_m": float(np.linalg.norm(index - thumb)),
            "IFtip_r_m": index.tolist(), "THtip_r_m": thumb.tolist(),
            "IFtip_r_box_m": box(index), "THtip_r_box_m": box(thumb)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--gap", type=float, default=0.01, help="tip-to-tip distance [m]")
    args = ap.parse_args(argv)
    print(json.dumps(prepare(args.gap), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
