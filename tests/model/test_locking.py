"""Locked joints (musclefinger.model.locking): a model with joints welded at values.

Checked against the full model in numeric Pinocchio: at the locked values every frame of
the reduced model is where the full model puts it, its mass matrix and gravity torques are
the full model's restricted to the free degrees of freedom, its visual geometry is placed
as the full model's, and its muscles have the full model's lengths and the free columns of
its moment arms. Muscles left out as crossing no free joint are those whose moment arms
on the free degrees of freedom of the full model vanish. Bad input names the field, the
value and what is valid; the ``[model] locked`` key of problem files is checked likewise.
The myoHand pinch example solves and verifies (needs the myo extra).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import musclefinger as mf
from musclefinger.errors import OCPError, ParameterError, ProblemFileError, UnknownNameError
from musclefinger.model.myo import myo_available
from musclefinger.ocp import problem_file as pf
from musclefinger.ocp.dmocc import DMOCC, load_checked_problem, load_problem_models
from musclefinger.ocp.problem import check_against_model

needs_myo = pytest.mark.skipif(not myo_available(), reason="needs the myo extra (myo-sim)")
REPO = Path(__file__).resolve().parents[2]
PIP = 0.5  # [rad], inside the bundled finger's PIP range


@pytest.fixture(scope="module")
def finger():
    return mf.load_model("finger")


@pytest.fixture(scope="module")
def locked(finger):
    return mf.lock_joints(finger, {"pip": PIP})


def _full_samples(full: mf.Model, n: int, seed: int) -> list[np.ndarray]:
    """Seeded random configurations of the full finger with PIP at its locked value."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        q = full.neutral()
        axis = rng.normal(size=3)
        q[:4] = pin.Quaternion(pin.exp3(0.6 * axis / np.linalg.norm(axis))).coeffs()
        q[4] = PIP
        q[5] = rng.uniform(0.0, 1.2)
        out.append(q)
    return out


def _free_dofs(full: mf.Model, model: mf.Model) -> np.ndarray:
    sl = full.joint_tangent_slices()
    return np.concatenate([np.arange(sl[n].start, sl[n].stop) for n in model.joint_names])


def test_locked_model_agrees_with_the_full_model(finger, locked):
    assert locked.joint_names == ("mcp", "dip") and (locked.nq, locked.nv) == (5, 4)
    assert locked.full is finger and locked.locked_joints == {"pip": (PIP,)}
    assert locked.frame_names == finger.frame_names  # every frame kept, in order
    free = _free_dofs(finger, locked)
    dr, df = locked.create_data(), finger.create_data()
    for q_full in _full_samples(finger, 5, seed=3):
        q = locked.free_configuration(q_full)
        assert np.array_equal(locked.full_configuration(q), q_full)
        pin.framesForwardKinematics(locked.pin, dr, q)
        pin.framesForwardKinematics(finger.pin, df, q_full)
        for i in range(finger.pin.nframes):
            assert np.allclose(dr.oMf[i].homogeneous, df.oMf[i].homogeneous, atol=1e-12)
        m_red = pin.crba(locked.pin, dr, q)
        m_full = pin.crba(finger.pin, df, q_full)
        m_red, m_full = (np.triu(m) + np.triu(m, 1).T for m in (m_red, m_full))
        assert np.allclose(m_red, m_full[np.ix_(free, free)], atol=1e-15, rtol=1e-12)
        g_red = pin.computeGeneralizedGravity(locked.pin, dr, q)
        g_full = pin.computeGeneralizedGravity(finger.pin, df, q_full)
        assert np.allclose(g_red, g_full[free], atol=1e-15, rtol=1e-12)


def test_load_model_locked_and_relocking(finger, locked):
    again = mf.load_model("finger", locked={"pip": PIP})
    assert again.joint_names == locked.joint_names and again.locked_joints == {"pip": (PIP,)}
    both = mf.lock_joints(locked, {"dip": 0.2})  # locks the full model at the union
    assert both.joint_names == ("mcp",) and both.full is finger
    assert both.locked_joints == {"pip": (PIP,), "dip": (0.2,)}
    assert both.summary()["locked_joints"] == {"pip": [PIP], "dip": [0.2]}
    with pytest.raises(ParameterError, match="every joint is locked"):
        mf.lock_joints(both, {"mcp": [0.0, 0.0, 0.0, 1.0]})


def test_locked_visual_geometry_is_placed_as_the_full_models(finger, locked):
    q_full = _full_samples(finger, 1, seed=5)[0]
    q = locked.free_configuration(q_full)
    placed = []
    for model, qq in ((finger, q_full), (locked, q)):
        geom = model.visual
        gdata = geom.createData()
        pin.updateGeometryPlacements(model.pin, model.create_data(), geom, gdata, qq)
        placed.append({g.name: gdata.oMg[k].homogeneous
                       for k, g in enumerate(geom.geometryObjects)})
    assert placed[0].keys() == placed[1].keys() and len(placed[0]) > 0
    for name, pose in placed[0].items():
        assert np.allclose(placed[1][name], pose, atol=1e-12), name


def test_locked_muscles_are_the_full_models(finger, locked):
    full_set = mf.load_muscles(finger, "finger")
    mset = mf.load_muscles(locked, "finger")
    assert mset.model is locked and mset.names == full_set.names
    free = _free_dofs(finger, locked)
    for q_full in _full_samples(finger, 4, seed=8):
        q = locked.free_configuration(q_full)
        assert np.allclose(mset.lengths(q), full_set.lengths(q_full), atol=1e-14)
        assert np.allclose(mset.moment_arms(q), full_set.moment_arms(q_full)[:, free],
                           atol=1e-13)


def test_muscles_crossing_no_free_joint_are_left_out(finger):
    """With MCP and PIP locked only DIP moves; MFDS (inserting on the middle phalanx)
    has zero DIP moment arm on the full model at every sampled posture, and is the one
    left out."""
    full_set = mf.load_muscles(finger, "finger")
    model = mf.lock_joints(finger, {"mcp": [0.0, 0.0, 0.0, 1.0], "pip": PIP})
    acting = mf.load_muscles(model, "finger").acting()
    assert acting.omitted == ("MFDS",) and acting.names == ("MFDP", "MED")
    dip = finger.joint_tangent_slices()["dip"]
    arms = np.array([full_set.moment_arms(q)[:, dip] for q in _full_samples(finger, 6, 11)])
    crossing = np.abs(arms).max(axis=(0, 2)) > 1e-6
    assert tuple(n for n, c in zip(full_set.names, crossing, strict=True) if not c) == \
        acting.omitted


@pytest.mark.parametrize(("locked", "error", "fragments"), [
    ({"pipp": 0.5}, UnknownNameError, ["locked.pipp", "did you mean 'pip'"]),
    ({"pip": 2.5}, ParameterError, ["locked.pip", "2.5", "range"]),
    ({"pip": "0.5"}, ParameterError, ["locked.pip", "'0.5'", "finite number"]),
    ({"pip": True}, ParameterError, ["locked.pip", "True"]),
    ({"pip": float("nan")}, ParameterError, ["locked.pip", "nan"]),
    ({"pip": [0.1, 0.2]}, ParameterError, ["locked.pip", "1 configuration coordinate"]),
    ({"mcp": 0.1}, ParameterError, ["locked.mcp", "4 finite numbers"]),
    ({"mcp": [0.0, 0.0, 0.0, 2.0]}, ParameterError, ["locked.mcp", "unit norm"]),
    ({}, ParameterError, ["locked", "non-empty"]),
    ({"mcp": [0.0, 0.0, 0.0, 1.0], "pip": 0.5, "dip": 0.1}, ParameterError,
     ["every joint is locked"]),
], ids=["unknown-joint", "out-of-range", "string", "bool", "nan", "too-many", "ball-one",
        "ball-not-unit", "empty", "all"])
def test_bad_locks(finger, locked, error, fragments):
    with pytest.raises(error) as info:
        mf.lock_joints(finger, locked)
    for f in fragments:
        assert f in str(info.value), (f, str(info.value))


# --------------------------------------------------------------------------------------
# problem files: [model] locked
# --------------------------------------------------------------------------------------
BASE = """\
[model]
name = "finger"
muscles = "finger"
locked = { pip = 0.5 }

[horizon]
nodes = 11
dt_s = 0.0005

[[target]]
frame = "fingertip"
box_m = { x = [0.070, 0.076], z = [-0.046, -0.040] }

[objective]
forces = 1.0
"""


def test_problem_file_locked_round_trip_and_models(tmp_path):
    p = pf.loads_problem(BASE)
    assert p.locked == {"pip": 0.5}
    assert pf.loads_problem(pf.dump_problem(p)) == p
    model, muscles = load_problem_models(p)
    assert model.joint_names == ("mcp", "dip") and muscles.model is model
    check_against_model(p, model, muscles)
    with pytest.raises(OCPError, match="model.locked"):  # a model without the locks
        check_against_model(p, mf.load_model("finger"), mf.load_muscles(
            mf.load_model("finger"), "finger"))


@pytest.mark.parametrize(("old", "new", "fragments"), [
    ("locked = { pip = 0.5 }", "locked = 0.5", ["model.locked", "non-empty table"]),
    ("locked = { pip = 0.5 }", "locked = {}", ["model.locked", "non-empty table"]),
    ("locked = { pip = 0.5 }", 'locked = { pip = "a" }', ["model.locked.pip", "'a'"]),
    ("locked = { pip = 0.5 }", "locked = { pip = nan }", ["model.locked.pip", "nan"]),
    ("locked = { pip = 0.5 }", "locked = { pip = [] }", ["model.locked.pip", "[]"]),
    ("locked = { pip = 0.5 }", "lockd = { pip = 0.5 }",
     ["model.lockd", "did you mean 'locked'"]),
], ids=["number", "empty", "string", "nan", "empty-list", "misspelt"])
def test_bad_locked_in_a_problem_file(tmp_path, old, new, fragments):
    path = tmp_path / "bad.toml"
    path.write_text(BASE.replace(old, new), encoding="utf-8")
    with pytest.raises(ProblemFileError) as info:
        pf.load_problem(path)
    for f in [str(path)] + fragments:
        assert f in str(info.value), (f, str(info.value))


@pytest.mark.parametrize(("new", "fragments"), [
    ("locked = { pipp = 0.5 }", ["model.locked.pipp", "did you mean 'pip'"]),
    ("locked = { pip = 3.0 }", ["model.locked.pip", "3.0", "range"]),
], ids=["unknown-joint", "out-of-range"])
def test_locked_checked_against_the_model(tmp_path, new, fragments):
    path = tmp_path / "bad.toml"
    path.write_text(BASE.replace("locked = { pip = 0.5 }", new), encoding="utf-8")
    with pytest.raises(ProblemFileError) as info:
        load_checked_problem(path)
    for f in [str(path)] + fragments:
        assert f in str(info.value), (f, str(info.value))


def test_result_of_a_locked_model_loads_locked(tmp_path, finger):
    """A result folder whose summary records locked joints and omitted muscles is read
    back on the locked model with the acting muscles (the trajectory fits it)."""
    import json

    from musclefinger.viz import load_result

    model = mf.lock_joints(finger, {"mcp": [0.0, 0.0, 0.0, 1.0], "pip": PIP})
    mset = mf.load_muscles(model, "finger").acting()
    sched = mf.ActivationSchedule.constant([0.1, 0.01], mset.hill)
    traj = mf.simulate_variational(model, mset, sched, t_end_s=2e-3, dt_s=1e-3, compile=False)
    traj.save(tmp_path / "trajectory.npz")
    (tmp_path / "summary.json").write_text(json.dumps(
        {"locked_joints": {"mcp": [0.0, 0.0, 0.0, 1.0], "pip": [PIP]},
         "muscles_omitted": list(mset.omitted)}))
    scene = load_result(tmp_path)
    assert scene.model.joint_names == ("dip",) and scene.muscles.names == ("MFDP", "MED")


# --------------------------------------------------------------------------------------
# the myoHand pinch
# --------------------------------------------------------------------------------------
@needs_myo
@pytest.mark.slow
def test_myohand_pinch_solves():
    """The example: 8 free degrees of freedom, 12 muscles; IPOPT converges, both tips in
    their boxes, the DEL holds at the solution and its re-simulation retraces it."""
    problem, model, muscles = load_checked_problem(REPO / "examples" / "myohand_pinch.toml")
    sol = DMOCC(model, muscles, problem).solve()
    summary = sol.summary()
    assert summary["status"] == "Solve_Succeeded" and summary["in_target"]
    assert summary["verification_ok"] and summary["joint_bounds_ok"]
    assert summary["del_residual_max"] < 1e-10 and summary["resim_gap_m"] < 1e-8
    assert len(summary["locked_joints"]) == 15 and len(summary["muscles_omitted"]) == 27
    assert sol.trajectory.q.shape[1] == 8 and len(muscles) == 12
