"""``musclefinger sweep PROBLEM --grid KEY=V1,V2 ... --out DIR``: many solves on Dask.

The cartesian product of the grids (and/or the tasks of a ``--list`` file) of overrides of
the problem file's fields, solved on a local Dask cluster (``--workers`` processes, one
thread each) or on the workers of a running scheduler (``--scheduler``); see
:mod:`musclefinger.batch`. A rerun with the same ``--out`` skips finished tasks.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..batch import parse_grid, sweep
from ..errors import SweepError

__all__ = ["add_parser"]


def add_parser(sub: argparse._SubParsersAction):
    """Add the ``sweep`` sub-command; returns its runner."""
    p = sub.add_parser(
        "sweep", help="solve many variations of a problem on Dask (resumable)",
        description="Solve every variation of a problem file (the cartesian product of the "
        "--grid options, and/or the tasks of a --list file) on Dask distributed, writing a "
        "result folder per task under OUT/tasks/ and a row per task into OUT/sweep.csv. A "
        "rerun skips the tasks already finished. Keys are dotted paths of the problem file "
        "(horizon.nodes, objective.forces, target.0.box_m.x, ...) or muscle scales "
        "(muscles.scale.f_im_n, muscles.MFDP.scale.f_im_n); values are TOML values.")
    p.add_argument("problem", help="a problem file or a bundled problem name (e.g. grasp)")
    p.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="values of one key (repeat for a product); commas inside [...] and "
                   "{...} do not split, e.g. 'target.0.box_m.x=[0.07,0.076],[0.06,0.066]'")
    p.add_argument("--list", type=Path, default=None, metavar="FILE",
                   help="tasks from a .json (list of objects) or .csv file (a column per key)")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes of the local cluster (default: 2)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="a running Dask scheduler (tcp://host:8786) instead of a local cluster")
    p.add_argument("--out", type=Path, required=True, help="the sweep's folder")
    p.add_argument("--retry-failed", action="store_true",
                   help="solve again the tasks whose earlier row failed")
    p.add_argument("--plots", action="store_true", help="write each task's figures")
    p.add_argument("--html", action="store_true", help="write each task's animation.html")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    return _run


def _run(args: argparse.Namespace) -> int:
    if args.workers is not None and args.workers < 1:
        raise SweepError("needs at least one worker", field="--workers", value=args.workers,
                         valid="an integer >= 1")
    res = sweep(args.problem, args.out, grid=parse_grid(args.grid), tasks=args.list,
                workers=args.workers, scheduler=args.scheduler, html=args.html,
                plots=args.plots, retry_failed=args.retry_failed, progress=not args.quiet)
    print(f"{len(res.rows)} tasks ({len(res.ran)} solved now, {len(res.skipped)} before), "
          f"{len(res.failed)} failed; table {res.table}")
    return 0 if not res.failed else 1
