"""Muscle routing (lengths, moment arms, forces), the muscle-set file and `info` muscles.

Every check is against a truth computed independently of the code under test:

* the generated muscle files against the generator (``scripts/generate/make_muscles.py``);
* length Jacobians, moment arms and length rates against central finite differences of
  the lengths *on the configuration manifold*, ``l(integrate(q, +-eps e_i))``, at seeded
  random configurations of the finger and the arm, numeric (Pinocchio) and symbolic
  (CasADi) both;
* numeric against symbolic evaluation (two separate implementations of the kinematics);
* the finger's moment arms at the straight posture against the calibration of
  ``make_muscles.py``, which for the flexors is the cadaver data of Ketchum et al. (1978)
  (tabulated in the reference sheet ``finger-data.md``: FDP 10.1 / 9.8 / 6.5 mm at
  MCP / PIP / DIP, FDS 12.1 / 8.3 mm at MCP / PIP and no DIP arm; the extensor's
  8.0 / 3.5 / 2.5 mm are an assumption of the script, no firm data exist); the arm's
  moment arm and path length against closed-form geometry;
* the work of the generalised force against ``-int F dl`` computed from lengths alone
  (integration by parts, no derivative of the path at all);
* the musculotendon length at the straight posture against the closed-form inverse of the
  SEC law (eq. 15) at the operating point ``DL_CC0_M`` of the script;
* file round trips through dataclass equality, and bad input through the error types
  and the file / field / value each message must name.

Random tests are seeded (``numpy.random.default_rng(<fixed seed>)``).
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from numpy.polynomial.legendre import leggauss
from scipy.spatial.transform import Rotation
from scripts_loader import load_script

from musclefinger import errors, fileio
from musclefinger.muscles import (
    HillParameters,
    Muscle,
    MuscleSet,
    PathPoint,
    force_length,
    load_muscles,
    pec_force,
    read_muscle_file,
    save_muscles,
)
from musclefinger.muscles import io as muscle_io

REPO = Path(__file__).resolve().parents[2]
URDF_DIR = REPO / "models" / "urdf"
FINGER_FILE = URDF_DIR / "finger_muscles.toml"

#: Central finite differences on the manifold: step [rad or m] and the tolerance. The
#: truncation error is ~eps^2 |l'''| / 6 < 1e-13 m; the round-off of a length (~0.1 m) is a
#: few 1e-17 m, i.e. ~1e-11 m after division by 2 eps. Moment arms are ~1e-2 m.
FD_EPS = 1e-6
FD_RTOL = 1e-7
FD_ATOL = 1e-10
#: Numeric (Pinocchio) vs symbolic (CasADi): absolute, SI units (m, m/s, N m).
SYM_ATOL = 1e-13
N_CONFIGS = 24




@pytest.fixture(scope="module")
def gen():
    return load_script("make_muscles")


def _min_segment(mset: MuscleSet, q: np.ndarray) -> float:
    return min(float(np.linalg.norm(np.diff(x, axis=0), axis=1).min())
               for x in mset.point_positions(q))


def _random_configs(model, mset, n: int, seed: int) -> list[np.ndarray]:
    """Seeded configurations ``integrate(neutral, u)``: spherical joints a rotation vector
    of up to 0.8 rad per component, revolute joints inside [-0.1, 1.5] rad; configurations
    where two consecutive path points come closer than 0.5 mm (the path is not smooth
    there) are drawn again."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        u = np.empty(model.nv)
        for sl in model.joint_tangent_slices().values():
            u[sl] = rng.uniform(-0.8, 0.8, 3) if sl.stop - sl.start == 3 else rng.uniform(-0.1, 1.5)
        q = pin.integrate(model.pin, model.neutral(), u)
        if _min_segment(mset, q) > 0.5e-3:
            out.append(q)
    return out


def _fd_jacobian(model, lengths, q: np.ndarray) -> np.ndarray:
    """Central differences of ``lengths`` along ``integrate(q, +-eps e_i)``."""
    cols = []
    for i in range(model.nv):
        e = np.zeros(model.nv)
        e[i] = FD_EPS
        lp = np.asarray(lengths(pin.integrate(model.pin, q, e))).ravel()
        lm = np.asarray(lengths(pin.integrate(model.pin, q, -e))).ravel()
        cols.append((lp - lm) / (2 * FD_EPS))
    return np.column_stack(cols)


# --------------------------------------------------------------------------------------
# 1. generated files
# --------------------------------------------------------------------------------------
def test_generated_muscle_files_identical_to_committed(gen):
    files = gen.generate()
    assert set(files) == {"finger_muscles.toml", "arm_muscles.toml", "index7_muscles.toml",
                          "finger_passive.toml", "kamper2002_passive.toml"}
    for rel, text in files.items():
        assert (URDF_DIR / rel).read_text() == text, rel


# --------------------------------------------------------------------------------------
# 2. Jacobians and moment arms against finite differences on the manifold
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("which, seed", [("finger", 20111), ("arm", 20112)])
def test_length_jacobian_matches_manifold_finite_differences(which, seed, request):
    model, mset = request.getfixturevalue(which), request.getfixturevalue(f"{which}_muscles")
    sym = mset.symbolic
    worst_num = worst_sym = 0.0
    for q in _random_configs(model, mset, N_CONFIGS, seed):
        fd_num = _fd_jacobian(model, mset.lengths, q)
        fd_sym = _fd_jacobian(model, lambda x: sym.lengths(x).full(), q)
        jac_num = mset.length_jacobian(q)
        jac_sym = sym.length_jacobian(q).full()
        np.testing.assert_allclose(jac_num, fd_num, rtol=FD_RTOL, atol=FD_ATOL)
        np.testing.assert_allclose(jac_sym, fd_sym, rtol=FD_RTOL, atol=FD_ATOL)
        np.testing.assert_array_equal(mset.moment_arms(q), -jac_num)
        np.testing.assert_allclose(sym.moment_arms(q).full(), -fd_sym, rtol=FD_RTOL,
                                   atol=FD_ATOL)
        worst_num = max(worst_num, float(np.abs(jac_num - fd_num).max()))
        worst_sym = max(worst_sym, float(np.abs(jac_sym - fd_sym).max()))
    # the test is not vacuous: the Jacobians are O(1 cm) and the differences far below
    assert worst_num < FD_ATOL and worst_sym < FD_ATOL


def test_jacobian_is_not_the_ambient_quaternion_derivative(finger, finger_muscles):
    """The spherical joint's three columns are d/du along integrate(q, u) (local angular
    velocity), which differs from differentiating the quaternion entries."""
    model, mset = finger, finger_muscles
    q = _random_configs(model, mset, 1, 7)[0]
    jac = mset.length_jacobian(q)
    amb = np.empty(3)
    for i in range(3):
        dq = np.zeros(model.nq)
        dq[i] = FD_EPS
        amb[i] = (mset.lengths(q + dq)[0] - mset.lengths(q - dq)[0]) / (2 * FD_EPS)
    assert np.abs(amb - jac[0, :3]).max() > 1e-3


@pytest.mark.parametrize("which, seed", [("finger", 3101), ("arm", 3102)])
def test_length_rates_match_time_finite_differences(which, seed, request):
    model, mset = request.getfixturevalue(which), request.getfixturevalue(f"{which}_muscles")
    sym = mset.symbolic
    rng = np.random.default_rng(seed)
    for q in _random_configs(model, mset, N_CONFIGS, seed):
        v = rng.uniform(-3.0, 3.0, model.nv)  # rad/s
        fd = (mset.lengths(pin.integrate(model.pin, q, FD_EPS * v))
              - mset.lengths(pin.integrate(model.pin, q, -FD_EPS * v))) / (2 * FD_EPS)
        np.testing.assert_allclose(mset.length_rates(q, v), fd, rtol=FD_RTOL, atol=10 * FD_ATOL)
        np.testing.assert_allclose(sym.length_rates(q, v).full().ravel(), fd, rtol=FD_RTOL,
                                   atol=10 * FD_ATOL)


def test_arm_against_closed_form_geometry(arm, arm_muscles, gen):
    """The arm's one muscle runs from (0, 0, a) on the wall to (b, 0, 0) on the arm, about
    a ball joint at the origin: l = |R p - o|, dl/du = p x (R^T e) (u: body angular
    velocity), with R from the quaternion by scipy (independent of Pinocchio)."""
    model, mset = arm, arm_muscles
    o = np.array(gen.ARM_ORIGIN_M)
    p = np.array(gen.ARM_INSERTION_M)
    a, b = o[2], p[0]
    q0 = model.neutral()
    assert mset.lengths(q0)[0] == pytest.approx(math.hypot(a, b), rel=1e-15)
    # at the horizontal posture the moment arm is the distance of the joint from the
    # muscle line, a b / l, about y; lifting (rotation about -y) is its positive direction
    np.testing.assert_allclose(mset.moment_arms(q0)[0], [0.0, -a * b / math.hypot(a, b), 0.0],
                               rtol=0, atol=1e-15)
    for q in _random_configs(model, mset, N_CONFIGS, 4242):
        rot = Rotation.from_quat(q[:4]).as_matrix()
        d = rot @ p - o
        length = np.linalg.norm(d)
        assert mset.lengths(q)[0] == pytest.approx(length, rel=1e-14)
        np.testing.assert_allclose(mset.length_jacobian(q)[0], np.cross(p, rot.T @ d / length),
                                   rtol=1e-12, atol=1e-15)


# --------------------------------------------------------------------------------------
# 3. numeric (Pinocchio) vs symbolic (CasADi)
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("which, seed", [("finger", 1301), ("arm", 1302)])
def test_numeric_and_symbolic_agree(which, seed, request):
    model, mset = request.getfixturevalue(which), request.getfixturevalue(f"{which}_muscles")
    sym = mset.symbolic
    rng = np.random.default_rng(seed)
    for q in _random_configs(model, mset, N_CONFIGS, seed):
        v = rng.uniform(-3.0, 3.0, model.nv)
        f = rng.uniform(0.0, 5.0, len(mset))  # N
        pts = np.vstack(mset.point_positions(q))
        np.testing.assert_allclose(sym.points(q).full().T, pts, rtol=0, atol=SYM_ATOL)
        np.testing.assert_allclose(sym.lengths(q).full().ravel(), mset.lengths(q), rtol=0,
                                   atol=SYM_ATOL)
        np.testing.assert_allclose(sym.length_jacobian(q).full(), mset.length_jacobian(q),
                                   rtol=0, atol=SYM_ATOL)
        np.testing.assert_allclose(sym.moment_arms(q).full(), mset.moment_arms(q), rtol=0,
                                   atol=SYM_ATOL)
        np.testing.assert_allclose(sym.length_rates(q, v).full().ravel(),
                                   mset.length_rates(q, v), rtol=0, atol=SYM_ATOL)
        np.testing.assert_allclose(sym.generalized_force(q, f).full().ravel(),
                                   mset.generalized_force(q, f), rtol=0, atol=SYM_ATOL)
    # the point count of the symbolic output is that of the muscle definitions
    assert sym.points.size1_out(0) == 3
    assert sym.points.size2_out(0) == sum(
        isinstance(p, PathPoint) for m in mset.muscles for p in m.points)


# --------------------------------------------------------------------------------------
# 4. the calibration at the straight posture
# --------------------------------------------------------------------------------------
#: Ketchum et al. (1978) index-finger moment arms [mm], from finger-data.md.
KETCHUM_MM = {"MFDP": {"mcp": 10.1, "pip": 9.8, "dip": 6.5}, "MFDS": {"mcp": 12.1, "pip": 8.3}}


def test_neutral_moment_arms_equal_the_calibration(finger, finger_muscles, gen):
    """At the straight posture each flexor's moment arm is the tendon's distance from the
    axis in ``ARMS_M``: the published Ketchum et al. numbers (FDP 10.1 / 9.8 / 6.5 mm,
    FDS 12.1 / 8.3 mm / none at DIP); the extensor's (assumed) 8.0 / 3.5 / 2.5 mm with
    the opposite sign. Flexion is +y at every joint (the MCP's second tangent component);
    the MCP's other two components (about x and z) vanish in the straight posture."""
    model, mset = finger, finger_muscles
    for name, arms in KETCHUM_MM.items():
        assert {j: 1e3 * d for j, d in gen.ARMS_M[name].items()} == pytest.approx(arms,
                                                                                  rel=1e-12)
    r = mset.moment_arms(model.neutral())
    sl = model.joint_tangent_slices()
    col = {"mcp": sl["mcp"].start + 1, "pip": sl["pip"].start, "dip": sl["dip"].start}
    assert mset.names == ("MFDP", "MFDS", "MED")
    for k, name in enumerate(mset.names):
        expected = np.zeros(model.nv)
        for joint, d in gen.ARMS_M[name].items():
            expected[col[joint]] = -gen.SIDE[name] * d  # palmar (side -1): flexion positive
        np.testing.assert_allclose(r[k], expected, rtol=0, atol=1e-12, err_msg=name)
        crossed = [col[j] for j in gen.ARMS_M[name]]
        sign = 1.0 if mset[name].role == "flexor" else -1.0
        assert np.all(sign * r[k, crossed] > 1e-3), name
    assert mset["MED"].role == "extensor"
    # FDS does not cross the DIP: its arm there is zero at any configuration, exactly
    for q in _random_configs(model, mset, 5, 99):
        assert mset.moment_arms(q)[1, sl["dip"]] == 0.0


def test_flexors_flex_and_extensor_extends_over_the_flexion_range(finger, finger_muscles, gen):
    model, mset = finger, finger_muscles
    sl = model.joint_tangent_slices()
    def limit(joint: str) -> float:
        return float(model.pin.upperPositionLimit[model.pin.joints[model.joint_id(joint)].idx_q])

    upper = {"mcp": math.pi / 2, "pip": limit("pip"), "dip": limit("dip")}  # 90, 109, 86 deg
    col = {"mcp": sl["mcp"].start + 1, "pip": sl["pip"].start, "dip": sl["dip"].start}
    for joint, hi in upper.items():
        for th in np.linspace(0.0, hi, 40):
            u = np.zeros(model.nv)
            u[col[joint]] = th
            r = mset.moment_arms(pin.integrate(model.pin, model.neutral(), u))
            for k, name in enumerate(mset.names):
                if joint in gen.ARMS_M[name]:
                    sign = 1.0 if mset[name].role == "flexor" else -1.0
                    assert sign * r[k, col[joint]] > 0, (name, joint, th)
                    # held on the joint's cylinder, the moment arm is its radius throughout
                    assert abs(r[k, col[joint]]) == pytest.approx(
                        gen.ARMS_M[name][joint], rel=1e-9), (name, joint, th)


# --------------------------------------------------------------------------------------
# 5. energy bookkeeping: work of Q = -int F dl
# --------------------------------------------------------------------------------------
def _tension(s: np.ndarray | float, f0: float) -> tuple:
    """A smooth positive tension profile F(s) [N] and its derivative."""
    return (f0 * (1.2 + 0.5 * np.sin(3.0 * s) + s**2),
            f0 * (1.5 * np.cos(3.0 * s) + 2.0 * s))


@pytest.mark.parametrize("which, seed", [("finger", 501), ("arm", 502)])
def test_work_of_generalized_force_equals_minus_integral_f_dl(which, seed, request):
    """Along q(s) = integrate(q0, s w) the tangent velocity is w, so the work of Q is
    int_0^1 Q(q(s), F(s)) . w ds (Jacobian side). The other side uses lengths only:
    -int F dl = -[F l]_0^1 + int F'(s) l(s) ds (integration by parts). Both by 60-point
    Gauss-Legendre quadrature of analytic integrands, exact to round-off (measured 2e-14
    relative; required 1e-12)."""
    model, mset = request.getfixturevalue(which), request.getfixturevalue(f"{which}_muscles")
    sym = mset.symbolic
    rng = np.random.default_rng(seed)
    x, wx = leggauss(60)
    s_nodes, s_weights = 0.5 * (x + 1.0), 0.5 * wx
    n_paths = 0
    while n_paths < 3:
        u0 = np.empty(model.nv)
        w = np.empty(model.nv)
        for sl in model.joint_tangent_slices().values():
            if sl.stop - sl.start == 3:
                u0[sl] = rng.uniform(-0.2, 0.2, 3)
                w[sl] = rng.uniform(-0.4, 0.4, 3)
            else:  # stay below the flexion where the finger's via points meet
                u0[sl] = rng.uniform(-0.1, 0.1)
                w[sl] = rng.uniform(0.1, 0.4)
        q0 = pin.integrate(model.pin, model.neutral(), u0)
        qs = [pin.integrate(model.pin, q0, s * w) for s in s_nodes]
        q1 = pin.integrate(model.pin, q0, w)
        if min(_min_segment(mset, q) for q in [q0, q1, *qs]) < 1e-3:
            continue
        n_paths += 1
        for k in range(len(mset)):
            f0 = float(rng.uniform(0.5, 3.0))
            f_nodes, df_nodes = _tension(s_nodes, f0)
            e_k = np.eye(len(mset))[k]
            work_num = sum(wt * mset.generalized_force(q, f * e_k) @ w
                           for q, f, wt in zip(qs, f_nodes, s_weights, strict=True))
            work_sym = sum(wt * float(sym.generalized_force(q, f * e_k).full().ravel() @ w)
                           for q, f, wt in zip(qs, f_nodes, s_weights, strict=True))
            lengths = np.array([mset.lengths(q)[k] for q in qs])
            f_start, _ = _tension(0.0, f0)
            f_end, _ = _tension(1.0, f0)
            minus_int_f_dl = (-(f_end * mset.lengths(q1)[k] - f_start * mset.lengths(q0)[k])
                              + float(np.sum(s_weights * df_nodes * lengths)))
            assert abs(minus_int_f_dl) > 1e-4, "path too short to test anything"
            assert work_num == pytest.approx(minus_int_f_dl, rel=1e-12, abs=1e-15)
            assert work_sym == pytest.approx(minus_int_f_dl, rel=1e-12, abs=1e-15)


# --------------------------------------------------------------------------------------
# 6. length consistency at the straight posture
# --------------------------------------------------------------------------------------
def test_neutral_lengths_match_the_operating_point(finger, finger_muscles, gen):
    """l_MTC(straight) = l_m + dl_SEC + dl_CC0 with dl_CC0 = DL_CC0_M (flexors +6 mm,
    extensor 0) and dl_SEC from the closed-form inverse of the exponential SEC law (15),
    dl_SEC = dl_SEC1 / ksh * ln(1 + F (e^ksh - 1) / F1), at the isometric force at A0,
    F = A0 F_im f_l(dl_CC0) + F_PEC(dl_CC0). Measured: MFDP and MFDS 51.30 mm, MED
    44.95 mm (l_m = 44.8 mm: +6.50 and +0.15 mm)."""
    model, mset = finger, finger_muscles
    q0 = model.neutral()
    lengths = mset.lengths(q0)
    expected = {"MFDP": 51.300126e-3, "MFDS": 51.300126e-3, "MED": 44.947071e-3}
    for k, m in enumerate(mset.muscles):
        h = m.hill
        dl_cc = gen.DL_CC0_M[m.name]
        force = h.a0 * h.f_im_n * force_length(dl_cc, h) + pec_force(dl_cc + h.l_m_m
                                                                      - h.l_mslack_m, h)
        assert 0 < force < h.f1_n  # on the exponential branch of (15)
        dl_sec = h.dl_sec1_m / h.ksh * math.log1p(force * math.expm1(h.ksh) / h.f1_n)
        assert lengths[k] == pytest.approx(h.l_m_m + dl_sec + dl_cc, abs=1e-11), m.name
        assert lengths[k] == pytest.approx(expected[m.name], abs=1e-9), m.name
        assert abs(lengths[k] - h.l_m_m) < 7e-3, m.name  # within millimetres of l_m
        # and the path is tendon plus Hill unit
        assert mset.path_lengths(q0)[k] == pytest.approx(lengths[k] + m.tendon_length_m,
                                                         abs=1e-15)
    dl_cc_iso = mset.isometric_states(q0, np.array([m.hill.a0 for m in mset.muscles]))
    np.testing.assert_allclose(dl_cc_iso, [gen.DL_CC0_M[n] for n in mset.names], rtol=0,
                               atol=1e-10)


# --------------------------------------------------------------------------------------
# 7. file round trip
# --------------------------------------------------------------------------------------
def test_save_load_round_trip_bundled(finger, finger_muscles, gen, tmp_path):
    model, mset = finger, finger_muscles
    path = save_muscles(mset, tmp_path / "f.toml", model_name="finger.urdf", header=gen.HEADER)
    assert path.read_text() == FINGER_FILE.read_text()
    assert tuple(read_muscle_file(path)) == mset.muscles
    assert load_muscles(model, path).muscles == mset.muscles


def test_save_load_round_trip_overrides_and_tendons(finger, finger_muscles, tmp_path):
    model, mset = finger, finger_muscles
    fdp, fds, med = mset.muscles
    muscles = [
        fdp,
        dataclasses.replace(fds, hill=HillParameters.finger(k1_n=0.3, l_mslack_m=0.046),
                            tendon_length_m=0.0123456789012345),
        dataclasses.replace(med, hill=HillParameters(l4_m=0.018, tau_s=0.05), tendon_length_m=0.0,
                            role="", description='quote " backslash \\ newline\n'
                                                 'tab\t cr\r bell\x07 del\x7f unicode \u00b5m'),
    ]
    path = tmp_path / "sub" / "m.toml"
    save_muscles(muscles, path)
    back = read_muscle_file(path)
    assert back == muscles
    assert back[1].hill != back[0].hill and back[2].hill.f_im_n == 11.2
    assert load_muscles(model, path).muscles == tuple(muscles)
    assert sorted(p.name for p in path.parent.iterdir()) == ["m.toml"]  # no temp files


def test_save_when_the_shared_hill_table_alone_is_not_valid(finger_muscles, tmp_path):
    """Both muscles share l4 = 0.9 mm (below Table 1's l3 = 1.05 mm) but not l3: a
    [hill] table with only the shared l4 would be non-physical, yet the muscles are fine."""
    mset = finger_muscles
    fdp, fds, _ = mset.muscles
    muscles = [dataclasses.replace(fdp, hill=HillParameters(l3_m=0.5e-3, l4_m=0.9e-3)),
               dataclasses.replace(fds, hill=HillParameters(l3_m=0.8e-3, l4_m=0.9e-3))]
    path = save_muscles(muscles, tmp_path / "m.toml")
    assert read_muscle_file(path) == muscles


def test_save_is_atomic(finger_muscles, tmp_path, monkeypatch):
    mset = finger_muscles
    calls = []
    real = fileio.atomic_write_text

    def spy(path, text):
        calls.append(Path(path))
        return real(path, text)

    monkeypatch.setattr(muscle_io, "atomic_write_text", spy)
    target = tmp_path / "m.toml"
    save_muscles(mset, target)
    assert calls == [target]
    before = target.read_text()

    def fail(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(fileio.os, "replace", fail)
    other = dataclasses.replace(mset.muscles[0], description="changed")
    with pytest.raises(OSError, match="disk full"):
        save_muscles([other], target)
    assert target.read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.toml"]


def test_load_default_file_beside_the_urdf(finger, finger_muscles):
    model, mset = finger, finger_muscles
    assert load_muscles(model).muscles == mset.muscles
    assert load_muscles(model, FINGER_FILE).muscles == mset.muscles


# --------------------------------------------------------------------------------------
# 8. bad input
# --------------------------------------------------------------------------------------
def _variant(tmp_path: Path, old: str, new: str, name: str = "bad.toml") -> Path:
    text = FINGER_FILE.read_text()
    assert text.count(old) == 1, old
    path = tmp_path / name
    path.write_text(text.replace(old, new))
    return path


def _write(tmp_path: Path, text: str, name: str = "bad.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _assert_names(exc: errors.MuscleFingerError, *parts: str) -> None:
    msg = str(exc)
    for part in parts:
        assert part in msg, (part, msg)


@pytest.mark.parametrize("line, field, value", [
    ("f_im_n = -1", "hill.f_im_n", "-1.0"),
    ("l4_m = 0.00105", "hill.l4_m", "0.00105"),  # l4 == l3
    ("l4_m = 0.0005", "hill.l4_m", "0.0005"),  # l4 < l3
    ("a0 = 0", "hill.a0", "0.0"),
    ("tau_s = 0", "hill.tau_s", "0.0"),
])
def test_non_physical_shared_hill_parameter(finger, tmp_path, line, field, value):
    model = finger
    path = _variant(tmp_path, "f_im_n = 2.4\n", ("" if "f_im_n" in line else "f_im_n = 2.4\n")
                    + line + "\n")
    with pytest.raises(errors.MuscleFileError) as ei:
        load_muscles(model, path)
    assert ei.value.field == field
    _assert_names(ei.value, str(path), f"field: {field}", f"value: {value}", "non-physical")


def test_non_physical_per_muscle_hill_parameter(finger, tmp_path):
    model = finger
    path = _variant(tmp_path, 'role = "extensor"\n', 'role = "extensor"\nhill = { l4_m = 0.001 }\n')
    with pytest.raises(errors.MuscleFileError) as ei:
        load_muscles(model, path)
    _assert_names(ei.value, str(path), "muscles[2] (MED).hill.l4_m", "0.001")


def test_point_on_a_body_the_model_lacks(finger, tmp_path):
    model = finger
    path = _variant(tmp_path, '{ frame = "proximal", position_m = [0.01, 0.0, -0.0101] }',
                    '{ frame = "proximl", position_m = [0.01, 0.0, -0.0101] }')
    with pytest.raises(errors.MusclePathError) as ei:
        load_muscles(model, path)
    assert ei.value.file == str(path)  # the muscle file, not the URDF
    _assert_names(ei.value, str(path), "MFDP", "points[2].frame", "'proximl'",
                  "did you mean 'proximal'?")


def test_coincident_consecutive_points(finger, tmp_path):
    model = finger
    path = _variant(tmp_path, '{ frame = "distal", position_m = [0.013, 0.0, -0.0065] }',
                    '{ frame = "distal", position_m = [0.01, 0.0, -0.0065] }')
    with pytest.raises(errors.MusclePathError) as ei:
        load_muscles(model, path)
    _assert_names(ei.value, str(path), "MFDP", "points[8:10]", "coincide")


def test_coincident_points_on_different_bodies(finger):
    """Points on two bodies that coincide at the neutral posture (here the MCP centre)."""
    model = finger
    m = Muscle("X", (PathPoint("hand", (-0.02, 0.0, 0.0)), PathPoint("hand", (0.0, 0.0, 0.0)),
                     PathPoint("proximal", (0.0, 0.0, 0.0)), PathPoint("proximal", (0.01, 0, 0))))
    with pytest.raises(errors.MusclePathError) as ei:
        MuscleSet(model, [m])
    _assert_names(ei.value, "'X'", "points[1:3]")


def test_missing_points(finger, tmp_path):
    model = finger
    path = _write(tmp_path, 'format = "musclefinger-muscles"\n[[muscles]]\nname = "X"\n')
    with pytest.raises(errors.MuscleFileError) as ei:
        load_muscles(model, path)
    _assert_names(ei.value, str(path), "missing field 'points'", "muscles[0] (X).points")


def test_misspelt_points(finger, tmp_path):
    model = finger
    text = FINGER_FILE.read_text()
    path = _write(tmp_path, text.replace("points = [", "pionts = [", 1))
    with pytest.raises(errors.MuscleFileError) as ei:
        load_muscles(model, path)
    _assert_names(ei.value, str(path), "'pionts'", "muscles[0].pionts", "did you mean 'points'?")


def test_misspelt_hill_field(finger, tmp_path):
    model = finger
    path = _variant(tmp_path, "f_im_n = 2.4\n", "f_im = 2.4\n")
    with pytest.raises(errors.MuscleFileError) as ei:
        load_muscles(model, path)
    _assert_names(ei.value, str(path), "hill.f_im", "did you mean 'f_im_n'?")


@pytest.mark.parametrize("old, new, field", [
    ("[-0.02, 0.0, -0.0101]", "[-0.02, nan, -0.0101]", "muscles[0] (MFDP).points[0].position_m"),
    ("tendon_length_m = 0.058024196816", "tendon_length_m = nan",
     "muscles[0] (MFDP).tendon_length_m"),
    ("tendon_length_m = 0.029733614625", "tendon_length_m = inf",
     "muscles[1] (MFDS).tendon_length_m"),
    ("f_im_n = 2.4", "f_im_n = nan", "hill.f_im_n"),
    ('role = "extensor"', 'role = "extensor"\nhill = { k1_n = nan }', "muscles[2] (MED).hill.k1_n"),
])
def test_nan_anywhere(finger, tmp_path, old, new, field):
    model = finger
    path = _variant(tmp_path, old, new)
    with pytest.raises(errors.MuscleFileError) as ei:
        load_muscles(model, path)
    assert ei.value.field == field
    _assert_names(ei.value, str(path), field, "finite")


def test_malformed_toml(finger, tmp_path):
    model = finger
    path = _variant(tmp_path, "version = 1\n", "version = = 1\n")
    with pytest.raises(errors.MuscleFileError) as ei:
        load_muscles(model, path)
    _assert_names(ei.value, str(path), "malformed TOML", "line 4")


def test_wrong_format_string(finger, tmp_path):
    model = finger
    path = _variant(tmp_path, 'format = "musclefinger-muscles"', 'format = "opensim"')
    with pytest.raises(errors.MuscleFileError) as ei:
        load_muscles(model, path)
    _assert_names(ei.value, str(path), "field: format", "'opensim'", "'musclefinger-muscles'")


def test_foreign_toml_file_is_not_a_muscle_file(finger, tmp_path):
    """Another TOML file (here a pyproject) says it is not a muscle file, rather than
    complaining about its first unknown table."""
    model = finger
    path = _write(tmp_path, '[build-system]\nrequires = ["setuptools"]\n', "pyproject.toml")
    with pytest.raises(errors.MuscleFileError) as ei:
        load_muscles(model, path)
    _assert_names(ei.value, str(path), "missing field 'format'")


def test_fewer_than_two_points(finger, tmp_path):
    model = finger
    text = ('format = "musclefinger-muscles"\n[[muscles]]\nname = "X"\n'
            'points = [{ frame = "hand", position_m = [0.0, 0.0, 0.0] }]\n')
    path = _write(tmp_path, text)
    with pytest.raises(errors.MuscleFileError) as ei:
        load_muscles(model, path)
    _assert_names(ei.value, str(path), "at least two points", "muscles[0] (X).points",
                  "value: 1")


def test_duplicate_muscle_names(finger, tmp_path):
    model = finger
    path = _variant(tmp_path, 'name = "MED"', 'name = "MFDP"')
    with pytest.raises(errors.MusclePathError) as ei:
        load_muscles(model, path)
    _assert_names(ei.value, str(path), "unique", "'MFDP'")


@pytest.mark.parametrize("text, field", [
    ('format = "musclefinger-muscles"\nmuscles = [1]\n', "muscles[0]"),
    ('format = "musclefinger-muscles"\nhill = 3\n[[muscles]]\nname = "X"\n', "hill"),
    ('format = "musclefinger-muscles"\n[[muscles]]\nname = "X"\npoints = 3\n',
     "muscles[0] (X).points"),
    ('format = "musclefinger-muscles"\n[[muscles]]\nname = "X"\nhill = 2\n',
     "muscles[0] (X).hill"),
])
def test_entry_of_the_wrong_kind(finger, tmp_path, text, field):
    model = finger
    path = _write(tmp_path, text)
    with pytest.raises(errors.MuscleFileError) as ei:
        load_muscles(model, path)
    assert ei.value.field == field
    _assert_names(ei.value, str(path), field)


@pytest.mark.parametrize("new, field", [
    ('tendon_length_m = "long"', "muscles[0] (MFDP).tendon_length_m"),
    ("tendon_length_m = true", "muscles[0] (MFDP).tendon_length_m"),
    ("tendon_length_m = -0.001", "muscles[0] (MFDP).tendon_length_m"),
])
def test_bad_tendon_length(finger, tmp_path, new, field):
    model = finger
    path = _variant(tmp_path, "tendon_length_m = 0.058024196816", new)
    with pytest.raises(errors.MuscleFileError) as ei:
        load_muscles(model, path)
    _assert_names(ei.value, str(path), field)


def test_name_not_a_string(finger, tmp_path):
    model = finger
    path = _variant(tmp_path, 'name = "MFDS"', "name = 5")
    with pytest.raises(errors.MuscleFileError) as ei:
        load_muscles(model, path)
    _assert_names(ei.value, str(path), "muscles[1] (5).name", "value: 5")


def test_missing_muscle_file(finger, tmp_path):
    model = finger
    path = tmp_path / "nope.toml"
    with pytest.raises(errors.MuscleFileError) as ei:
        load_muscles(model, path)
    _assert_names(ei.value, str(path), "not found")


@pytest.mark.parametrize("method", ["lengths", "path_lengths", "length_jacobian",
                                    "point_positions", "moment_arms"])
def test_configuration_of_the_wrong_size(finger, finger_muscles, method):
    model, mset = finger, finger_muscles
    with pytest.raises(errors.MusclePathError) as ei:
        getattr(mset, method)(np.zeros(model.nv))  # nv = 5 instead of nq = 6
    assert ei.value.field == "q" and ei.value.value == 5
    _assert_names(ei.value, "wrong size", "nq = 6")


# --------------------------------------------------------------------------------------
# 9. the command line
# --------------------------------------------------------------------------------------
def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "musclefinger.cli", *args], capture_output=True,
                          text=True, cwd=REPO, timeout=120)


def test_cli_info_finger_muscles(finger, finger_muscles, gen):
    model, mset = finger, finger_muscles
    out = _cli("info", "finger", "--json")
    assert out.returncode == 0, out.stderr
    muscles = json.loads(out.stdout)["muscles"]
    assert [m["name"] for m in muscles] == ["MFDP", "MFDS", "MED"]
    lengths = mset.lengths(model.neutral())
    for k, m in enumerate(muscles):
        arms = m["moment_arms_m"]
        assert set(arms) == {"mcp", "pip", "dip"}
        assert len(arms["mcp"]) == 3 and len(arms["pip"]) == 1 and len(arms["dip"]) == 1
        assert m["length_m"] == pytest.approx(lengths[k], abs=1e-15)
        sign = -1.0 if m["name"] == "MED" else 1.0
        for joint, d in gen.ARMS_M[m["name"]].items():
            flexion = arms[joint][1 if joint == "mcp" else 0]
            assert sign * flexion > 0, (m["name"], joint)
            assert flexion == pytest.approx(sign * d, abs=1e-12)
    fds = muscles[1]["moment_arms_m"]
    assert fds["dip"] == [0.0]


def test_cli_info_finger_with_the_arm_muscles_fails_cleanly():
    out = _cli("info", "models/urdf/finger.urdf", "--muscles", "models/urdf/arm_muscles.toml")
    assert out.returncode == 2, (out.stdout, out.stderr)
    assert "Traceback" not in out.stderr
    assert out.stderr.startswith("musclefinger info: error:")
    for part in ("arm_muscles.toml", "'wall'", "points[0].frame"):
        assert part in out.stderr, (part, out.stderr)


def test_cli_info_arm_muscle(gen):
    out = _cli("info", "arm", "--json")
    assert out.returncode == 0, out.stderr
    muscles = json.loads(out.stdout)["muscles"]
    assert [m["name"] for m in muscles] == ["M"]
    a, b = gen.ARM_ORIGIN_M[2], gen.ARM_INSERTION_M[0]
    assert muscles[0]["length_m"] == pytest.approx(math.hypot(a, b), rel=1e-14)
    arms = muscles[0]["moment_arms_m"]
    assert list(arms) == ["shoulder"] and len(arms["shoulder"]) == 3
    assert arms["shoulder"][1] == pytest.approx(-a * b / math.hypot(a, b), rel=1e-12)
