"""Validation rules of problem declarations: one rule per kind of field.

One job: the checks every field of :mod:`.problem`'s dataclasses goes through (integers,
numbers with units and ranges, vectors, booleans, choices, names, axis letters, bounds
pairs), each raising an :class:`~musclefinger.errors.OCPError` that names the field
(``owner.name``), the value and what is valid.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..errors import OCPError, closest

__all__ = ["AXES", "where", "check_int", "check_float", "check_vector", "check_bool",
           "check_bool_or_auto", "check_choice", "check_name", "check_components",
           "check_bounds_pair"]

#: The world axes by letter.
AXES = "xyz"


def where(owner: str, name: str) -> str:
    """The field path ``owner.name`` (``name`` alone without an owner)."""
    return f"{owner}.{name}" if owner else name


def check_int(value: Any, name: str, *, lo: int | None = None, owner: str = "") -> int:
    """An int (at least ``lo``); booleans and floats refused."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise OCPError("must be an integer", field=where(owner, name), value=value,
                       valid=f"an integer >= {lo}" if lo is not None else "an integer")
    if lo is not None and value < lo:
        raise OCPError(f"must be at least {lo}", field=where(owner, name), value=value,
                       valid=f"an integer >= {lo}")
    return int(value)


def check_float(value: Any, name: str, *, positive: bool = False, nonneg: bool = False,
                owner: str = "", unit: str = "") -> float:
    """A finite float, positive or non-negative where asked [``unit``]."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise OCPError("must be a number", field=where(owner, name), value=value,
                       valid=f"a finite number{' [' + unit + ']' if unit else ''}")
    v = float(value)
    if not math.isfinite(v):
        raise OCPError("must be finite", field=where(owner, name), value=value,
                       valid="a finite number")
    if positive and v <= 0:
        raise OCPError("must be positive", field=where(owner, name), value=value,
                       valid=f"> 0{' ' + unit if unit else ''}")
    if nonneg and v < 0:
        raise OCPError("must not be negative", field=where(owner, name), value=value,
                       valid=f">= 0{' ' + unit if unit else ''}")
    return v


def check_vector(value: Any, name: str, *, size: int | None = None, owner: str = "",
                 allow_inf: bool = False) -> tuple[float, ...]:
    """A tuple of finite floats (of length ``size``; infinities where allowed)."""
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, (Sequence, np.ndarray)):
        raise OCPError("must be a list of numbers", field=where(owner, name), value=value,
                       valid="a list of numbers" + (f" of length {size}" if size else ""))
    out = []
    for i, x in enumerate(value):
        if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)):
            raise OCPError("must be a number", field=f"{where(owner, name)}[{i}]", value=x,
                           valid="a number")
        x = float(x)
        if math.isnan(x) or (not allow_inf and not math.isfinite(x)):
            raise OCPError("must be finite", field=f"{where(owner, name)}[{i}]", value=x,
                           valid="a finite number")
        out.append(x)
    if size is not None and len(out) != size:
        raise OCPError(f"needs {size} entries", field=where(owner, name), value=list(value),
                       valid=f"a list of {size} numbers")
    return tuple(out)


def check_bool(value: Any, name: str, owner: str = "") -> bool:
    """True or False (no truthy strings)."""
    if not isinstance(value, (bool, np.bool_)):
        raise OCPError("must be true or false", field=where(owner, name), value=value,
                       valid="true or false")
    return bool(value)


def check_bool_or_auto(value: Any, name: str, owner: str = "") -> bool | str:
    """True, False or the string ``auto``."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, str) and value == "auto":
        return "auto"
    hint = closest(value.strip().lower(), ["auto", "true", "false"]) \
        if isinstance(value, str) else None
    if hint is not None:
        hint = "did you mean 'auto'?" if hint == "auto" else \
            f"did you mean the boolean {hint} (not a string)?"
    raise OCPError("must be true, false or 'auto'", field=where(owner, name), value=value,
                   valid="true, false or 'auto'", hint=hint)


def check_choice(value: Any, name: str, choices: Sequence[Any], owner: str = "") -> Any:
    """One of ``choices`` (a misspelt string gets a suggestion)."""
    if isinstance(value, bool) and not any(isinstance(c, bool) for c in choices):
        ok = False
    else:
        ok = any(value is c or (type(value) is type(c) and value == c) for c in choices)
    if not ok:
        hint = closest(str(value), [str(c) for c in choices]) if isinstance(value, str) else None
        raise OCPError("is not one of the choices", field=where(owner, name), value=value,
                       valid=", ".join(repr(c) for c in choices),
                       hint=f"did you mean {hint!r}?" if hint else None)
    return value


def check_name(value: Any, name: str, owner: str = "") -> str:
    """A non-empty string."""
    if not isinstance(value, str) or not value:
        raise OCPError("must be a non-empty name", field=where(owner, name), value=value,
                       valid="a frame, joint or muscle name of the model")
    return value


def check_components(value: Any, owner: str) -> str:
    """Distinct world axis letters (``"xz"``), returned in the order x, y, z."""
    if not isinstance(value, str) or not value or any(c not in AXES for c in value) \
            or len(set(value)) != len(value):
        raise OCPError("must be a set of world axes", field=where(owner, "components"),
                       value=value, valid="distinct letters of 'xyz', e.g. 'xz'")
    return "".join(sorted(value))


def check_bounds_pair(lo: tuple[float, ...], hi: tuple[float, ...], owner: str,
                      names: tuple[str, str] = ("lower", "upper"), strict: bool = True) -> None:
    """Every ``lo[i] < hi[i]`` (``<=`` unless ``strict``)."""
    for i, (a, b) in enumerate(zip(lo, hi, strict=True)):
        if (a >= b) if strict else (a > b):
            raise OCPError("the range is empty" if strict else
                           "the box is empty (a lower bound above its upper bound)",
                           field=f"{owner}.{names[0]}/{names[1]}[{i}]", value=(a, b),
                           valid=f"{names[0]} {'<' if strict else '<='} {names[1]}")
