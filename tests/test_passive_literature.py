"""The bundled published passive set (``kamper2002``) against the published moments it
was fitted to.

The independent truth is the published equation, evaluated here from the published
coefficients (written out below, not imported from the generator): Kamper, Hornby & Rymer
2002 (J Biomech 35:1581-1589), Table 2, the static passive torque of the healthy index
finger's MCP, PIP and DIP as cubics of the joint's flexion angle, tau_s = c3 th^3 + c2 th^2
+ c1 th + c0 [N m, th in rad, positive flexing], and the joints' damping B [N m s/rad].

The set ``kamper2002_passive.toml`` holds least-squares fits of our double-exponential form
to those cubics (``scripts/generate/make_muscles.py``); it is no model's default (the defaults are
the rule-derived sets, see ``models/README.md``). Its moments must agree at a few angles
per joint within the stated fit tolerance (``models/README.md``: the largest fit error over
the fit range, rounded up), for both skeletons it is loaded for (the paper's finger and
index7, which share joints and ranges), read through the model (the passive generalised
force at a posture), not through the file's numbers. The damping is the published B
exactly.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

import musclefinger as mf
from musclefinger.errors import MuscleFileError
from musclefinger.ocp.dmocc import load_problem_models
from musclefinger.ocp.problem import FinalRest, Horizon, Problem

#: Kamper et al. 2002 Table 2: (c3, c2, c1, c0) [N m; rad] and B [N m s/rad].
KAMPER_2002 = {
    "mcp": ((-0.071, 0.145, -0.154, 0.029), 0.0142),
    "pip": ((0.056, 0.016, -0.132, 0.015), 0.0105),
    "dip": ((-0.103, 0.102, -0.052, -0.019), 0.0081),
}
#: Stated fit tolerance [N m] (models/README.md): the fit's largest error, rounded up.
TOLERANCE_NM = {"mcp": 1.5e-3, "pip": 5e-3, "dip": 8.5e-3}
#: Test angles [deg] inside each fit range (Kamper's operating points, -10..60 deg, within
#: the joint's range; the PIP's up to 45.6 deg, where its cubic turns back).
ANGLES_DEG = {"mcp": (-10, 0, 15, 30, 45, 60), "pip": (-5, 0, 15, 30, 45),
              "dip": (-10, 0, 15, 30, 45, 60)}


def kamper_torque(joint: str, theta_rad: float) -> float:
    c3, c2, c1, c0 = KAMPER_2002[joint][0]
    return c3 * theta_rad ** 3 + c2 * theta_rad ** 2 + c1 * theta_rad + c0


def _posture(model, theta: dict[str, float]) -> np.ndarray:
    """q with the MCP flexed by theta["mcp"] about its y axis and PIP, DIP at theirs."""
    q = model.neutral().copy()
    for joint, angle in theta.items():
        j = model.pin.joints[model.joint_id(joint)]
        if j.nq == 4:  # the fused spherical MCP: quaternion (x, y, z, w)
            q[j.idx_q:j.idx_q + 4] = pin.Quaternion(pin.exp3(np.array([0.0, angle, 0.0]))
                                                    ).coeffs()
        else:
            q[j.idx_q] = angle
    return q


@pytest.mark.parametrize("name", ["finger", "index7"])
def test_bundled_moments_match_kamper_2002(name):
    model = mf.load_model(name)
    passive = mf.load_passive(model, "kamper2002")
    _, tau = passive.functions()
    iv = {"mcp": model.pin.joints[model.joint_id("mcp")].idx_v + 1,  # tangent y: flexion
          "pip": model.pin.joints[model.joint_id("pip")].idx_v,
          "dip": model.pin.joints[model.joint_id("dip")].idx_v}
    for joint, angles in ANGLES_DEG.items():
        for deg in angles:
            th = math.radians(deg)
            got = float(np.asarray(tau(_posture(model, {joint: th}))).ravel()[iv[joint]])
            want = kamper_torque(joint, th)
            assert got == pytest.approx(want, abs=TOLERANCE_NM[joint]), (joint, deg, got, want)


@pytest.mark.parametrize("name", ["finger", "index7"])
def test_bundled_damping_is_kamper_2002(name):
    model = mf.load_model(name)
    passive = mf.load_passive(model, "kamper2002")
    c = passive.damping_matrix()
    for joint, (_, b) in KAMPER_2002.items():
        j = model.pin.joints[model.joint_id(joint)]
        iv = j.idx_v + (1 if j.nv == 3 else 0)  # the MCP's flexion is its tangent y
        assert c[iv, iv] == b


def test_published_curves_are_restoring_where_fitted():
    """A sanity check of the transcribed coefficients themselves: each cubic falls
    (restoring stiffness) over its fit range, and its zero (the passive equilibrium) lies
    where the paper's experiment put the relaxed joints, between -15 and 20 deg."""
    for joint, angles in ANGLES_DEG.items():
        th = np.radians(np.linspace(angles[0], angles[-1], 200))
        tau = np.array([kamper_torque(joint, t) for t in th])
        assert np.all(np.diff(tau) < 0), joint
        c3, c2, c1, c0 = KAMPER_2002[joint][0]
        real = [r.real for r in np.roots([c3, c2, c1, c0]) if abs(r.imag) < 1e-12]
        assert any(-15 < math.degrees(r) < 20 for r in real), (joint, np.degrees(real))


@pytest.mark.parametrize("name", ["finger", "index7"])
def test_published_set_is_no_default_and_reaches_problems(name):
    """The models' default sets are not the published one (their MCP flexion has the
    rule's single width), and ``[model] passive = "kamper2002"`` attaches exactly the tables
    :func:`musclefinger.load_passive` reads."""
    model = mf.load_model(name)
    published = mf.load_passive(model, "kamper2002").as_tables()
    assert mf.load_passive(model, name).as_tables() != published
    assert "upper_width_rad" not in mf.load_passive(model, name).as_tables()[0]
    problem = Problem(model=name, muscles=name, passive="kamper2002",
                      horizon=Horizon(11, 5e-4), terms=(FinalRest(),),
                      objective={"activations": 1.0})
    muscles = load_problem_models(problem)[1]
    assert muscles.passive is not None and muscles.passive.as_tables() == published


def test_unknown_passive_set_names_the_valid_ones():
    with pytest.raises(MuscleFileError) as info:
        mf.load_passive(mf.load_model("finger"), "kamper2003")
    assert "kamper2002" in str(info.value) and "kamper2003" in str(info.value)
