"""Bundled torque-driven models and the independent reference OCP solutions.

The closed-form equations of motion of ``tests/reference_ocp.py`` are checked against
Pinocchio's numerical algorithms on the bundled URDFs; the collocation solutions are
checked by mesh refinement (fourth-order convergence of the objective) and by
re-integrating their controls on the Pinocchio model with a tight-tolerance ODE solver.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import reference_ocp as ref
from scripts_loader import load_script

import musclefinger
from musclefinger import load_model

REPO = Path(__file__).resolve().parents[2]
MESHES = (40, 80, 160)


# --------------------------------------------------------------------------------------
# the bundled models
# --------------------------------------------------------------------------------------
def test_generated_torque_models_identical_to_committed():
    files = load_script("make_torque_models").prepare()
    assert set(files) == {"cartpole.urdf", "double_pendulum.urdf"}
    for rel, text in files.items():
        assert (REPO / "models" / "urdf" / rel).read_text() == text, rel


def test_torque_models_are_bundled():
    assert {"cartpole", "double_pendulum"} <= set(musclefinger.model.bundled_models())
    for name in ("cartpole", "double_pendulum"):
        m = load_model(name)
        assert m.name == name and m.source.is_file()
        assert (m.nq, m.nv) == (2, 2)
        assert m.visual.ngeoms == 3  # base/rail and two bodies


def _tip(m, q):
    data = m.create_data()
    pin.framesForwardKinematics(m.pin, data, np.asarray(q, dtype=float))
    return data.oMf[m.frame_id("tip")].translation


def test_cartpole_structure():
    gen = load_script("make_torque_models").CartPoleParameters()
    m = load_model("cartpole")
    assert m.joint_types == {"slider": "JointModelPX", "hinge": "JointModelRY"}
    np.testing.assert_allclose(m.pin.effortLimit, [gen.force_limit_n, 0.0])
    np.testing.assert_allclose(m.pin.upperPositionLimit, [2.0, 2.0 * math.pi])
    np.testing.assert_allclose(m.pin.lowerPositionLimit, [-2.0, -2.0 * math.pi])
    assert m.mass_kg == pytest.approx(1.2, rel=1e-14)
    L = gen.pole_length_m
    # theta = 0 hangs down, pi is upright, a positive angle swings the tip to -x
    np.testing.assert_allclose(_tip(m, [0.3, 0.0]), [0.3, 0, -L], atol=1e-15)
    np.testing.assert_allclose(_tip(m, [0.0, math.pi]), [0, 0, L], atol=1e-15)
    np.testing.assert_allclose(_tip(m, [0.0, 0.5]), [-L * math.sin(0.5), 0, -L * math.cos(0.5)],
                               atol=1e-15)
    np.testing.assert_allclose(m.pin.gravity.linear, [0, 0, -ref.G])


def test_double_pendulum_structure():
    gen = load_script("make_torque_models").DoublePendulumParameters()
    m = load_model("double_pendulum")
    assert m.joint_types == {"shoulder": "JointModelRY", "elbow": "JointModelRY"}
    np.testing.assert_allclose(m.pin.effortLimit, [gen.shoulder_torque_limit_nm,
                                                   gen.elbow_torque_limit_nm])
    assert m.mass_kg == pytest.approx(2.0, rel=1e-14)
    l1, l2 = gen.link1_length_m, gen.link2_length_m
    np.testing.assert_allclose(_tip(m, [0, 0]), [0, 0, -(l1 + l2)], atol=1e-15)
    np.testing.assert_allclose(_tip(m, [math.pi, 0]), [0, 0, l1 + l2], atol=1e-15)
    np.testing.assert_allclose(_tip(m, [0, math.pi]), [0, 0, l2 - l1], atol=1e-15)


def test_problems_use_the_urdf_limits():
    for name, p in ref.PROBLEMS.items():
        m = load_model(name)
        B = np.array(p.actuation)
        np.testing.assert_array_equal(B.T @ m.pin.effortLimit, p.u_max)
        np.testing.assert_allclose(m.pin.upperPositionLimit, p.q_bound, rtol=1e-14)
        # unactuated coordinates have zero effort limit
        assert np.all(m.pin.effortLimit[~B.any(axis=1)] == 0.0)


# --------------------------------------------------------------------------------------
# closed-form equations of motion against Pinocchio
# --------------------------------------------------------------------------------------
SYSTEMS = {"cartpole": ref.CartPole(), "double_pendulum": ref.DoublePendulum()}


def _rel(a, b):
    return np.linalg.norm(np.asarray(a) - np.asarray(b)) / max(np.linalg.norm(b), 1e-300)


@pytest.mark.parametrize("name", sorted(SYSTEMS))
def test_closed_form_matches_pinocchio(name):
    m = load_model(name)
    data = m.create_data()
    rng = np.random.default_rng(20261215)
    worst = {"M": 0.0, "Cv+g": 0.0, "g": 0.0, "aba": 0.0}
    for _ in range(25):
        q = rng.uniform(-math.pi, math.pi, 2)
        v = rng.uniform(-5.0, 5.0, 2)
        tau = rng.uniform(-10.0, 10.0, 2)
        M, cv, g = ref.terms_numeric(SYSTEMS[name], q, v)
        Mp = pin.crba(m.pin, data, q).copy()
        Mp = np.triu(Mp) + np.triu(Mp, 1).T
        nle = pin.rnea(m.pin, data, q, v, np.zeros(2)).copy()
        grav = pin.rnea(m.pin, data, q, np.zeros(2), np.zeros(2)).copy()
        acc = pin.aba(m.pin, data, q, v, tau).copy()
        mine = np.array(ref.forward_dynamics(SYSTEMS[name], q, v, tau))
        worst["M"] = max(worst["M"], _rel(M, Mp))
        worst["Cv+g"] = max(worst["Cv+g"], _rel(cv + g, nle))
        worst["g"] = max(worst["g"], _rel(g, grav))
        worst["aba"] = max(worst["aba"], _rel(mine, acc))
        # the velocity term alone: rnea(q, v, 0) - rnea(q, 0, 0)
        np.testing.assert_allclose(cv, nle - grav, rtol=1e-11, atol=1e-12)
    assert max(worst.values()) < 1e-12, worst


def test_closed_form_symmetric_positive_definite():
    rng = np.random.default_rng(7)
    for system in SYSTEMS.values():
        for _ in range(20):
            M, _, _ = ref.terms_numeric(system, rng.uniform(-4, 4, 2), np.zeros(2))
            assert M[0, 1] == M[1, 0]
            assert np.all(np.linalg.eigvalsh(M) > 0)


# --------------------------------------------------------------------------------------
# the reference solutions
# --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def solutions():
    return {(name, n): ref.solve_reference(name, n_intervals=n)
            for name in ref.PROBLEMS for n in MESHES}


def test_initial_guess_is_linear_in_time():
    p = ref.PROBLEMS["double_pendulum"]
    t, x, tm, xm = ref.initial_guess("double_pendulum", n_intervals=10)
    np.testing.assert_allclose(x[:, 0], math.pi * t / p.T, rtol=1e-14)
    np.testing.assert_allclose(xm[:, 0], math.pi * tm / p.T, rtol=1e-14)
    np.testing.assert_allclose(x[:, 2], math.pi / p.T)
    assert np.all(x[:, 1] == 0) and np.all(x[:, 3] == 0)


@pytest.mark.parametrize("name", sorted(ref.PROBLEMS))
def test_reference_satisfies_the_problem(name, solutions):
    p = ref.PROBLEMS[name]
    for n in MESHES:
        s = solutions[name, n]
        assert s["success"], s["status"]
        np.testing.assert_allclose(s["q"][0], p.q0, atol=1e-14)
        np.testing.assert_allclose(s["q"][-1], p.qT, atol=1e-14)
        np.testing.assert_allclose(s["v"][[0, -1]], 0.0, atol=1e-14)
        assert s["t"][-1] == pytest.approx(p.T)
        u = np.vstack([s["u"], s["u_mid"]])
        # well posed: the control bounds and the joint limits are not active anywhere
        assert np.all(np.abs(u).max(axis=0) < 0.8 * np.array(p.u_max))
        assert np.all(np.abs(s["q"]).max(axis=0) < 0.8 * np.array(p.q_bound))


@pytest.mark.parametrize("name", sorted(ref.PROBLEMS))
def test_objective_converges_under_mesh_refinement(name, solutions):
    J = np.array([solutions[name, n]["objective"] for n in MESHES])
    d = np.diff(J)
    # Hermite-Simpson is fourth order: each halving divides the difference by about 16
    ratio = d[0] / d[1]
    assert 12.0 < ratio < 20.0, (J, ratio)
    richardson = J[-1] + d[-1] / 15.0
    assert np.all(np.abs(J - richardson) / richardson < 5e-3)
    assert np.all(np.abs(J - richardson) / richardson < 5e-5)  # in fact much closer
    # the same optimum as recorded (converged value from meshes up to 640 intervals)
    assert richardson == pytest.approx(ref.REFERENCE_OBJECTIVES[name]["converged"], rel=1e-7)
    for n, j in zip(MESHES, J, strict=True):
        assert j == pytest.approx(ref.REFERENCE_OBJECTIVES[name][n], rel=1e-7)


@pytest.mark.parametrize("name", sorted(ref.PROBLEMS))
def test_controls_reintegrated_on_pinocchio_reach_the_target(name, solutions):
    m = load_model(name)
    p = ref.PROBLEMS[name]
    target = np.concatenate([p.qT, [0.0, 0.0]])
    errs = {}
    for n in (80, 160):
        s = solutions[name, n]
        r = ref.reintegrate(s, m.pin)
        along = max(np.abs(r["q"] - s["q"]).max(), np.abs(r["v"] - s["v"]).max())
        final = np.abs(np.concatenate([r["q"][-1], r["v"][-1]]) - target).max()
        errs[n] = (along, final)
    # at 160 intervals the open-loop controls land within 2e-3 (rad, m, rad/s, m/s) of the
    # upright rest state on the Pinocchio model, and the error falls at fourth order
    assert errs[160][1] < 2e-3, errs
    assert errs[160][0] < 2e-3, errs
    assert errs[80][1] / errs[160][1] > 10.0, errs


def test_tighter_force_bound_is_respected_and_costs_more(solutions):
    s = ref.solve_reference("cartpole", n_intervals=80, u_max=10.0)
    assert s["success"], s["status"]
    u = np.concatenate([s["u"].ravel(), s["u_mid"].ravel()])
    assert np.abs(u).max() <= 10.0 * (1.0 + 1e-7)  # IPOPT relaxes bounds by 1e-8 relative
    assert np.abs(u).max() > 10.0 - 1e-6  # now active
    assert s["objective"] > solutions["cartpole", 80]["objective"]


def test_control_interpolant_passes_through_the_collocation_values(solutions):
    s = solutions["double_pendulum", 40]
    for k in (0, 7, 39):
        np.testing.assert_allclose(ref.control_at(s, s["t"][k]), s["u"][k], atol=1e-12)
        np.testing.assert_allclose(ref.control_at(s, s["t_mid"][k]), s["u_mid"][k], atol=1e-12)
    np.testing.assert_allclose(ref.control_at(s, s["T"]), s["u"][-1], atol=1e-12)


def test_state_interpolant_hits_nodes_and_midpoints(solutions):
    s = solutions["cartpole", 40]
    for k in (0, 13, 39):
        q, v = ref.state_at(s, s["t"][k])
        np.testing.assert_allclose(q, s["q"][k], atol=1e-12)
        np.testing.assert_allclose(v, s["v"][k], atol=1e-12)
        q, v = ref.state_at(s, s["t_mid"][k])
        np.testing.assert_allclose(q, s["q_mid"][k], atol=1e-8)
        np.testing.assert_allclose(v, s["v_mid"][k], atol=1e-8)
    q, v = ref.state_at(s, s["T"])
    np.testing.assert_allclose(q, ref.PROBLEMS["cartpole"].qT, atol=1e-12)
