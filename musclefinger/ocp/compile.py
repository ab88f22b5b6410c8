"""Compiled stage functions of the DMOCC NLP, keyed on what defines them.

The stage functions of a transcription (values, sparse Jacobians and Hessians of each
constraint family and of the objective) do not depend on the number of nodes, on the
step (a parameter) or on the guess (the chart references are parameters): they are
defined by the model, the muscle set and the problem's structural options alone. Each is
compiled once by :func:`musclefinger.codegen.compile_functions` (two compilers at a time,
cached on disk) under a key made of the function's serialised definition, so a later
solve of any size, step or guess loads them without generating any C source.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence

import casadi as ca

from ..codegen import compile_functions, has_compiler

__all__ = ["compile_stage_functions", "stage_key", "integrator_compile"]


def stage_key(fn: ca.Function) -> str:
    """A key that identifies a stage function completely: its serialised definition."""
    h = hashlib.sha256(b"dmocc-stage\n")
    h.update(fn.name().encode())
    h.update(fn.serialize().encode())
    return h.hexdigest()[:32]


def compile_stage_functions(fns: Sequence[ca.Function], *,
                            cached_only: bool = False) -> list[ca.Function] | None:
    """``fns`` compiled (loaded from the cache where possible), in the same order.

    None when no compiler is available, when ``cached_only`` and one is not cached, or
    when one fails to compile (:mod:`musclefinger.codegen` warns): callers then keep the
    functions as they are, in CasADi's virtual machine.
    """
    if not fns or not has_compiler():
        return None
    out = compile_functions(list(fns), keys=[stage_key(f) for f in fns],
                            cached_only=cached_only)
    if any(f is None for f in out):
        return None
    return list(out)


def integrator_compile(problem) -> bool:
    """Whether the forward runs of a problem (guess, re-simulation) use compiled steps.

    As the problem's own functions: compiled unless ``solver.compile`` is False or there
    is no C compiler (the integrator's step functions are cached on disk the same way).
    """
    return problem.solver.compile is not False and has_compiler()
