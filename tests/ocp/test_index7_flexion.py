"""Free flexion of index7 with activation dynamics and the muscles' springs in L_d.

What is checked: the two bundled files (``index7_flexion``, 0.15 s, and
``index7_flexion_slow``, 0.40 s) load, name only joints and muscles index7 has, state
their final posture as a unit quaternion and two angles (MCP 30, PIP 60, DIP 40 deg) and
round-trip through ``dump_problem``; the fast one at 31 nodes (h = 5 ms, compile=False)
solves with ``Solve_Succeeded`` without restoration and is verified: the same-step
re-simulation from the solved excitations ends within 1e-8 m, the final posture measured
with Pinocchio (``pin.difference`` from the target, per tangent component) is within the
file's tolerance, and the flexion angles of ``musclefinger.coordination`` at the end give
the posture's excursions and its DIP/PIP ratio 40/60 within what that tolerance allows.
The bundled files themselves (61 and 81 nodes) are solved by
scripts/bench/bench_index7_flexion.py.
"""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
import pinocchio as pin
import pytest

import musclefinger as mf
from musclefinger.coordination import coordination, flexion_angles
from musclefinger.ocp.dmocc import DMOCC, load_checked_problem
from musclefinger.ocp.problem_file import dump_problem, load_problem, loads_problem

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

NAMES = ("index7_flexion", "index7_flexion_slow")
POSTURE_DEG = {"mcp": 30.0, "pip": 60.0, "dip": 40.0}


@pytest.mark.parametrize("name", NAMES)
def test_flexion_files_load_and_round_trip(name):
    p = load_problem(name)
    text = dump_problem(p)
    assert loads_problem(text) == p.replace(source=None)
    tomllib.loads(text)
    assert dump_problem(loads_problem(text)) == text
    problem, model, muscles = load_checked_problem(name)
    assert model.name == "index7" and len(muscles) == 7 and muscles.passive is not None
    assert problem.muscle.activation_dynamics and problem.muscle.elastic == "potential"
    assert problem.final_rest
    assert 0.002 <= problem.horizon.dt_s <= 0.005
    assert problem.horizon.duration_s == pytest.approx(0.15 if name == NAMES[0] else 0.40)
    final = problem.terms_of(mf.FinalConfiguration)[0]
    q = np.asarray(final.configuration)
    assert pin.isNormalized(model.pin, q, 1e-12)
    ang = flexion_angles(model, q[None, :])
    for joint, deg in POSTURE_DEG.items():
        assert np.degrees(ang[joint][0]) == pytest.approx(deg, abs=1e-9)


@pytest.fixture(scope="module")
def solved():
    """index7_flexion at 31 nodes (h = 5 ms), in CasADi's virtual machine."""
    problem, model, muscles = load_checked_problem("index7_flexion")
    small = problem.replace(
        horizon=mf.Horizon(nodes=31, dt_s=problem.horizon.duration_s / 30),
        solver=dataclasses.replace(problem.solver, compile=False))
    return small, model, DMOCC(model, muscles, small).solve()


def test_reduced_flexion_solves_and_replays(solved):
    _, _, sol = solved
    s = sol.summary()
    assert s["status"] == "Solve_Succeeded" and sol.success
    assert s["restoration_iterations"] == 0
    assert s["verification_ok"]
    assert s["resim_converged"] and s["resim_gap_m"] <= 1e-8
    assert s["resim_activation_gap"] < 1e-8  # activations re-integrated from excitations
    assert s["final_momentum_max_rel"] <= 1e-8
    assert s["del_residual_max"] < 1e-8


def test_reduced_flexion_reaches_the_posture(solved):
    problem, model, sol = solved
    final = problem.terms_of(mf.FinalConfiguration)[0]
    traj = sol.trajectory
    d = pin.difference(model.pin, np.asarray(final.configuration), traj.q[-1])
    assert np.max(np.abs(d)) <= final.tolerance + 1e-8
    c = coordination(model, traj.t_s, traj.q, traj.fingertip_m)
    tol = final.tolerance + 1e-8
    for joint, deg in POSTURE_DEG.items():
        assert abs(c.excursion_rad[joint] - np.radians(deg)) <= tol
    lo = (np.radians(40.0) - tol) / (np.radians(60.0) + tol)
    hi = (np.radians(40.0) + tol) / (np.radians(60.0) - tol)
    assert lo <= c.dip_pip_ratio <= hi
    assert c.speed_peaks >= 1
    assert c.spiral_fit_rms_mm is not None and np.isfinite(c.spiral_fit_rms_mm)
