"""``musclefinger export``: OpenSim Storage and CSV tables, read back by a reader written
here from the format's definition (and by OpenSim's own where it is installed)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import musclefinger as mf
from musclefinger.commands.export import export_result
from musclefinger.errors import ResultError, UnknownNameError
from musclefinger.ocp import DMOCC
from musclefinger.ocp.grasp import grasp_problem
from musclefinger.ocp.problem import FrameTarget
from musclefinger.runs import write_solution


def read_sto(path: Path) -> tuple[dict[str, str], list[str], np.ndarray]:
    """Header (key=value lines, and ``name``), column labels and data of a .sto file."""
    lines = path.read_text().splitlines()
    end = lines.index("endheader")
    header = {"name": lines[0]}
    for line in lines[1:end]:
        key, _, value = line.partition("=")
        header[key] = value
    labels = lines[end + 1].split("\t")
    data = np.array([[float(x) for x in line.split("\t")] for line in lines[end + 2:]])
    return header, labels, data


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    lines = path.read_text().splitlines()
    return lines[0].split(","), np.array([[float(x) for x in ln.split(",")]
                                          for ln in lines[1:]])


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    finger = mf.load_model("finger")
    muscles = mf.load_muscles(finger, "finger")
    sched = mf.ActivationSchedule.step_response([True, True, False], muscles.hill)
    tr = mf.VariationalIntegrator(finger, muscles, 1e-4, compile=False).run(sched, 0.01)
    folder = tmp_path_factory.mktemp("result")
    tr.save(folder / "trajectory.npz")
    return finger, tr, folder


def test_sto_tables_read_back(result):
    finger, tr, folder = result
    files = export_result(folder, "sto")
    assert [f.name for f in files] == ["trajectory_coordinates.sto", "trajectory_controls.sto",
                                       "trajectory_muscle_states.sto"]
    head, labels, data = read_sto(files[0])
    assert head["name"] == "trajectory_coordinates" and head["version"] == "1"
    assert head["inDegrees"] == "yes"
    assert int(head["nRows"]) == data.shape[0] == tr.t_s.size
    assert int(head["nColumns"]) == data.shape[1] == len(labels)
    assert labels == ["time", "mcp_rx", "mcp_ry", "mcp_rz", "pip", "dip"]
    np.testing.assert_array_equal(data[:, 0], tr.t_s)
    # the ball joint: body-fixed X-Y-Z angles in degrees give back the quaternion
    quat = Rotation.from_euler("XYZ", np.radians(data[:, 1:4])).as_quat()
    sign = np.sign(np.sum(quat * tr.q[:, :4], axis=1))[:, None]
    np.testing.assert_allclose(sign * quat, tr.q[:, :4], rtol=0, atol=1e-12)
    assert np.abs(data[-1, 1:]).max() > 1.0  # degrees, and the finger did flex
    np.testing.assert_allclose(np.radians(data[:, 4:]), tr.q[:, 4:], rtol=1e-15, atol=0)
    head, labels, data = read_sto(files[1])
    assert head["inDegrees"] == "no" and labels == ["time", "MFDP", "MFDS", "MED"]
    np.testing.assert_array_equal(data[:, 1:], tr.activation)
    head, labels, data = read_sto(files[2])
    assert labels[1:5] == ["MFDP.dl_cc_m", "MFDP.v_cc_m_s", "MFDP.l_mtc_m", "MFDP.f_mtc_n"]
    assert int(head["nColumns"]) == 1 + 4 * 3
    np.testing.assert_array_equal(data[:, 4], tr.f_mtc_n[:, 0])
    np.testing.assert_array_equal(data[:, 11], tr.l_mtc_m[:, 2])


def test_csv_equals_sto(result, tmp_path):
    _, tr, folder = result
    sto = export_result(folder, "sto", tmp_path)
    csv = export_result(folder, "csv", tmp_path)
    for a, b in zip(sto, csv, strict=True):
        _, la, da = read_sto(a)
        lb, db = read_csv(b)
        assert la == lb
        np.testing.assert_array_equal(da, db)


def test_cli_export(result, tmp_path):
    _, tr, folder = result
    proc = subprocess.run([sys.executable, "-m", "musclefinger.cli", "export", str(folder),
                           "--format", "csv", "--out", str(tmp_path / "x")],
                          capture_output=True, text=True, check=False, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "x" / "trajectory_controls.csv").is_file()
    bad = subprocess.run([sys.executable, "-m", "musclefinger.cli", "export",
                          str(tmp_path / "none")], capture_output=True, text=True,
                         check=False, timeout=300)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert "result folder not found" in bad.stderr


def test_export_bad_input(result, tmp_path):
    _, _, folder = result
    with pytest.raises(UnknownNameError, match="did you mean 'sto'"):
        export_result(folder, "stp")
    with pytest.raises(ResultError, match="no trajectory"):
        export_result(tmp_path)


_OSIM = """
import json, sys
import opensim
table = opensim.TimeSeriesTable(sys.argv[1])
print(json.dumps({"rows": table.getNumRows(), "labels": list(table.getColumnLabels()),
                  "t_end": table.getIndependentColumn()[table.getNumRows() - 1],
                  "last": [table.getRowAtIndex(table.getNumRows() - 1)[k]
                           for k in range(table.getNumColumns())],
                  "degrees": table.getTableMetaDataAsString("inDegrees")}))
"""


def test_opensim_reads_the_sto(result, tmp_path):
    """OpenSim's own reader, in a process of its own: its Python module links its own
    CasADi, which clashes with the one musclefinger loads."""
    probe = subprocess.run([sys.executable, "-c", "import opensim"], capture_output=True,
                           text=True, check=False, timeout=300)
    if probe.returncode != 0:
        pytest.skip("the opensim package is not importable (optional extra 'opensim')")
    _, tr, folder = result
    files = export_result(folder, "sto", tmp_path)
    proc = subprocess.run([sys.executable, "-c", _OSIM, str(files[0])], capture_output=True,
                          text=True, check=False, timeout=300)
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got["rows"] == tr.t_s.size and got["degrees"] == "yes"
    assert got["labels"] == ["mcp_rx", "mcp_ry", "mcp_rz", "pip", "dip"]
    assert got["t_end"] == pytest.approx(tr.t_s[-1], rel=1e-15)
    _, _, data = read_sto(files[0])
    np.testing.assert_allclose(got["last"], data[-1, 1:], rtol=1e-15, atol=0)


def test_excitations_are_the_controls_and_activations_states(result, tmp_path):
    """With excitations, the controls are the excitations (OpenSim's convention) and the
    activations are states ``<muscle>/activation``; the coordinates do not change."""
    import dataclasses

    _, tr, folder = result
    exc = np.clip(tr.activation + 0.05 * np.sin(np.arange(tr.t_s.size))[:, None], 0.0, 1.0)
    with_exc = dataclasses.replace(tr, excitation=exc)
    src = tmp_path / "src"
    src.mkdir()
    with_exc.save(src / "solution.npz")
    plain = export_result(folder, "sto", tmp_path / "plain")
    files = export_result(src, "sto", tmp_path / "exc")
    assert [f.name for f in files] == ["solution_coordinates.sto", "solution_controls.sto",
                                       "solution_muscle_states.sto"]
    _, lc, dc = read_sto(files[0])
    _, lp, dp = read_sto(plain[0])
    assert lc == lp
    np.testing.assert_array_equal(dc, dp)
    head, labels, data = read_sto(files[1])
    assert head["inDegrees"] == "no" and labels == ["time", "MFDP", "MFDS", "MED"]
    np.testing.assert_array_equal(data[:, 0], tr.t_s)
    np.testing.assert_array_equal(data[:, 1:], exc)
    assert not np.array_equal(data[:, 1:], tr.activation)
    head, labels, data = read_sto(files[2])
    assert labels[1:6] == ["MFDP.dl_cc_m", "MFDP.v_cc_m_s", "MFDP.l_mtc_m", "MFDP.f_mtc_n",
                           "MFDP/activation"]
    assert int(head["nColumns"]) == len(labels) == 1 + 5 * 3
    for k, m in enumerate(("MFDP", "MFDS", "MED")):
        np.testing.assert_array_equal(data[:, labels.index(f"{m}/activation")],
                                      tr.activation[:, k])
        np.testing.assert_array_equal(data[:, labels.index(f"{m}.f_mtc_n")],
                                      tr.f_mtc_n[:, k])
    # the plain export has no activation states
    _, labels, _ = read_sto(plain[2])
    assert not any(lab.endswith("/activation") for lab in labels)
    lb, db = read_csv(export_result(src, "csv", tmp_path / "csv")[1])
    assert lb == ["time", "MFDP", "MFDS", "MED"]
    np.testing.assert_array_equal(db[:, 1:], exc)


def test_solved_excitations_exported(finger, finger_muscles, tmp_path):
    """A small DMOCC solve with activation dynamics, written as ``musclefinger solve``
    writes it: its solution.npz exports the solved excitations as the controls and the
    activations as states, and its muscles.png is drawn."""

    grasp = mf.load_problem("grasp")
    (x0, z0), (x1, z1) = grasp.terms_of(FrameTarget)[0].lower_m, \
        grasp.terms_of(FrameTarget)[0].upper_m
    problem = grasp_problem(activation_dynamics=True, nodes=11,
                            dt_s=grasp.horizon.duration_s / 10,
                            target_box_m=(x0, x1, z0, z1), compile=False, print_level=0)
    sol = DMOCC(finger, finger_muscles, problem).solve()
    assert sol.success
    out = tmp_path / "solved"
    write_solution(sol, finger, finger_muscles, out, html=False)
    assert (out / "muscles.png").is_file()
    files = export_result(out / "solution.npz", "csv", tmp_path / "x")
    tr = sol.trajectory
    labels, data = read_csv(files[1])
    assert labels == ["time", "MFDP", "MFDS", "MED"]
    np.testing.assert_array_equal(data[:, 0], tr.t_s)
    np.testing.assert_array_equal(data[:, 1:], tr.excitation)
    labels, data = read_csv(files[2])
    assert len(labels) == 1 + 5 * 3
    for k, m in enumerate(labels[5::5]):
        assert m == f"{tr.muscle_names[k]}/activation"
        np.testing.assert_array_equal(data[:, 5 + 5 * k], tr.activation[:, k])
