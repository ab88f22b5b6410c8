"""Sweeps: many solves of one problem file, run on Dask distributed, resumable.

One job: turn a problem file and a set of variations of its fields into tasks, run them on
a Dask cluster (a local cluster of processes, one thread each, or an existing scheduler by
address) and collect one row per task into one table.

A task is a small dict of *overrides* of the problem file's data, by dotted key:

* a field of the file: ``horizon.nodes``, ``horizon.dt_s``, ``objective.forces`` (one
  weight), ``objective`` (the whole table, e.g. ``{stress = 1.0}``), ``guess.kind``,
  ``target.0.box_m.x`` (an element of an array of tables by its index), ``solver.tol``;
* a scale of a Hill parameter of the muscle set the file names (``[model] muscles``):
  ``muscles.scale.f_im_n`` (every muscle) or ``muscles.MFDP.scale.f_im_n`` (one muscle);
  the scaled set is written once, content-addressed, under ``OUT/muscles/``.

Every task is validated in the client before anything is submitted (a misspelt key or a
value out of range is a :class:`~musclefinger.errors.ProblemFileError` naming the key), then
the worker builds the :class:`~musclefinger.ocp.problem.Problem` again from the problem
file's text and the dict, solves it (:func:`~musclefinger.runs.run_problem`), and writes
its folder ``OUT/tasks/<id>/`` atomically: everything is written into a temporary folder
that is renamed when complete. ``<id>`` is a hash of the problem file's text and the
overrides, so a rerun (after an interruption, or with a grid extended) skips every task
whose folder exists and solves the rest. A solve that fails (IPOPT's status, a failed
verification, an error while building or simulating the guess) is a row with its status
and ``success = False``, never lost.

The table ``OUT/sweep.csv`` (written atomically, after every finished task and at the end)
has a row per task: its id and inputs (a column ``in.<key>`` per override key), the status and
success, iterations, times, the objective and its terms (``term.<name>``), the
verification numbers and the fingertip-path measures of the solution (spiral fits [mm],
path length [mm], final position [m]). CSV only: Parquet would add pyarrow (about 100 MB)
for tables of some thousand rows that any reader loads from CSV in milliseconds.

Why Dask distributed: it starts a local cluster in about a second, costs a few ms per task
and runs the same code on a Slurm cluster through ``dask-jobqueue`` (see the README). It is
an optional dependency (``pip install 'musclefinger[sweep]'``).
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import itertools
import json
import math
import os
import platform
import shutil
import sys
import time
import traceback
import uuid
from collections.abc import Callable, Iterable, Mapping, Sequence
from copy import deepcopy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .checks import check_output_dir
from .errors import (
    MissingDependencyError,
    MuscleFingerError,
    ProblemFileError,
    SweepError,
    closest,
)
from .fileio import atomic_replace, atomic_write_json, atomic_write_text, parse_toml
from .muscles.hill import HillParameters
from .muscles.io import read_muscle_file, save_muscles
from .ocp.problem_file import (
    muscle_set_file,
    parse_problem_data,
    problem_from_data,
    resolve_problem_path,
)
from .runs import run_problem

__all__ = ["sweep", "SweepResult", "SweepTask", "parse_grid", "parse_grid_values",
           "read_task_list", "expand_tasks", "build_task_problem", "run_task", "task_id",
           "TASKS_DIR", "TABLE_NAME", "THREAD_ENV", "INPUT_PREFIX"]

#: Folder of the task folders under the sweep's output folder.
TASKS_DIR = "tasks"
#: The sweep's table under its output folder.
TABLE_NAME = "sweep.csv"
#: Environment of a worker process: one thread for OpenMP and the BLAS libraries (each
#: worker runs one single-threaded IPOPT/MUMPS solve at a time).
THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
              "BLIS_NUM_THREADS": "1", "VECLIB_MAXIMUM_THREADS": "1",
              "NUMEXPR_NUM_THREADS": "1"}

_MUSCLE_PREFIX = "muscles."
#: Prefix of the input columns of the table: ``in.horizon.nodes``, ``in.objective``.
INPUT_PREFIX = "in."
_ROW_FILE = "row.json"
_TASK_FILE = "task.json"


# --------------------------------------------------------------------------------------
# grids and task lists
# --------------------------------------------------------------------------------------
def _split_top_level(text: str) -> list[str]:
    """Split at commas outside brackets, braces and quotes."""
    parts, depth, quote, cur = [], 0, "", []
    for c in text:
        if quote:
            quote = "" if c == quote else quote
        elif c in "\"'":
            quote = c
        elif c in "[{":
            depth += 1
        elif c in "]}":
            depth -= 1
        elif c == "," and depth == 0:
            parts.append("".join(cur))
            cur = []
            continue
        cur.append(c)
    parts.append("".join(cur))
    return [p.strip() for p in parts]


def _toml_value(text: str) -> Any:
    """A TOML value (number, boolean, array, inline table, quoted string), else the text."""
    try:
        return parse_toml(f"v = {text}", SweepError, what="grid value")["v"]
    except SweepError:
        return text


def parse_grid_values(text: str) -> list[Any]:
    """``"V1,V2,..."`` as values: each a TOML value (``51``, ``1e-3``, ``true``,
    ``[0.07, 0.076]``, ``{stress = 1.0}``) or else a bare string; commas inside brackets and
    braces do not split."""
    values = [_toml_value(p) for p in _split_top_level(text)]
    if any(v == "" for v in values):
        raise ProblemFileError("a grid value is empty", field="--grid", value=text,
                               valid="KEY=V1,V2,... with no empty value")
    return values


def parse_grid(specs: Iterable[str]) -> dict[str, list[Any]]:
    """``["KEY=V1,V2", ...]`` (the ``--grid`` options) as ``{key: [values]}``."""
    grid: dict[str, list[Any]] = {}
    for spec in specs:
        key, sep, values = str(spec).partition("=")
        key = key.strip()
        if not sep or not key or not values.strip():
            raise ProblemFileError("a grid is KEY=V1,V2,...", field="--grid", value=spec,
                                   valid="e.g. horizon.nodes=51,101 or objective.forces=1,0.1")
        if key in grid:
            raise ProblemFileError("the key is given twice", field="--grid", value=key,
                                   valid="each key once (list all its values in one --grid)")
        grid[key] = parse_grid_values(values)
    return grid


def read_task_list(path: str | os.PathLike) -> list[dict[str, Any]]:
    """Tasks from a file: JSON (a list of ``{key: value}`` objects) or CSV (a header of keys,
    a row per task, each cell a TOML value or a bare string; empty cells are left out)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ProblemFileError(f"cannot read the task list: {exc}", file=p,
                               valid="a readable UTF-8 .json or .csv file") from exc
    if p.suffix.lower() == ".json":
        try:
            tasks = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ProblemFileError(f"malformed JSON: {exc.msg}", file=p,
                                   element=f"line {exc.lineno}, column {exc.colno}") from exc
        if not isinstance(tasks, list) or not all(isinstance(t, dict) for t in tasks):
            raise ProblemFileError("a task list is a JSON list of objects", file=p,
                                   value=type(tasks).__name__,
                                   valid='[{"horizon.nodes": 51}, ...]')
        return [dict(t) for t in tasks]
    if p.suffix.lower() == ".csv":
        rows = list(csv.DictReader(io.StringIO(text)))
        return [{k.strip(): _toml_value(v.strip()) for k, v in r.items()
                 if k is not None and v is not None and v.strip() != ""} for r in rows]
    raise ProblemFileError("a task list is a .json or .csv file", file=p, value=p.suffix,
                           valid=".json or .csv")


def expand_tasks(grid: Mapping[str, Sequence[Any]] | None = None,
                 tasks: Sequence[Mapping[str, Any]] | None = None) -> list[dict[str, Any]]:
    """The tasks: the cartesian product of the grid (keys in their order), times each task
    of the list (a list alone: its tasks; neither: the problem as it is, one task)."""
    grid = dict(grid or {})
    for k, vals in grid.items():
        if isinstance(vals, (str, bytes)) or not isinstance(vals, Sequence) or not vals:
            raise ProblemFileError("a grid key needs a list of values", field=f"grid.{k}",
                                   value=vals, valid="a non-empty list")
    combos = [dict(zip(grid, c, strict=True)) for c in itertools.product(*grid.values())]
    base = [dict(t) for t in tasks] if tasks else [{}]
    out = []
    for t in base:
        for c in combos:
            clash = set(t) & set(c)
            if clash:
                raise ProblemFileError("a key is both in the grid and in the task list",
                                       field="grid", value=sorted(clash),
                                       valid="each key in one of them")
            out.append({**t, **c})
    return out


def task_id(problem_text: str, overrides: Mapping[str, Any]) -> str:
    """A task's id: a hash of the problem file's text and its overrides (12 hex digits)."""
    blob = json.dumps({"problem": problem_text, "overrides": overrides}, sort_keys=True,
                      default=str)
    return hashlib.sha256(blob.encode("utf-8")).hexdigest()[:12]


# --------------------------------------------------------------------------------------
# a task's problem
# --------------------------------------------------------------------------------------
def _set_dotted(doc: dict, key: str, value: Any, source: Path | None) -> None:
    parts = key.split(".")
    if any(not p for p in parts):
        raise ProblemFileError("an override key is a dotted path", file=source, field=key,
                               value=value, valid="e.g. horizon.nodes or target.0.box_m.x")
    node: Any = doc
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise ProblemFileError("no such element of the array", file=source, field=key,
                                       value=part, valid=f"an index 0 .. {len(node) - 1} "
                                       f"of {'.'.join(parts[:i])}")
            part = int(part)  # type: ignore[assignment]
            if last:
                node[part] = value
            else:
                node = node[part]
            continue
        if not isinstance(node, dict):
            raise ProblemFileError("the key goes below a value", file=source, field=key,
                                   value=value, valid=f"{'.'.join(parts[:i])} is not a table")
        if last:
            node[part] = value
        else:
            if part not in node:
                node[part] = {}
            node = node[part]


def _split_overrides(overrides: Mapping[str, Any]) -> tuple[dict, dict]:
    """(problem-file overrides, muscle scales ``{(muscle or None, parameter): factor}``)."""
    fields_, scales = {}, {}
    for k, v in overrides.items():
        if not isinstance(k, str) or not k:
            raise ProblemFileError("an override key is a non-empty string", field="overrides",
                                   value=k, valid="a dotted key")
        if k.startswith(_MUSCLE_PREFIX):
            parts = k.split(".")
            if len(parts) == 3 and parts[1] == "scale":
                target = (None, parts[2])
            elif len(parts) == 4 and parts[2] == "scale":
                target = (parts[1], parts[3])
            else:
                raise ProblemFileError("a muscle override is a scale of a Hill parameter",
                                       field=k, value=v, valid="muscles.scale.PARAM or "
                                       "muscles.MUSCLE.scale.PARAM, e.g. muscles.scale.f_im_n")
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v <= 0:
                raise ProblemFileError("a scale is a positive number", field=k, value=v,
                                       valid="> 0, e.g. 0.8")
            scales[target] = float(v)
        else:
            fields_[k] = v
    return fields_, scales


def _scaled_muscles(muscle_file: Path, scales: Mapping[tuple, float], source: Path | None):
    """The muscles of a set with Hill parameters scaled (validated by HillParameters)."""
    muscles = read_muscle_file(muscle_file)
    names = [m.name for m in muscles]
    params = {f.name for f in dataclasses.fields(HillParameters)}
    for (muscle, param), _ in scales.items():
        key = f"muscles.{muscle + '.' if muscle else ''}scale.{param}"
        if param not in params:
            hint = closest(param, params)
            raise ProblemFileError("not a Hill parameter", file=source, field=key, value=param,
                                   valid=", ".join(sorted(params)),
                                   hint=f"did you mean {hint!r}?" if hint else None)
        if muscle is not None and muscle not in names:
            hint = closest(muscle, names)
            raise ProblemFileError("the muscle set has no such muscle", file=source, field=key,
                                   value=muscle, valid=", ".join(names),
                                   hint=f"did you mean {hint!r}?" if hint else None)
    out = []
    for m in muscles:
        changes = {}
        for (muscle, param), factor in scales.items():
            if muscle is None or muscle == m.name:
                changes[param] = changes.get(param, getattr(m.hill, param)) * factor
        if changes:
            try:
                m = dataclasses.replace(m, hill=dataclasses.replace(m.hill, **changes))
            except MuscleFingerError as exc:
                raise ProblemFileError(f"the scaled muscle is invalid: {exc.message}",
                                       file=source, field=f"muscles.{m.name}.{exc.field}",
                                       value=exc.value, valid=exc.valid) from exc
        out.append(m)
    return out


def build_task_problem(problem_text: str, source: str | os.PathLike | None,
                       overrides: Mapping[str, Any], muscle_dir: str | os.PathLike | None = None):
    """The :class:`~musclefinger.ocp.problem.Problem` of a task: the problem file's text
    with the overrides applied.

    ``muscle_dir``: where a scaled muscle set is written (content-addressed); None only
    validates the scales (the problem then names the unscaled set).
    """
    src = None if source is None else Path(source)
    doc = deepcopy(parse_problem_data(problem_text, src))
    plain, scales = _split_overrides(overrides)
    for k, v in plain.items():
        _set_dotted(doc, k, deepcopy(v), src)
    if scales:
        model = doc.get("model", {})
        name = model.get("muscles") if isinstance(model, dict) else None
        path = muscle_set_file(name, src)
        if path is None:
            raise ProblemFileError("muscle scales need the problem's muscle set file",
                                   file=src, field="model.muscles", value=name,
                                   valid="a bundled muscle set or an existing muscle TOML")
        muscles = _scaled_muscles(path, scales, src)
        if muscle_dir is not None:
            digest = hashlib.sha256(json.dumps(
                [str(path), sorted((str(k), v) for k, v in scales.items())]).encode()
            ).hexdigest()[:12]
            target = Path(muscle_dir) / f"{path.stem}-{digest}.toml"
            if not target.exists():
                target.parent.mkdir(parents=True, exist_ok=True)
                save_muscles(muscles, target, header=f"{path.name} with Hill parameters "
                             f"scaled: {dict((str(k), v) for k, v in scales.items())}")
            doc["model"]["muscles"] = str(target.resolve())
    return problem_from_data(doc, src)


# --------------------------------------------------------------------------------------
# a task in the worker
# --------------------------------------------------------------------------------------
def _number(v: Any) -> Any:
    if isinstance(v, (bool, str)) or v is None:
        return v
    if isinstance(v, int) or (hasattr(v, "dtype") and getattr(v.dtype, "kind", "") in "iu"):
        return int(v)
    try:
        x = float(v)
    except (TypeError, ValueError):
        return str(v)
    return x if math.isfinite(x) else None


def _summary_row(summary: Mapping[str, Any], traj) -> dict[str, Any]:
    """The numbers of a solve that go into its row."""
    row: dict[str, Any] = {}
    for k in ("status", "success", "iterations", "restoration_iterations", "wall_time_s",
              "build_time_s", "verify_time_s", "objective", "initial_objective"):
        row[k] = _number(summary.get(k))
    for k, v in (summary.get("objective_terms") or {}).items():
        row[f"term.{k}"] = _number(v)
    skip = {"objective_terms", "objective_weights", "solver_phases", "files", "spiral",
            "spiral_fit", "target", "target_box", "fingertip_final", "actuated_dofs",
            "model_identity", "problem", "model", "muscles", "function_time_s"}
    for k, v in summary.items():
        if k in row or k in skip or k.startswith("term."):
            continue
        if isinstance(v, (bool, int, float, str)) or v is None:
            row[k] = _number(v)
    tip = getattr(traj, "fingertip_m", None)
    if tip is not None and len(tip):
        tip = np.asarray(tip, dtype=float)
        row["fingertip_path_mm"] = float(np.sum(np.linalg.norm(np.diff(tip, axis=0), axis=1))
                                         * 1e3)
        for i, c in enumerate("xyz"):
            row[f"fingertip_final_{c}_m"] = float(tip[-1, i])
    return row


def _env_threads() -> None:
    for k, v in THREAD_ENV.items():
        os.environ.setdefault(k, v)


def run_task(problem_text: str, source: str | None, overrides: Mapping[str, Any],
             out_dir: str, tid: str, *, html: bool = False, plots: bool = False) -> dict:
    """Solve one task and write its folder ``out_dir/tasks/<tid>`` atomically; its row.

    Runs in a worker. Every failure of the solve is a row (``success`` False, ``status``
    and ``message`` saying what happened); the folder holds ``task.json``, ``row.json`` and
    the result files of :func:`~musclefinger.runs.write_solution`.
    """
    _env_threads()
    t0 = time.perf_counter()
    out = Path(out_dir)
    final = out / TASKS_DIR / tid
    tmp = out / TASKS_DIR / f".tmp-{tid}-{os.getpid()}-{uuid.uuid4().hex[:6]}"
    tmp.mkdir(parents=True)
    row: dict[str, Any] = {"task": tid, **_input_cells(overrides)}
    try:
        problem = build_task_problem(problem_text, source, overrides, out / "muscles")
        sol, summary = run_problem(problem, tmp, html=html, plots=plots)
        row.update(_summary_row(summary, sol.trajectory))
        row["message"] = "" if sol.success else (
            "the solver did not converge" if not sol.report.solved
            else "the verification failed")
    except MuscleFingerError as exc:
        row.update(status=f"error: {type(exc).__name__}", success=False, message=str(exc))
    except Exception as exc:  # noqa: BLE001 - a bug, but its row is kept with its traceback
        row.update(status=f"crashed: {type(exc).__name__}", success=False, message=str(exc))
        atomic_write_text(tmp / "traceback.txt", traceback.format_exc())
    row["task_time_s"] = time.perf_counter() - t0
    row["worker"] = f"{platform.node()}:{os.getpid()}"
    atomic_write_json(tmp / _TASK_FILE, {"task": tid, "overrides": dict(overrides),
                                         "problem_source": source})
    atomic_write_json(tmp / _ROW_FILE, row)
    try:
        atomic_replace(tmp, final)  # the folder appears complete or not at all
    except OSError:  # the task finished elsewhere meanwhile (same id, same result)
        shutil.rmtree(tmp, ignore_errors=True)
    return row


def _cell(v: Any) -> Any:
    """An input value as a table cell (lists and tables as compact JSON)."""
    if isinstance(v, (list, tuple, dict)):
        return json.dumps(v, separators=(",", ":"))
    return v


def _input_cells(overrides: Mapping[str, Any]) -> dict[str, Any]:
    """The inputs of a row: ``in.<key>`` per override (apart from the outputs' names)."""
    return {f"{INPUT_PREFIX}{k}": _cell(v) for k, v in overrides.items()}


# --------------------------------------------------------------------------------------
# the sweep
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SweepTask:
    """One task: its id and overrides."""

    id: str
    overrides: Mapping[str, Any]


@dataclass
class SweepResult:
    """The outcome of :func:`sweep`.

    Attributes
    ----------
    out:
        The sweep's folder; ``table``: its CSV.
    rows:
        A row per task, in task order (finished before and now).
    ran, skipped:
        Ids of the tasks solved by this call, and of those found finished.
    elapsed_s:
        Wall time of the call [s].
    """

    out: Path
    table: Path
    rows: list[dict[str, Any]] = field(default_factory=list)
    ran: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    elapsed_s: float = 0.0

    @property
    def failed(self) -> list[str]:
        """Ids of the tasks whose row says ``success`` False."""
        return [r["task"] for r in self.rows if not r.get("success")]


def _read_row(folder: Path) -> dict | None:
    try:
        return json.loads((folder / _ROW_FILE).read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return None


def _write_table(path: Path, rows: list[dict[str, Any]], inputs: list[str]) -> None:
    first = ["task", *inputs, "status", "success", "message", "iterations", "objective"]
    cols = list(dict.fromkeys(first))
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in cols})
    atomic_write_text(path, buf.getvalue())


def _progress_line(done: int, total: int, row: Mapping[str, Any], t0: float) -> str:
    el = time.perf_counter() - t0
    rate = done / el * 60 if el > 0 else float("nan")
    return (f"[{done}/{total}] {row.get('task')} {row.get('status')} "
            f"({row.get('task_time_s', float('nan')):.1f} s)  {el:.0f} s elapsed, "
            f"{rate:.1f} tasks/min")


def _client(workers: int | None, scheduler: str | None):
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:
        raise MissingDependencyError(
            "sweeps run on Dask distributed, which is not installed",
            valid="pip install 'musclefinger[sweep]' (dask and distributed)") from exc
    if scheduler is not None:
        try:
            return Client(scheduler, timeout="20s"), None
        except (OSError, TimeoutError) as exc:
            raise SweepError(f"cannot reach the Dask scheduler: {exc}", field="scheduler",
                             value=scheduler, valid="the address of a running scheduler, "
                             "e.g. tcp://host:8786") from exc
    n = workers if workers is not None else max(1, min(os.cpu_count() or 1, 2))
    # the scheduler's HTTP server (health, metrics; no dashboard without bokeh) on a free
    # local port: a fixed one would clash with any other cluster on the machine
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           dashboard_address="127.0.0.1:0", env=dict(THREAD_ENV),
                           silence_logs=40)
    return Client(cluster), cluster


def sweep(problem: str | os.PathLike, out: str | os.PathLike, *,
          grid: Mapping[str, Sequence[Any]] | None = None,
          tasks: Sequence[Mapping[str, Any]] | str | os.PathLike | None = None,
          workers: int | None = None, scheduler: str | None = None, html: bool = False,
          plots: bool = False, retry_failed: bool = False, progress: bool = True,
          on_result: Callable[[dict], None] | None = None) -> SweepResult:
    """Run every variation of a problem file on Dask distributed; a row per task.

    Parameters
    ----------
    problem:
        A problem file or a bundled problem name (``"grasp"``).
    out:
        The sweep's folder: ``tasks/<id>/`` per task, ``sweep.csv``, ``sweep.json``.
    grid:
        ``{dotted key: [values]}``, run as the cartesian product (see the module's
        docstring for the keys).
    tasks:
        A list of override dicts (or a .json/.csv file of them), each combined with the
        grid.
    workers:
        Worker processes of the local cluster (one thread each; default: up to 2, the
        cores). Ignored with ``scheduler``.
    scheduler:
        The address of a running Dask scheduler (``tcp://host:8786``): its workers run the
        tasks (they need musclefinger installed and this folder on a shared file system).
    html, plots:
        Write each task's animation.html and figures (off: they cost more than a small
        solve).
    retry_failed:
        Solve again the tasks whose earlier row says ``success`` False.
    progress:
        Print a line per finished task on stderr.
    on_result:
        Called in the client with each new row as it arrives.
    """
    t0 = time.perf_counter()
    path = resolve_problem_path(problem)
    text = path.read_text(encoding="utf-8")
    out = check_output_dir(out, "out")
    if tasks is not None and isinstance(tasks, (str, os.PathLike)):
        tasks = read_task_list(tasks)
    overrides = expand_tasks(grid, tasks)
    seen, todo = set(), []
    for ov in overrides:  # validate every task before any work
        build_task_problem(text, path, ov, None)
        tid = task_id(text, ov)
        if tid not in seen:
            seen.add(tid)
            todo.append(SweepTask(tid, ov))
    inputs = list(dict.fromkeys(k for t in todo for k in _input_cells(t.overrides)))
    (out / TASKS_DIR).mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / "sweep.json", {"problem": str(path), "grid": dict(grid or {}),
                                           "tasks": [dict(id=t.id, overrides=t.overrides)
                                                     for t in todo]})
    result = SweepResult(out=out, table=out / TABLE_NAME)
    rows: dict[str, dict] = {}
    pending = []
    for t in todo:
        row = _read_row(out / TASKS_DIR / t.id)
        if row is not None and (row.get("success") or not retry_failed):
            rows[t.id] = {**row, **_input_cells(t.overrides)}
            result.skipped.append(t.id)
        else:
            if row is not None:
                shutil.rmtree(out / TASKS_DIR / t.id, ignore_errors=True)
            pending.append(t)

    def table() -> None:
        result.rows = [rows[t.id] for t in todo if t.id in rows]
        _write_table(result.table, result.rows, inputs)

    if progress:
        print(f"sweep: {len(todo)} tasks, {len(result.skipped)} finished before, "
              f"{len(pending)} to run", file=sys.stderr, flush=True)
    if pending:
        client, cluster = _client(workers, scheduler)
        try:
            from distributed import as_completed

            futures = [client.submit(run_task, text, str(path), dict(t.overrides), str(out),
                                     t.id, html=html, plots=plots, pure=False,
                                     key=f"musclefinger-task-{t.id}-{uuid.uuid4().hex[:6]}")
                       for t in pending]
            for k, fut in enumerate(as_completed(futures), 1):
                try:
                    row = fut.result()
                except Exception as exc:  # noqa: BLE001 - the worker died (no folder
                    # written, so a rerun solves the task again)
                    tid = pending[futures.index(fut)].id
                    row = {"task": tid, **_input_cells(pending[futures.index(fut)].overrides),
                           "status": f"lost: {type(exc).__name__}", "success": False,
                           "message": str(exc)}
                rows[row["task"]] = row
                result.ran.append(row["task"])
                table()
                if progress:
                    print(_progress_line(k, len(pending), row, t0), file=sys.stderr,
                          flush=True)
                if on_result is not None:
                    on_result(row)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    table()
    result.elapsed_s = time.perf_counter() - t0
    if progress:
        print(f"sweep: {len(result.rows)} rows ({len(result.failed)} failed) in "
              f"{result.table}", file=sys.stderr, flush=True)
    return result
