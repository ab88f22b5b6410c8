"""The linear stability of the same-step forward map (``ocp.verify.forward_step_stability``).

What is checked, against independent truths:

* on the seven-muscle index finger (spherical MCP, passive joints, backward-Euler CC
  rule), the spectral radius of every step Jacobian equals that of central finite
  differences of the forward variational integrator's own converged step (its Newton
  solves, Pinocchio's mass matrix for the momenta), at two step sizes;
* without muscles and damping, the midpoint-rule DEL of a pendulum at rest in its stable
  equilibrium is a linear symplectic map with its eigenvalues on the unit circle
  (spectral radius 1, no growth over the horizon), whatever the step;
* the verification of a trajectory carries the same numbers.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

import musclefinger as mf
from musclefinger.ocp.transcription import Transcription
from musclefinger.ocp.verify import forward_step_stability, verify_solution

#: (h [s], the co-contraction level of FDP and EDC, MCP flexion, PIP, DIP [rad]): a step
#: where the forward map is stable, and one where it is not (h = 1 ms on index7)
CASES = {"stable": (2.5e-4, 0.3, 0.6, 0.8, 0.4), "unstable": (1e-3, 0.05, 0.3, 0.3, 0.2)}


def _index7_case(case: str, nodes: int = 5):
    dt_s, level, mcp, pip, dip = CASES[case]
    model = mf.load_model("index7")
    muscles = mf.load_muscles(model, "index7")
    problem = mf.load_problem("index7_grasp_rest")
    # the virtual machine's integrator: the compiled step rounds exactly like it
    # (tests/dynamics/test_variational.py), and compiling one per step size takes longer
    # than all its steps here
    problem = problem.replace(horizon=mf.Horizon(nodes=nodes, dt_s=dt_s),
                              solver=replace(problem.solver, compile=False))
    tr = Transcription(problem, model, muscles)
    # a forward run at constant, co-contracted activations from a flexed posture
    levels = [level if m.name in ("FDP", "EDC") else m.hill.a0 for m in muscles.muscles]
    sched = mf.ActivationSchedule.constant(levels, muscles.hill)
    q0 = model.neutral().copy()
    q0[:4] = model.fused[0].quaternion([0.05 * mcp, mcp, 0.03 * mcp])
    q0[4:] = (pip, dip)
    vi = tr.integrator(1)
    traj = vi.run(sched, (nodes - 1) * dt_s, q0=q0)
    return model, tr, vi, sched, traj


def _fd_step_jacobian(model, vi, sched, traj, n: int) -> np.ndarray:
    """Central differences of one integrator step from node n, state (e, p, dl_CC)."""
    mdl = model.pin
    nv, nm = mdl.nv, traj.dl_cc_m.shape[1]
    data = mdl.createData()

    def mass(q):
        m = pin.crba(mdl, data, q)
        return np.triu(m) + np.triu(m, 1).T

    p_n = mass(traj.q[n]) @ traj.v[n]

    def step(z):
        q = pin.integrate(mdl, traj.q[n], z[:nv])
        v0 = np.linalg.solve(mass(q), p_n + z[nv:2 * nv])
        sim = vi.run(sched, vi.h, q0=q, v0=v0, dl_cc0_m=traj.dl_cc_m[n] + z[2 * nv:])
        return np.concatenate([pin.difference(mdl, traj.q[n + 1], sim.q[-1]),
                               mass(sim.q[-1]) @ sim.v[-1], sim.dl_cc_m[-1]])

    size = 2 * nv + nm
    eps = np.concatenate([np.full(nv, 1e-7), np.full(nv, 1e-7 * vi.p_scale),
                          np.full(nm, 1e-9)])
    jac = np.zeros((size, size))
    for i in range(size):
        d = np.zeros(size)
        d[i] = eps[i]
        jac[:, i] = (step(d) - step(-d)) / (2 * eps[i])
    return jac


@pytest.mark.parametrize("case", list(CASES))
def test_step_radii_match_finite_differences_of_the_integrator(case):
    model, tr, vi, sched, traj = _index7_case(case)
    out = forward_step_stability(tr, traj)
    radii = out["step_spectral_radii"]
    assert len(radii) == tr.N
    for n in (0, tr.N - 1):
        jac = _fd_step_jacobian(model, vi, sched, traj, n)
        rho = float(np.max(np.abs(np.linalg.eigvals(jac))))
        assert radii[n] == pytest.approx(rho, rel=1e-5), n
    assert out["step_spectral_radius_max"] == pytest.approx(max(radii), rel=1e-15)


def test_conservative_pendulum_at_rest_has_unit_spectral_radius():
    problem = mf.Problem(
        model="double_pendulum",
        torques=(mf.TorqueActuator("shoulder", -20.0, 20.0),
                 mf.TorqueActuator("elbow", -20.0, 20.0)),
        horizon=mf.Horizon(nodes=11, dt_s=0.02), objective={"torques": 1.0})
    model = mf.load_model("double_pendulum")
    tr = Transcription(problem, model, None)
    traj = tr.integrator(1).run(None, 10 * 0.02, q0=model.neutral())
    assert np.max(np.abs(traj.q - model.neutral())) < 1e-12  # hanging at rest
    out = forward_step_stability(tr, traj)
    assert np.allclose(out["step_spectral_radii"], 1.0, atol=1e-9)
    assert abs(out["horizon_amplification_log10"]) < 1e-8


def test_verification_reports_the_step_stability():
    _, tr, _, _, traj = _index7_case("unstable")
    # a forward run's trajectory: its replay reproduces it, so the linearisation is asked
    ver = verify_solution(tr, traj, np.zeros((traj.t_s.size, 0)), stability=True)
    s = ver.summary()
    direct = forward_step_stability(tr, traj)
    for key in ("step_spectral_radius_max", "step_unstable_steps",
                "horizon_amplification_log10"):
        assert s[key] == pytest.approx(direct[key], rel=1e-12)
    # at h = 1 ms the finger's step is unstable: a real, negative
    # dominant eigenvalue (a perturbation alternating in sign from node to node)
    assert s["step_spectral_radius_max"] > 1.0
    re, im = s["step_dominant_eigenvalue"]
    assert re < -1.0 and abs(im) < 1e-9 * abs(re)


def test_stability_only_where_the_replay_departs(finger):
    """By default the verification linearises the steps only when the same-step replay
    does not reproduce the solution: a tiny grasp whose replay ends within round-off
    carries no ``step_*`` keys; asked, it carries the numbers forward_step_stability
    gives."""
    from musclefinger.ocp.dmocc import DMOCC
    from musclefinger.ocp.grasp import grasp_problem

    muscles = mf.load_muscles(finger, "finger")
    oc = DMOCC(finger, muscles, grasp_problem(nodes=6, dt_s=5e-4, compile=False))
    traj, tau = oc.initial_guess()
    auto = verify_solution(oc.tr, traj, tau)
    assert auto.resim["resim_converged"] and auto.resim["resim_gap_m"] < 1e-8
    assert "step_spectral_radius_max" not in auto.resim
    asked = verify_solution(oc.tr, traj, tau, stability=True)
    direct = forward_step_stability(oc.tr, traj)
    assert asked.resim["step_spectral_radius_max"] == pytest.approx(
        direct["step_spectral_radius_max"], rel=1e-12)
    assert "step_spectral_radius_max" not in verify_solution(
        oc.tr, traj, tau, stability=False).resim
