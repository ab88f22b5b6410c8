"""Sweeps on Dask distributed (musclefinger.batch): folders, rows, resume, failures, a
scheduler in separate processes.

The tasks are the torque-driven cart-pole swing-up at few nodes, uncompiled (about 0.3 s a
solve); each row is checked against its own folder's summary and, for one task, against a
direct solve of the same problem without Dask.
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("distributed")

import musclefinger as mf  # noqa: E402
from musclefinger import batch  # noqa: E402
from musclefinger.errors import ProblemFileError  # noqa: E402
from musclefinger.ocp.problem_file import bundled_problem_path, load_problem  # noqa: E402

DASK = Path(sys.executable).with_name("dask")


def _cartpole(tmp_path: Path, nodes: int = 41, dt: float = 0.05) -> Path:
    text = bundled_problem_path("cartpole_swingup").read_text(encoding="utf-8")
    lines = []
    for line in text.splitlines():
        if line.startswith("nodes ="):
            line = f"nodes = {nodes}"
        elif line.startswith("dt_s ="):
            line = f"dt_s = {dt}"
        elif line.startswith("[solver]"):
            line = "[solver]\ncompile = false"
        lines.append(line)
    path = tmp_path / "cartpole.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    assert load_problem(path).solver.compile is False
    return path


def _rows(table: Path) -> list[dict]:
    with table.open(encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _folders(out: Path) -> list[Path]:
    return sorted(p for p in (out / batch.TASKS_DIR).iterdir() if not p.name.startswith("."))


def test_grid_values_parse_as_toml():
    grid = batch.parse_grid(["horizon.nodes=41,51", "target.0.box_m.x=[0.07,0.076],[0.06,0.066]",
                             "objective={forces=1.0,activations=0.01},{stress=1.0}",
                             "guess.kind=forward,interpolate"])
    assert grid["horizon.nodes"] == [41, 51]
    assert grid["target.0.box_m.x"] == [[0.07, 0.076], [0.06, 0.066]]
    assert grid["objective"] == [{"forces": 1.0, "activations": 0.01}, {"stress": 1.0}]
    assert grid["guess.kind"] == ["forward", "interpolate"]
    assert len(batch.expand_tasks(grid)) == 16
    with pytest.raises(ProblemFileError, match="KEY=V1"):
        batch.parse_grid(["horizon.nodes"])
    with pytest.raises(ProblemFileError, match="empty"):
        batch.parse_grid(["horizon.nodes=41,,51"])


def test_overrides_are_validated_and_applied(tmp_path):
    path = bundled_problem_path("grasp")
    text = path.read_text(encoding="utf-8")
    p = batch.build_task_problem(text, path, {"target.0.box_m.x": [0.06, 0.066],
                                              "objective": {"stress": 1.0},
                                              "muscles.scale.f_im_n": 1.5,
                                              "muscles.MED.scale.pcsa_m2": 2.0}, tmp_path)
    assert p.terms_of(mf.FrameTarget)[0].lower_m == (0.06, -0.046)
    assert p.objective == {"stress": 1.0}
    base = {m.name: m.hill for m in mf.muscles.read_muscle_file(
        mf.model.bundled_path("finger", "_muscles.toml"))}
    scaled = {m.name: m.hill for m in mf.muscles.read_muscle_file(p.muscles)}
    for name, hill in base.items():
        assert scaled[name].f_im_n == pytest.approx(1.5 * hill.f_im_n, rel=1e-15)
        factor = 2.0 if name == "MED" else 1.0
        assert scaled[name].pcsa_m2 == pytest.approx(factor * hill.pcsa_m2, rel=1e-15)
        assert scaled[name].l_m_m == hill.l_m_m
    for bad, field in (({"horizon.nodez": 51}, "horizon.nodez"),
                       ({"target.2.box_m.x": [0.0, 1.0]}, "target.2.box_m.x"),
                       ({"muscles.scale.f_imn": 2.0}, "muscles.scale.f_imn"),
                       ({"muscles.XYZ.scale.f_im_n": 2.0}, "muscles.XYZ.scale.f_im_n"),
                       ({"muscles.scale.f_im_n": -1.0}, "muscles.scale.f_im_n"),
                       ({"horizon.nodes": 2}, "horizon.nodes")):
        with pytest.raises(ProblemFileError) as exc:
            batch.build_task_problem(text, path, bad, None)
        assert exc.value.field == field


def test_sweep_2x2_on_two_local_workers(tmp_path):
    problem = _cartpole(tmp_path)
    out = tmp_path / "out"
    res = batch.sweep(problem, out, grid={"horizon.nodes": [41, 51],
                                       "objective": [{"torques": 1.0}, {"torques": 2.0}]},
                   workers=2, progress=False)
    folders = _folders(out)
    assert len(folders) == 4 and len(res.ran) == 4 and not res.skipped
    rows = _rows(res.table)
    assert len(rows) == 4
    key = {(int(r["in.horizon.nodes"]), json.loads(r["in.objective"])["torques"]): r
           for r in rows}
    assert set(key) == {(41, 1.0), (41, 2.0), (51, 1.0), (51, 2.0)}
    workers = set()
    for (nodes, weight), r in key.items():
        folder = out / batch.TASKS_DIR / r["task"]
        summary = json.loads((folder / "summary.json").read_text())
        solved = load_problem(folder / "problem.toml")
        # the row is the folder's solve, of the problem the row's inputs describe
        assert solved.horizon.nodes == nodes and solved.objective == {"torques": weight}
        assert r["status"] == summary["status"] == "Solve_Succeeded"
        assert float(r["objective"]) == summary["objective"]
        assert int(r["iterations"]) == summary["iterations"]
        workers.add(r["worker"])
    assert len(workers) == 2  # both worker processes solved tasks
    # a doubled weight doubles the optimal objective (the same minimiser)
    for nodes in (41, 51):
        assert float(key[nodes, 2.0]["objective"]) == pytest.approx(
            2 * float(key[nodes, 1.0]["objective"]), rel=1e-6)
    # one task against a direct solve of the same problem, without Dask
    p = load_problem(problem)
    sol = mf.solve_problem(p.replace(horizon=mf.Horizon(51, p.horizon.dt_s)))
    assert sol.status == key[51, 1.0]["status"]
    assert float(key[51, 1.0]["objective"]) == pytest.approx(sol.objective, rel=1e-9)


def test_failed_solve_is_a_row(tmp_path):
    problem = _cartpole(tmp_path)
    # the cart's travel is +-2 m (URDF): a final cart position at 5 m is infeasible
    res = batch.sweep(problem, tmp_path / "out",
                   grid={"final.configuration": [[0.0, math.pi], [5.0, math.pi]]},
                   workers=1, progress=False)
    rows = {json.loads(r["in.final.configuration"])[0]: r for r in _rows(res.table)}
    assert rows[0.0]["success"] == "True" and rows[0.0]["status"] == "Solve_Succeeded"
    assert rows[5.0]["success"] == "False"
    assert rows[5.0]["status"] != "Solve_Succeeded" and rows[5.0]["message"]
    assert res.failed == [rows[5.0]["task"]]
    # a rerun keeps the failed row (it is finished) unless asked to retry it
    again = batch.sweep(problem, tmp_path / "out",
                     grid={"final.configuration": [[0.0, math.pi], [5.0, math.pi]]},
                     workers=1, progress=False)
    assert not again.ran and len(again.rows) == 2


@pytest.mark.slow
def test_killed_sweep_resumes_without_redoing(tmp_path):
    problem = _cartpole(tmp_path, nodes=201, dt=0.01)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "musclefinger.cli", "sweep", str(problem),
           "--grid", "horizon.nodes=201,301", "--grid", "torque.0.upper=20.0,15.0",
           "--workers", "1", "--out", str(out), "--quiet"]
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline:
            if (out / batch.TASKS_DIR).is_dir() and _folders(out):
                break
            time.sleep(0.01)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the client, its cluster and worker
        proc.wait()
    first = _folders(out)
    assert 1 <= len(first) < 4
    marks = {p.name: (p / "row.json").stat().st_mtime_ns for p in first}
    res = batch.sweep(problem, out, grid={"horizon.nodes": [201, 301],
                                       "torque.0.upper": [20.0, 15.0]},
                   workers=1, progress=False)
    assert sorted(res.skipped) == sorted(marks)
    assert len(res.ran) == 4 - len(marks)
    assert len(_folders(out)) == 4 and len(_rows(res.table)) == 4
    for name, mtime in marks.items():  # the first results were not solved again
        assert (out / batch.TASKS_DIR / name / "row.json").stat().st_mtime_ns == mtime
    assert all(r["success"] == "True" for r in _rows(res.table))


@pytest.mark.slow
@pytest.mark.skipif(not DASK.exists(), reason="the dask command is not installed")
def test_sweep_on_a_separate_scheduler_and_worker(tmp_path):
    problem = _cartpole(tmp_path)
    sched_file = tmp_path / "scheduler.json"
    env = dict(os.environ, OMP_NUM_THREADS="1")
    sched = subprocess.Popen([str(DASK), "scheduler", "--scheduler-file", str(sched_file),
                              "--port", "0", "--no-dashboard", "--host", "127.0.0.1"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    worker = None
    try:
        deadline = time.monotonic() + 60
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        address = json.loads(sched_file.read_text())["address"]
        worker = subprocess.Popen([str(DASK), "worker", address, "--nthreads", "1",
                                   "--no-nanny", "--no-dashboard"],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
        from distributed import Client

        with Client(address, timeout="30s") as c:
            c.wait_for_workers(1, timeout=60)
        res = batch.sweep(problem, tmp_path / "out", grid={"horizon.nodes": [41, 51]},
                       scheduler=address, progress=False)
        rows = _rows(res.table)
        assert len(rows) == 2 and all(r["success"] == "True" for r in rows)
        # solved in the worker process started here, not in a local cluster
        assert {r["worker"].rsplit(":", 1)[1] for r in rows} == {str(worker.pid)}
    finally:
        for p in (worker, sched):
            if p is not None:
                p.terminate()
                try:
                    p.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()


def test_cli_sweep_bad_key_is_one_line(tmp_path):
    problem = _cartpole(tmp_path)
    r = subprocess.run([sys.executable, "-m", "musclefinger.cli", "sweep", str(problem),
                        "--grid", "horizon.nodez=41,51", "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert "horizon.nodez" in r.stderr and "did you mean 'nodes'" in r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "o" / batch.TASKS_DIR).exists()
