"""The Meshcat viewer: static page, headless-browser render, bad input, live server, CLI."""

from __future__ import annotations

import base64
import hashlib
import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pinocchio as pin
import pytest
import umsgpack

import musclefinger.fileio
from musclefinger import errors, load_model, simulate_classic
from musclefinger.cli import main
from musclefinger.contact import ContactPair, ContactParameters, ContactSet, ContactSphere
from musclefinger.dynamics import VariationalIntegrator
from musclefinger.dynamics.trajectory import ActivationSchedule, Trajectory
from musclefinger.experiments import run_simulation
from musclefinger.model import SceneObject, add_objects, model_identity
from musclefinger.viz import (
    BACKGROUND_COLOR,
    HIGH_COLOR,
    LOW_COLOR,
    MAX_FRAMES,
    MuscleViewer,
    choose_slowdown,
    level_color,
    load_result,
    write_animation_html,
)
from musclefinger.viz.animation import COLOR_BY, _levels

DURATION_S = 0.05
TARGET_BOX = (0.055, 0.08, -0.05, -0.03)
WINDOW = (800, 600)


# --------------------------------------------------------------------------------------
# data
# --------------------------------------------------------------------------------------
def make_trajectory(model, muscles, n_nodes: int = 201, duration: float = DURATION_S):
    """PIP and DIP flex linearly (pin.integrate); all activations ramp 0.01 -> 1."""
    t = np.linspace(0.0, duration, n_nodes)
    slices = model.joint_tangent_slices()
    du = np.zeros(model.nv)
    du[slices["pip"]] = 1.3
    du[slices["dip"]] = 1.0
    q = np.array([pin.integrate(model.pin, model.neutral(), du * s) for s in t / duration])
    data = model.create_data()
    tip_id = model.frame_id("fingertip")
    tip = []
    for qi in q:
        pin.framesForwardKinematics(model.pin, data, qi)
        tip.append(data.oMf[tip_id].translation.copy())
    n_m = len(muscles)
    act = np.tile(np.linspace(0.01, 1.0, n_nodes)[:, None], (1, n_m))
    zeros_m, zeros = np.zeros((n_nodes, n_m)), np.zeros(n_nodes)
    return Trajectory(
        model="finger", integrator="test ramp", t_s=t, q=q,
        v=np.tile(du / duration, (n_nodes, 1)), activation=act, dl_cc_m=zeros_m,
        v_cc_m_s=zeros_m, l_mtc_m=np.array([muscles.lengths(qi) for qi in q]),
        f_mtc_n=act * 2.4, kinetic_j=zeros, potential_j=zeros, work_j=zeros,
        muscle_names=muscles.names, fingertip_m=np.array(tip),
    )


@pytest.fixture(scope="module")
def result_dir(finger, finger_muscles, tmp_path_factory):
    model, muscles = finger, finger_muscles
    d = tmp_path_factory.mktemp("result")
    make_trajectory(model, muscles).save(d / "trajectory.npz")
    (d / "summary.json").write_text(json.dumps({"target_box": list(TARGET_BOX)}))
    return d


@pytest.fixture(scope="module")
def page(finger, finger_muscles, result_dir):
    """animation.html of the result, and what the viewer says it shows."""
    model, muscles = finger, finger_muscles
    traj = Trajectory.load(result_dir / "trajectory.npz")
    with MuscleViewer(model, muscles) as viewer:
        viewer.animate(traj, target_box=TARGET_BOX)
        path = viewer.save_html(result_dir / "animation.html")
        info = dict(viewer.info)
    return path, info, traj


def page_commands(text: str) -> list[dict]:
    """The meshcat commands a page replays."""
    blobs = re.findall(r'^"([A-Za-z0-9+/=]+)",?$', text, flags=re.M)
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


def alive(pid: int) -> bool:
    """Whether a process exists and is not a zombie."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        return True
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


# --------------------------------------------------------------------------------------
# pure helpers
# --------------------------------------------------------------------------------------
def test_choose_slowdown():
    assert choose_slowdown(0.05) == 60.0  # plays in 3 s
    assert choose_slowdown(0.07) == 50.0  # 42.9 -> 50: 3.5 s
    assert choose_slowdown(0.002) == 1500.0
    assert choose_slowdown(3.0) == 1.0
    assert choose_slowdown(20.0) == 1.0  # never sped up
    for d in (0.0011, 0.013, 0.05, 0.37, 1.9):
        assert 3.0 <= d * choose_slowdown(d) < 4.5 + 1e-9
    with pytest.raises(errors.ViewerError, match="positive"):
        choose_slowdown(0.0)


def test_level_colors():
    assert level_color(0.0) == pytest.approx(LOW_COLOR)
    assert level_color(1.0) == pytest.approx(HIGH_COLOR)
    assert level_color(7.0) == pytest.approx(HIGH_COLOR)
    assert level_color(float("nan")) != level_color(0.0)


# --------------------------------------------------------------------------------------
# the static page
# --------------------------------------------------------------------------------------
def test_static_page_is_self_contained_and_animated(page):
    path, info, traj = page
    text = path.read_text(encoding="utf-8")
    # no external resources at all: every script is inline
    assert not re.search(r"<(script|link|img|iframe)\b[^>]*\b(src|href)\s*=", text, re.I)
    assert not re.search(r"""\b(src|href)\s*=\s*["']?\s*(https?:)?//""", text, re.I)
    assert "MeshCat.Viewer" in text and "musclefinger-overlay" in text
    # the slow-down is in the title and the overlay
    title = re.search(r"<title>(.*?)</title>", text).group(1)
    assert "60\N{MULTIPLICATION SIGN}" in title and "0.05 s plays in 3 s" in title
    assert info["slowdown"] == 60.0 and info["playback_s"] == pytest.approx(3.0)

    cmds = page_commands(text)
    assert cmds[-1]["type"] == "set_animation"  # replayed after every object
    assert sum(c["type"] == "set_animation" for c in cmds) == 1
    anims = cmds[-1]["animations"]
    paths = {a["path"] for a in anims}
    assert any(p.startswith("/meshcat/pinocchio/visuals/") for p in paths)
    assert any(p.startswith("/meshcat/musclefinger/muscles/MFDP/") for p in paths)
    assert "/meshcat/musclefinger/fingertip/marker" in paths
    names = {t["name"] for a in anims for t in a["clip"]["tracks"]}
    assert {".position", ".quaternion", ".scale", ".material.color"} <= names
    # frame limits: <= 60 per second of playback, <= MAX_FRAMES, spanning the playback
    assert 2 <= info["n_frames"] <= MAX_FRAMES and info["fps"] <= 60.0 + 1e-9
    track = next(t for a in anims if a["path"].endswith("/MFDP/p0")
                 for t in a["clip"]["tracks"] if t["name"] == ".position")
    times = np.frombuffer(track["times"].data, dtype=np.float32) / anims[0]["clip"]["fps"]
    assert times.size == info["n_frames"]
    assert times[0] == 0.0 and times[-1] == pytest.approx(3.0, rel=1e-5)
    assert np.all(np.diff(times) >= 1.0 / 60.0 - 1e-6)
    # the scene: skeleton, muscles, trace, target box, camera
    objects = {c["path"] for c in cmds if c["type"] == "set_object"}
    assert "/meshcat/musclefinger/fingertip/trace" in objects
    assert "/meshcat/musclefinger/target_box/fill" in objects
    assert sum(p.startswith("/meshcat/pinocchio/visuals/") for p in objects) == 4
    assert any(c["type"] == "set_property" and c["path"] == "/Cameras/default/rotated/<object>"
               for c in cmds)


def test_write_animation_html_is_atomic(finger, finger_muscles, tmp_path, monkeypatch):
    model, muscles = finger, finger_muscles
    traj = make_trajectory(model, muscles, n_nodes=41)
    out = tmp_path / "animation.html"
    assert write_animation_html(model, muscles, traj, out) == out
    first = out.read_bytes()
    assert b"musclefinger-overlay" in first
    assert [p.name for p in tmp_path.iterdir()] == ["animation.html"]

    def broken_replace(src, dst):
        raise OSError("disk full (simulated)")

    monkeypatch.setattr(musclefinger.fileio.os, "replace", broken_replace)
    with pytest.raises(OSError, match="simulated"):
        write_animation_html(model, muscles, traj, out, slowdown=10.0)
    assert out.read_bytes() == first  # the old page is intact
    assert [p.name for p in tmp_path.iterdir()] == ["animation.html"]  # no temporary left


def test_frame_rate_and_frame_count_limits(finger, finger_muscles):
    model, muscles = finger, finger_muscles
    long = make_trajectory(model, muscles, n_nodes=1201, duration=10.0)
    with MuscleViewer(model) as viewer:  # skeleton only
        viewer.animate(long)
        assert viewer.info["slowdown"] == 1.0 and viewer.info["label"] == "real time"
        assert viewer.info["n_frames"] == 301 and viewer.info["fps"] == pytest.approx(30.0)
        viewer.animate(long, fps=60)
        assert viewer.info["n_frames"] == MAX_FRAMES
        assert viewer.info["fps"] <= 60.0
        cmds = page_commands(viewer.static_html())
        assert "srcdoc=" in viewer.jupyter_cell().data  # inline page without a server
    assert not any("musclefinger/muscles" in c.get("path", "") for c in cmds)
    # the skeleton without muscles stays opaque
    assert not any(c["type"] == "set_property" and c["property"] == "color" for c in cmds)


# --------------------------------------------------------------------------------------
# headless browser
# --------------------------------------------------------------------------------------
def chromium_binary() -> str:
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    if found:
        return found
    if os.environ.get("MUSCLEFINGER_REQUIRE_BROWSER") == "1":
        pytest.fail("MUSCLEFINGER_REQUIRE_BROWSER=1 but neither chromium nor chromium-browser "
                    "is on PATH")
    pytest.skip("headless Chromium not found (chromium / chromium-browser); install it, e.g. "
                "apt-get install chromium, to run the browser test")


def screenshot(browser: str, page: Path, fragment: str, out: Path, profile: Path) -> np.ndarray:
    """Render ``page#fragment`` in headless Chromium; the PNG as an (H, W, 3) float array."""
    cmd = [
        browser, "--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        "--no-first-run", "--hide-scrollbars", f"--user-data-dir={profile}",
        f"--screenshot={out}", f"--window-size={WINDOW[0]},{WINDOW[1]}",
        "--virtual-time-budget=1500", page.as_uri() + fragment,
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)
    try:
        _, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        pytest.fail(f"chromium did not finish {page.name}{fragment} within 60 s")
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # helpers of the chromium we started, if any
        except ProcessLookupError:
            pass
    assert out.is_file(), f"chromium wrote no screenshot: {err.decode(errors='replace')[-2000:]}"
    img = mpimg.imread(out)
    return np.asarray(img[..., :3], dtype=float)


def project(points: np.ndarray, camera: dict, size: tuple[int, int]) -> np.ndarray:
    """Pixel coordinates (x right, y down) of world points seen by the viewer's camera."""
    pos, target, up = (np.asarray(camera[k], dtype=float) for k in ("position", "target", "up"))
    fwd = (target - pos) / np.linalg.norm(target - pos)
    right = np.cross(fwd, up)
    right /= np.linalg.norm(right)
    upv = np.cross(right, fwd)
    rel = np.asarray(points) - pos
    x, y, z = rel @ right, rel @ upv, rel @ fwd
    tan_half = math.tan(math.radians(camera["fov_deg"]) / 2.0)
    w, h = size
    return np.column_stack([(x / (z * tan_half * w / h) + 1.0) / 2.0 * w,
                            (1.0 - y / (z * tan_half)) / 2.0 * h])


def blue_mask(img):
    return (img[..., 2] - np.maximum(img[..., 0], img[..., 1]) > 0.2) & (img[..., 2] > 0.45)


def red_mask(img):
    return (img[..., 0] - np.maximum(img[..., 1], img[..., 2]) > 0.25) & (img[..., 0] > 0.5)


def near_fraction(mask: np.ndarray, pixels: np.ndarray, radius: int = 6) -> float:
    h, w = mask.shape
    inside = [(int(round(x)), int(round(y))) for x, y in pixels if 0 <= x < w and 0 <= y < h]
    hits = [mask[max(0, y - radius): y + radius + 1, max(0, x - radius): x + radius + 1].any()
            for x, y in inside]
    return sum(hits) / max(1, len(inside))


@pytest.mark.browser
def test_render_in_headless_chromium(finger_muscles, page, tmp_path):
    browser = chromium_binary()
    muscles = finger_muscles
    path, info, traj = page
    end = info["playback_s"]  # the last frame (the page pauses there)
    img_a = screenshot(browser, path, "#t=0", tmp_path / "frame_a.png", tmp_path / "profile_a")
    img_b = screenshot(browser, path, f"#t={end}", tmp_path / "frame_b.png",
                       tmp_path / "profile_b")
    shots = os.environ.get("MUSCLEFINGER_SHOTS_DIR")
    if shots:
        Path(shots).mkdir(parents=True, exist_ok=True)
        for name in ("frame_a.png", "frame_b.png"):
            shutil.copyfile(tmp_path / name, Path(shots) / name)
    assert img_a.shape[:2] == (WINDOW[1], WINDOW[0])

    region = np.ones(img_a.shape[:2], dtype=bool)
    region[:100] = False  # the text overlay (top left) and meshcat's controls (top right)
    for img, active, idle, q in ((img_a, blue_mask, red_mask, traj.q[0]),
                                 (img_b, red_mask, blue_mask, traj.q[-1])):
        # not blank: at least 2 % of the picture differs from the background
        scene = (np.abs(img - np.array(BACKGROUND_COLOR)).max(axis=-1) > 0.06) & region
        assert scene.mean() > 0.02, f"blank render: {scene.mean():.4f} of pixels drawn"
        # the muscles have the colour of their activation (blue at 0.01, red at 1) ...
        hot, cold = active(img) & region, idle(img) & region
        assert hot.sum() >= 300, f"only {hot.sum()} pixels of the expected muscle colour"
        assert cold.sum() < 0.1 * hot.sum()
        # ... and are where the model puts them, seen through the viewer's camera
        pts = np.vstack(muscles.point_positions(q))
        assert near_fraction(hot, project(pts, info["camera"], WINDOW)) >= 0.8
        # the muscle pixels lie within the drawn finger
        ys, xs = np.nonzero(hot)
        sy, sx = np.nonzero(scene)
        assert sx.min() <= xs.min() and xs.max() <= sx.max()
        assert sy.min() <= ys.min() and ys.max() <= sy.max()
    # the finger moved: the frames differ, and the muscle pixels went down (flexion, -z)
    changed = (np.abs(img_a - img_b).max(axis=-1) > 0.15) & region
    assert changed.mean() > 0.01
    ya = np.nonzero(blue_mask(img_a) & region)[0].mean()
    yb = np.nonzero(red_mask(img_b) & region)[0].mean()
    assert yb > ya + 10


# --------------------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------------------
def test_result_directory_without_trajectory(tmp_path, capsys):
    (tmp_path / "summary.json").write_text("{}")
    with pytest.raises(errors.ResultError) as exc:
        load_result(tmp_path)
    assert exc.value.file == str(tmp_path / "trajectory.npz")
    assert "simulate" in str(exc.value.valid)
    assert main(["view", str(tmp_path), "--no-wait"]) == 2
    err = capsys.readouterr().err
    assert "trajectory.npz" in err and "error" in err


def test_trajectory_of_the_wrong_size(finger, finger_muscles, tmp_path):
    model, muscles = finger, finger_muscles
    traj = make_trajectory(model, muscles, n_nodes=11)
    traj.q = traj.q[:, :5]
    traj.save(tmp_path / "trajectory.npz")
    with pytest.raises(errors.ResultError) as exc:
        load_result(tmp_path)
    assert exc.value.file.endswith("trajectory.npz") and "6 columns" in str(exc.value)
    with MuscleViewer(model, muscles) as viewer, pytest.raises(errors.ViewerError) as exc2:
        viewer.animate(traj)
    assert exc2.value.field == "q" and "(n_nodes, 6)" in str(exc2.value)
    with MuscleViewer(model, muscles) as viewer, pytest.raises(errors.ViewerError):
        viewer.show(np.zeros(5))


def test_bad_target_box_and_slowdown(finger, finger_muscles):
    model, muscles = finger, finger_muscles
    traj = make_trajectory(model, muscles, n_nodes=11)
    with MuscleViewer(model, muscles) as viewer:
        with pytest.raises(errors.ViewerError, match="target box"):
            viewer.animate(traj, target_box=(0.1, 0.0, -0.05, -0.03))
        with pytest.raises(errors.ViewerError, match="four numbers"):
            viewer.animate(traj, target_box="box")
        with pytest.raises(errors.ViewerError, match="slow-down"):
            viewer.animate(traj, slowdown=-2.0)


BARE_URDF = """\
<?xml version="1.0"?>
<robot name="bare">
  <link name="base"/>
  <joint name="hinge" type="revolute">
    <parent link="base"/><child link="rod"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="1" velocity="10"/>
  </joint>
  <link name="rod">
    <inertial>
      <origin xyz="0.04 0 0" rpy="0 0 0"/><mass value="0.01"/>
      <inertia ixx="1e-7" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/>
    </inertial>
  </link>
  <joint name="tip_joint" type="fixed">
    <parent link="rod"/><child link="fingertip"/><origin xyz="0.08 0 0" rpy="0 0 0"/>
  </joint>
  <link name="fingertip"/>
</robot>
"""


def test_model_without_visuals_draws_frames(tmp_path):
    urdf = tmp_path / "bare.urdf"
    urdf.write_text(textwrap.dedent(BARE_URDF))
    model = load_model(urdf)
    assert model.visual is None
    with pytest.warns(UserWarning, match="no visual geometry: drawing the coordinate frames"):
        viewer = MuscleViewer(model)
    with viewer:
        assert viewer.info["frames_drawn"] is True
        assert viewer.info["visual_geometry"] is False
        t = np.linspace(0.0, 0.05, 26)
        q = np.linspace(0.0, 1.2, 26)[:, None]
        zeros = np.zeros(26)
        traj = Trajectory(model="bare", integrator="test", t_s=t, q=q, v=q * 0,
                          activation=np.zeros((26, 0)), dl_cc_m=np.zeros((26, 0)),
                          v_cc_m_s=np.zeros((26, 0)), l_mtc_m=np.zeros((26, 0)),
                          f_mtc_n=np.zeros((26, 0)), kinetic_j=zeros, potential_j=zeros,
                          work_j=zeros)
        viewer.animate(traj)
        text = viewer.static_html()
    assert "no visual geometry: body frames drawn" in text
    cmds = page_commands(text)
    frames = {c["path"] for c in cmds if c["type"] == "set_object"
              and c["path"].startswith("/meshcat/pinocchio/frames/")}
    assert frames == {f"/meshcat/pinocchio/frames/{n}" for n in ("base", "rod", "fingertip")}
    anim_paths = {a["path"] for a in cmds[-1]["animations"]}
    assert "/meshcat/pinocchio/frames/rod" in anim_paths


def test_unknown_model_name(tmp_path, capsys):
    out = tmp_path / "unused.html"
    assert main(["view", "fingr", "--html", str(out)]) == 2
    err = capsys.readouterr().err
    assert "unknown" in err and "finger" in err
    assert not out.exists()


# --------------------------------------------------------------------------------------
# live server and the command line
# --------------------------------------------------------------------------------------
def test_live_server_starts_on_localhost_and_stops(finger, finger_muscles):
    model, muscles = finger, finger_muscles
    viewer = MuscleViewer(model, muscles, server=True)
    pid = viewer.server_pid
    try:
        assert re.match(r"^http://127\.0\.0\.1:\d+/static/$", viewer.url)
        assert alive(pid) and viewer.server_running()
        viewer.show(model.neutral(), [0.2, 0.5, 1.0])
        assert "MeshCat.Viewer" in viewer.static_html()
        assert viewer.url in viewer.jupyter_cell().data  # an iframe of the live page
    finally:
        viewer.close()
    assert not alive(pid) and not viewer.server_running()
    viewer.close()  # idempotent
    with pytest.raises(errors.ViewerError, match="closed"):
        viewer.show(model.neutral())
    with MuscleViewer(model, server=True) as other:
        pid2 = other.server_pid
        assert alive(pid2)
    assert not alive(pid2)


def test_cli_view_result_no_wait(result_dir):
    proc = subprocess.run(
        [sys.executable, "-m", "musclefinger.cli", "view", str(result_dir), "--no-wait"],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert re.search(r"at http://127\.0\.0\.1:\d+/static/", out)
    assert "slowed down 60\N{MULTIPLICATION SIGN}" in out and "plays in 3 s" in out
    pid = int(re.search(r"pid (\d+)", out).group(1))
    assert not alive(pid), "the meshcat server outlived the command"
    assert "meshcat server stopped" in out


def test_cli_view_html_only(tmp_path, capsys):
    out = tmp_path / "finger.html"
    assert main(["view", "finger", "--html", str(out)]) == 0
    assert "neutral posture" in capsys.readouterr().out
    text = out.read_text(encoding="utf-8")
    assert "<title>musclefinger: finger</title>" in text
    assert not any(c["type"] == "set_animation" for c in page_commands(text))
    assert main(["view", str(out.parent), "--html", str(tmp_path / "x.html")]) == 2


# --------------------------------------------------------------------------------------
# the muscle drawing
# --------------------------------------------------------------------------------------
def test_path_point_indices_locate_the_points_in_the_drawn_paths(finger, finger_muscles):
    model, muscles = finger, finger_muscles
    rng = np.random.default_rng(5)
    for _ in range(5):
        q = pin.integrate(model.pin, model.neutral(), rng.uniform(-0.8, 0.8, model.nv))
        drawn = muscles.path_polylines(q, arc_samples=5, point_indices=True)
        plain = muscles.path_polylines(q, arc_samples=5)
        for (poly, idx), same, pts in zip(drawn, plain, muscles.point_positions(q), strict=True):
            assert np.array_equal(poly, same)
            assert idx[0] == 0 and idx[-1] == len(poly) - 1 and np.all(np.diff(idx) > 0)
            assert np.array_equal(poly[idx], pts)


def test_muscles_drawn_as_chords_with_a_warning_when_paths_fail(finger, finger_muscles,
                                                                monkeypatch):
    model, muscles = finger, finger_muscles

    def broken(*args, **kwargs):
        raise ValueError("no paths today (simulated)")

    monkeypatch.setattr(muscles, "path_polylines", broken)
    with pytest.warns(UserWarning, match="straight chords.*simulated"):
        viewer = MuscleViewer(model, muscles)
    with viewer:
        text = viewer.static_html()
    segments = {c["path"] for c in page_commands(text) if c["type"] == "set_object"
                and re.search(r"/muscles/[^/]+/s\d+/tube$", c["path"])}
    n_points = [len(p) for p in muscles.point_positions(model.neutral())]
    assert len(segments) == sum(n - 1 for n in n_points)


def test_one_rule_for_muscles_of_another_model(finger, finger_muscles, arm, arm_muscles):
    again = load_model("finger")  # the same URDF loaded twice: the muscles fit
    assert finger_muscles.fits(finger) and finger_muscles.fits(again)
    assert not arm_muscles.fits(finger) and not finger_muscles.fits(arm)
    with pytest.raises(errors.ViewerError, match="different model") as exc:
        MuscleViewer(finger, arm_muscles)
    assert exc.value.value == arm.name
    sched = ActivationSchedule.constant(1.0, arm_muscles.hill)
    with pytest.raises(errors.ParameterError, match="different model") as exc2:
        simulate_classic(finger, arm_muscles, sched, t_end_s=0.01)
    assert exc2.value.field == "muscles"


def test_result_folder_is_shown_with_the_model_file_it_was_made_from(finger, tmp_path):
    """A custom URDF whose robot is called ``finger`` is not shown as the bundled finger."""
    urdf = tmp_path / "custom.urdf"
    urdf.write_text(textwrap.dedent(BARE_URDF).replace('robot name="bare"', 'robot name="finger"'))
    custom = load_model(urdf)
    assert custom.name == "finger" and custom.nq != finger.nq
    ident = model_identity(custom)
    assert ident["file"] == str(urdf.resolve())
    assert ident["sha256"] == hashlib.sha256(urdf.read_bytes()).hexdigest()
    assert model_identity(finger)["sha256"] != ident["sha256"]
    n = 11
    t = np.linspace(0.0, 0.01, n)
    q = np.linspace(0.0, 0.5, n)[:, None]
    zeros, none = np.zeros(n), np.zeros((n, 0))
    Trajectory(model="finger", integrator="test", t_s=t, q=q, v=q * 0, activation=none,
               dl_cc_m=none, v_cc_m_s=none, l_mtc_m=none, f_mtc_n=none, kinetic_j=zeros,
               potential_j=zeros, work_j=zeros).save(tmp_path / "trajectory.npz")
    summary = {"model_file": ident["file"], "model_sha256": ident["sha256"]}
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    res = load_result(tmp_path)
    assert res.model.source.resolve() == urdf.resolve() and res.muscles is None
    # the file changed since: its hash no longer matches, so the name decides (the bundled
    # finger), which the trajectory does not fit
    urdf.write_text(urdf.read_text() + "\n")
    with pytest.raises(errors.ResultError, match="does not fit"):
        load_result(tmp_path)


def test_simulation_summary_records_the_model_file(tmp_path):

    summary = run_simulation("finger", "variational", dt_s=1e-4, t_end_s=0.002, out=tmp_path,
                             compile=False, html=False, plots=False, progress=False)
    assert summary["model_file"] == str(load_model("finger").source.resolve())
    assert len(summary["model_sha256"]) == 64
    assert load_result(tmp_path).model.source.resolve() == Path(summary["model_file"])


def test_colour_by_excitation(finger, finger_muscles, tmp_path):
    """``color_by="excitation"`` colours the muscles by the excitations where the
    trajectory has them, else by the activations (as the export's controls)."""
    import dataclasses


    assert COLOR_BY == ("activation", "excitation", "force")
    base = make_trajectory(finger, finger_muscles, n_nodes=41)
    exc = base.activation[::-1].copy()  # falls 1 -> 0.01 while the activation rises
    with_exc = dataclasses.replace(base, excitation=exc)

    def first_colors(viewer, traj, name):
        viewer.animate(traj)
        text = viewer.save_html(tmp_path / name).read_text(encoding="utf-8")
        anims = page_commands(text)[-1]["animations"]
        track = next(t for a in anims if a["path"].startswith(
            "/meshcat/musclefinger/muscles/MFDP/") for t in a["clip"]["tracks"]
            if t["name"] == ".material.color")
        return np.frombuffer(track["values"].data, dtype=np.float32)[:3], text

    with MuscleViewer(finger, finger_muscles, color_by="excitation") as viewer:
        levels = _levels(viewer.scene, with_exc, 41, "excitation")
        np.testing.assert_array_equal(levels, np.clip(exc, 0.0, 1.0))
        np.testing.assert_array_equal(_levels(viewer.scene, base, 41, "excitation"),
                                      _levels(viewer.scene, base, 41, "activation"))
        rgb, text = first_colors(viewer, with_exc, "e.html")
        assert viewer.info["muscle_colors"] == "excitation" and "excitation 0" in text
        np.testing.assert_allclose(rgb, HIGH_COLOR, atol=1e-6)  # e_0 = 1
        rgb, text = first_colors(viewer, base, "a.html")
        assert viewer.info["muscle_colors"] == "activation" and "excitation 0" not in text
        np.testing.assert_allclose(rgb, level_color(0.01), atol=1e-6)
    with MuscleViewer(finger, finger_muscles) as viewer:  # the default: the activation
        rgb, _ = first_colors(viewer, with_exc, "d.html")
        assert viewer.info["muscle_colors"] == "activation"
        np.testing.assert_allclose(rgb, level_color(0.01), atol=1e-6)
    with pytest.raises(errors.ViewerError, match="'excitation'"):
        MuscleViewer(finger, finger_muscles, color_by="excitations")


def test_objects_and_contact_forces_are_drawn_and_animated(finger):
    """A finger striking a free ball: the ball's primitive joins the skeleton's geometry and
    follows its free flyer; each contact pair has an arrow whose animation track carries
    position, orientation and length (the force's magnitude over the force scale)."""
    tip = finger.fingertip_frame
    data = finger.create_data()
    pin.framesForwardKinematics(finger.pin, data, finger.neutral())
    x_tip = data.oMf[finger.frame_id(tip)].translation
    ball = SceneObject("ball", "sphere", (0.01,), 0.03, tuple(x_tip + [0.0, 0.0, -0.0165]))
    scene = add_objects(finger, [ball]).with_gravity([0, 0, 0])
    contacts = ContactSet(scene, [ContactPair(ContactSphere(tip, 0.006),
                                              ContactSphere("ball", 0.01),
                                              ContactParameters.finger_pulp())])
    v0 = np.zeros(scene.nv)
    v0[finger.joint_tangent_slices()["pip"]] = 20.0
    traj = VariationalIntegrator(scene, None, 2e-4, contacts=contacts, compile=False).run(
        None, 0.02, v0=v0)
    assert traj.contact_normal_force_n.max() > 0.05
    with MuscleViewer(scene) as viewer:
        viewer.animate(traj)
        cmds = page_commands(viewer.static_html())
    objects = [c["path"] for c in cmds if c["type"] == "set_object"]
    assert any("object_ball" in p for p in objects)
    arrow = [p for p in objects if "musclefinger/contacts/" in p]
    assert len(arrow) == 1
    anims = cmds[-1]["animations"]
    tracks = {t["name"] for a in anims if a["path"] == arrow[0]
              for t in a["clip"]["tracks"]}
    assert {".position", ".quaternion", ".scale"} <= tracks
    assert any(a["path"].endswith("object_ball") for a in anims)  # the ball moves
