"""``musclefinger view``: a result directory or a model in Meshcat, live or as one page.

``musclefinger view RESULT_DIR`` plays ``trajectory.npz`` (with the target box of
``summary.json``, if any); ``musclefinger view MODEL`` shows a URDF or bundled model at its
neutral posture with its muscles. Live, a meshcat server is started on 127.0.0.1 and runs
until Ctrl-C (or ``--seconds``; ``--no-wait`` returns at once), and is shut down on exit;
``--html OUT`` only writes a self-contained page (no server). The drawing is
:class:`musclefinger.viz.MuscleViewer`.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..errors import ResultError, ViewerError
from ..model import bundled_models, load_model
from ..muscles import default_muscle_file, load_muscles
from ..viz import MuscleViewer
from ..viz.animation import COLOR_BY
from ..viz.results import load_result

__all__ = ["add_parser"]

Command = Callable[[argparse.Namespace], int]


def add_parser(sub: argparse._SubParsersAction) -> Command:
    """Add the ``view`` sub-command; returns its runner."""
    p = sub.add_parser(
        "view", help="show a result directory or a model in Meshcat (live, or --html page)",
        description="Show a result directory (trajectory.npz, optional summary.json) or a "
        "model (URDF file or bundled name) in Meshcat. Live: a server on 127.0.0.1 until "
        "Ctrl-C. With --html: only write a self-contained page.",
    )
    p.add_argument("target", metavar="RESULT_DIR|MODEL",
                   help="a folder with trajectory.npz, a URDF file or a bundled model name")
    p.add_argument("--html", metavar="OUT", default=None,
                   help="only write a self-contained HTML page to OUT (no server)")
    p.add_argument("--seconds", metavar="S", type=float, default=None,
                   help="keep the live server running S seconds, then exit")
    p.add_argument("--no-wait", action="store_true",
                   help="exit as soon as the scene is set up (shuts the server down)")
    p.add_argument("--slowdown", metavar="X", type=float, default=None,
                   help="playback slow-down factor (default: automatic, about 3 s of playback)")
    p.add_argument("--color-by", choices=COLOR_BY, default="activation",
                   help="muscle colour: activation (default), excitation (where the result "
                   "has excitations, else the activation) or force / F_im")
    p.add_argument("--muscles", metavar="FILE", default=None,
                   help="a muscle-set file (default: the model's own muscle set)")
    p.add_argument("--no-muscles", action="store_true", help="draw the skeleton only")
    p.add_argument("--open", action="store_true", help="open the live page in a web browser")
    return _run


def _scene(args: argparse.Namespace) -> dict[str, Any]:
    """Load the model, muscles, trajectory and target box the arguments ask for."""
    target = Path(args.target).expanduser()
    muscles: Any = False if args.no_muscles else (args.muscles or True)
    if target.is_file() and target.name == "trajectory.npz":
        target = target.parent
    if target.is_dir():
        res = load_result(target, muscles=muscles)
        return {"model": res.model, "muscles": res.muscles, "trajectory": res.trajectory,
                "target_box": res.target_box, "what": str(target)}
    looks_like_dir = args.target.endswith(("/", os.sep)) or (
        os.sep in args.target and target.suffix.lower() != ".urdf")
    if looks_like_dir and not target.exists():
        raise ResultError(
            "no such result directory", file=target,
            valid="a folder with trajectory.npz, a URDF file or a bundled model name: "
            + ", ".join(bundled_models()),
        )
    model = load_model(args.target)
    mset = None
    if muscles is not False:
        if muscles is not True:
            mset = load_muscles(model, muscles)
        elif args.target in bundled_models() or default_muscle_file(model) is not None:
            mset = load_muscles(model, args.target if args.target in bundled_models() else None)
    return {"model": model, "muscles": mset, "trajectory": None, "target_box": None,
            "what": args.target}


def _stop(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def _run(args: argparse.Namespace) -> int:
    if args.seconds is not None and not args.seconds >= 0:
        raise ViewerError("--seconds must be >= 0", field="--seconds", value=args.seconds,
                          valid=">= 0 s")
    scene = _scene(args)
    traj = scene["trajectory"]
    live = args.html is None
    previous = None
    if live and threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _stop)  # end as after Ctrl-C: clean up
    viewer = None
    try:
        viewer = MuscleViewer(scene["model"], scene["muscles"], server=live,
                              color_by=args.color_by)
        if traj is not None:
            viewer.animate(traj, slowdown=args.slowdown, target_box=scene["target_box"])
            info = viewer.info
            timing = (f"{info['label']}: {info['duration_s']:.4g} s plays in "
                      f"{info['playback_s']:.3g} s ({info['n_frames']} frames)")
        else:
            viewer.show(scene["model"].neutral())
            timing = "neutral posture"
        if viewer.info.get("frames_drawn"):
            timing += "; no visual geometry: body frames drawn"
        if not live:
            out = viewer.save_html(args.html)
            print(f"wrote {out} ({scene['what']}; {timing})")
            return 0
        print(f"meshcat server (pid {viewer.server_pid}) at {viewer.url}")
        print(f"showing {scene['what']}: {timing}")
        sys.stdout.flush()
        if args.open:
            viewer.open()
        if not args.no_wait:
            deadline = None if args.seconds is None else time.monotonic() + args.seconds
            if deadline is None:
                print("press Ctrl-C to stop")
                sys.stdout.flush()
            while deadline is None or time.monotonic() < deadline:
                if not viewer.server_running():
                    raise ViewerError("the meshcat server exited unexpectedly",
                                      value=viewer.server_pid)
                time.sleep(0.2 if deadline is None else
                           max(0.0, min(0.2, deadline - time.monotonic())))
    except KeyboardInterrupt:
        print("stopped", file=sys.stderr)
    finally:
        if viewer is not None:
            viewer.close()
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    if live:
        print("meshcat server stopped")
    return 0
