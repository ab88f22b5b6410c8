"""Optimal control on the seven-muscle index finger: the bundled problem files.

What is checked: the three files load, name only joints, frames and muscles ``index7``
has, and carry its passive joint properties (which the transcription applies:
tests/test_passive.py); the radial and ulnar targets cannot be reached without MCP
ab/adduction (the fingertip stays in the sagittal plane for any flexion); rest to rest
solves at 21 nodes with ``Solve_Succeeded``, the final momentum at round-off (<= 1e-10
relative), the target met and the DEL residual at round-off, all recomputed by the
solver's verification from the returned trajectory, and that verification reports the
21-node optimum's step as unstable (h = 2.5 ms: a real eigenvalue below -1). The bundled
files themselves (201 nodes, 40-50 s each) are solved by scripts/bench/bench_index7.py.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

import musclefinger as mf
from musclefinger.ocp.dmocc import load_checked_problem


@pytest.mark.parametrize("name", ["index7_grasp_rest", "index7_reach_radial",
                                  "index7_reach_ulnar"])
def test_index7_problems_load_with_passive_joints(name):
    problem, model, muscles = load_checked_problem(name)
    assert model.name == "index7" and len(muscles) == 7
    assert muscles.passive is not None and len(muscles.passive) == 5
    assert problem.objective == {"forces": 1.0, "activations": 0.01}


@pytest.mark.parametrize("name", ["index7_reach_radial", "index7_reach_ulnar"])
def test_lateral_targets_need_abduction(name):
    problem, model, _ = load_checked_problem(name)
    target = problem.terms_of(mf.FrameTarget)[0]
    i = target.components.index("y")
    assert min(abs(target.lower_m[i]), abs(target.upper_m[i])) >= 0.01
    assert target.lower_m[i] * target.upper_m[i] > 0  # the box excludes y = 0
    rng = np.random.default_rng(5)
    data = model.pin.createData()
    fid = model.frame_id("fingertip")
    for _ in range(20):  # any flexion, no ab/adduction or axial rotation: y = 0
        f, p, d = rng.uniform([-0.6, -0.1, -0.3], [1.6, 1.9, 1.5])
        q = model.neutral().copy()
        q[:4] = model.fused[0].quaternion([0.0, f, 0.0])
        q[4:] = (p, d)
        pin.framesForwardKinematics(model.pin, data, q)
        assert abs(data.oMf[fid].translation[1]) < 1e-15


@pytest.mark.slow
def test_index7_rest_to_rest_solves():
    """21 nodes, compile=False (about 70 s on a loaded 2-core machine)."""
    problem, model, muscles = load_checked_problem("index7_grasp_rest")
    small = dataclasses.replace(
        problem, horizon=mf.Horizon(nodes=21, dt_s=problem.horizon.duration_s / 20),
        solver=dataclasses.replace(problem.solver, compile=False))
    sol = mf.DMOCC(model, muscles, small).solve()
    assert sol.status == "Solve_Succeeded"
    s = sol.summary()
    assert s["in_target"] is True
    assert s["final_momentum_max_rel"] <= 1e-10
    assert s["del_residual_max"] < 1e-8
    # h = 2.5 ms is beyond the stability of the forward step on this optimum (the paper's
    # nodal tendon forces): the verification says so, the same-step re-simulation cannot
    # follow it, and a solution its own replay cannot follow is not verified
    assert s["step_spectral_radius_max"] > 2.0 and s["step_dominant_eigenvalue"][0] < -2.0
    assert s["resim_converged"] is False
    assert s["verification_ok"] is False and not sol.success
    ang = muscles.passive.angles(sol.trajectory.q[-1])
    lo = [d.lower_rad for d in muscles.passive.dofs]
    hi = [d.upper_rad for d in muscles.passive.dofs]
    assert np.all((ang >= lo) & (ang <= hi))
