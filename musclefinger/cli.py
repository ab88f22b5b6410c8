"""The ``musclefinger`` command line: ``info``, ``simulate``, ``solve``, ``sweep``, ``view``,
``export``.

Each sub-command is a module of :mod:`musclefinger.commands`.

Every sub-command is a thin layer over the public API; errors of the
:mod:`musclefinger.errors` hierarchy are printed as one line on stderr with exit code 2
(no traceback), anything else is a bug and shows its traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from ._version import __version__
from .commands import export, info, problem, simulate, solve, sweep, view
from .errors import MuscleFingerError

__all__ = ["main", "build_parser"]

Command = Callable[[argparse.Namespace], int]

#: Modules defining the sub-commands, each with ``add_parser(subparsers) -> runner``, in
#: the order ``musclefinger --help`` lists them.
_SUBCOMMANDS = (info, simulate, solve, problem, sweep, view, export)


# --------------------------------------------------------------------------------------
# main
# --------------------------------------------------------------------------------------
def build_parser() -> tuple[argparse.ArgumentParser, dict[str, Command]]:
    """The argument parser and the runner of each sub-command."""
    ap = argparse.ArgumentParser(
        prog="musclefinger",
        description="Structure-preserving simulation and optimal control of muscle-driven "
        "finger movements.",
    )
    ap.add_argument("--version", action="version", version=f"musclefinger {__version__}")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")
    runners: dict[str, Command] = {}
    for mod in _SUBCOMMANDS:
        runners[mod.__name__.rsplit(".", 1)[1]] = mod.add_parser(sub)
    return ap, runners


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``musclefinger`` console script."""
    ap, runners = build_parser()
    args = ap.parse_args(argv)
    try:
        return runners[args.command](args)
    except MuscleFingerError as exc:
        print(f"musclefinger {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"musclefinger {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
