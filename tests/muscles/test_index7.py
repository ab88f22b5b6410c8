"""The seven-muscle index finger ``index7``: moment arms, Hill scaling, its files.

What is checked: each muscle's moment-arm signs at the neutral posture as anatomy says
(flexors positive at MCP and PIP, extensors negative, the lumbrical an MCP flexor and PIP
extensor, the dorsal and palmar interossei opposite in ab/adduction); the magnitudes
against the published values of independent sources (Ketchum et al. 1978 for FDP/FDS,
An et al. 1983 for EDC/EIP at the MCP), within the spread between those sources and the
myoHand set the paths are calibrated to; the calibration itself; the first dorsal
interosseous turning from MCP extensor to MCP flexor as the MCP flexes (as measured on
myoHand); moment arms against manifold finite differences of the path lengths; the Hill
parameters against their stated scaling from PCSA and fibre length; ``musclefinger info
index7 --json``.
"""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest
from manifold import tangent_differences

import musclefinger as mf


@pytest.fixture(scope="module")
def index7():
    model = mf.load_model("index7")
    return model, mf.load_muscles(model, "index7")


def _arms_mm(model, muscles, q=None):
    """{muscle: {mcp, abd, pip, dip}} [mm] (MCP flexion y, ab/adduction z tangents)."""
    r = muscles.moment_arms(model.neutral() if q is None else q) * 1e3
    return {m: {"mcp": a[1], "abd": a[2], "pip": a[3], "dip": a[4]}
            for m, a in zip(muscles.names, r, strict=True)}


def test_the_seven_muscles(index7):
    _, muscles = index7
    assert muscles.names == ("FDP", "FDS", "EDC", "EIP", "LU", "FDI", "FPI")


def test_moment_arm_signs_at_neutral(index7):
    a = _arms_mm(*index7)
    tiny = 1e-9
    for m in ("FDP", "FDS"):  # extrinsic flexors
        assert a[m]["mcp"] > 0 and a[m]["pip"] > 0
    assert a["FDP"]["dip"] > 0 and abs(a["FDS"]["dip"]) < tiny  # FDS ends on the medial
    for m in ("EDC", "EIP"):  # extensors: all three joints
        assert a[m]["mcp"] < 0 and a[m]["pip"] < 0 and a[m]["dip"] < 0
    assert a["LU"]["mcp"] > 0 and a["LU"]["pip"] < 0  # MCP flexor, PIP extensor
    assert a["FPI"]["mcp"] > 0 and a["FPI"]["pip"] < 0
    assert a["FDI"]["abd"] > 0 > a["FPI"]["abd"]  # dorsal abducts, palmar adducts
    assert a["LU"]["abd"] > 0  # the lumbrical runs on the radial side
    for m in ("LU", "FDI", "FPI"):
        assert abs(a[m]["dip"]) < tiny  # none reaches the distal phalanx
    assert abs(a["FDI"]["pip"]) < tiny  # FDI ends on the proximal phalanx


#: Published values from sources other than the calibration set [mm] (as tabulated in
#: models/README.md): Ketchum et al. 1978 (cadaver) for FDP and FDS, An et al. 1983 for
#: the extensors at the MCP.
PUBLISHED = {("FDP", "mcp"): 10.1, ("FDP", "pip"): 9.8, ("FDP", "dip"): 6.5,
             ("FDS", "mcp"): 12.1, ("FDS", "pip"): 8.3,
             ("EDC", "mcp"): -8.6, ("EIP", "mcp"): -9.0}
#: The calibration set: myoHand (myo-sim 0.2.3) measured by central differences.
MYOHAND = {"FDP": (9.58, 0.70, 6.86, 4.33), "FDS": (8.61, 0.74, 4.76, 0.0),
           "EDC": (-8.73, -0.42, -5.21, -3.57), "EIP": (-9.23, 1.49, -6.52, -2.68),
           "LU": (3.05, 6.55, -3.48, 0.0), "FDI": (-4.23, 5.91, 0.0, 0.0),
           "FPI": (3.61, -6.73, -2.51, 0.0)}


def test_moment_arms_equal_the_calibration_set(index7):
    a = _arms_mm(*index7)
    for m, (mcp, abd, pip, dip) in MYOHAND.items():
        np.testing.assert_allclose([a[m]["mcp"], a[m]["abd"], a[m]["pip"], a[m]["dip"]],
                                   [mcp, abd, pip, dip], atol=5e-3, err_msg=m)


def test_magnitudes_within_the_published_spread(index7):
    """Within 45 % of the independent published value: the spread between the sources
    themselves (FDS's PIP arm: 8.3 mm in Ketchum 1978, 4.76 mm in myoHand, 43 % apart;
    FDP's PIP arm 9.8 and 6.86 mm, 30 %). The extensors' MCP arms agree within 3 %."""
    a = _arms_mm(*index7)
    for (m, j), value in PUBLISHED.items():
        assert np.sign(a[m][j]) == np.sign(value)
        assert abs(a[m][j] - value) <= 0.45 * abs(value), (m, j, a[m][j], value)
    for m, value in (("EDC", -8.6), ("EIP", -9.0)):
        assert abs(a[m]["mcp"] - value) <= 0.03 * abs(value)


def test_first_dorsal_interosseous_becomes_an_mcp_flexor(index7):
    """myoHand: FDI's MCP arm -4.23 mm at 0 deg, +6.38 mm at 45 deg (free via points)."""
    model, muscles = index7
    q = model.neutral().copy()
    q[:4] = model.fused[0].quaternion([0.0, np.pi / 4, 0.0])
    assert _arms_mm(model, muscles)["FDI"]["mcp"] < 0 < _arms_mm(model, muscles, q)["FDI"]["mcp"]
    # the flexors' pulleys keep their arms constant over flexion
    assert _arms_mm(model, muscles, q)["FDP"]["mcp"] == pytest.approx(9.58, abs=5e-3)


def test_moment_arms_match_manifold_finite_differences(index7):
    model, muscles = index7
    rng = np.random.default_rng(11)
    for _ in range(4):
        q = pin.integrate(model.pin, model.neutral(), rng.uniform(-0.5, 0.8, model.nv))
        fd = -tangent_differences(model, muscles.lengths, q).T
        np.testing.assert_allclose(muscles.moment_arms(q), fd, atol=1e-8)


def test_hill_parameters_follow_the_stated_scaling(index7):
    """F_im = 0.30 MPa x PCSA (Wu et al. 2008), l_m = fibre length, Table 1 otherwise
    scaled: the SEC stiffness by (F0/11.2 N)/(l_f/44.8 mm), v_max by l_f/44.8 mm."""
    _, muscles = index7
    t1 = mf.HillParameters()
    arch = {"FDP": (4.79, 66), "FDS": (4.79, 70), "EDC": (1.39, 60), "EIP": (1.12, 60),
            "LU": (0.28, 66), "FDI": (3.53, 14), "FPI": (2.80, 15)}  # cm^2, mm
    for m in muscles.muscles:
        pcsa_cm2, lf_mm = arch[m.name]
        f0 = 30.0 * pcsa_cm2  # N
        sf, sl = f0 / t1.f_im_n, lf_mm * 1e-3 / t1.l_m_m
        h = m.hill
        assert h.f_im_n == pytest.approx(f0, rel=1e-12)
        assert h.pcsa_m2 == pytest.approx(pcsa_cm2 * 1e-4, rel=1e-12)
        assert h.l_m_m == pytest.approx(lf_mm * 1e-3, rel=1e-12)
        assert h.sec_stiffness_n_per_m == pytest.approx(
            t1.sec_stiffness_n_per_m * sf / sl, rel=1e-12)
        assert h.v_max_m_s == pytest.approx(t1.v_max_m_s * sl, rel=1e-12)
        assert (h.fc, h.gamma, h.ksh, h.a0) == (t1.fc, t1.gamma, t1.ksh, t1.a0)


def test_info_lists_the_muscles_with_moment_arms(capsys):
    from musclefinger.cli import main

    assert main(["info", "index7", "--json"]) in (0, None)
    info = json.loads(capsys.readouterr().out)
    names = [m["name"] for m in info["muscles"]]
    assert names == ["FDP", "FDS", "EDC", "EIP", "LU", "FDI", "FPI"]
    lu = next(m for m in info["muscles"] if m["name"] == "LU")
    assert lu["moment_arms_m"]["pip"][0] == pytest.approx(-3.48e-3, abs=1e-6)
    assert [(d["joint"], d["dof"]) for d in info["passive"]] == [
        ("mcp", "flexion"), ("mcp", "abduction"), ("mcp", "axial"), ("pip", "flexion"),
        ("dip", "flexion")]
