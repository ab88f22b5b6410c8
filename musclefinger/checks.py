"""Shared input checks: numbers, arrays, the time grid, quaternions, output folders.

Every public entry point (the integrators, the experiments, the command line) validates
its input with these helpers, so one kind of bad input gives one typed error
(:class:`~musclefinger.errors.ParameterError` unless stated) with the same wording
wherever it is passed in. Each error names the field, the offending value and what
would be valid.

The time grid rule
------------------
A run from t = 0 to ``t_end`` with step ``dt`` has the nodes ``t = 0, dt, ..., N dt``
with ``N dt = t_end``: :func:`time_grid` accepts ``t_end / dt`` within a relative
``1e-9`` of a whole number ``N >= 1`` and refuses anything else (an end time between two
nodes is not rounded to either), naming both values and the two nearest valid end times.
"""

from __future__ import annotations

import importlib.metadata
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .errors import MissingDependencyError, MuscleFingerError, ParameterError, ResultError

__all__ = [
    "GRID_RTOL",
    "QUATERNION_NORM_TOL",
    "finite_number",
    "positive_number",
    "finite_array",
    "time_grid",
    "quaternion_slices",
    "check_unit_quaternions",
    "check_output_dir",
    "check_target_box",
    "check_mass_matrix",
    "tuple_of",
    "piecewise_linear",
    "positive_int",
    "boolean",
]

#: Relative tolerance of "t_end is a whole number of steps".
GRID_RTOL = 1e-9
#: Largest accepted | |quaternion| - 1 | of an initial configuration.
QUATERNION_NORM_TOL = 1e-6


def _is_real(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(
        value, (int, float, np.integer, np.floating))


def finite_number(value: Any, field: str, *, unit: str = "", file: Any = None,
                  element: Any = None) -> float:
    """``value`` as a float; ParameterError unless it is a finite real number.

    Strings, booleans and None are refused (``"1e-3"`` is not a number here).
    """
    if not _is_real(value) or not math.isfinite(float(value)):
        raise ParameterError(f"{field} must be a finite number", field=field,
                             value="None" if value is None else value, file=file,
                             element=element,
                             valid=f"a finite number{' [' + unit + ']' if unit else ''}")
    return float(value)


def positive_number(value: Any, field: str, *, unit: str = "", file: Any = None,
                    element: Any = None) -> float:
    """``value`` as a float; ParameterError unless it is finite and > 0."""
    x = finite_number(value, field, unit=unit, file=file, element=element)
    if not x > 0.0:
        raise ParameterError(f"{field} must be positive", field=field, value=value, file=file,
                             element=element,
                             valid=f"a finite number > 0{' ' + unit if unit else ''}")
    return x


def finite_array(value: Any, field: str, shape: Sequence[int | None], *, unit: str = "",
                 what: str = "") -> np.ndarray:
    """``value`` as a float array of ``shape`` (None: any length along that axis).

    A 1-D ``shape`` also accepts any array with that many elements (it is flattened).
    ParameterError for non-numeric entries, a wrong shape or a NaN/inf entry.
    """
    want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"
    desc = f"{what} " if what else ""
    valid = f"{desc}finite numbers of shape {want}{' [' + unit + ']' if unit else ''}"
    if isinstance(value, (str, bytes)) or value is None:
        raise ParameterError(f"{field} must be an array of numbers", field=field,
                             value=value, valid=valid)
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{field} must be an array of numbers", field=field,
                             value=_short(value), valid=valid) from exc
    if len(shape) == 1 and shape[0] is not None:
        arr = arr.reshape(-1)
    if arr.ndim != len(shape) or any(s is not None and n != s
                                     for n, s in zip(arr.shape, shape, strict=True)):
        raise ParameterError(f"{field} has the wrong shape", field=field,
                             value=f"shape {tuple(arr.shape)}", valid=valid)
    bad = ~np.isfinite(arr)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ParameterError(f"{field} must be finite", field=field,
                             value=f"{arr[idx]} at index {idx if len(idx) > 1 else idx[0]}",
                             valid=valid)
    return arr


def _short(value: Any) -> str:
    s = repr(value)
    return s if len(s) <= 80 else s[:77] + "..."


def positive_int(value: Any, field: str) -> int:
    """``value`` as an int >= 1; ParameterError for strings, floats, booleans, <= 0."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ParameterError(f"{field} must be a whole number >= 1", field=field,
                             value=value, valid="an int >= 1")
    return int(value)


def boolean(value: Any, field: str) -> bool:
    """``value`` if it is True or False (a truthy string such as ``"no"`` is refused)."""
    if not isinstance(value, (bool, np.bool_)):
        raise ParameterError(f"{field} must be True or False", field=field, value=value,
                             valid="True or False")
    return bool(value)


def tuple_of(value: Any, kind: type | tuple[type, ...], field: str, valid: str) -> tuple:
    """``value`` (an iterable of ``kind``, or a single one) as a tuple; ParameterError
    naming the field and the type found otherwise."""
    if isinstance(value, kind):
        return (value,)
    try:
        out = tuple(value)
    except TypeError:
        out = None
    if out is None or not all(isinstance(x, kind) for x in out):
        what = " or ".join(k.__name__ for k in kind) if isinstance(kind, tuple) else kind.__name__
        raise ParameterError(f"{field} must be {what} objects", field=field,
                             value=type(value).__name__, valid=valid)
    return out


def piecewise_linear(t_samples: np.ndarray | None, values: np.ndarray,
                     t_s: float | np.ndarray) -> np.ndarray:
    """Values at ``t_s``: linear between samples, held outside (constant if no samples).

    ``values`` has shape (n_samples, k), or (k,) when ``t_samples`` is None; the result
    is (k,) for a scalar ``t_s`` and (len(t_s), k) otherwise.
    """
    t = np.asarray(t_s, dtype=float)
    scalar = t.ndim == 0
    t = np.atleast_1d(t)
    if t_samples is None:
        out = np.tile(values, (t.size, 1))
    else:
        out = np.column_stack([np.interp(t, t_samples, values[:, k])
                               for k in range(values.shape[1])])
    return out[0] if scalar else out


def time_grid(dt_s: Any, t_end_s: Any) -> int:
    """The number of steps N of the grid ``0, dt, ..., N dt = t_end`` (module docstring).

    Raises
    ------
    ParameterError
        ``dt_s`` or ``t_end_s`` not a finite positive number (field ``dt_s`` /
        ``t_end_s``), ``t_end_s`` shorter than one step, or not a whole number of steps
        within a relative ``1e-9`` (the message names both and the nearest valid end
        times).
    """
    dt = positive_number(dt_s, "dt_s", unit="s")
    t_end = positive_number(t_end_s, "t_end_s", unit="s")
    ratio = t_end / dt
    n = int(round(ratio))
    if n < 1 or abs(ratio - n) > GRID_RTOL * max(ratio, 1.0):
        lo = max(math.floor(ratio), 1)
        near = [k * dt for k in sorted({lo, lo + 1} if ratio >= 1 else {1})]
        what = ("the end time must be at least one time step" if ratio < 1 else
                "the end time must be a whole number of time steps")
        raise ParameterError(
            f"{what} (end time {t_end!r} s with dt {dt!r} s is {ratio:.12g} steps)",
            field="t_end_s", value=t_end,
            valid=f"N * dt_s for a whole N >= 1, e.g. {' or '.join(f'{x:.12g}' for x in near)} s",
        )
    return n


def quaternion_slices(pin_model) -> list[tuple[str, int]]:
    """``(joint name, idx_q of its unit quaternion)`` of every spherical/free-flyer joint."""
    out = []
    for i in range(1, pin_model.njoints):
        j = pin_model.joints[i]
        short = j.shortname()
        if short == "JointModelSpherical":
            out.append((pin_model.names[i], int(j.idx_q)))
        elif short == "JointModelFreeFlyer":
            out.append((pin_model.names[i], int(j.idx_q) + 3))
    return out


def check_unit_quaternions(pin_model, q: np.ndarray, field: str = "q0",
                           tol: float = QUATERNION_NORM_TOL) -> np.ndarray:
    """A copy of ``q`` with every quaternion normalised; ParameterError if one is not unit.

    A quaternion whose norm differs from 1 by more than ``tol`` (a zero quaternion, a
    typo) is refused: normalising it silently would start the run elsewhere than asked.
    """
    q = np.array(q, dtype=float).reshape(-1)
    for name, iq in quaternion_slices(pin_model):
        nrm = float(np.linalg.norm(q[iq:iq + 4]))
        if not abs(nrm - 1.0) <= tol:
            raise ParameterError(
                f"the quaternion of joint {name!r} in {field} is not of unit norm",
                field=f"{field}[{iq}:{iq + 4}]", element=name, value=nrm,
                valid=f"|quat| = 1 +- {tol:g} ([x, y, z, w])")
        q[iq:iq + 4] /= nrm
    return q


def check_output_dir(path: Any, field: str = "--out") -> Path:
    """``path`` as a Path of a folder that exists and is writable or can be created.

    Raises :class:`ResultError` (before any long work) if ``path`` is an existing file,
    lies below a file, or is in a folder the user cannot write to.
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ResultError("the output path is a file, not a folder", file=p, field=field,
                          valid="a folder (existing or to be created)")
    probe = p
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise ResultError("the output folder would lie below a file", file=p, field=field,
                          value=str(probe), valid="a path whose existing part is a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ResultError("the output folder is not writable", file=p, field=field,
                          value=str(probe), valid="a folder you can write to")
    return p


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


def check_mass_matrix(pin_model, q: np.ndarray, mass: np.ndarray, field: str = "q0") -> None:
    """ParameterError if the mass matrix at ``q`` is singular (a motion that moves no mass).

    Such a model (a massless body at the end of a chain, a massless root on a free flyer
    with a joint at its origin, a zero-length joint axis) has no defined dynamics; the
    message names the joint that moves most in the massless motion.
    """
    m = 0.5 * (mass + mass.T)
    eig, vec = np.linalg.eigh(m)
    if np.all(np.isfinite(eig)) and eig[0] > 1e-12 * max(float(eig[-1]), 1e-300):
        return
    k = int(np.argmax(np.abs(vec[:, 0])))
    joint = next(pin_model.names[i] for i in range(1, pin_model.njoints)
                 if pin_model.joints[i].idx_v <= k < pin_model.joints[i].idx_v
                 + pin_model.joints[i].nv)
    raise ParameterError(
        f"the mass matrix at {field} is singular: a motion of joint {joint!r} moves no mass",
        field="model", element=joint,
        value=f"smallest/largest eigenvalue {eig[0]:.3g}/{eig[-1]:.3g}",
        valid="a model whose every degree of freedom moves a body with mass and inertia")


#: (distribution, oldest working version, first untested version): older versions are
#: refused at import (the code relies on their behaviour), newer ones warned about.
TESTED_VERSIONS = (("pin", (4, 1), (4, 2)), ("casadi", (3, 8), (3, 9)),
                   ("meshcat", (0, 3, 2), (0, 4)))


def _version_tuple(text: str) -> tuple[int, ...]:
    out = []
    for part in text.split(".")[:3]:
        digits = "".join(c for c in part if c.isdigit()) if part[:1].isdigit() else ""
        if not digits:
            break
        out.append(int(digits))
    return tuple(out)


def check_dependency_versions(version_of=None) -> list[str]:
    """Refuse dependency versions known not to work; return warnings for untested ones.

    ``version_of(name) -> str`` defaults to :func:`importlib.metadata.version`. Raises
    :class:`~musclefinger.errors.MissingDependencyError` naming the package, the version
    found and the range the suite runs on.
    """
    get = version_of or importlib.metadata.version
    notes = []
    for name, oldest, untested in TESTED_VERSIONS:
        try:
            found = get(name)
        except importlib.metadata.PackageNotFoundError:
            continue  # e.g. Pinocchio built from source: nothing to compare
        ver = _version_tuple(found)
        span = f">= {'.'.join(map(str, oldest))}, < {'.'.join(map(str, untested))}"
        if ver and ver < oldest:
            raise MissingDependencyError(
                f"{name} {found} is too old for musclefinger", field=name, value=found,
                valid=span, hint=f"pip install '{name}{span.replace(' ', '')}'")
        if ver and ver >= untested:
            notes.append(f"{name} {found} is newer than the versions musclefinger is tested "
                         f"with ({span})")
    return notes
