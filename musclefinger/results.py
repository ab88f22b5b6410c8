"""Results on disk: trajectories and solutions (``.npz``) and summaries (JSON), written atomically.

Every file is written to a temporary name in the destination folder and moved into place
with ``os.replace``, so a reader (or an interrupted run) sees either the old complete file
or the new complete file, never a partial one.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import MuscleFingerError, ResultError
from .model import lock_joints

if TYPE_CHECKING:
    from .dynamics.trajectory import Trajectory
    from .model import Model
    from .muscles.path import MuscleSet

__all__ = [
    "atomic_write_text",
    "atomic_write_bytes",
    "atomic_write_json",
    "atomic_save_npz",
    "load_npz",
    "load_json",
    "to_jsonable",
    "sync_generated",
    "check_target_box",
    "model_identity",
    "ResultScene",
    "load_result",
]


def atomic_write_bytes(path: Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temporary file + rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; results are ordinary files
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def atomic_write_text(path: Path, text: str) -> Path:
    """Write text (UTF-8) atomically."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def sync_generated(files: Mapping[str, str], folder: Path, *, check: bool = False) -> list[str]:
    """Write generated text files under ``folder`` (atomically), or with ``check`` only
    compare them; returns the relative paths that differ (check) or were written."""
    out = []
    for rel, text in files.items():
        path = Path(folder) / rel
        if check:
            if not path.is_file() or path.read_text() != text:
                out.append(rel)
            continue
        atomic_write_text(path, text)
        out.append(rel)
    return out


def to_jsonable(obj: Any) -> Any:
    """Convert numpy scalars/arrays and paths to JSON types; non-finite floats to None."""
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def atomic_write_json(path: Path, obj: Any) -> Path:
    """Write a JSON document atomically (numpy values converted, NaN/inf as null)."""
    return atomic_write_text(path, json.dumps(to_jsonable(obj), indent=2, allow_nan=False) + "\n")


def atomic_save_npz(path: Path, **arrays: Any) -> Path:
    """Save arrays to a compressed ``.npz`` atomically."""
    import io

    buf = io.BytesIO()
    np.savez_compressed(buf, **{k: np.asarray(v) for k, v in arrays.items()})
    return atomic_write_bytes(Path(path), buf.getvalue())


#: Largest array a result file may declare [bytes] (refused before anything is allocated).
MAX_ARRAY_BYTES = 2 ** 31


def _npz_members(path: Path) -> None:
    """Check every member of an ``.npz`` from its header before numpy allocates it.

    A member must be a ``.npy`` array of a plain (non-object) dtype whose declared shape
    fits in the member's uncompressed size and in :data:`MAX_ARRAY_BYTES`.
    """
    import zipfile

    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
        raise ResultError(f"not a readable .npz (zip) file: {exc}", file=path,
                          valid="an .npz written by numpy.savez") from exc
    with zf:
        for info in zf.infolist():
            name = info.filename
            if not name.endswith(".npy"):
                raise ResultError("the .npz holds a member that is not an array", file=path,
                                  field=name, valid="only .npy members")
            try:
                with zf.open(info) as fh:
                    version = np.lib.format.read_magic(fh)
                    read = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                            else np.lib.format.read_array_header_2_0)
                    shape, _, dtype = read(fh, max_header_size=10000)
                    header = fh.tell()
            except (ValueError, OSError, EOFError, zipfile.BadZipFile, RuntimeError) as exc:
                raise ResultError(f"a member of the .npz is corrupt: {exc}", file=path,
                                  field=name[:-4], valid="an .npz written by numpy.savez") from exc
            if dtype.hasobject:
                raise ResultError("the .npz holds an object (pickled) array; refused",
                                  file=path, field=name[:-4], value=str(dtype),
                                  valid="numeric or string arrays (allow_pickle=False)")
            n = 1
            for d in shape:
                n *= int(d)
            nbytes = n * dtype.itemsize
            if nbytes > MAX_ARRAY_BYTES or nbytes > info.file_size - header:
                raise ResultError(
                    "a member of the .npz declares a shape larger than its data", file=path,
                    field=name[:-4], value=f"shape {tuple(shape)} of {dtype} = {nbytes} bytes",
                    valid=f"at most the member's {info.file_size - header} data bytes "
                    f"(and {MAX_ARRAY_BYTES} bytes)")


def load_npz(path: Path, required: tuple[str, ...] = ()) -> dict[str, np.ndarray]:
    """Load an ``.npz`` into a dict, checking that the ``required`` arrays are present.

    Corrupt or truncated files, members that are not plain arrays and members whose
    declared shape exceeds their data are a :class:`ResultError` (checked from the
    headers before any array is allocated); pickles are never loaded.
    """
    import zipfile

    path = Path(path)
    if not path.is_file():
        raise ResultError("result file not found", file=path)
    _npz_members(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            out = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, RuntimeError) as exc:
        raise ResultError(f"cannot read the result file: {exc}", file=path) from exc
    missing = [k for k in required if k not in out]
    if missing:
        raise ResultError("result file lacks required arrays", file=path, field=missing,
                          valid=", ".join(required))
    return out


def load_json(path: Path) -> dict:
    """Load a JSON summary: a UTF-8 file holding one JSON object (ResultError otherwise)."""
    path = Path(path)
    if not path.is_file():
        raise ResultError("summary file not found", file=path)
    from .checks import read_utf8

    text = read_utf8(path, ResultError, "summary file", "a JSON file encoded as UTF-8")
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ResultError(f"malformed JSON: {exc}", file=path) from exc
    except RecursionError as exc:
        raise ResultError("the JSON nests too deeply", file=path) from exc
    if not isinstance(doc, dict):
        raise ResultError("the summary file must hold a JSON object", file=path,
                          value=type(doc).__name__, valid="a JSON object {...}")
    return doc


# --------------------------------------------------------------------------------------
# result folders for the viewer
# --------------------------------------------------------------------------------------
def check_target_box(box: Any, *, error: type[MuscleFingerError] = ResultError,
                     **context: Any) -> tuple[float, float, float, float]:
    """Return a target box ``(xmin, xmax, zmin, zmax)`` [m] as four floats.

    Raises ``error`` (with ``context``, e.g. ``file=``) unless the box is four finite
    numbers with ``xmin < xmax`` and ``zmin < zmax``.
    """
    valid = "(xmin, xmax, zmin, zmax) in metres, finite, with xmin < xmax and zmin < zmax"
    try:
        vals = tuple(float(v) for v in box)
    except (TypeError, ValueError) as exc:
        raise error("target_box must be four numbers", field="target_box", value=box,
                    valid=valid, **context) from exc
    if len(vals) != 4 or not all(math.isfinite(v) for v in vals) \
            or not (vals[0] < vals[1] and vals[2] < vals[3]):
        raise error("invalid target box", field="target_box", value=box, valid=valid,
                    **context)
    return vals  # type: ignore[return-value]


def model_identity(model: Model) -> dict[str, Any]:
    """Which model file a model was loaded from: ``name``, ``file`` and its ``sha256``.

    ``file`` is the absolute path of the URDF (None for a model built in memory) and
    ``sha256`` the hex SHA-256 of its bytes (None without a readable file), so that a
    result can tell a custom URDF from a bundled one whose robot has the same name.
    """
    import hashlib

    source = getattr(model, "source", None)
    path = None if source is None else Path(source).resolve()
    digest = None
    if path is not None and path.is_file():
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
    return {"name": model.name, "file": None if path is None else str(path), "sha256": digest}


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
    from .model import bundled_models, load_model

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
    ``model_sha256`` when given; see :func:`model_identity`), else the trajectory's model
    name (a bundled model, or a URDF path relative to the directory); with the joints
    ``summary.json`` records as ``locked_joints`` locked, and the muscles it records as
    ``muscles_omitted`` left out.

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
    from .dynamics.trajectory import Trajectory
    from .model import bundled_models, bundled_path
    from .muscles import default_muscle_file, load_muscles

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
