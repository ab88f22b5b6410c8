"""Compiled stage functions of the DMOCC NLP, built in parallel and cached on disk.

The stage functions of a transcription (values, sparse Jacobians and Hessians of each
constraint family and of the objective) do not depend on the number of nodes, on the
step (a parameter) or on the guess (the chart references are parameters): they are
defined by the model, the muscle set and the problem's structural options alone. So they
are generated as C once, split into as many files as there are workers, compiled in
parallel processes and loaded with ``casadi.external``; the shared libraries are kept in
the package's cache directory (:func:`musclefinger.dynamics.variational.cache_dir`) under a
key made of the functions' serialised definitions (not of the generated source), the
compiler flags and the CasADi version, so a later solve of any size loads them at once.

Why by hand: CasADi's ``jit`` option compiles each function in-process, one at a time,
and keeps no cache across processes.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import tempfile
import warnings
from collections.abc import Sequence
from pathlib import Path

import casadi as ca

__all__ = ["compile_stage_functions", "COMPILE_FLAGS"]

#: -O1: the long straight-line derivative code compiles about twice as fast as with -O2
#: and runs within about 10 % of it; no FMA contraction, so results round like CasADi's
#: virtual machine.
COMPILE_FLAGS = ("-O1", "-fno-math-errno", "-ffp-contract=off", "-fPIC", "-shared")


def _key(fns: Sequence[ca.Function], cc: str) -> str:
    h = hashlib.sha256()
    for fn in fns:
        h.update(fn.name().encode())
        h.update(fn.serialize().encode())
    h.update(" ".join(COMPILE_FLAGS).encode())
    h.update(ca.__version__.encode())
    h.update(cc.encode())
    return h.hexdigest()[:24]


def compile_stage_functions(fns: Sequence[ca.Function], *, workers: int = 2,
                            cached_only: bool = False) -> list[ca.Function] | None:
    """``fns`` compiled (loaded from the cache where possible), in the same order.

    Returns None when no compiler is available, when ``cached_only`` and the libraries
    are not cached, or when compilation fails (with a warning): callers then use the
    functions as they are, in CasADi's virtual machine.
    """
    from ..dynamics.variational import _compiler, cache_dir

    cc = _compiler()
    if cc is None or not fns:
        return None
    n = max(1, min(int(workers), len(fns)))
    # balance the groups by instruction count
    order = sorted(range(len(fns)), key=lambda i: -fns[i].n_instructions()
                   if hasattr(fns[i], "n_instructions") else 0)
    groups: list[list[int]] = [[] for _ in range(n)]
    loads = [0] * n
    for i in order:
        k = loads.index(min(loads))
        groups[k].append(i)
        loads[k] += max(1, fns[i].n_instructions() if hasattr(fns[i], "n_instructions") else 1)
    groups = [g for g in groups if g]
    folder = cache_dir()
    tmp = None
    if folder is not None:
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError:
            folder = None
    if folder is None:
        tmp = tempfile.mkdtemp(prefix="musclefinger-ocp-")
        folder = Path(tmp)
    libs = []
    jobs = []
    work = tempfile.mkdtemp(prefix="build-", dir=folder)
    try:
        for gi, g in enumerate(groups):
            key = _key([fns[i] for i in g], cc)
            lib = folder / f"ocp_stages_{key}.so"
            libs.append(lib)
            if lib.exists():
                continue
            if cached_only:
                return None
            cg = ca.CodeGenerator(f"ocp_stages_{gi}.c", {"with_header": False})
            for i in g:
                cg.add(fns[i])
            c_file = Path(work) / f"ocp_stages_{gi}.c"
            c_file.write_text(cg.dump())
            out = Path(work) / lib.name
            proc = subprocess.Popen([cc, *COMPILE_FLAGS, str(c_file), "-o", str(out), "-lm"],
                                    stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                    text=True)
            jobs.append((proc, out, lib))
        failed = []
        for proc, out, lib in jobs:
            _, err = proc.communicate()
            if proc.returncode != 0 or not out.exists():
                failed.append(err.strip()[:300])
            else:
                os.replace(out, lib)  # atomic: concurrent processes never load a partial file
        if failed:
            warnings.warn("compiling the DMOCC stage functions failed (" + failed[0] + "); "
                          "using CasADi's virtual machine", RuntimeWarning, stacklevel=2)
            return None
    finally:
        for p in Path(work).glob("*"):
            try:
                p.unlink()
            except OSError:
                pass
        try:
            os.rmdir(work)
        except OSError:
            pass
    out_fns: list[ca.Function | None] = [None] * len(fns)
    for g, lib in zip(groups, libs, strict=True):
        for i in g:
            out_fns[i] = ca.external(fns[i].name(), str(lib))
    return [f for f in out_fns if f is not None]
