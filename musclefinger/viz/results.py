"""Result folders read back for the views: the trajectory, its model and muscles, the target.

A folder written by ``musclefinger simulate`` or ``solve`` holds ``trajectory.npz`` and
(optionally) ``summary.json``; :func:`load_result` turns it into a :class:`ResultScene`,
with the model the summary records (:func:`~musclefinger.model.model_identity`).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..checks import check_target_box
from ..dynamics.trajectory import Trajectory
from ..errors import MuscleFingerError, ResultError
from ..fileio import load_json
from ..model import Model, bundled_models, bundled_path, load_model, lock_joints, model_identity
from ..muscles import MuscleSet, default_muscle_file, load_muscles

__all__ = ["ResultScene", "load_result"]


@dataclass
class ResultScene:
    """What a result directory holds for the viewer."""

    directory: Path
    trajectory: Trajectory
    model: Model
    muscles: MuscleSet | None
    target_box: tuple[float, float, float, float] | None


def _model_of(name: str, directory: Path, summary: Mapping[str, Any]) -> Model:
    """The model of a result, with the joints ``summary.json`` records as locked."""
    model = _unlocked_model_of(name, directory, summary)
    locked = summary.get("locked_joints")
    if locked:
        try:
            return lock_joints(model, locked)
        except MuscleFingerError as exc:
            raise ResultError(f"the recorded locked joints do not fit the model: {exc.message}",
                              file=directory / "summary.json", field="locked_joints",
                              value=exc.value, valid=exc.valid) from exc
    return model


def _unlocked_model_of(name: str, directory: Path, summary: Mapping[str, Any]) -> Model:
    """The model of a result: the recorded file (if its hash matches), else by name."""
    recorded = summary.get("model_file")
    if isinstance(recorded, str) and Path(recorded).is_file():
        model = load_model(Path(recorded))
        want = summary.get("model_sha256")
        if want is None or model_identity(model)["sha256"] == want:
            return model
    if name in bundled_models():
        return load_model(name)
    p = Path(name).expanduser()
    if not p.is_absolute() and (directory / p).exists():
        p = directory / p
    return load_model(p if p.exists() else name)


def load_result(directory: str | os.PathLike, *, muscles: str | os.PathLike | bool = True,
                ) -> ResultScene:
    """Read a result directory (``trajectory.npz``, optionally ``summary.json``).

    The model is the file ``summary.json`` records (``model_file``, checked against
    ``model_sha256`` when given; see :func:`~musclefinger.model.model_identity`), else the
    trajectory's model name (a bundled model, or a URDF path relative to the directory);
    with the joints ``summary.json`` records as ``locked_joints`` locked, and the muscles
    it records as ``muscles_omitted`` left out.

    Parameters
    ----------
    directory:
        A folder written by ``musclefinger simulate`` or ``solve``.
    muscles:
        ``True``: the trajectory's bundled muscle set (or the file beside its URDF);
        ``False``: none; or a muscle-set file.

    Raises
    ------
    ResultError
        No ``trajectory.npz``; a trajectory that does not fit its model; a malformed
        ``target_box`` in ``summary.json``.
    """
    directory = Path(directory)
    tfile = directory / "trajectory.npz"
    if not tfile.is_file():
        raise ResultError(
            "the result directory has no trajectory.npz", file=tfile,
            valid="a folder written by `musclefinger simulate` or `musclefinger solve` "
            "(it holds trajectory.npz)",
        )
    traj = Trajectory.load(tfile)
    sfile = directory / "summary.json"
    summary = load_json(sfile) if sfile.is_file() else {}
    model = _model_of(traj.model, directory, summary)
    q = np.asarray(traj.q)
    if q.ndim != 2 or q.shape[1] != model.nq:
        raise ResultError(
            "the trajectory does not fit its model", file=tfile, field="q",
            value=f"shape {q.shape}",
            valid=f"{model.nq} columns (nq of model {model.name!r})",
        )
    bundled = traj.model in bundled_models() and \
        model_identity(model)["file"] == str(bundled_path(traj.model).resolve())
    mset = None
    if muscles is not False:
        if muscles is not True:
            mset = load_muscles(model, muscles)
        elif bundled:
            mset = load_muscles(model, traj.model)
        elif default_muscle_file(model) is not None:
            mset = load_muscles(model)
        if mset is not None and summary.get("muscles_omitted"):
            mset = mset.acting()
    box = None
    raw = summary.get("target_box")
    if raw is not None:
        box = check_target_box(raw, file=sfile)
    return ResultScene(directory, traj, model, mset, box)
