"""Bad input, one case per kind: every case must raise a typed error from
``musclefinger.errors`` whose message names the culprit (file, field, value).

Each case is ``(id, action, error class, needles)``: ``action(ctx)`` must raise the class
and every needle must appear in the message. ``ctx`` holds the models, muscle sets and
integrators (built once) and ``ctx.tmp`` a fresh folder for the files a case writes.
"""

from __future__ import annotations

import io
import json
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest

import musclefinger as mf
from musclefinger import errors
from musclefinger.checks import check_output_dir, time_grid
from musclefinger.dynamics.classic import simulate_classic
from musclefinger.dynamics.schedules import JointTorqueSchedule
from musclefinger.dynamics.trajectory import ActivationSchedule, Trajectory
from musclefinger.dynamics.variational import VariationalIntegrator
from musclefinger.experiments import prepare_experiment, run_simulation, simulate
from musclefinger.fileio import load_json
from musclefinger.muscles import Muscle, MuscleSet, PathPoint, load_muscles

PE, MFE, URE, RE = (errors.ParameterError, errors.MuscleFileError, errors.URDFParseError,
                    errors.ResultError)

# ---------------------------------------------------------------------------------- files
URDF = """<?xml version="1.0"?>
<robot name="two">
  <link name="base"/>
  <link name="arm">
    <inertial>
      <origin xyz="{com}" rpy="0 0 0"/>
      <mass value="{mass}"/>
      <inertia ixx="{ixx}" ixy="{ixy}" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/>
    </inertial>
  </link>
  <joint name="hinge" type="revolute">
    <parent link="base"/>
    <child link="arm"/>
    <origin xyz="{origin}" rpy="0 0 0"/>
    <axis xyz="{axis}"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
</robot>
"""
GOOD = dict(com="0.1 0 0", mass="1.0", ixx="1e-3", ixy="0", origin="0 0 0", axis="0 0 1")

MUSCLES = """format = "musclefinger-muscles"
version = 1
[hill]
{hill}
[[muscles]]
name = "M1"
tendon_length_m = {tendon}
points = [
  {{ frame = "{frame}", position_m = {p0} }},
  {{ frame = "distal", position_m = [0.01, 0.0, -0.0065] }},
]
"""
GOOD_M = dict(hill="f_im_n = 2.4", tendon="0.01", frame="hand", p0="[-0.02, 0.0, -0.01]")


def urdf(ctx, **kw) -> Path:
    path = ctx.tmp / "m.urdf"
    path.write_text(URDF.format(**{**GOOD, **kw}))
    return path


def massless(ctx):
    """The template's hinge carrying a body without mass or inertia."""
    path = ctx.tmp / "massless.urdf"
    path.write_text(URDF.format(**{**GOOD, "mass": "0", "ixx": "0"})
                    .replace('iyy="1e-3"', 'iyy="0"').replace('izz="1e-3"', 'izz="0"'))
    return mf.load_model(path)


def muscle_file(ctx, text: str | None = None, **kw) -> Path:
    path = ctx.tmp / "m.toml"
    path.write_text(text if text is not None else MUSCLES.format(**{**GOOD_M, **kw}))
    return path


def load_urdf(**kw):
    return lambda ctx: mf.load_model(urdf(ctx, **kw))


def load_mfile(text: str | None = None, **kw):
    return lambda ctx: load_muscles(ctx.finger, muscle_file(ctx, text, **kw))


def write_bytes(ctx, name: str, data: bytes) -> Path:
    path = ctx.tmp / name
    path.write_bytes(data)
    return path


def npz_bytes(**arrays) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def altered(ctx, name: str, **changes) -> Path:
    """The valid trajectory.npz with some arrays replaced."""
    with np.load(io.BytesIO(ctx.traj_bytes)) as z:
        arrays = {k: z[k] for k in z.files}
    arrays.update(changes)
    return write_bytes(ctx, name, npz_bytes(**arrays))


def truncated(ctx) -> Path:
    data = ctx.traj_bytes
    return write_bytes(ctx, "cut.npz", data[: len(data) // 2])


def cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "musclefinger.cli", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=600, check=False)


class CLIError(Exception):
    """A command-line run that failed the way bad input must: exit 2, one error line."""


def run_cli(*args: str):
    def action(ctx):
        proc = cli(*(a.format(tmp=ctx.tmp) for a in args), cwd=ctx.tmp)
        lines = proc.stderr.strip().splitlines()
        if (proc.returncode == 2 and len(lines) == 1 and "Traceback" not in proc.stderr
                and lines[0].startswith("musclefinger ")):
            raise CLIError(lines[0])
        raise AssertionError(f"exit {proc.returncode}: {proc.stderr}")
    return action


def file_at_out(ctx) -> Path:
    (ctx.tmp / "afile").write_text("x")
    return ctx.tmp / "afile"


def vi_run(**kw):
    return lambda ctx: ctx.vi.run(kw.pop("schedule", ctx.flexors), kw.pop("t_end", 1e-3), **kw)


def classic_run(**kw):
    def action(ctx):
        args = dict(method="rk45", t_end_s=1e-3, dt_s=1e-4)
        args.update(kw)
        sched = args.pop("schedule", ctx.flexors)
        return simulate_classic(ctx.finger, ctx.muscles, sched, **args)
    return action


def quat(value):
    """A finger configuration whose MCP quaternion is ``value``."""
    q = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0])
    q[:4] = value
    return q


CASES = [
    # ------------------------------------------------------------ URDF inertial data
    ("urdf-mass-nan", load_urdf(mass="nan"), URE, ["mass", "'arm'", "nan"]),
    ("urdf-mass-inf", load_urdf(mass="inf"), URE, ["mass", "'arm'", "inf"]),
    ("urdf-mass-text", load_urdf(mass="heavy"), URE, ["mass", "heavy"]),
    ("urdf-mass-negative", load_urdf(mass="-1"), URE, ["mass", "negative", "-1"]),
    ("urdf-mass-empty", load_urdf(mass=""), URE, ["mass", "'arm'"]),
    ("urdf-mass-two-numbers", load_urdf(mass="1 2"), URE, ["mass", "1 2"]),
    ("urdf-inertia-nan", load_urdf(ixx="nan"), URE, ["ixx", "'arm'"]),
    ("urdf-inertia-text", load_urdf(ixx="big"), URE, ["ixx", "big"]),
    ("urdf-inertia-negative-diagonal", load_urdf(ixx="-1e-3"), URE,
     ["positive semi-definite", "'arm'"]),
    ("urdf-inertia-indefinite", load_urdf(ixy="0.5"), URE, ["positive semi-definite", "ixy"]),
    ("urdf-com-inf", load_urdf(com="0 0 inf"), URE, ["inertial/origin@xyz", "inf"]),
    ("urdf-com-short", load_urdf(com="0 0"), URE, ["inertial/origin@xyz", "'0 0'"]),
    ("urdf-axis-zero", load_urdf(axis="0 0 0"), URE, ["axis", "zero length", "'hinge'"]),
    ("urdf-axis-nan", load_urdf(axis="nan 0 1"), URE, ["axis@xyz", "nan 0 1"]),
    ("urdf-axis-two", load_urdf(axis="0 1"), URE, ["axis@xyz", "'0 1'"]),
    ("urdf-joint-origin-text", load_urdf(origin="a b c"), URE, ["origin@xyz", "a b c"]),
    ("urdf-not-utf8", lambda ctx: mf.load_model(write_bytes(
        ctx, "latin.urdf", URDF.format(**GOOD).replace("two", "tw\xf6").encode("latin-1"))),
     errors.ModelFileError, ["UTF-8", "latin.urdf", "0xf6"]),
    ("urdf-malformed", lambda ctx: mf.load_model(write_bytes(ctx, "x.urdf", b"<robot><link>")),
     URE, ["malformed XML", "x.urdf"]),
    ("urdf-root-not-robot", lambda ctx: mf.load_model(write_bytes(ctx, "x.urdf", b"<r/>")),
     URE, ["<robot>", "<r>"]),
    ("urdf-entity-bomb", lambda ctx: mf.load_model(write_bytes(ctx, "bomb.urdf", (
        '<?xml version="1.0"?><!DOCTYPE r [<!ENTITY a "aaaaaaaaaa">'
        + "".join(f'<!ENTITY {c} "{("&" + p + ";") * 10}">'
                  for p, c in zip("abcdefgh", "bcdefghi", strict=True))
        + ']><robot name="&i;"><link name="l"/></robot>').encode())),
     URE, ["bomb.urdf", "amplification"]),
    ("urdf-external-entity", lambda ctx: mf.load_model(write_bytes(ctx, "xxe.urdf", (
        b'<?xml version="1.0"?><!DOCTYPE r [<!ENTITY x SYSTEM "file:///etc/hostname">]>'
        b'<robot name="&x;"><link name="l"/></robot>'))), URE, ["xxe.urdf", "external entity"]),
    ("urdf-missing", lambda ctx: mf.load_model(ctx.tmp / "none.urdf"), errors.ModelFileError,
     ["not found", "none.urdf"]),
    ("urdf-folder", lambda ctx: mf.load_model(str(ctx.tmp) + "/"), errors.ModelFileError,
     ["folder"]),
    ("model-name-misspelt", lambda ctx: mf.load_model("fnger"), errors.UnknownNameError,
     ["fnger", "did you mean 'finger'"]),
    ("fingertip-frame-unknown", lambda ctx: mf.load_model("finger", fingertip_frame="tipp"),
     errors.UnknownNameError, ["tipp", "fingertip"]),
    ("fuse-option", lambda ctx: mf.load_model("finger", fuse_ball_joints="yes"),
     errors.ModelError, ["fuse_ball_joints", "'yes'"]),
    ("model-free-flyer-string", lambda ctx: mf.load_model("finger", free_flyer="no"), PE,
     ["free_flyer", "'no'"]),
    ("model-path-number", lambda ctx: mf.load_model(3), errors.ModelFileError,
     ["path_or_name", "int"]),
    ("muscle-set-string", lambda ctx: MuscleSet(ctx.finger, "MFDP"), errors.MusclePathError,
     ["muscles", "str", "Muscle"]),
    ("muscle-file-number", lambda ctx: load_muscles(ctx.finger, 5), MFE,
     ["path_or_bundled_name", "int"]),
    ("gravity-shape", lambda ctx: ctx.finger.with_gravity([0, -9.81]), PE,
     ["gravity", "shape (2,)"]),
    ("gravity-nan", lambda ctx: ctx.finger.with_gravity([0, 0, np.nan]), PE,
     ["gravity", "nan"]),
    ("gravity-text", lambda ctx: ctx.finger.with_gravity("down"), PE, ["gravity", "down"]),
    # ------------------------------------------------------------------ muscle files
    ("toml-not-utf8", lambda ctx: load_muscles(ctx.finger, write_bytes(
        ctx, "m.toml", MUSCLES.format(**GOOD_M).replace("M1", "M\xe9").encode("latin-1"))),
     MFE, ["UTF-8", "m.toml", "0xe9"]),
    ("toml-nested-arrays", load_mfile('format = "musclefinger-muscles"\nx = '
                                      + "[" * 5000 + "]" * 5000 + "\n"),
     MFE, ["nested too deeply", "depth 5000", "m.toml"]),
    ("toml-nested-tables", load_mfile("x = " + "{a = " * 3000 + "1" + "}" * 3000 + "\n"),
     MFE, ["nested too deeply", "m.toml"]),
    ("toml-malformed", load_mfile("format = = 3"), MFE, ["malformed TOML", "m.toml"]),
    ("toml-wrong-format", load_mfile('format = "other"\n'), MFE, ["format", "'other'"]),
    ("toml-unknown-top-key", load_mfile("muscels = 1\n" + MUSCLES.format(**GOOD_M)), MFE,
     ["muscels", "did you mean 'muscles'"]),
    ("toml-version", load_mfile(MUSCLES.format(**GOOD_M).replace("version = 1", "version = 7")),
     MFE, ["version", "7"]),
    ("toml-hill-misspelt", load_mfile(hill="f_im = 2.4"), MFE, ["f_im", "did you mean"]),
    ("toml-hill-string", load_mfile(hill='f_im_n = "2.4"'), MFE, ["hill.f_im_n", "2.4"]),
    ("toml-hill-nan", load_mfile(hill="f_im_n = nan"), MFE, ["hill.f_im_n", "nan"]),
    ("toml-hill-negative", load_mfile(hill="f_im_n = -2.4"), MFE, ["f_im_n", "-2.4"]),
    ("toml-frame-misspelt", load_mfile(frame="hnd"), errors.MusclePathError,
     ["hnd", "did you mean 'hand'", "m.toml"]),
    ("toml-position-short", load_mfile(p0="[0.0, 0.0]"), MFE, ["position_m", "M1"]),
    ("toml-position-text", load_mfile(p0='["a", 0.0, 0.0]'), MFE, ["position_m", "M1"]),
    ("toml-tendon-text", load_mfile(tendon='"long"'), MFE, ["tendon_length_m", "long"]),
    ("toml-tendon-negative", load_mfile(tendon="-0.1"), MFE, ["tendon_length_m", "-0.1"]),
    ("toml-tendon-longer-than-path", load_mfile(tendon="0.5"), errors.MusclePathError,
     ["l_MTC", "M1", "tendon 0.5"]),
    ("toml-infinite-path", load_mfile(p0="[1e308, -1e308, 1e308]"), errors.MusclePathError,
     ["l_MTC", "M1", "inf"]),
    ("toml-no-muscles", load_mfile('format = "musclefinger-muscles"\nmuscles = []\n'), MFE,
     ["muscles", "non-empty"]),
    ("toml-missing-file", lambda ctx: load_muscles(ctx.finger, ctx.tmp / "none.toml"), MFE,
     ["not found", "none.toml"]),
    ("muscle-duplicate-names", lambda ctx: MuscleSet(ctx.finger, [ctx.muscles.muscles[0]] * 2),
     errors.MusclePathError, ["unique", "MFDP"]),
    ("muscle-one-point", lambda ctx: Muscle("X", (PathPoint("hand", (0.0, 0.0, 0.0)),)),
     errors.MusclePathError, ["two points", "X"]),
    ("muscle-infinite-length-api", lambda ctx: MuscleSet(ctx.finger, [Muscle("X", (
        PathPoint("hand", (1e308, 1e308, 0.0)), PathPoint("distal", (-1e308, 0.0, 0.0))))]),
     errors.MusclePathError, ["l_MTC", "'X'"]),
    ("muscle-zero-length-api", lambda ctx: MuscleSet(ctx.finger, [Muscle("Y", (
        PathPoint("hand", (0.0, 0.0, 0.0)), PathPoint("distal", (0.01, 0.0, 0.0))),
        tendon_length_m=1.0)]), errors.MusclePathError, ["l_MTC", "'Y'"]),
    # -------------------------------------------------------------- results on disk
    ("npz-not-zip", lambda ctx: Trajectory.load(write_bytes(ctx, "t.npz", b"hello")), RE,
     ["t.npz", "zip"]),
    ("npz-empty-file", lambda ctx: Trajectory.load(write_bytes(ctx, "e.npz", b"")), RE,
     ["e.npz"]),
    ("npz-truncated", lambda ctx: Trajectory.load(truncated(ctx)), RE, ["cut.npz"]),
    ("npz-missing-arrays", lambda ctx: Trajectory.load(write_bytes(
        ctx, "few.npz", npz_bytes(t_s=np.zeros(2)))), RE, ["few.npz", "q"]),
    ("npz-times-decreasing", lambda ctx: Trajectory.load(altered(
        ctx, "rev.npz", t_s=np.array([1e-4, 0.0]))), RE, ["rev.npz", "t_s", "increasing"]),
    ("npz-times-text", lambda ctx: Trajectory.load(altered(
        ctx, "txt.npz", t_s=np.array(["a", "b"]))), RE, ["txt.npz", "t_s"]),
    ("npz-rows-mismatch", lambda ctx: Trajectory.load(altered(
        ctx, "rows.npz", q=np.zeros((3, 6)))), RE, ["rows.npz", "field: q", "shape (3, 6)"]),
    ("npz-q-nan", lambda ctx: Trajectory.load(altered(
        ctx, "nan.npz", v=np.full((2, 5), np.nan))), RE, ["nan.npz", "field: v"]),
    ("npz-missing-file", lambda ctx: Trajectory.load(ctx.tmp / "nothing.npz"), RE,
     ["nothing.npz", "not found"]),
    # ---------------------------------------------------------------- the time grid
    ("grid-not-whole", lambda ctx: time_grid(1e-4, 1.5e-4), PE,
     ["whole number", "0.00015", "0.0001", "0.0002"]),
    ("grid-shorter-than-step", lambda ctx: time_grid(1e-4, 5e-5), PE,
     ["at least one time step", "5e-05"]),
    ("grid-dt-zero", lambda ctx: time_grid(0.0, 1.0), PE, ["dt_s", "0.0"]),
    ("grid-dt-negative", lambda ctx: time_grid(-1e-4, 1.0), PE, ["dt_s", "-0.0001"]),
    ("grid-dt-nan", lambda ctx: time_grid(float("nan"), 1.0), PE, ["dt_s", "nan"]),
    ("grid-dt-string", lambda ctx: time_grid("1e-4", 1.0), PE, ["dt_s", "'1e-4'"]),
    ("grid-dt-bool", lambda ctx: time_grid(True, 1.0), PE, ["dt_s", "True"]),
    ("grid-t-end-inf", lambda ctx: time_grid(1e-4, float("inf")), PE, ["t_end_s", "inf"]),
    ("grid-t-end-none", lambda ctx: time_grid(1e-4, None), PE, ["t_end_s", "None"]),
    ("grid-variational", vi_run(t_end=1.5e-4), PE, ["whole number", "0.00015", "0.0002"]),
    ("grid-rk45", classic_run(t_end_s=1.5e-4), PE, ["whole number", "0.00015", "0.0002"]),
    ("grid-rk8", classic_run(method="rk8", t_end_s=1.5e-4), PE, ["whole number", "0.00015"]),
    ("grid-experiment", lambda ctx: simulate(ctx.exp, "variational", dt_s=1e-4,
                                             t_end_s=2.5e-4), PE, ["whole number", "0.00025"]),
    ("grid-vi-dt", lambda ctx: VariationalIntegrator(ctx.finger, ctx.muscles, -1.0), PE,
     ["dt_s", "-1.0"]),
    # ------------------------------------------------------------ initial conditions
    ("q0-zero-quaternion-vi", vi_run(q0=quat([0, 0, 0, 0])), PE,
     ["quaternion", "'mcp'", "q0[0:4]", "0.0"]),
    ("q0-non-unit-vi", vi_run(q0=quat([0, 0, 0, 2])), PE, ["quaternion", "q0[0:4]", "2.0"]),
    ("q0-zero-quaternion-rk45", classic_run(q0=quat([0, 0, 0, 0])), PE,
     ["quaternion", "q0[0:4]"]),
    ("q0-non-unit-rk8", classic_run(method="rk8", q0=quat([0, 0.5, 0, 0.5])), PE,
     ["quaternion", "q0[0:4]"]),
    ("q0-nan-vi", vi_run(q0=quat([0, 0, 0, np.nan])), PE, ["q0", "nan"]),
    ("q0-size-vi", vi_run(q0=np.zeros(5)), PE, ["q0", "shape (5,)", "nq = 6"]),
    ("q0-size-rk45", classic_run(q0=np.zeros(5)), PE, ["q0", "shape (5,)"]),
    ("q0-text-vi", vi_run(q0="neutral"), PE, ["q0", "neutral"]),
    ("v0-size-vi", vi_run(v0=np.zeros(3)), PE, ["v0", "shape (3,)", "nv = 5"]),
    ("v0-nan-rk45", classic_run(v0=[0, 0, np.nan, 0, 0]), PE, ["v0", "nan"]),
    ("v0-size-rk8", classic_run(method="rk8", v0=np.zeros(6)), PE, ["v0", "shape (6,)"]),
    ("dl-cc0-size-vi", vi_run(dl_cc0_m=np.zeros(2)), PE, ["dl_cc0_m", "shape (2,)"]),
    ("dl-cc0-size-rk45", classic_run(dl_cc0_m=np.zeros(2)), PE, ["dl_cc0_m", "shape (2,)"]),
    ("free-flyer-zero-quaternion", lambda ctx: VariationalIntegrator(
        ctx.free, None, 1e-3, compile=False, gravity=[0, 0, 0]).run(
        None, 1e-3, q0=np.zeros(ctx.free.nq)), PE, ["quaternion", "root_joint", "q0[3:7]"]),
    ("singular-mass-free-flyer", lambda ctx: VariationalIntegrator(
        ctx.free, None, 1e-3, compile=False, gravity=[0, 0, 0]).run(None, 1e-3), PE,
     ["mass matrix", "singular", "moves no mass"]),
    ("singular-mass-massless-link-vi", lambda ctx: mf.simulate_variational(
        massless(ctx), t_end_s=1e-3, dt_s=1e-3, compile=False), PE, ["singular", "'hinge'"]),
    ("singular-mass-massless-link-rk45", lambda ctx: mf.simulate_classic(
        massless(ctx), t_end_s=1e-3, dt_s=1e-3), PE, ["singular", "'hinge'"]),
    # ------------------------------------------------------------------- schedules
    ("schedule-list-vi", vi_run(schedule=[1.0, 1.0, 0.01]), PE,
     ["schedule", "list", "ActivationSchedule"]),
    ("schedule-list-rk45", classic_run(schedule=[1.0, 1.0, 0.01]), PE,
     ["schedule", "list", "ActivationSchedule"]),
    ("schedule-array-vi", vi_run(schedule=np.ones(3)), PE, ["schedule", "ndarray"]),
    ("schedule-count-vi", lambda ctx: ctx.vi.run(ActivationSchedule.constant(
        [1.0], ctx.muscles.hill[:1]), 1e-3), PE, ["wrong number of muscles", "3"]),
    ("schedule-count-rk8", classic_run(method="rk8", schedule=ActivationSchedule.constant(
        [1.0], mf.load_muscles(mf.load_model("finger"), "finger").hill[:1])), PE,
     ["wrong number of muscles"]),
    ("schedule-missing-vi", vi_run(schedule=None), PE, ["needs an activation schedule", "3"]),
    ("schedule-missing-rk45", classic_run(schedule=None), PE, ["needs an activation schedule"]),
    ("levels-count", lambda ctx: ActivationSchedule.constant([1.0, 1.0], ctx.muscles.hill), PE,
     ["levels", "shape (2,)", "3"]),
    ("levels-text", lambda ctx: ActivationSchedule.constant("full", ctx.muscles.hill), PE,
     ["levels", "full"]),
    ("levels-above-one", lambda ctx: ActivationSchedule.constant([1.5, 1, 1], ctx.muscles.hill),
     PE, ["activation", "1.5"]),
    ("levels-below-a0", lambda ctx: ActivationSchedule.constant([1, 1, 0.0], ctx.muscles.hill),
     PE, ["activation", "0.0"]),
    ("params-not-hill", lambda ctx: ActivationSchedule.constant(1.0, [1, 2, 3]), PE,
     ["params", "HillParameters"]),
    ("sampled-shape", lambda ctx: ActivationSchedule.sampled(
        [0.0, 1.0], np.ones((2, 2)), ctx.muscles.hill), PE, ["values", "shape (2, 2)", "(2, 3)"]),
    ("sampled-rows", lambda ctx: ActivationSchedule.sampled(
        [0.0, 1.0, 2.0], np.ones((2, 3)), ctx.muscles.hill), PE, ["values", "shape (2, 3)"]),
    ("sampled-times", lambda ctx: ActivationSchedule.sampled(
        [0.0, 0.0], np.ones((2, 3)), ctx.muscles.hill), PE, ["t_s", "increase"]),
    ("sampled-nan", lambda ctx: ActivationSchedule.sampled(
        [0.0, 1.0], [[1, 1, 1], [1, np.nan, 1]], ctx.muscles.hill), PE, ["values", "nan"]),
    ("sampled-text", lambda ctx: ActivationSchedule.sampled(
        [0.0, "x"], np.ones((2, 3)), ctx.muscles.hill), PE, ["t_s"]),
    ("stimulated-text", lambda ctx: ActivationSchedule.step_response("yes", ctx.muscles.hill),
     PE, ["stimulated", "yes"]),
    ("stimulated-count", lambda ctx: ActivationSchedule.step_response(
        [True, False], ctx.muscles.hill), PE, ["stimulated", "3"]),
    ("torques-list-vi", vi_run(joint_torques=[0.0] * 5), PE,
     ["joint_torques", "list", "JointTorqueSchedule"]),
    ("torques-nv-vi", vi_run(joint_torques=JointTorqueSchedule.constant(np.zeros(3))), PE,
     ["joint_torques", "3", "nv = 5"]),
    ("torques-nv-rk45", classic_run(joint_torques=JointTorqueSchedule.constant(np.zeros(6))),
     PE, ["joint_torques", "6", "nv = 5"]),
    ("torques-nan", lambda ctx: JointTorqueSchedule.constant([0, np.nan]), PE,
     ["joint_torques", "nan"]),
    ("torques-text", lambda ctx: JointTorqueSchedule.constant("strong"), PE,
     ["joint_torques", "strong"]),
    ("torques-empty", lambda ctx: JointTorqueSchedule.constant([]), PE, ["joint_torques"]),
    ("torques-sampled-shape", lambda ctx: JointTorqueSchedule.sampled(
        [0.0, 1.0], np.zeros((3, 5))), PE, ["joint_torques.values", "shape (3, 5)"]),
    ("torques-sampled-times", lambda ctx: JointTorqueSchedule.sampled(
        [1.0, 0.5], np.zeros((2, 5))), PE, ["joint_torques.t_s", "increase"]),
    # ------------------------------------------------------------ integrator options
    ("vi-tol-string", lambda ctx: VariationalIntegrator(ctx.finger, ctx.muscles, 1e-4,
                                                        tol="1e-9"), PE, ["tol", "'1e-9'"]),
    ("vi-tol-negative", lambda ctx: VariationalIntegrator(ctx.finger, ctx.muscles, 1e-4,
                                                          tol=-1.0), PE, ["tol", "-1.0"]),
    ("vi-compile-no", lambda ctx: VariationalIntegrator(ctx.finger, ctx.muscles, 1e-4,
                                                        compile="no"), PE, ["compile", "'no'"]),
    ("vi-compile-int", lambda ctx: VariationalIntegrator(ctx.finger, ctx.muscles, 1e-4,
                                                         compile=2), PE, ["compile", "2"]),
    ("vi-chunk-string", lambda ctx: VariationalIntegrator(ctx.finger, ctx.muscles, 1e-4,
                                                          chunk="100"), PE, ["chunk", "'100'"]),
    ("vi-del-iterations-float", lambda ctx: VariationalIntegrator(
        ctx.finger, ctx.muscles, 1e-4, del_iterations=2.5), PE, ["del_iterations", "2.5"]),
    ("vi-max-iter-zero", lambda ctx: VariationalIntegrator(ctx.finger, ctx.muscles, 1e-4,
                                                           max_iter=0), PE, ["max_iter", "0"]),
    ("vi-smooth-string", lambda ctx: VariationalIntegrator(ctx.finger, ctx.muscles, 1e-4,
                                                           smooth="no"), PE, ["smooth", "'no'"]),
    ("vi-wrench-frame", lambda ctx: VariationalIntegrator(
        ctx.finger, ctx.muscles, 1e-4, wrench_frames=("fingertp",)), errors.UnknownNameError,
     ["fingertp", "did you mean 'fingertip'"]),
    ("vi-muscles-type", lambda ctx: VariationalIntegrator(ctx.finger, "finger", 1e-4), PE,
     ["muscles", "str"]),
    ("vi-muscles-other-model", lambda ctx: VariationalIntegrator(ctx.arm, ctx.muscles, 1e-4),
     PE, ["muscle set", "finger"]),
    ("vi-progress", vi_run(progress="bar"), PE, ["progress", "str"]),
    ("vi-gravity-shape", lambda ctx: VariationalIntegrator(ctx.finger, ctx.muscles, 1e-4,
                                                           gravity=[0, 0]), PE, ["gravity"]),
    ("rk45-rtol", classic_run(rtol="loose"), PE, ["rtol", "loose"]),
    ("rk45-atol", classic_run(atol=-1.0), PE, ["atol", "-1.0"]),
    ("rk45-progress", classic_run(progress=3), PE, ["progress", "int"]),
    ("rk45-method", classic_run(method="rk4"), errors.UnknownNameError, ["rk4", "did you mean"]),
    ("rk45-gravity", classic_run(gravity=[0, 0, "x"]), PE, ["gravity"]),
    ("experiment-name", lambda ctx: prepare_experiment("fingr"), errors.UnknownNameError,
     ["fingr", "did you mean 'finger'"]),
    ("experiment-integrator", lambda ctx: simulate(ctx.exp, "rk44"), errors.UnknownNameError,
     ["rk44", "did you mean"]),
    # ------------------------------------------------------------ output folders
    ("out-is-file", lambda ctx: check_output_dir(file_at_out(ctx)), RE, ["afile", "file"]),
    ("out-below-file", lambda ctx: check_output_dir(file_at_out(ctx) / "sub"), RE,
     ["afile", "below a file"]),
    ("run-simulation-out-file", lambda ctx: run_simulation(
        "finger", t_end_s=1e-4, out=file_at_out(ctx), html=False, plots=False,
        progress=False), RE, ["afile", "not a folder"]),
    # ------------------------------------------------------------ the command line
    ("cli-out-file", run_cli("simulate", "finger", "--out", "{tmp}/out.txt", "--quiet"),
     CLIError, ["out.txt", "file"]),
    ("cli-t-end", run_cli("simulate", "finger", "--t-end", "0.00015", "--quiet"), CLIError,
     ["whole number", "0.00015"]),
    ("cli-info-bad-urdf", run_cli("info", "{tmp}/m.urdf"), CLIError, ["mass", "'arm'"]),
    ("cli-info-muscles-not-utf8", run_cli("info", "finger", "--muscles", "{tmp}/m.toml"),
     CLIError, ["UTF-8", "m.toml"]),
]

# the files the command-line cases read
_CLI_FILES = {
    "cli-out-file": lambda ctx: (ctx.tmp / "out.txt").write_text("x"),
    "cli-info-bad-urdf": lambda ctx: urdf(ctx, mass="nan"),
    "cli-info-muscles-not-utf8": lambda ctx: write_bytes(ctx, "m.toml", b"name = '\xff'"),
}


@pytest.fixture(scope="module")
def shared():
    finger = mf.load_model("finger")
    muscles = load_muscles(finger, "finger")
    flexors = ActivationSchedule.constant([1.0, 1.0, muscles.hill[2].a0], muscles.hill)
    vi = VariationalIntegrator(finger, muscles, 1e-4, compile=False)
    exp = prepare_experiment("finger")
    buf = io.BytesIO()
    tr = vi.run(flexors, 1e-4)
    arrays = tr.arrays()
    arrays.update(meta=np.array([tr.model, tr.integrator, tr.message]), dt_s=np.array(1e-4),
                  converged=np.array(True))
    np.savez_compressed(buf, **arrays)
    return types.SimpleNamespace(
        finger=finger, muscles=muscles, flexors=flexors, vi=vi, exp=exp,
        arm=mf.load_model("arm"), free=mf.load_model("finger", free_flyer=True),
        traj_bytes=buf.getvalue())


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_bad_input(case, shared, tmp_path):
    name, action, cls, needles = case
    ctx = types.SimpleNamespace(**vars(shared), tmp=tmp_path)
    if name in _CLI_FILES:
        _CLI_FILES[name](ctx)
    with pytest.raises(cls) as exc:
        action(ctx)
    if cls is not CLIError:
        assert isinstance(exc.value, errors.MuscleFingerError)
    msg = str(exc.value)
    for needle in needles:
        assert needle in msg, (needle, msg)


def test_case_count():
    assert len(CASES) >= 100
    assert len({c[0] for c in CASES}) == len(CASES)


def test_valid_inputs_of_the_templates_load(shared, tmp_path):
    """The templates the cases mutate are valid: the failures come from the mutation."""
    ctx = types.SimpleNamespace(**vars(shared), tmp=tmp_path)
    model = mf.load_model(urdf(ctx))
    assert model.nv == 1 and model.mass_kg == pytest.approx(1.0)
    ms = load_muscles(shared.finger, muscle_file(ctx))
    assert ms.names == ("M1",) and 0 < ms.lengths(shared.finger.neutral())[0] < 1
    tr_path = write_bytes(ctx, "ok.npz", shared.traj_bytes)
    assert Trajectory.load(tr_path).steps == 1
    assert load_json(write_bytes(ctx, "ok.json", json.dumps({"a": 1}).encode())) == {"a": 1}
    assert time_grid(1e-4, 3e-4) == 3 and time_grid(0.1, 0.3) == 3


def test_info_accepts_an_indefinite_inertia_on_request(tmp_path):
    path = tmp_path / "m.urdf"
    path.write_text(URDF.format(**{**GOOD, "ixy": "0.5"}))
    refused = cli("info", str(path), cwd=tmp_path)
    assert refused.returncode == 2 and "positive semi-definite" in refused.stderr
    assert "check_inertia=False" in refused.stderr
    accepted = cli("info", str(path), "--no-check-inertia", "--json", cwd=tmp_path)
    assert accepted.returncode == 0, accepted.stderr
    assert "positive semi-definite" in accepted.stderr  # the warning
    assert json.loads(accepted.stdout)["nv"] == 1


def test_info_json_is_strict_json():
    """``info --json`` never prints Infinity or NaN (invalid JSON)."""
    proc = cli("info", "finger", "--json", cwd=Path.cwd())
    assert proc.returncode == 0, proc.stderr
    json.loads(proc.stdout, parse_constant=lambda c: pytest.fail(f"non-strict JSON: {c}"))
