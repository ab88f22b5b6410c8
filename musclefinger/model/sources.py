"""Finding model files: the bundled models and example-robot-data's robots by name.

One job: turning a model name into a file. The bundled URDFs live in the top-level
``models/`` folder (the package ``musclefinger.bundled`` when installed); the robots of
the optional ``robots`` extra (example-robot-data) are found from its installed file
list. MyoSuite's models are found by :mod:`musclefinger.model.myo`.
"""

from __future__ import annotations

import functools
import importlib.metadata
import os
from importlib import resources
from pathlib import Path

from ..errors import MissingDependencyError, ModelFileError, UnknownNameError

__all__ = [
    "BUNDLED",
    "ROBOTS_HINT",
    "bundled_models",
    "bundled_path",
    "bundled_dir",
    "example_robot_names",
    "example_robot_urdf",
]

BUNDLED = ("finger", "arm", "cartpole", "double_pendulum", "index7")
ROBOTS_HINT = "install the optional extra: pip install 'musclefinger[robots]'"


def bundled_dir() -> Path:
    """The folder of the bundled URDFs, in an installed package or in the source tree.

    Installed, the top-level ``models/`` folder is the package ``musclefinger.bundled``;
    when the source tree itself is imported (``python -m pytest`` in a checkout puts it
    first on ``sys.path``) that package does not exist and ``models/urdf`` is used.
    """
    try:
        return Path(str(resources.files("musclefinger.bundled") / "urdf"))
    except ModuleNotFoundError:
        return Path(__file__).resolve().parents[2] / "models" / "urdf"


def bundled_models() -> tuple[str, ...]:
    """Names of the models shipped with musclefinger."""
    return BUNDLED


def bundled_path(name: str, suffix: str = ".urdf") -> Path:
    """Path of a bundled file: ``bundled_path("finger")``, ``("finger", "_muscles.toml")``."""
    if name not in BUNDLED:
        raise UnknownNameError("bundled model", name, BUNDLED)
    return bundled_dir() / f"{name}{suffix}"


@functools.lru_cache(maxsize=1)
def _example_robot_index() -> tuple[Path, dict[str, Path]] | None:
    """The example-robot-data ``share`` folder and its URDFs by name, or None if absent.

    The wheel installs data only (no Python module), so the files are found from the
    installed distribution's file list. A URDF is named by its file stem; stems that occur
    more than once are also reachable as ``<description>/<stem>``.
    """
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return None
    urdfs = [f for f in (dist.files or []) if str(f).endswith(".urdf") and "robots/" in str(f)]
    if not urdfs:
        return None
    index: dict[str, Path] = {}
    counts: dict[str, int] = {}
    for f in urdfs:
        counts[Path(str(f)).stem] = counts.get(Path(str(f)).stem, 0) + 1
    share: Path | None = None
    for f in sorted(urdfs, key=str):
        path = Path(str(dist.locate_file(f)))
        parts = Path(str(f)).parts
        desc = parts[parts.index("robots") + 1]
        stem = path.stem
        index[f"{desc}/{stem}"] = path
        if counts[stem] == 1:
            index[stem] = path
        if share is None:
            share = Path(*path.parts[: len(path.parts) - len(parts) + parts.index("robots") - 1])
    assert share is not None  # noqa: S101 - internal invariant, not input checking
    return share, index


def example_robot_names() -> tuple[str, ...]:
    """Names of the example-robot-data URDFs (empty if the ``robots`` extra is absent)."""
    idx = _example_robot_index()
    return tuple(sorted(idx[1])) if idx else ()


def example_robot_urdf(name: str) -> Path:
    """Path of an example-robot-data URDF by name (e.g. ``"panda"``, ``"solo12"``)."""
    idx = _example_robot_index()
    if idx is None:
        raise MissingDependencyError(
            f"{name!r} is not a bundled model or an existing file, and example-robot-data "
            "is not installed",
            value=name,
            valid=", ".join(BUNDLED) + ", a URDF path, or an example-robot-data name",
            hint=ROBOTS_HINT,
        )
    if name not in idx[1]:
        raise UnknownNameError("model", name, list(BUNDLED) + list(idx[1]))
    return idx[1][name]


def package_dirs(urdf: Path) -> list[str]:
    """Folders Pinocchio searches for ``package://`` mesh paths: the URDF's own folder,
    example-robot-data's ``share`` folder (when installed), ``ROS_PACKAGE_PATH``."""
    dirs = [str(urdf.parent)]
    idx = _example_robot_index()
    if idx is not None:
        dirs.append(str(idx[0]))
    dirs += [d for d in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if d]
    return dirs


def resolve_source(path_or_name: str | os.PathLike) -> tuple[Path, str | None]:
    """A model file (URDF or MJCF) and, for bundled models, their name: a bundled name, an
    existing file, or an example-robot-data name."""
    s = os.fspath(path_or_name)
    if s in BUNDLED:
        return bundled_path(s), s
    p = Path(s).expanduser()
    if p.suffix.lower() in (".urdf", ".xml", ".mjcf") or os.sep in s or p.exists():
        if not p.exists():
            raise ModelFileError(
                "model file not found", file=p,
                valid="an existing .urdf or MJCF .xml file, or a bundled name: "
                + ", ".join(BUNDLED),
            )
        if p.is_dir():
            raise ModelFileError("expected a URDF file, got a folder", file=p)
        return p.resolve(), None
    return example_robot_urdf(s), None
