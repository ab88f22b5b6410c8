"""``musclefinger problem NAME``: print a bundled problem file, to copy and edit."""

from __future__ import annotations

import argparse

from ..errors import UnknownNameError
from ..ocp.problem_file import bundled_problem_path, bundled_problems

__all__ = ["add_parser"]


def add_parser(sub: argparse._SubParsersAction):
    """Add the ``problem`` sub-command; returns its runner."""
    p = sub.add_parser("problem", help="print a bundled problem file (or list them)",
                       description="Print a bundled optimal control problem file, e.g. "
                       "'musclefinger problem grasp > my_grasp.toml', then edit it and run "
                       "'musclefinger solve my_grasp.toml'.")
    p.add_argument("name", nargs="?", default=None, help="a bundled problem name")
    p.add_argument("--list", action="store_true", help="list the bundled problems")
    return _run


def _run(args: argparse.Namespace) -> int:
    if args.list or args.name is None:
        for name in bundled_problems():
            print(name)
        return 0
    if args.name not in bundled_problems():
        raise UnknownNameError("bundled problem", args.name, bundled_problems())
    print(bundled_problem_path(args.name).read_text(encoding="utf-8"), end="")
    return 0
