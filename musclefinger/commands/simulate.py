"""``musclefinger simulate {arm,finger,myofinger,myohand}``: the paper's forward experiments
(sections 4, 5) and their analogues on MyoSuite's models (the ``myo`` extra)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..checks import check_output_dir
from ..errors import ConvergenceError
from ..experiments import EXPERIMENTS, INTEGRATORS, run_simulation
from ..muscles.degroote2016 import MUSCLE_MODELS

__all__ = ["add_parser"]


def add_parser(sub: argparse._SubParsersAction):
    """Add the ``simulate`` sub-command; returns its runner."""
    p = sub.add_parser(
        "simulate", help="muscle-driven forward dynamics of a forward experiment",
        description="Simulate the paper's arm (section 4) or finger (section 5) experiment and "
        "write trajectory.npz, summary.json, PNG plots and animation.html.")
    p.add_argument("model", choices=sorted(EXPERIMENTS), help="which experiment")
    p.add_argument("--integrator", default="variational", choices=INTEGRATORS,
                   help="variational (symplectic momentum), rk45 (ode45 analogue, adaptive) or "
                   "rk8 (ode8 analogue, fixed step)")
    p.add_argument("--dt", type=float, default=None,
                   help="time step [s] (default 1e-4; 1e-3 for myofinger and myohand)")
    p.add_argument("--t-end", type=float, default=None,
                   help="end time [s] (default: arm 1.0, the others 0.05)")
    p.add_argument("--activation", choices=("constant", "step"), default=None,
                   help="constant full activation, or eq. (14)'s step response "
                   "(default: arm step, finger constant)")
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default results/<model>-<integrator>)")
    p.add_argument("--compile", choices=("auto", "yes", "no"), default="auto",
                   help="compile the variational step with the C compiler")
    p.add_argument("--passive", default=None, metavar="NAME|FILE|none",
                   help="passive joint properties: a bundled set (e.g. finger, off by "
                   "default for the paper's finger, or kamper2002), a passive or muscle "
                   "file, or none")
    p.add_argument("--elastic", choices=("forcing", "potential"), default="forcing",
                   help="the muscles' SEC and PEC: forces at the nodes (the paper's, the "
                   "default) or springs in the discrete Lagrangian (stable at any step); "
                   "variational only")
    p.add_argument("--muscle-model", choices=MUSCLE_MODELS, default="maas2011",
                   help="the muscle model: the paper's [CC] (maas2011, the default) or De "
                   "Groote et al. 2016's curves (degroote2016), the set's muscles mapped")
    p.add_argument("--no-html", action="store_true", help="skip animation.html")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return _run


def _run(args: argparse.Namespace) -> int:
    out = check_output_dir(args.out or Path("results") / f"{args.model}-{args.integrator}")
    comp = {"auto": "auto", "yes": True, "no": False}[args.compile]
    try:
        summary = run_simulation(args.model, args.integrator, dt_s=args.dt, t_end_s=args.t_end,
                                 out=out, activation=args.activation, compile=comp,
                                 html=not args.no_html, plots=not args.no_plots,
                                 progress=not args.quiet, passive=args.passive,
                                 elastic=args.elastic, muscle_model=args.muscle_model)
    except ConvergenceError as exc:  # both integrator families fail this way
        print(f"musclefinger simulate: error: {exc}; the trajectory up to the step before "
              f"is in {out}", file=sys.stderr)
        return 1
    keys = ("model", "integrator", "dt", "steps", "t_end", "wall_time_s", "converged",
            "energy_balance_max_abs", "energy_balance_max_rel", "momentum_balance_max_abs",
            "momentum_balance_max_rel", "fingertip_final")
    print(json.dumps({k: summary[k] for k in keys if k in summary}, indent=2))
    print(f"wrote {out}/: " + ", ".join(summary.get("files", [])))
    return 0
