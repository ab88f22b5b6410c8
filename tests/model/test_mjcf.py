"""MJCF models: loading through Pinocchio's parser, checked against MuJoCo itself."""

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import musclefinger as mf
from musclefinger.errors import MissingDependencyError, MJCFParseError, ModelError
from musclefinger.model.mjcf import read_mjcf
from musclefinger.model.mjcf_pinocchio import pinocchio_mjcf_quirks
from musclefinger.model.myo import myo_available

DATA = Path(__file__).resolve().parents[1] / "data" / "mjcf"
needs_myo = pytest.mark.skipif(not myo_available(), reason="needs the myo extra (myo-sim)")


def mujoco_pair(model, seed, n):
    """(MjModel, MjData, list of (q_pinocchio, qpos)) at n random postures in the ranges."""
    mujoco = pytest.importorskip("mujoco")
    mj = mujoco.MjModel.from_xml_path(str(model.source))
    data = mujoco.MjData(mj)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        qpos = mj.qpos0.copy()
        q = model.neutral()
        for j in range(mj.njnt):
            name = mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_JOINT, j)
            lo, hi = mj.jnt_range[j] if mj.jnt_limited[j] else (-1.0, 1.0)
            qpos[mj.jnt_qposadr[j]] = rng.uniform(lo, hi)
            q[model.pin.joints[model.joint_id(name)].idx_q] = qpos[mj.jnt_qposadr[j]]
        out.append((q, qpos))
    return mj, data, out


def frame_errors(model, seed=0, n=20):
    mujoco = pytest.importorskip("mujoco")
    mj, data, postures = mujoco_pair(model, seed, n)
    d = model.create_data()
    worst_body = worst_site = 0.0
    for q, qpos in postures:
        data.qpos[:] = qpos
        mujoco.mj_kinematics(mj, data)
        pin.framesForwardKinematics(model.pin, d, q)
        for i in range(1, mj.nbody):
            name = mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_BODY, i)
            f = model.pin.getFrameId(name, pin.FrameType.BODY)
            worst_body = max(worst_body, np.linalg.norm(d.oMf[f].translation - data.xpos[i]))
            rot = d.oMf[f].rotation - data.xmat[i].reshape(3, 3)
            worst_body = max(worst_body, float(np.abs(rot).max()))
        for i in range(mj.nsite):
            name = mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_SITE, i)
            f = model.pin.getFrameId(name, pin.FrameType.OP_FRAME)
            worst_site = max(worst_site,
                             np.linalg.norm(d.oMf[f].translation - data.site_xpos[i]))
    return worst_body, worst_site


def test_hand_written_mjcf_matches_mujoco():
    """include, <frame> (posed, around a body, a site and a geom), childclass, a posed
    root body, two joints in one body, euler/xyaxes orientations, a world site."""
    model = mf.load_model(DATA / "chain.xml")
    assert model.mjcf is not None and model.name == "chain"
    assert model.nq == model.nv == 3
    assert set(model.joint_types.values()) <= {"JointModelRX", "JointModelRY", "JointModelRZ",
                                               "JointModelRevoluteUnaligned"}
    worst_body, worst_site = frame_errors(model, seed=1, n=30)
    assert worst_body < 1e-12 and worst_site < 1e-12
    mujoco = pytest.importorskip("mujoco")
    mj = mujoco.MjModel.from_xml_path(str(model.source))
    for j in range(mj.njnt):
        name = mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_JOINT, j)
        jm = model.pin.joints[model.joint_id(name)]
        lo, hi = model.pin.lowerPositionLimit[jm.idx_q], model.pin.upperPositionLimit[jm.idx_q]
        assert np.allclose([lo, hi], mj.jnt_range[j], atol=1e-12)


def test_document_collects_what_pinocchio_drops():
    doc = read_mjcf(DATA / "chain.xml")
    assert doc.sites["anchor"].body == "world"
    assert doc.geoms["knuckle"].type == "cylinder"
    # fromto along y: the cylinder axis (geom z) is the body's y axis
    assert np.allclose(np.array(doc.geoms["knuckle"].rotation)[:, 2], [0, 1, 0])
    assert doc.geoms["knuckle"].size[0] == pytest.approx(0.008)
    assert "childclass" not in doc.xml and "<include" not in doc.xml and "<frame" not in doc.xml


def test_quirk_probe_reports_booleans():
    q = pinocchio_mjcf_quirks()
    assert set(q) == {"root_pose_dropped", "sites_misplaced"}
    if pin.__version__ == "4.1.0":  # the two bugs measured on this release
        assert q == {"root_pose_dropped": True, "sites_misplaced": True}


@needs_myo
@pytest.mark.parametrize("name", ["myofinger", "myohand"])
def test_myo_models_match_mujoco(name):
    model = mf.load_model(name)
    nq = {"myofinger": 4, "myohand": 23}[name]
    assert model.nq == model.nv == nq
    worst_body, worst_site = frame_errors(model, seed=2, n=10)
    assert worst_body < 1e-12 and worst_site < 1e-12


def test_myo_names_without_the_extra(monkeypatch):
    import musclefinger.model.myo as myo

    monkeypatch.setattr(myo, "myo_available", lambda: False)
    with pytest.raises(MissingDependencyError, match=r"musclefinger\[myo\]"):
        mf.load_model("myohand")


@pytest.mark.parametrize("fname, match", [
    ("missing_include.xml", "included file does not exist"),
    ("bad_geom.xml", "unknown geom type"),
    ("bad_tendon.xml", "passes a site the model lacks"),
])
def test_bad_mjcf_gives_typed_errors(fname, match):
    with pytest.raises(MJCFParseError, match=match) as info:
        mf.load_model(DATA / fname)
    assert info.value.file is not None and fname in info.value.file


def test_mjcf_entities_and_free_flyer_refused(tmp_path):
    bomb = tmp_path / "bomb.xml"
    bomb.write_text('<?xml version="1.0"?><!DOCTYPE m [<!ENTITY a "aaaa">'
                    + "".join(f'<!ENTITY a{i} "{"&a;" * 10}">' for i in range(5))
                    + ']><mujoco><worldbody>&a4;</worldbody></mujoco>')
    with pytest.raises(MJCFParseError, match="document type"):
        mf.load_model(bomb)
    with pytest.raises(ModelError, match="free_flyer"):
        mf.load_model(DATA / "chain.xml", free_flyer=True)


@needs_myo
@pytest.mark.slow
def test_myofinger_info_simulate_and_view(tmp_path, capsys):
    """The MyoSuite names through the command line: info lists the tendons as muscles,
    simulate runs the variational integrator (checked against RK45), view draws the
    MJCF geometry."""
    import json

    from musclefinger.cli import main
    from musclefinger.experiments import prepare_experiment, simulate

    assert main(["info", "myofinger", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert [m["name"] for m in info["muscles"]] == ["extn", "mflx", "dflx", "adabR", "adabL"]
    arms = {m["name"]: m["moment_arms_m"] for m in info["muscles"]}
    assert arms["mflx"]["IFmcp"][0] > 0 and arms["extn"]["IFmcp"][0] < 0  # MuJoCo: -ten_J

    exp = prepare_experiment("myofinger")
    vi = simulate(exp, "variational", dt_s=2e-4, t_end_s=0.004, compile=False)
    rk = simulate(exp, "rk45", dt_s=2e-4, t_end_s=0.004, rtol=1e-9, atol=1e-12)
    assert vi.converged and rk.converged
    flexion = np.abs(vi.q[-1] - vi.q[0]).max()
    assert flexion > 0.01  # the flexors move the finger
    # second order in h: about 1e-4 of the motion at this step (measured 0.3e-4 at 10 ms)
    assert np.abs(vi.q[-1] - rk.q[-1]).max() < 1e-3 * flexion

    out = tmp_path / "view.html"
    assert main(["view", "myofinger", "--html", str(out)]) == 0
    assert out.stat().st_size > 1000


def test_mjcf_geometry_placed_like_mujoco():
    mujoco = pytest.importorskip("mujoco")
    model = mf.load_model(DATA / "chain.xml")
    geom = model.visual
    mj = mujoco.MjModel.from_xml_path(str(model.source))
    data = mujoco.MjData(mj)
    _, _, postures = mujoco_pair(model, 7, 5)
    gdata = pin.GeometryData(geom)
    d = model.create_data()
    names = {mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_GEOM, i): i for i in range(mj.ngeom)}
    checked = 0
    for q, qpos in postures:
        data.qpos[:] = qpos
        mujoco.mj_kinematics(mj, data)
        pin.framesForwardKinematics(model.pin, d, q)
        pin.updateGeometryPlacements(model.pin, d, geom, gdata)
        for k, go in enumerate(geom.geometryObjects):
            i = names.get(go.name)
            if i is None:
                continue
            assert np.allclose(gdata.oMg[k].translation, data.geom_xpos[i], atol=1e-12)
            checked += 1
    assert checked == 3 * 5  # the named geoms: knuckle, ball, tip


@needs_myo
@pytest.mark.slow
def test_myofinger_reach_solves(tmp_path):
    """The example problem on myoFinger through the solve command: IPOPT converges, the
    DEL holds at the solution and a re-simulation of its controls retraces it."""
    import json

    from musclefinger.cli import main

    problem = Path(__file__).resolve().parents[2] / "examples" / "myofinger_reach.toml"
    out = tmp_path / "reach"
    assert main(["solve", str(problem), "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "Solve_Succeeded" and summary["in_target"]
    assert summary["del_residual_max"] < 1e-10
    assert summary["resim_gap_m"] < 1e-8
    # the wraps' state changes between nodes, recounted from the written trajectory
    import musclefinger as mf
    from musclefinger.muscles import wrap_state_changes

    model = mf.load_model("myofinger")
    muscles = mf.load_muscles(model, "myofinger")
    with np.load(out / "solution.npz") as z:
        qs = z["q"]
    assert summary["wrap_state_changes"] == len(wrap_state_changes(muscles, qs))


@needs_myo
def test_myohand_flat_file_points_into_this_installation(tmp_path, monkeypatch):
    """The cached flat myoHand XML names its meshes by absolute path: every file it names
    is in this environment, and the cache is keyed on the installation, so the file
    written for another (since moved or removed) installation is never used here."""
    import re

    import myo_sim

    from musclefinger.model.myo import myo_model_path

    monkeypatch.setenv("MUSCLEFINGER_CACHE_DIR", str(tmp_path))
    here = myo_model_path("myohand")
    text = here.read_text()
    (meshdir,) = re.findall(r'meshdir="([^"]*)"', text)
    root = Path(myo_sim.__file__).resolve().parent
    assert Path(meshdir).resolve().is_relative_to(root)
    files = re.findall(r'<mesh [^>]*file="([^"]+)"', text)
    assert files and all((Path(meshdir) / f).is_file() for f in files)
    # the same version installed elsewhere: another cache entry, not this one
    monkeypatch.setattr(myo_sim, "__file__", str(tmp_path / "elsewhere" / "__init__.py"))
    assert myo_model_path("myohand").parent != here.parent
