"""C code generation of CasADi functions, compiled once and cached on disk.

Used by the variational integrator (its step function) and the optimal control (its
derivative functions): a :class:`casadi.Function` is generated as C
(``casadi.CodeGenerator``), compiled into a shared library with :data:`COMPILE_FLAGS` and
loaded with ``casadi.external``. The compiled function rounds exactly like CasADi's virtual
machine (no FMA contraction, no ``-march``), so results are bit for bit the same.

The cache
---------
Libraries are kept in :func:`cache_dir`:

* ``$MUSCLEFINGER_CACHE_DIR`` if set; set but empty: no disk cache (each process compiles
  into a temporary folder);
* else ``$XDG_CACHE_HOME/musclefinger``, else ``~/.cache/musclefinger``.

A library is named ``<function name>_<24 hex digits>.so``, the digits a hash of the C
source (or of a caller's ``key``), the flags, the compiler, and the CasADi and musclefinger
versions, so a second process with the same function loads it without compiling. Files are
moved into place atomically (concurrent processes never load a partial library). After each
compilation the cache keeps the :data:`CACHE_KEEP` most recently used libraries of every
kind (step functions, OCP derivatives, ...): loading a cached library marks it used.

Failures are reported, not swallowed: a failed compilation warns once per function and is
not retried in the same process (later calls return None: CasADi's virtual machine is
used); an unusable cache folder or a failed pruning warns once.

The compiler is ``$CC`` if set and found, else the first of gcc, cc, clang on the ``PATH``.

Definition keys
---------------
Hashing the generated C source costs as much as generating it. A caller that knows what
defines a function passes a key instead: :func:`definition_key` hashes the caller's parts
(e.g. the serialised small functions the big one is built from, and its options) with
:func:`code_digest`, the hash of the Python sources that build the function from them, so
a change of that code also changes the key. With a key, :func:`load_compiled` loads a
cached library without the function being built at all, and :func:`cached_function`
keeps a function CasADi's virtual machine runs (where no compiler is found, or for rarely
used fallbacks) serialised in the same folder (``<name>_<digits>.casadi``): loading it
costs a tenth of building and simplifying the expression graph again.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import warnings
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import casadi as ca

from ._version import __version__
from .errors import ParameterError
from .fileio import atomic_path, atomic_replace

__all__ = ["COMPILE_FLAGS", "CACHE_KEEP", "MAX_WORKERS", "compiled_function",
           "compile_functions", "has_compiler", "compiler", "cache_dir", "prune_cache",
           "code_digest", "definition_key", "load_compiled", "cached_function"]

#: Flags of the C compilation: -O1 compiles long straight-line code about twice as fast as
#: -O2/-O3 and runs within 10 % of them; no FMA contraction and no -march, so the compiled
#: function rounds exactly like CasADi's virtual machine (checked by the tests) and the
#: cached library runs on any machine of the same kind.
COMPILE_FLAGS = ("-O1", "-fno-math-errno", "-ffp-contract=off", "-fPIC", "-shared")

#: Compiled libraries kept in the disk cache (all kinds together): the DMOCC compiles one
#: library per stage function (about 20 per model, muscle set and set of terms), so a few
#: hundred keep the problems of a study cached (about 0.3 MB each on average).
CACHE_KEEP = 512

#: Compilers run at the same time by :func:`compile_functions`.
MAX_WORKERS = 2

_SUFFIX = ".so"
#: Suffix of a serialised function (:func:`cached_function`).
_SERIAL_SUFFIX = ".casadi"
_HASH_DIGITS = 24
#: Libraries whose compilation failed in this process (not retried).
_FAILED: set[str] = set()
#: Warnings already given in this process (each kind once).
_WARNED: set[str] = set()


def _warn_once(kind: str, message: str, stacklevel: int = 3) -> None:
    if kind not in _WARNED:
        _WARNED.add(kind)
        warnings.warn(message, RuntimeWarning, stacklevel=stacklevel + 1)


@lru_cache(maxsize=4)
def _find_compiler(cc: str | None) -> str | None:
    if cc and shutil.which(cc):
        return shutil.which(cc)
    for name in ("gcc", "cc", "clang"):
        path = shutil.which(name)
        if path:
            return path
    return None


def compiler() -> str | None:
    """Return the C compiler: ``$CC`` if set and found, else gcc, cc or clang on the PATH."""
    return _find_compiler(os.environ.get("CC"))


def has_compiler() -> bool:
    """Whether a C compiler is available for CasADi's code generation."""
    return compiler() is not None


def cache_dir() -> Path | None:
    """Folder of the compiled libraries (None: no disk cache).

    ``$MUSCLEFINGER_CACHE_DIR`` if set (empty: no disk cache), else
    ``$XDG_CACHE_HOME/musclefinger``, else ``~/.cache/musclefinger``.
    """
    env = os.environ.get("MUSCLEFINGER_CACHE_DIR")
    if env is not None:
        return Path(env) if env else None
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "musclefinger"


def _mark_used(lib: Path) -> None:
    """Set a library's modification time to now, so pruning keeps what is in use."""
    try:
        os.utime(lib)
    except OSError:  # missing, or a read-only cache: pruning order is only a preference
        pass


def prune_cache(folder: Path, keep: int = CACHE_KEEP) -> int:
    """Delete all but the ``keep`` most recently used libraries in ``folder``.

    Every kind of cached library counts (any ``<name>_<hash>.so``, and the serialised
    functions ``<name>_<hash>.casadi``). Returns the number
    deleted; a failure (e.g. permissions) warns once and deletes what it can.
    """
    deleted = 0
    try:
        libs = []
        files = [*Path(folder).glob(f"*_*{_SUFFIX}"), *Path(folder).glob(f"*_*{_SERIAL_SUFFIX}")]
        for f in files:
            stem = f.name.rsplit(".", 1)[0]
            digits = stem.rsplit("_", 1)[-1]
            if len(digits) == _HASH_DIGITS and all(c in "0123456789abcdef" for c in digits):
                try:
                    libs.append((f.stat().st_mtime, f))
                except FileNotFoundError:  # pruned by another process meanwhile
                    continue
        libs.sort(reverse=True)
        for _, old in libs[keep:]:
            old.unlink(missing_ok=True)
            deleted += 1
    except OSError as exc:
        _warn_once(f"prune:{folder}",
                   f"could not prune the compiled-function cache {folder}: {exc}")
    return deleted


def _source(fn: ca.Function) -> str:
    cg = ca.CodeGenerator(fn.name() + ".c", {"with_header": False})
    cg.add(fn)
    return cg.dump()


def _version() -> str:
    return __version__


@dataclass
class _Job:
    """One function to compile: its library path and, when it must be built, its source."""

    fn: ca.Function
    lib: Path
    source: str | None
    error: str | None = None


def _folder() -> tuple[Path, bool]:
    """The cache folder, or a new temporary one; and whether it is the persistent cache."""
    folder = cache_dir()
    if folder is not None:
        try:
            folder.mkdir(parents=True, exist_ok=True)
            return folder, True
        except OSError as exc:
            _warn_once(f"cache_dir:{folder}",
                       f"cannot use the compiled-function cache {folder} ({exc}); "
                       "compiling into a temporary folder", stacklevel=4)
    return Path(tempfile.mkdtemp(prefix="musclefinger-")), False


def _library(name: str, key: str | None, source: str | None, folder: Path,
             cc: str | None) -> Path:
    ident = "\n".join([f"key:{key}" if key is not None else str(source),
                       " ".join(COMPILE_FLAGS), ca.__version__, _version(), str(cc)])
    digest = hashlib.sha256(ident.encode()).hexdigest()[:_HASH_DIGITS]
    return folder / f"{name}_{digest}{_SUFFIX}"


def _job(fn: ca.Function, key: str | None, folder: Path, cc: str | None) -> _Job:
    src = None if key is not None else _source(fn)
    return _Job(fn, _library(fn.name(), key, src, folder, cc), src)


def _compile(job: _Job, cc: str) -> None:
    """Build ``job.lib`` (atomically); on failure set ``job.error``."""
    if job.source is None:
        job.source = _source(job.fn)
    with tempfile.TemporaryDirectory(dir=job.lib.parent) as work:
        c_file = Path(work) / f"{job.fn.name()}.c"
        c_file.write_text(job.source)
        out = Path(work) / job.lib.name
        try:
            proc = subprocess.run([cc, *COMPILE_FLAGS, str(c_file), "-o", str(out), "-lm"],
                                  capture_output=True, text=True, check=False)
        except OSError as exc:
            job.error = str(exc)
            return
        if proc.returncode != 0 or not out.exists():
            job.error = proc.stderr.strip()[:300] or f"exit status {proc.returncode}"
            return
        atomic_replace(out, job.lib)  # concurrent processes never load a partial file


def compile_functions(fns: Sequence[ca.Function], *, keys: Sequence[str | None] | None = None,
                      cached_only: bool = False,
                      workers: int = MAX_WORKERS) -> list[ca.Function | None]:
    """Compile several functions, up to ``workers`` compilers at a time; load them.

    Parameters
    ----------
    fns:
        The functions (names must be valid C identifiers, as for ``casadi.CodeGenerator``).
    keys:
        Per function, a string that identifies it completely (e.g. the model file's hash,
        the options and the function's role), or None: the hash of its generated C source.
        A key saves generating the C source of a cached function; a key that does not
        change with the function would load a stale library.
    cached_only:
        Return None for a function not in the cache instead of compiling it.
    workers:
        Compilers run in parallel (each compiler is its own process), at least 1.

    Returns
    -------
    list
        Per function, the loaded ``casadi.external`` or None (not cached with
        ``cached_only``, no compiler, or compilation failed: a warning says so, once per
        function, and later calls do not retry it).
    """
    fns = list(fns)
    keys = [None] * len(fns) if keys is None else list(keys)
    if len(keys) != len(fns):
        raise ParameterError("one key per function is needed", field="keys", value=len(keys),
                             valid=f"{len(fns)} keys (or None)")
    cc = compiler()
    if cached_only and cache_dir() is None:
        return [None] * len(fns)
    folder, persistent = _folder()
    jobs = [_job(fn, key, folder, cc) for fn, key in zip(fns, keys, strict=True)]
    todo = [j for j in jobs if not j.lib.exists() and str(j.lib) not in _FAILED]
    if todo and not cached_only and cc is not None:
        with ThreadPoolExecutor(max_workers=max(1, min(int(workers), len(todo)))) as pool:
            list(pool.map(lambda j: _compile(j, cc), todo))
        for j in todo:
            if j.error is not None:
                _FAILED.add(str(j.lib))
                _warn_once(f"compile:{j.lib}",
                           f"compiling {j.fn.name()} failed ({j.error}); compilation of this "
                           "function is switched off for this process: CasADi's virtual "
                           "machine runs it", stacklevel=3)
        if persistent:
            prune_cache(folder)
    for j in jobs:
        _mark_used(j.lib)
    return [ca.external(j.fn.name(), str(j.lib)) if j.lib.exists() else None for j in jobs]


def compiled_function(fn: ca.Function, *, key: str | None = None,
                      cached_only: bool = False) -> ca.Function | None:
    """Generate ``fn`` as C, compile it and load it (``casadi.external``).

    The shared library is kept in :func:`cache_dir` under a hash of ``key`` (or, without
    one, of the C source), the flags and the versions, so a second process (or
    integrator) with the same function loads it without compiling. ``cached_only``: return
    None instead of compiling when it is not cached. Returns None (with a warning, once)
    if compilation fails. See :func:`compile_functions`.
    """
    return compile_functions([fn], keys=[key], cached_only=cached_only, workers=1)[0]


@lru_cache(maxsize=32)
def code_digest(*modules: str) -> str:
    """SHA-256 of Python sources: the named modules' files, or the whole package.

    ``modules`` are module names of this package (e.g. ``"musclefinger.ocp.assembly"``);
    none: every module of the package (path and bytes). Part of every
    :func:`definition_key`. Computed once per process and set of modules.
    """
    root = Path(__file__).resolve().parent
    if modules:
        files = sorted(root.joinpath(*m.split(".")[1:]).with_suffix(".py") for m in modules)
    else:
        files = sorted(root.rglob("*.py"))
    h = hashlib.sha256()
    for f in files:
        h.update(f.relative_to(root).as_posix().encode())
        h.update(b"\0")
        h.update(f.read_bytes())
        h.update(b"\0")
    return h.hexdigest()


def definition_key(kind: str, *parts: str | bytes | float | int,
                   code: tuple[str, ...] = ()) -> str:
    """A key for a function from what defines it: ``kind``, the ``parts``, the code.

    ``parts`` must determine the function completely together with the code that builds
    it from them: the modules named in ``code`` (module names of this package; default:
    the whole package). E.g. the serialised small functions a big one is built from, its
    options, and the module that differentiates them. This module and CasADi's version
    are always part of the key.
    """
    digest = code_digest(*sorted({*code, __name__})) if code else code_digest()
    h = hashlib.sha256(f"{kind}\n{ca.__version__}\n{digest}\n".encode())
    for part in parts:
        data = part if isinstance(part, bytes) else repr(part).encode() \
            if not isinstance(part, str) else part.encode()
        h.update(len(data).to_bytes(8, "little"))
        h.update(data)
    return h.hexdigest()


def load_compiled(name: str, key: str) -> ca.Function | None:
    """The cached library of the function ``name`` compiled under ``key``, or None.

    The function itself is not needed (nor built): the library's path follows from the
    name and the key as in :func:`compile_functions`. None without a compiler, without a
    disk cache, or when it is not cached.
    """
    folder, cc = cache_dir(), compiler()
    if folder is None or cc is None:
        return None
    lib = _library(name, key, None, folder, cc)
    if str(lib) in _FAILED or not lib.exists():
        return None
    _mark_used(lib)
    try:
        return ca.external(name, str(lib))
    except RuntimeError:  # a truncated or foreign file: compile again
        return None


def cached_function(name: str, key: str, build) -> ca.Function:
    """``build()`` (a :class:`casadi.Function`), kept serialised in the disk cache.

    A later call with the same ``name`` and ``key`` loads it instead of building it (for
    the virtual machine: no compiler is involved). Without a disk cache, or if the cache
    cannot be written, the function is built and returned as it is.
    """
    folder = cache_dir()
    path = None
    if folder is not None:
        digest = hashlib.sha256(f"serial:{key}\n{_version()}".encode()).hexdigest()
        path = folder / f"{name}_{digest[:_HASH_DIGITS]}{_SERIAL_SUFFIX}"
        if path.exists():
            try:
                fn = ca.Function.load(str(path))
                _mark_used(path)
                return fn
            except RuntimeError:  # truncated or from another CasADi: build it again
                pass
    fn = build()
    if path is not None:
        try:
            # atomic: other processes never load a partial file
            with atomic_path(path, prefix=f".{name}-", suffix=_SERIAL_SUFFIX) as tmp:
                fn.save(str(tmp))
            prune_cache(folder)
        except (OSError, RuntimeError) as exc:
            _warn_once(f"serial:{folder}", f"could not cache {name} in {folder}: {exc}")
    return fn
