"""The hand profile benchmark (scripts/bench/bench_hand.py), run small on the paper's finger.

Truths checked against computations made here, not by the benchmark: the blocks it times
evaluate what they say (its kinematics against Pinocchio's placements, its in-place
evaluation of the mass matrix against ``pin.crba``, of the MTC lengths against the
numeric paths, of the unrolled LU against numpy); the steps it times are the
integrator's (its one-step-at-a-time run reproduces an independent run of the
integrator, with the same fallbacks and the same energy balance, which is small); the
composed step equals the fused one; the Newton counts are positive integers within the
step's own rules; the profile's shares are a partition (non-negative, summing to at most
1). No time is asserted.
"""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest
from scripts_loader import load_script

import musclefinger as mf


@pytest.fixture(scope="module")
def bench():
    return load_script("bench_hand")


@pytest.fixture(scope="module")
def finger(bench):
    setup = bench.prepare("finger", quick=True, first_step=False, use_compiled=False)
    rec = bench.measure(setup, repeat=2, repeat_runs=1, newton_steps=10, n_postures=3)
    return setup, rec


def test_setup_sizes_and_split(finger):
    setup, rec = finger
    assert rec["sizes"]["nq"] == setup.model.nq == 6
    assert rec["sizes"]["nv"] == setup.model.nv == 5
    assert rec["sizes"]["muscles"] == len(setup.muscles) == 3
    n_wraps = sum(isinstance(p, (mf.WrapCylinder, mf.WrapSurface))
                  for m in setup.muscles.muscles for p in m.points)
    assert rec["sizes"]["wraps"] == n_wraps > 0
    times = rec["setup"]
    for key in ("load_model_s", "load_muscles_s", "symbolic_model_s",
                "discrete_mechanics_s", "integrator_functions_s", "step_build_cold_s",
                "step_cache_load_s", "initial_state_s"):
        assert times[key] >= 0.0
    assert rec["compiled"]["available"] is False  # not asked for
    json.dumps(rec)  # the record is JSON as it is


def test_kinematics_and_in_place_blocks_agree_with_pinocchio(bench, finger):
    setup, _ = finger
    model, dm = setup.model, setup.dm
    fk_joints, fk_frames = bench.kinematics_functions(setup.sym)
    data = model.pin.createData()
    for q in bench.postures(setup, 3, seed=11):
        pin.framesForwardKinematics(model.pin, data, q)
        ours = np.asarray(fk_joints(q)).reshape(-1, 12)
        for i, m in enumerate(data.oMi):
            assert np.allclose(ours[i, :9].reshape(3, 3, order="F"), m.rotation, atol=1e-12)
            assert np.allclose(ours[i, 9:], m.translation, atol=1e-12)
        frames = np.asarray(fk_frames(q)).reshape(-1, 12)
        for i, m in enumerate(data.oMf):
            assert np.allclose(frames[i, 9:], m.translation, atol=1e-12)
        # the in-place evaluation the benchmark times (Function.buffer)
        v = np.linspace(-0.2, 0.3, model.nv)
        call = bench.Call(dm.lagrangian_gradient, q, v)
        call()
        mass = call.dense(2)
        ref = pin.crba(model.pin, data, q)
        ref = np.triu(ref) + np.triu(ref, 1).T
        assert np.allclose(mass, ref, rtol=1e-12, atol=1e-14)
        assert np.allclose(call.dense(1).reshape(-1), ref @ v, rtol=1e-12, atol=1e-14)
        lengths = bench.Call(dm.muscle_lengths, q)()[0]
        assert np.allclose(lengths, setup.muscles.lengths(q), rtol=0, atol=1e-14)


def test_unrolled_lu_solves(bench):
    rng = np.random.default_rng(3)
    J = rng.standard_normal((4, 4)) + 5 * np.eye(4)
    rs = [rng.standard_normal(4) for _ in range(2)]
    fn = bench.linear_solve_function(4, 2)
    for out, r in zip(fn(J, *rs), rs, strict=True):
        assert np.allclose(np.asarray(out).reshape(-1), np.linalg.solve(J, r), rtol=1e-12)


def test_timed_steps_are_the_integrators(bench, finger):
    """The benchmark's one-step-at-a-time run and its instrumented runs against a fresh
    integrator's run of the same experiment, made here."""
    setup, rec = finger
    vi = mf.VariationalIntegrator(setup.model, setup.muscles, setup.dt_s, compile=False)
    traj = vi.run(setup.schedule, setup.t_end_s)
    newton = rec["newton"]
    n = newton["steps"]
    stepped = step_states(bench, setup, n)
    assert np.abs(stepped - traj.q[:n + 1]).max() <= 1e-12
    assert rec["agreement"]["stepped_vs_run_q"] <= 1e-12
    run = rec["runs"]["vm"]
    assert run["median"]["steps"] == traj.steps
    assert run["median"]["fallback_steps"] == traj.info["fallback_steps"]
    assert np.allclose(run["q_final"], traj.q[-1], rtol=0, atol=1e-12)
    bal = mf.balance(traj).summary()
    assert run["energy_balance_max_rel"] == pytest.approx(bal["energy_balance_max_rel"],
                                                          rel=1e-9, abs=1e-15)
    # the integrator's own balance: energy in = work done, to a small fraction
    assert bal["energy_balance_max_rel"] < 1e-2
    assert run["residual_max"] <= run["tol"]
    comp = rec["agreement"]["composed_vs_fused_step"]
    assert comp["x_next_max_rel"] <= 1e-12 and comp["outputs_max_rel"] <= 1e-12


def step_states(bench, setup, n):
    """q along n steps of the setup's fast step, stepped here through its in-place call
    (the integrator's fallbacks where a step is not accepted, as its run does)."""
    vi = setup.vi
    X, ins = bench.run_inputs(setup, n)
    call = bench.Call(vi.step, X, ins[1])
    qs = [X[:vi.nq].copy()]
    for k in range(n):
        call.set(0, X)
        call.set(1, ins[k + 1])
        xn, y = (r.copy() for r in call())
        if not y[0] <= vi.tol:
            xn, y = vi._redo(X, ins[k + 1])
        X = xn
        qs.append(X[:vi.nq].copy())
    return np.array(qs)


def test_newton_counts(finger):
    _, rec = finger
    nw = rec["newton"]
    assert nw["fixed_del_iterations"] == 3 and nw["fixed_muscle_iterations"] == 5
    per = nw["iterations_per_step"]
    assert len(per) == nw["steps"] == 10
    for c in per:
        assert isinstance(c["del_chord"], int) and c["del_chord"] >= 1  # the finger moves
        assert isinstance(c["muscle"], int) and c["muscle"] >= 0
    assert nw["del_chord_max"] == max(c["del_chord"] for c in per)
    assert nw["del_chord_mean"] == pytest.approx(np.mean([c["del_chord"] for c in per]))
    assert 1 <= nw["del_newton_mean"] <= nw["del_chord_mean"]  # a fresh Jacobian helps
    more = sum(c["del_chord"] > 3 or c["muscle"] > 5 for c in per)
    assert nw["fallback_steps"] <= more


def test_profile_is_a_partition(bench, finger):
    _, rec = finger
    prof = rec["step_profile"]
    shares = prof["shares"]
    assert all(v >= 0.0 for v in shares.values())
    assert sum(shares.values()) <= 1.0 + 1e-12
    assert prof["composed_us"] == pytest.approx(sum(prof["blocks_us"].values()))
    top = bench.top_blocks(rec)
    assert len(top["top_blocks"]) == 3
    s = [b["share"] for b in top["top_blocks"]]
    assert s == sorted(s, reverse=True)
    assert top["shares_sum"] <= 1.0 + 1e-12
    run_shares = rec["runs"]["vm"]["median"]["shares"]
    assert all(v >= 0.0 for v in run_shares.values())
    assert sum(run_shares.values()) <= 1.0 + 1e-12
    row = bench.summary_row(rec)  # no peer given: no ratios
    assert row["step_instructions"] == rec["expression_sizes"]["step"]["instructions"]
    assert "ratio_step_vm" not in row
    json.dumps(row)
    sizes = rec["expression_sizes"]
    assert sizes["step"]["instructions"] > sizes["del_residual_and_jacobian"]["instructions"] \
        > sizes["del_residual"]["instructions"] > 0
