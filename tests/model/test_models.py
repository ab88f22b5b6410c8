"""Bundled models, URDF loading, ball-joint fusion, `musclefinger info`, bad input."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from scripts_loader import load_script

import musclefinger
from musclefinger import errors, load_model
from musclefinger.model import example_robot_names

REPO = Path(__file__).resolve().parents[2]
HAS_ROBOTS = bool(example_robot_names())




# --------------------------------------------------------------------------------------
# generated files
# --------------------------------------------------------------------------------------
def test_generated_files_identical_to_committed():
    gen = load_script("make_finger_urdf")
    files = gen.generate()
    assert set(files) >= {"finger.urdf", "arm.urdf", "meshes/distal_cone.obj"}
    for rel, text in files.items():
        assert (REPO / "models" / "urdf" / rel).read_text() == text, rel


def test_finger_masses_from_solids_and_density():
    gen = load_script("make_finger_urdf")
    g = gen.FingerGeometry()
    m = load_model("finger")
    rho = g.density_kg_m3
    expected = {
        "mcp": rho * math.pi * g.proximal_radius_m**2 * g.proximal_length_m,
        "pip": rho * math.pi * g.middle_radius_m**2 * g.middle_length_m,
        "dip": rho * math.pi * g.distal_base_radius_m**2 * g.distal_length_m / 3.0,
    }
    for joint, mass in expected.items():
        inertia = m.pin.inertias[m.joint_id(joint)]
        assert inertia.mass == pytest.approx(mass, rel=1e-12)
    # the cone: centre of mass a quarter of the length from its base; axial 3/10 m r^2
    cone = m.pin.inertias[m.joint_id("dip")]
    assert cone.lever[0] == pytest.approx(g.distal_length_m / 4, rel=1e-12)
    assert cone.inertia[0, 0] == pytest.approx(0.3 * expected["dip"] * g.distal_base_radius_m**2)
    # Buchholz et al. 1992 fractions at hand length 0.195 m: 47.8, 27.9, 18.9 mm
    assert g.proximal_length_m == pytest.approx(47.8e-3, abs=0.05e-3)
    assert g.middle_length_m == pytest.approx(27.9e-3, abs=0.05e-3)
    assert g.distal_length_m == pytest.approx(18.9e-3, abs=0.05e-3)


def test_finger_structure_neutral_straight_along_x():
    m = load_model("finger")
    assert (m.nq, m.nv) == (6, 5)
    assert m.joint_types == {"mcp": "JointModelSpherical", "pip": "JointModelRY",
                             "dip": "JointModelRY"}
    assert m.fingertip_frame == "fingertip"
    assert "hand" in m.body_names
    np.testing.assert_allclose(m.pin.gravity.linear, [0, 0, -9.81])
    data = m.create_data()
    pin.framesForwardKinematics(m.pin, data, m.neutral())
    tip = data.oMf[m.frame_id("fingertip")].translation
    gen = load_script("make_finger_urdf")
    g = gen.FingerGeometry()
    length = g.proximal_length_m + g.middle_length_m + g.distal_length_m
    np.testing.assert_allclose(tip, [length, 0, 0], atol=1e-15)
    # flexion (+y) moves the fingertip down (palmar side is -z)
    q = m.neutral()
    q[m.pin.joints[m.joint_id("pip")].idx_q] = 0.3
    pin.framesForwardKinematics(m.pin, data, q)
    assert data.oMf[m.frame_id("fingertip")].translation[2] < 0
    # visual geometry: the three phalanges and the hand; the cone is a mesh
    names = {o.name.rsplit("_", 1)[0] for o in m.visual.geometryObjects}
    assert names == {"hand", "proximal", "middle", "distal"}


def test_arm_model():
    m = load_model("arm")
    assert (m.nq, m.nv) == (4, 3)
    assert m.joint_types == {"shoulder": "JointModelSpherical"}
    assert 0.05 < m.mass_kg < 0.2
    assert m.visual is not None


# --------------------------------------------------------------------------------------
# fusion: the spherical model against the three-revolute model
# --------------------------------------------------------------------------------------
def _check_fused_equivalent(m, seed: int, n: int = 25):
    rng = np.random.default_rng(seed)
    rev = m.unfused
    lo, hi = rev.lowerPositionLimit.copy(), rev.upperPositionLimit.copy()
    lo[~np.isfinite(lo)], hi[~np.isfinite(hi)] = -math.pi, math.pi
    d_rev, d_fus = rev.createData(), m.pin.createData()
    common = [f.name for f in rev.frames if m.pin.existFrame(f.name)]
    assert len(common) >= 3
    for _ in range(n):
        q_rev = lo + (hi - lo) * rng.random(rev.nq)
        v_rev = rng.standard_normal(rev.nv)
        q = m.fuse_configuration(q_rev)
        pin.framesForwardKinematics(rev, d_rev, q_rev)
        pin.framesForwardKinematics(m.pin, d_fus, q)
        for name in common:
            np.testing.assert_allclose(
                d_fus.oMf[m.pin.getFrameId(name)].homogeneous,
                d_rev.oMf[rev.getFrameId(name)].homogeneous, atol=1e-14, err_msg=name)
        # velocities: the ball's tangent is the last body's angular velocity in its frame
        v = np.zeros(m.nv)
        pin.forwardKinematics(rev, d_rev, q_rev, v_rev)
        for ball in m.fused:
            last = rev.getJointId(ball.revolute_joints[-1])
            parent = rev.parents[rev.getJointId(ball.revolute_joints[0])]
            r_last, r_par = d_rev.oMi[last].rotation, d_rev.oMi[parent].rotation
            # angular velocity of the last body relative to the ball's parent, last frame
            w = r_last.T @ (r_last @ d_rev.v[last].angular - r_par @ d_rev.v[parent].angular)
            j = m.pin.joints[m.pin.getJointId(ball.name)]
            v[j.idx_v : j.idx_v + 3] = w
        for i in range(1, rev.njoints):
            name = rev.names[i]
            if m.pin.existJointName(name):
                ju, jf = rev.joints[i], m.pin.joints[m.pin.getJointId(name)]
                v[jf.idx_v : jf.idx_v + jf.nv] = v_rev[ju.idx_v : ju.idx_v + ju.nv]
        t_rev = pin.computeKineticEnergy(rev, d_rev, q_rev, v_rev)
        t_fus = pin.computeKineticEnergy(m.pin, d_fus, q, v)
        assert t_fus == pytest.approx(t_rev, rel=1e-12, abs=1e-16)
        v_rev_pot = pin.computePotentialEnergy(rev, d_rev, q_rev)
        assert pin.computePotentialEnergy(m.pin, d_fus, q) == pytest.approx(
            v_rev_pot, rel=1e-12, abs=1e-16)
        np.testing.assert_allclose(pin.centerOfMass(m.pin, d_fus, q),
                                   pin.centerOfMass(rev, d_rev, q_rev), atol=1e-15)


@pytest.mark.parametrize("name", ["finger", "arm"])
def test_fused_matches_revolute_model(name):
    m = load_model(name)
    assert len(m.fused) == 1
    _check_fused_equivalent(m, seed=20261212)


BALL_TEMPLATE = """<?xml version="1.0"?>
<robot name="generic_ball">
  <link name="base"/>
  <joint name="lift" type="prismatic">
    <parent link="base"/><child link="carriage"/>
    <origin xyz="0.1 0.2 0.3" rpy="0.3 -0.2 0.5"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
  <link name="carriage">
    <inertial><origin xyz="0 0 0.05"/><mass value="0.7"/>
      <inertia ixx="0.01" iyy="0.02" izz="0.03" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="hip_a" type="revolute">
    <parent link="carriage"/><child link="l1"/>
    <origin xyz="0 0 0.2" rpy="0.1 0.2 0.3"/><axis xyz="{ax1}"/>
    <limit lower="-2" upper="2" effort="1" velocity="1"/>
  </joint>
  <link name="l1">{l1_inertial}</link>
  <joint name="hip_b" type="revolute">
    <parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0" rpy="{rpy2}"/><axis xyz="{ax2}"/>
    <limit lower="-1.2" upper="1.2" effort="1" velocity="1"/>
  </joint>
  <link name="l2"/>
  <joint name="hip_c" type="revolute">
    <parent link="l2"/><child link="thigh"/>
    <origin xyz="0 0 0" rpy="0 0 0.4"/><axis xyz="{ax3}"/>
    <limit lower="-2" upper="2" effort="1" velocity="1"/>
  </joint>
  <link name="thigh">
    <inertial><origin xyz="0.2 0.01 -0.02" rpy="0.1 0 0"/><mass value="1.3"/>
      <inertia ixx="0.02" iyy="0.05" izz="0.06" ixy="0.001" ixz="0" iyz="0.002"/></inertial>
  </link>
  <joint name="knee" type="revolute">
    <parent link="thigh"/><child link="shank"/>
    <origin xyz="0.4 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="1" velocity="1"/>
  </joint>
  <link name="shank">
    <inertial><origin xyz="0.15 0 0"/><mass value="0.5"/>
      <inertia ixx="0.002" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="toe_joint" type="fixed">
    <parent link="shank"/><child link="toe"/><origin xyz="0.3 0 0"/>
  </joint>
  <link name="toe"/>
</robot>
"""

# three mutually orthogonal axes written in their own (rotated) joint frames
_C, _S = math.cos(0.7), math.sin(0.7)
GOOD = dict(ax1=f"{_C} {_S} 0", rpy2="0 0 0", ax2=f"{-_S} {_C} 0", ax3="0 0 1", l1_inertial="")


def _write(tmp_path: Path, text: str, name: str = "robot.urdf") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_generic_fusion_unaligned_axes_and_rotated_frames(tmp_path):
    text = BALL_TEMPLATE.format(**GOOD)
    m = load_model(_write(tmp_path, text))
    assert [b.name for b in m.fused] == ["hip"]
    assert m.joint_types["hip"] == "JointModelSpherical"
    assert (m.nq, m.nv) == (1 + 4 + 1, 1 + 3 + 1)
    _check_fused_equivalent(m, seed=7)
    off = load_model(_write(tmp_path, text), fuse_ball_joints=False)
    assert off.fused == () and off.nq == 5 and off.unfused is None


def test_massive_intermediate_link_is_not_fused(tmp_path):
    inertial = ('<inertial><mass value="0.1"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" '
                'ixy="0" ixz="0" iyz="0"/></inertial>')
    text = BALL_TEMPLATE.format(**{**GOOD, "l1_inertial": inertial})
    path = _write(tmp_path, text)
    m = load_model(path)
    assert m.fused == ()
    assert m.joint_types["hip_a"] == "JointModelRevoluteUnaligned"
    with pytest.raises(errors.BallJointFusionError) as exc:
        load_model(path, fuse_ball_joints="require")
    msg = str(exc.value)
    assert str(path) in msg and "hip_a" in msg and "mass" in msg


def test_non_orthogonal_axes_are_not_fused(tmp_path):
    text = BALL_TEMPLATE.format(**{**GOOD, "ax3": f"{_C} {_S} 0.3"})
    path = _write(tmp_path, text)
    assert load_model(path).fused == ()
    with pytest.raises(errors.BallJointFusionError, match="not orthogonal") as exc:
        load_model(path, fuse_ball_joints="require")
    assert exc.value.file == str(path)
    assert "hip_c" in exc.value.element


def test_require_without_any_triple_is_an_error(tmp_path):
    load_model(_write(tmp_path, BALL_TEMPLATE.format(**GOOD)), fuse_ball_joints="require")
    two_link = textwrap.dedent("""\
        <robot name="two">
          <link name="a"/>
          <joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
            <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
          <link name="b"><inertial><mass value="1"/>
            <inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>
        </robot>""")
    with pytest.raises(errors.BallJointFusionError, match="no chain"):
        load_model(_write(tmp_path, two_link, "two.urdf"), fuse_ball_joints="require")


# --------------------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------------------
def test_missing_file(tmp_path):
    with pytest.raises(errors.ModelFileError) as exc:
        load_model(tmp_path / "nope.urdf")
    assert "nope.urdf" in str(exc.value)


def test_folder_instead_of_file(tmp_path):
    (tmp_path / "d.urdf").mkdir()
    with pytest.raises(errors.ModelFileError):
        load_model(tmp_path / "d.urdf")


def test_malformed_xml(tmp_path):
    path = _write(tmp_path, '<robot name="x"><link name="a"></robot>')
    with pytest.raises(errors.URDFParseError) as exc:
        load_model(path)
    assert exc.value.file == str(path)
    assert "line 1" in exc.value.element


def test_root_not_robot(tmp_path):
    path = _write(tmp_path, "<sdf><model/></sdf>")
    with pytest.raises(errors.URDFParseError, match="<robot>"):
        load_model(path)


def test_urdf_pinocchio_rejects(tmp_path):
    text = textwrap.dedent("""\
        <robot name="bad">
          <link name="a"/>
          <joint name="j" type="revolute">
            <parent link="a"/><child link="missing_link"/><axis xyz="0 0 1"/>
            <limit lower="-1" upper="1" effort="1" velocity="1"/>
          </joint>
        </robot>""")
    path = _write(tmp_path, text)
    with pytest.raises(errors.URDFParseError) as exc:
        load_model(path)
    assert exc.value.file == str(path) and "Pinocchio" in str(exc.value)


def test_unknown_name_suggests():
    with pytest.raises(errors.UnknownNameError) as exc:
        load_model("fingr")
    if HAS_ROBOTS:
        assert exc.value.suggestion == "finger"


def test_unknown_frame_suggests():
    m = load_model("finger")
    with pytest.raises(errors.UnknownNameError) as exc:
        m.frame_id("fingertp")
    assert exc.value.suggestion == "fingertip"


def test_robot_name_without_extra_gives_install_hint(monkeypatch):
    from musclefinger.model import sources

    monkeypatch.setattr(sources, "_example_robot_index", lambda: None)
    with pytest.raises(errors.MissingDependencyError) as exc:
        load_model("panda")
    assert "musclefinger[robots]" in str(exc.value)


def test_invalid_fuse_option():
    with pytest.raises(errors.ModelError):
        load_model("finger", fuse_ball_joints="yes")


# --------------------------------------------------------------------------------------
# example-robot-data
# --------------------------------------------------------------------------------------
@pytest.mark.skipif(not HAS_ROBOTS, reason="needs the robots extra (example-robot-data)")
@pytest.mark.parametrize("name", ["panda", "ur5_robot", "tiago", "double_pendulum_continuous"])
def test_example_robots_by_name(name):
    if name == "tiago":  # its published URDF has a link with an indefinite inertia
        with pytest.raises(errors.URDFParseError) as exc:
            load_model(name)
        assert "base_antenna_left_link" in str(exc.value)
        with pytest.warns(RuntimeWarning, match="positive semi-definite"):
            m = load_model(name, check_inertia=False)
    else:
        m = load_model(name)
    ref = pin.buildModelFromUrdf(str(m.source))
    # each fused ball trades three angles for a quaternion: nq grows by one, nv is kept
    assert (m.nq, m.nv) == (ref.nq + len(m.fused), ref.nv)
    assert m.joint_names[-1] == ref.names[-1] or m.fused


@pytest.mark.skipif(not HAS_ROBOTS, reason="needs the robots extra (example-robot-data)")
def test_example_robot_free_flyer_and_visuals():
    m = load_model("solo12", free_flyer=True)
    assert m.joint_types["root_joint"] == "JointModelFreeFlyer"
    assert m.nq == 19 and m.nv == 18
    assert m.visual is not None and len(m.visual.geometryObjects) > 0


# --------------------------------------------------------------------------------------
# the command line and the installed package
# --------------------------------------------------------------------------------------
def _cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "musclefinger.cli", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=300)


def test_info_json_finger_file():
    out = _cli("info", str(REPO / "models" / "urdf" / "finger.urdf"), "--json")
    assert out.returncode == 0, out.stderr
    info = json.loads(out.stdout)
    assert info["nq"] == 6 and info["nv"] == 5
    types = [j["type"] for j in info["joints"]]
    assert types.count("JointModelSpherical") == 1
    assert info["mass_kg"] == pytest.approx(load_model("finger").mass_kg)
    assert "fingertip" in [f["name"] for f in info["frames"]]


def test_info_bad_input_is_one_line_error(tmp_path):
    out = _cli("info", str(tmp_path / "x.urdf"))
    assert out.returncode == 2
    assert "Traceback" not in out.stderr and "x.urdf" in out.stderr


def test_package_data_found_from_outside_the_checkout(tmp_path):
    """The bundled models and the viewer page's script come with the installed package."""
    code = textwrap.dedent("""\
        import json, musclefinger
        from importlib import resources
        from musclefinger.viz.page import page_script
        m = musclefinger.load_model("finger")
        js = resources.files("musclefinger.viz").joinpath("page.js")
        print(json.dumps({"pkg": musclefinger.__file__, "urdf": str(m.source),
                          "visuals": len(m.visual.geometryObjects), "js": str(js),
                          "script": page_script()}))
        """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=tmp_path, timeout=120)
    assert out.returncode == 0, out.stderr
    res = json.loads(out.stdout)
    assert Path(res["urdf"]).is_file() and res["visuals"] == 4
    assert Path(res["js"]).is_file() and "musclefingerPage" in res["script"]
    pkg = Path(res["pkg"]).resolve()
    if REPO not in pkg.parents:  # a real (non-editable) install: data must come from it
        assert REPO not in Path(res["urdf"]).resolve().parents
        assert REPO not in Path(res["js"]).resolve().parents


def test_public_names():
    assert callable(musclefinger.load_model)
    assert hasattr(musclefinger, "Model")


@pytest.mark.skipif(not HAS_ROBOTS, reason="needs the robots extra (example-robot-data)")
def test_example_robot_ball_joints_fused_generically():
    """example-robot-data's human model writes six ball joints as revolute triples."""
    m = load_model("human")
    assert len(m.fused) == 6
    assert list(m.joint_types.values()).count("JointModelSpherical") == 6
    _check_fused_equivalent(m, seed=11, n=20)
