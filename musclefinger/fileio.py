"""Files on disk: atomic writers and the checked readers of npz, JSON and TOML.

Every writer of the package (result folders, summaries, figures and pages, muscle,
passive and problem files, the compiled-function cache, the flat MyoSuite models, the
generated files of the scripts) writes through this module, and every reader of a file a
user may hand in (result arrays, summaries, muscle, passive and problem files) reads
through it, so each rule below holds in one place:

* A file is written to a temporary name in its destination folder and moved into place
  with ``os.replace`` (:func:`atomic_write_bytes` and the text, JSON and npz writers on
  it; :func:`atomic_path` for a writer that needs a file name, such as CasADi's
  ``Function.save``; :func:`atomic_replace` for a file or folder made complete
  elsewhere, such as a compiler's output): a reader, or an interrupted run, sees either
  the old complete file or the new complete file, never a partial one, and a failed
  write leaves no temporary file behind.
* An ``.npz`` is checked from its members' headers before numpy allocates anything
  (:func:`load_npz`, :data:`MAX_ARRAY_BYTES`); pickles are never loaded.
* A JSON summary is one UTF-8 object (:func:`load_json`).
* A TOML file (muscle, passive and problem files, the values of a sweep's grid) is read by
  one reader, :func:`read_toml` / :func:`parse_toml`: at most :data:`MAX_TOML_BYTES`,
  UTF-8 (a byte-order mark allowed), arrays and inline tables nested at most
  :data:`MAX_TOML_NESTING` deep, and every failure the error class the caller passes in
  (:class:`~musclefinger.errors.MuscleFileError` for muscle files,
  :class:`~musclefinger.errors.ProblemFileError` for problem files), naming the file.

This module imports only the standard library, numpy and :mod:`musclefinger.errors`.
"""

from __future__ import annotations

import io
import json
import math
import os
import re
import sys
import tempfile
import zipfile
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from .errors import MuscleFingerError, ResultError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = [
    "atomic_write_bytes",
    "atomic_write_text",
    "atomic_write_json",
    "atomic_save_npz",
    "atomic_path",
    "atomic_replace",
    "read_utf8",
    "sync_generated",
    "to_jsonable",
    "MAX_ARRAY_BYTES",
    "load_npz",
    "load_json",
    "MAX_TOML_BYTES",
    "MAX_TOML_NESTING",
    "toml_nesting",
    "parse_toml",
    "read_toml",
]


# --------------------------------------------------------------------------------------
# atomic writers
# --------------------------------------------------------------------------------------
def _temporary(path: Path, prefix: str | None, suffix: str) -> tuple[int, str]:
    """A new temporary file in ``path``'s folder (created): its descriptor and name."""
    path.parent.mkdir(parents=True, exist_ok=True)
    return tempfile.mkstemp(prefix=f".{path.name}." if prefix is None else prefix,
                            suffix=suffix, dir=path.parent)


def atomic_write_bytes(path: Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temporary file, fsync, rename).

    The folder is created if needed; the file gets the ordinary permissions of a new file
    (``0o666`` less the umask). On any failure the old file is left as it was and the
    temporary file is removed.
    """
    path = Path(path)
    fd, tmp = _temporary(path, None, ".tmp")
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
    """Write text (UTF-8) atomically (:func:`atomic_write_bytes`)."""
    return atomic_write_bytes(path, text.encode("utf-8"))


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
    """Write a JSON document atomically (numpy values converted, NaN/inf as null).

    The document is serialised before anything is written: an object JSON cannot hold
    is a ``TypeError`` and the old file stays.
    """
    return atomic_write_text(path, json.dumps(to_jsonable(obj), indent=2, allow_nan=False) + "\n")


def atomic_save_npz(path: Path, /, *, compressed: bool = True, **arrays: Any) -> Path:
    """Save arrays to an ``.npz`` atomically (``numpy.savez_compressed``, or with
    ``compressed=False`` ``numpy.savez``)."""
    buf = io.BytesIO()
    save = np.savez_compressed if compressed else np.savez
    save(buf, **{k: np.asarray(v) for k, v in arrays.items()})
    return atomic_write_bytes(Path(path), buf.getvalue())


@contextmanager
def atomic_path(path: Path, *, prefix: str | None = None, suffix: str = ".tmp"
                ) -> Iterator[Path]:
    """A temporary file name beside ``path`` for a writer that needs a name, moved onto
    ``path`` when the block ends without an error (removed otherwise).

    For writers that open the file themselves (CasADi's ``Function.save``). The file
    exists (empty) when the block starts; ``prefix`` defaults to ``".<name>."``.
    """
    path = Path(path)
    fd, tmp = _temporary(path, prefix, suffix)
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def atomic_replace(src: Path, dst: Path) -> Path:
    """Move a file or folder made complete elsewhere onto ``dst`` in one step.

    ``os.replace``: on one file system, readers see the old ``dst`` or the new one (a
    compiled library built in a temporary folder beside the cache; a sweep's task folder
    written under a temporary name). Raises ``OSError`` as ``os.replace`` does (e.g. a
    folder ``dst`` that exists and is not empty).
    """
    os.replace(src, dst)
    return Path(dst)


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


# --------------------------------------------------------------------------------------
# npz and JSON readers
# --------------------------------------------------------------------------------------
#: Largest array a result file may declare [bytes] (refused before anything is allocated).
MAX_ARRAY_BYTES = 2 ** 31


def _npz_members(path: Path) -> None:
    """Check every member of an ``.npz`` from its header before numpy allocates it.

    A member must be a ``.npy`` array of a plain (non-object) dtype whose declared shape
    fits in the member's uncompressed size and in :data:`MAX_ARRAY_BYTES`.
    """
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
    declared shape exceeds their data are a :class:`~musclefinger.errors.ResultError`
    (checked from the headers before any array is allocated); pickles are never loaded.
    """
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


def read_utf8(path: Path, error: type[MuscleFingerError], what: str, valid: str) -> str:
    """The text of a UTF-8 file; ``error`` (naming the file) if missing, unreadable or not
    UTF-8 (with the offending byte and its offset). JSON summaries, URDF and MJCF files
    are read through it."""
    try:
        raw = Path(path).read_bytes()
    except FileNotFoundError as exc:
        raise error(f"{what} not found", file=path) from exc
    except OSError as exc:
        raise error(f"cannot read the {what}: {exc.strerror}", file=path) from exc
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"the {what} is not UTF-8 text", file=path,
                    value=f"byte 0x{raw[exc.start]:02x} at offset {exc.start}",
                    valid=valid) from exc


def load_json(path: Path) -> dict:
    """Load a JSON summary: a UTF-8 file holding one JSON object (ResultError otherwise)."""
    path = Path(path)
    if not path.is_file():
        raise ResultError("summary file not found", file=path)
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
# the TOML reader
# --------------------------------------------------------------------------------------
#: TOML files (muscle, passive, problem files) larger than this are refused before
#: parsing [bytes].
MAX_TOML_BYTES = 1_000_000
#: Arrays and inline tables nested deeper than this are refused before parsing, in every
#: kind of TOML file. The muscle schema needs 4 levels (a wrap's vector in a point table
#: in a muscle's ``points`` array; the bundled muscle files reach 3), problem files 2
#: (``box_m = { x = [...] }``). 16, the limit problem files always had, leaves room for
#: any of them and stays far below the depth (about 500 on CPython 3.11) at which
#: ``tomllib``'s recursive parser exhausts Python's recursion limit; muscle files had
#: 32, which no file of their schema comes near.
MAX_TOML_NESTING = 16


def toml_nesting(text: str) -> tuple[int, int]:
    """The deepest nesting of ``[`` and ``{`` outside strings and comments, and its line.

    Counts table headers too (``[[muscles]]`` is 2), so it bounds what the parser
    recurses into from above.
    """
    depth = best = 0
    best_line = line = 1
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c == "\n":
            line += 1
        elif c == "#":
            j = text.find("\n", i)
            i = n if j < 0 else j
            continue
        elif c in "\"'":
            quote = c * 3 if text.startswith(c * 3, i) else c
            j = i + len(quote)
            while j < n and not text.startswith(quote, j):
                if c == '"' and text[j] == "\\":
                    j += 1
                elif text[j] == "\n":
                    if len(quote) == 1:
                        break  # unterminated: let the parser report it
                    line += 1
                j += 1
            i = j + len(quote)
            continue
        elif c in "[{":
            depth += 1
            if depth > best:
                best, best_line = depth, line
        elif c in "]}":
            depth = max(depth - 1, 0)
        i += 1
    return best, best_line


def _line_column(exc: Exception) -> str | None:
    line, col = getattr(exc, "lineno", None), getattr(exc, "colno", None)
    if line is None:
        m = re.search(r"line (\d+), column (\d+)", str(exc))
        if m is None:
            return None
        line, col = m.groups()
    return f"line {line}, column {col}"


def parse_toml(data: str | bytes, error: type[MuscleFingerError], *, what: str,
               file: Path | None = None) -> dict:
    """The parsed TOML document of a text (``str``, or UTF-8 ``bytes``).

    Parameters
    ----------
    data:
        The text; bytes are decoded as UTF-8 (a leading byte-order mark is dropped).
    error:
        The class of every failure (e.g. :class:`~musclefinger.errors.ProblemFileError`).
    what:
        What the text is, for the messages (``"problem file"``).
    file:
        The file the text stands for, named by every error.

    Raises
    ------
    error
        More than :data:`MAX_TOML_BYTES`; bytes that are not UTF-8 (the byte, its offset
        and line); arrays or tables nested deeper than :data:`MAX_TOML_NESTING` (the depth
        and its line); malformed TOML (``element`` is its line and column).
    """
    size = len(data.encode("utf-8", "surrogatepass") if isinstance(data, str) else data)
    if size > MAX_TOML_BYTES:
        raise error(f"the text is too large for a {what}", file=file,
                    value=f"{size} bytes", valid=f"<= {MAX_TOML_BYTES} bytes")
    if isinstance(data, bytes):
        try:
            data = data.decode("utf-8-sig")
        except UnicodeDecodeError as exc:
            line = data[:exc.start].count(b"\n") + 1
            raise error(f"the {what} is not UTF-8 text (line {line})", file=file,
                        value=f"byte 0x{data[exc.start]:02x} at offset {exc.start}",
                        valid="a TOML file encoded as UTF-8") from exc
    depth, line = toml_nesting(data)
    if depth > MAX_TOML_NESTING:
        raise error(f"arrays or tables nested too deeply (line {line})", file=file,
                    value=f"depth {depth}", valid=f"<= {MAX_TOML_NESTING} levels")
    try:
        return tomllib.loads(data)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"malformed TOML: {exc}", file=file, element=_line_column(exc)) from exc
    except RecursionError as exc:  # pragma: no cover - the nesting check comes first
        raise error("arrays or tables nested too deeply to read", file=file,
                    valid=f"<= {MAX_TOML_NESTING} levels") from exc


def read_toml(path: Path, error: type[MuscleFingerError], what: str) -> dict:
    """The parsed TOML document of a file: :func:`parse_toml` of its bytes, its size
    checked before it is read (``error`` also when it is missing or unreadable)."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_TOML_BYTES:
            raise error(f"the file is too large for a {what}", file=path,
                        value=f"{size} bytes", valid=f"<= {MAX_TOML_BYTES} bytes")
        data = path.read_bytes()
    except FileNotFoundError as exc:
        raise error(f"{what} not found", file=path) from exc
    except OSError as exc:
        raise error(f"cannot read the {what}: {exc.strerror}", file=path) from exc
    return parse_toml(data, error, what=what, file=path)
