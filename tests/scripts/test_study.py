"""The cost-function study's script, run small: one objective, one target, 31 nodes.

The report's numbers are checked against an independent recomputation from the solution
files: the spiral fit of the fingertip path equals the one the solve's own summary holds,
and the onsets follow from the joint angles of the saved trajectory.
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

pytest.importorskip("distributed")

from scripts_loader import load_script  # noqa: E402

import musclefinger as mf  # noqa: E402


@pytest.mark.slow
def test_study_small_configuration(tmp_path):
    study = load_script("study_objectives")
    c = study.Config(nodes=31, dt_s=1e-3, objectives=("squared forces (eq. 24)",),
                     centres_m=((0.083, -0.033), (0.2, 0.2)), compile=False, workers=1,
                     out=tmp_path / "out", docs=tmp_path / "docs")
    summary = study.run(c, progress=False)
    # the unreachable centre (0.2, 0.2) m is left out by the inverse kinematics check
    assert summary["solves"] == 1 and summary["converged"] == 1
    text = (c.docs / "README.md").read_text()
    for col in ("spiral fit RMS [mm]", "PIP leads", "DIP last", "DIP/PIP ratio",
                "single-peaked speed", "measured free flexion"):
        assert col in text
    assert (c.docs / "paths.png").stat().st_size > 1000
    assert (c.docs / "coordination.png").stat().st_size > 1000
    with (c.docs / "results.csv").open() as fh:
        (rec,) = list(csv.DictReader(fh))
    folder = c.out / "tasks" / rec["task"]
    summary_json = json.loads((folder / "summary.json").read_text())
    assert float(rec["spiral_fit_rms_mm"]) == pytest.approx(summary_json["spiral_fit_rms_mm"],
                                                            rel=1e-6)
    traj = mf.Trajectory.load(folder / "solution.npz")
    pip = traj.q[:, mf.load_model("finger").pin.joints[
        mf.load_model("finger").pin.getJointId("pip")].idx_q]
    w = np.abs(np.gradient(pip, traj.t_s))
    assert float(rec["onset_s.pip"]) == pytest.approx(traj.t_s[np.argmax(w >= 0.05 * w.max())])
    row = study.table(c, study.measure(c, [json.loads((folder / "row.json").read_text())]))[0]
    assert row["converged"] == "1/1"


def test_index7_preset_holds_the_fingertip_near_the_sagittal_plane(tmp_path):
    """The index7 preset: its problem files' guess, and |y| bounded in every target box."""
    study = load_script("study_objectives")
    preset = study.PRESETS["index7"]
    c = study.Config(model="index7", muscles="index7", out=tmp_path / "out",
                     docs=tmp_path / "docs", **preset)
    path, grid, targets = study.prepare(c)
    problem = mf.load_problem(path)
    bundled = mf.load_problem("index7_grasp_rest")
    assert problem.guess.activation == bundled.guess.activation
    assert targets and len(grid["target.0.box_m"]) == len(targets)
    y = preset["lateral_half_width_m"]
    for box, (x, z) in zip(grid["target.0.box_m"], targets, strict=True):
        assert box["y"] == [-y, y]
        assert box["x"] == pytest.approx([x - c.half_width_m, x + c.half_width_m])
        assert box["z"] == pytest.approx([z - c.half_width_m, z + c.half_width_m])
