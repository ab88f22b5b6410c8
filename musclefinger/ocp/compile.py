"""Compiled stage functions of the DMOCC NLP, keyed on what defines them.

The stage functions of a transcription (values, sparse Jacobians and Hessians of each
constraint family and of the objective) do not depend on the number of nodes, on the
step (a parameter) or on the guess (the chart references are parameters): they are
defined by the constraint families' and the objective's stage functions, which the
transcription builds anyway (small: the model, the muscle set and the problem's terms
enter through them), and by the code that differentiates them. :func:`stage_key` hashes
exactly that (:func:`musclefinger.codegen.definition_key`), so a warm build loads the
compiled libraries and a small manifest of their sparsity indices without building or
serialising any derivative: :func:`compiled_stages`. A cold build differentiates them,
compiles them (two compilers at a time, :func:`musclefinger.codegen.compile_functions`)
and writes the manifest (atomically) for the next build, of any size, step or guess
(within one form of the skeleton's constraints: with ``momenta = "auto"`` a horizon
above :data:`~.problem.AUTO_MOMENTA_NODES` nodes has the momentum form's own functions).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..codegen import (
    cache_dir,
    compile_functions,
    definition_key,
    has_compiler,
    load_compiled,
)
from ..fileio import atomic_save_npz
from .assembly import stage_derivatives

__all__ = ["compiled_stages", "stage_key"]

_MANIFEST = "dmocc_stages_{}.npz"
#: The modules that build the derivative functions from the stage functions.
_CODE = ("musclefinger.ocp.assembly", "musclefinger.ocp.compile")


def stage_key(tr) -> str:
    """The key of a transcription's stage functions: what defines them (module docstring).

    Each constraint family's name, span, linearity, whether it is mapped over the horizon,
    its serialised stage function and the terms its Hessian is taken of, the
    objective's node integrand, and (through the definition key) the code that
    differentiates them (:mod:`.assembly`, this module) and CasADi's version.
    """
    parts: list = []
    for b in tr.blocks:
        parts += [b.name, b.span, b.linear, b.over_horizon, b.fn.serialize()]
        for part in b.parts:  # the terms its second derivatives are taken of
            parts += ["part", part.offset, part.span, part.fn.serialize()]
    parts.append(tr.phi.serialize())
    for span, fn in sorted(getattr(tr, "windows", {}).items()):
        parts += ["window", span, fn.serialize()]
    return definition_key("dmocc-stages", *parts, code=_CODE)


def _function_key(key: str, name: str) -> str:
    return f"{key}:{name}"


def _load(tr, key: str):
    folder = cache_dir()
    if folder is None:
        return None
    manifest = folder / _MANIFEST.format(key[:24])
    if not manifest.is_file():
        return None
    try:
        with np.load(manifest, allow_pickle=False) as z:
            if str(z["key"]) != key:
                return None
            names = [str(n) for n in z["names"]]
            index = {n: (z[f"{n}.rows"], z[f"{n}.cols"]) for n in names
                     if f"{n}.rows" in z.files}
    except (OSError, ValueError, KeyError):  # unreadable: build and write it again
        return None
    fns = [load_compiled(n, _function_key(key, n)) for n in names]
    if any(f is None for f in fns):
        return None
    return dict(zip(names, fns, strict=True)), index


def _write(key: str, names: list[str], index: dict) -> None:
    folder = cache_dir()
    if folder is None:
        return
    arrays = {"key": np.array(key), "names": np.array(names)}
    for n, (rows, cols) in index.items():
        arrays[f"{n}.rows"] = np.asarray(rows, dtype=np.int64)
        arrays[f"{n}.cols"] = np.asarray(cols, dtype=np.int64)
    try:
        atomic_save_npz(folder / _MANIFEST.format(key[:24]), compressed=False, **arrays)
    except OSError:  # a read-only cache: the next build differentiates again
        pass


def compiled_stages(tr, *, cached_only: bool = False
                    ) -> tuple[dict[str, ca.Function], dict[str, tuple]] | None:
    """The compiled stage functions of ``tr`` by name, and their sparsity indices.

    Loaded from the cache without differentiating anything when they are there;
    otherwise (unless ``cached_only``) differentiated, compiled and cached. None when no
    compiler is available or one fails to compile (:mod:`musclefinger.codegen` warns):
    callers then use the functions in CasADi's virtual machine.
    """
    if not has_compiler():
        return None
    key = stage_key(tr)
    hit = _load(tr, key)
    if hit is not None or cached_only:
        return hit
    fns, index = stage_derivatives(tr)
    names = [f.name() for f in fns]
    out = compile_functions(fns, keys=[_function_key(key, n) for n in names])
    if any(f is None for f in out):
        return None
    _write(key, names, index)
    return dict(zip(names, out, strict=True)), index

