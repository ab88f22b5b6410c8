"""The variational integrator (eq. 5-12 with the muscles of eq. 13-22).

What is checked: the discrete momentum balance per step at round-off, the discrete
equations themselves (evaluated with the literal ``DiscreteMechanics`` functions on the
returned nodes), the closed-form increment form against the literal slot derivatives,
energy without secular drift, second-order convergence, exact conservation of the
vertical angular momentum of the unforced finger, numeric (Pinocchio) against symbolic
(CasADi) muscle paths at the simulated nodes, reproducibility, compiled = virtual machine
bit for bit, the fallbacks, and the errors on bad input. No timing assertions.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import musclefinger as mf
from musclefinger.codegen import has_compiler
from musclefinger.dynamics.balance import balance
from musclefinger.dynamics.trajectory import ActivationSchedule
from musclefinger.dynamics.variational import VariationalIntegrator
from musclefinger.errors import ConvergenceError, ParameterError
from musclefinger.model.myo import myo_available
from musclefinger.muscles import MuscleSet

H = 1e-4
#: A non-planar initial velocity of the finger (MCP rotation vector rate, PIP, DIP) [rad/s].
V0 = np.array([3.0, 1.0, -2.0, 1.0, 0.5])


@pytest.fixture(scope="module")
def flexors(finger_muscles):
    """Paper section 5: flexors fully activated, MED at A0."""
    return ActivationSchedule.constant([1.0, 1.0, 0.01], finger_muscles.hill)


@pytest.fixture(scope="module")
def vi(finger, finger_muscles):
    return VariationalIntegrator(finger, finger_muscles, H, compile=False)


@pytest.fixture(scope="module")
def run(vi, flexors):
    return vi.run(flexors, 0.05)


@pytest.fixture(scope="module")
def unforced(finger):
    """The finger without muscles (an empty MuscleSet), driven by gravity only."""
    return MuscleSet(finger, []), ActivationSchedule.constant([], ())


# ---------------------------------------------------------------------------- balances
def test_run_converges_and_reports(run):
    assert run.converged and run.steps == 500
    assert run.integrator == "variational"
    assert np.all(run.residual[1:] <= 1e-9)
    assert run.info["residual_max"] <= 1e-9
    assert np.all(np.isfinite(run.q)) and np.all(np.isfinite(run.f_mtc_n))
    # the flexors flex the finger (positive angles about the joint axes)
    assert run.q[-1, 4] > 0.5 and run.fingertip_m.shape == (501, 3)


def test_momentum_balance_per_step_round_off(run):
    b = balance(run)
    assert b.momentum_scale > 1e-5
    assert b.momentum_max_rel <= 1e-10
    assert np.linalg.norm(b.momentum_total) <= 1e-10 * b.momentum_scale


def test_discrete_equations_hold_with_literal_functions(vi, run):
    """The nodes satisfy eq. 8 (literal D1/D2 through the logarithm), 13 and 22."""
    dm, h = vi.dm, vi.h
    for n in range(1, run.steps, 37):
        r8 = np.asarray(dm.del_residual(run.q[n - 1], run.q[n], run.q[n + 1],
                                        run.dl_cc_m[n], h)).ravel() / vi.p_scale
        r13 = np.asarray(dm.force_balance(run.q[n + 1], run.dl_cc_m[n + 1],
                                          run.v_cc_m_s[n + 1], run.activation[n + 1])).ravel()
        r22 = np.asarray(dm.trapezoid(run.dl_cc_m[n], run.dl_cc_m[n + 1], run.v_cc_m_s[n],
                                      run.v_cc_m_s[n + 1], h)).ravel()
        assert np.abs(r8).max() <= 1e-8, n  # tol plus the logarithm's round-off
        assert np.abs(r13).max() <= 1e-9 and np.abs(r22).max() <= 1e-9, n
        # the stored momentum is the discrete Legendre transform p+ of the step before
        p_plus = np.asarray(dm.momentum_right(run.q[n - 1], run.q[n], run.dl_cc_m[n],
                                              h)).ravel()
        assert np.allclose(p_plus, run.p[n], rtol=1e-9, atol=1e-12 * vi.p_scale / h)


def test_energy_balance_bounded(run):
    b = balance(run)
    assert b.energy_max_rel < 1e-2


def test_energy_no_secular_drift(finger, unforced):
    """Unforced finger (gravity only) for 10^4 steps: bounded, oscillating energy error."""
    muscles, sched = unforced
    tr = VariationalIntegrator(finger, muscles, 1e-3, compile=False).run(sched, 10.0, v0=V0)
    e = tr.energy_j - tr.energy_j[0]
    amp = np.abs(e).max()
    scale = balance(tr).energy_scale_j
    assert 0 < amp < 1e-2 * scale  # O(h^2) and bounded
    slope = np.polyfit(tr.t_s, e, 1)[0]
    assert abs(slope) * tr.t_s[-1] < 0.1 * amp  # no secular trend
    quarters = [np.abs(q).max() for q in np.array_split(e, 4)]
    assert max(quarters) < 3 * min(quarters)  # it does not grow
    assert np.any(np.diff(np.sign(e[1:])) != 0)  # it oscillates


def test_second_order_convergence_unforced(finger, unforced):
    muscles, sched = unforced
    t_end = 0.3
    ref = VariationalIntegrator(finger, muscles, t_end / 4800, compile=False).run(
        sched, t_end, v0=V0)
    errs = []
    for n in (150, 300, 600):
        tr = VariationalIntegrator(finger, muscles, t_end / n, compile=False).run(
            sched, t_end, v0=V0)
        errs.append(np.linalg.norm(pin.difference(finger.pin, tr.q[-1], ref.q[-1])))
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    orders = np.log2(ratios)
    assert np.all((orders >= 1.8) & (orders <= 2.2)), ratios


def test_second_order_convergence_with_muscles(finger, finger_muscles, flexors):
    t_end = 0.02
    ref = VariationalIntegrator(finger, finger_muscles, t_end / 3200, compile=False).run(
        flexors, t_end)
    errs = []
    for n in (200, 400):
        tr = VariationalIntegrator(finger, finger_muscles, t_end / n, compile=False).run(
            flexors, t_end)
        errs.append(np.linalg.norm(pin.difference(finger.pin, tr.q[-1], ref.q[-1])))
    order = np.log2(errs[0] / errs[1])
    assert 1.8 <= order <= 2.2, errs


def test_vertical_angular_momentum_conserved_unforced(finger, unforced):
    """Gravity has no moment about the vertical through the MCP centre: L_z is a
    conserved discrete momentum map, to round-off, even for a non-planar motion."""
    assert np.allclose(finger.pin.gravity.linear, [0, 0, -9.81])
    muscles, sched = unforced
    tr = VariationalIntegrator(finger, muscles, 1e-3, compile=False).run(sched, 2.0, v0=V0)
    lz = tr.angular_momentum[:, 2]
    scale = np.abs(tr.angular_momentum).max()
    assert abs(lz[0]) > 1e-2 * scale  # the test means something
    assert np.abs(np.diff(tr.angular_momentum[:, :2], axis=0)).max() > 1e3 * scale * 1e-10
    assert np.abs(lz - lz[0]).max() <= 1e-10 * scale
    assert balance(tr).momentum_max_rel <= 1e-10


# --------------------------------------------------------------- symbolic vs numeric
def test_tensions_symbolic_match_numeric_at_nodes(vi, run, finger_muscles):
    for n in range(0, run.steps + 1, 50):
        num = finger_muscles.tensions(run.q[n], run.dl_cc_m[n])
        sym = np.asarray(vi.dm.tension(run.q[n], run.dl_cc_m[n])).ravel()
        assert np.allclose(sym, num, rtol=1e-12, atol=1e-12), n
        assert np.allclose(run.f_mtc_n[n], num, rtol=1e-12, atol=1e-12), n
        assert np.allclose(run.l_mtc_m[n], finger_muscles.lengths(run.q[n]), rtol=0,
                           atol=1e-14), n
        q_sym = np.asarray(vi.dm.generalized_force(run.q[n], run.dl_cc_m[n])).ravel()
        q_num = finger_muscles.generalized_force(run.q[n], num)
        assert np.allclose(q_sym, q_num, rtol=1e-10, atol=1e-15), n


def test_node_outputs_match_pinocchio(finger, run):
    data = finger.pin.createData()
    for n in (0, 250, 500):
        m = pin.crba(finger.pin, data, run.q[n])
        m = np.triu(m) + np.triu(m, 1).T
        assert np.allclose(m @ run.v[n], run.p[n], rtol=1e-10, atol=1e-14)
        assert np.isclose(run.kinetic_j[n], 0.5 * run.v[n] @ m @ run.v[n], rtol=1e-10,
                          atol=1e-16)
        assert np.isclose(run.potential_j[n], pin.computePotentialEnergy(finger.pin, data,
                                                                         run.q[n]), atol=1e-14)


def test_increment_form_matches_literal_slot_derivatives(vi, finger):
    """Closed-form D1/D2 of the increment equal d1/d2 (through the logarithm)."""
    rng = np.random.default_rng(7)
    dm = vi.dm
    assert dm.increment_form
    for scale in (1e-6, 1e-3, 0.05, 0.5, 1.5):
        for _ in range(5):
            q0 = pin.integrate(finger.pin, finger.neutral(), rng.normal(size=finger.nv))
            u = scale * rng.normal(size=finger.nv)
            u[:3] *= min(1.0, 2.5 / np.linalg.norm(u[:3]))  # |u| < pi: no log branch cut
            q1 = pin.integrate(finger.pin, q0, u)
            h = 1e-3
            d1, d2 = (np.asarray(x).ravel() for x in dm.d12_increment(q0, u, h))
            ref1 = np.asarray(dm.d1(q0, q1, h)).ravel()
            ref2 = np.asarray(dm.d2(q0, q1, h)).ravel()
            for a, b in ((d1, ref1), (d2, ref2)):
                assert np.abs(a - b).max() <= 1e-10 * np.abs(b).max(), scale


# ------------------------------------------------------------------- reproducibility
def test_two_runs_identical(vi, flexors, run):
    again = vi.run(flexors, 0.05)
    for name in ("q", "p", "v", "dl_cc_m", "v_cc_m_s", "f_mtc_n", "kinetic_j",
                 "angular_momentum", "residual"):
        assert np.array_equal(getattr(again, name), getattr(run, name)), name


@pytest.mark.slow
@pytest.mark.skipif(not has_compiler(), reason="no C compiler")
def test_compiled_equals_virtual_machine(finger, finger_muscles, flexors, run, tmp_path,
                                         monkeypatch):
    monkeypatch.setenv("MUSCLEFINGER_CACHE_DIR", str(tmp_path))
    vc = VariationalIntegrator(finger, finger_muscles, H, compile=True)
    tr = vc.run(flexors, 0.05)
    assert tr.info["compiled"] and tr.info["compile_time_s"] > 0
    for name in ("q", "p", "dl_cc_m", "v_cc_m_s", "f_mtc_n", "residual"):
        assert np.array_equal(getattr(tr, name), getattr(run, name)), name
    assert list(tmp_path.glob("vi_step_*.so"))
    # a second integrator finds the library on disk: "auto" uses it for a short run
    vi_again = VariationalIntegrator(finger, finger_muscles, H, compile="auto")
    again = vi_again.run(flexors, 0.01)
    assert again.info["compiled"] and again.info["compile_time_s"] < 1.0
    assert np.array_equal(again.q, run.q[:101])
    assert "step" not in vi_again.__dict__  # found by its definition key: never built


def test_step_functions_are_kept_by_their_definition(finger, finger_muscles, flexors, run,
                                                      tmp_path, monkeypatch):
    """The VM's step function is serialised in the cache and loaded (not rebuilt) by an
    integrator of the same definition; another step or curve is another definition."""
    monkeypatch.setenv("MUSCLEFINGER_CACHE_DIR", str(tmp_path))
    first = VariationalIntegrator(finger, finger_muscles, H, compile=False)
    assert np.array_equal(first.run(flexors, 0.002).q, run.q[:21])
    assert len(list(tmp_path.glob("vi_step_*.casadi"))) == 1
    second = VariationalIntegrator(finger, finger_muscles, H, compile=False)

    def refuse(*args, **kwargs):
        raise AssertionError("the cached step function was built again")

    monkeypatch.setattr(second, "_solve", refuse)
    assert np.array_equal(second.run(flexors, 0.002).q, run.q[:21])
    assert second.definition_key == first.definition_key
    keys = {VariationalIntegrator(finger, finger_muscles, 2 * H, compile=False).definition_key,
            VariationalIntegrator(finger, finger_muscles, H, compile=False,
                                  smooth=True).definition_key,
            VariationalIntegrator(finger, finger_muscles, H, compile=False,
                                  muscle_iterations=4).definition_key}
    assert first.definition_key not in keys and len(keys) == 3


def test_auto_without_compiler_uses_vm(finger, finger_muscles, flexors, run, monkeypatch):
    import musclefinger.dynamics.variational_step as step

    monkeypatch.setattr(step, "has_compiler", lambda: False)
    tr = VariationalIntegrator(finger, finger_muscles, H, compile="auto",
                               compile_threshold=10).run(flexors, 0.01)
    assert not tr.info["compiled"]
    assert np.array_equal(tr.q, run.q[:101])


def test_fallbacks_settle_the_steps_the_fast_iteration_does_not(finger, finger_muscles,
                                                                flexors, run):
    weak = VariationalIntegrator(finger, finger_muscles, H, compile=False, del_iterations=1,
                                 muscle_iterations=1)
    tr = weak.run(flexors, 0.01)
    assert tr.info["fallback_steps"] > 0
    # the deep step (the first fallback) settles them: the rootfinder is not needed
    assert tr.info["rootfinder_steps"] == 0
    assert np.all(tr.residual <= 1e-9)
    assert np.allclose(tr.q, run.q[:101], rtol=0, atol=1e-9)


# ----------------------------------------------------------------------- bad input
def test_bad_time_grid(finger, finger_muscles):
    for dt in (0.0, -1e-4, float("nan"), float("inf")):
        with pytest.raises(ParameterError):
            VariationalIntegrator(finger, finger_muscles, dt, compile=False)
    with pytest.raises(ParameterError):
        VariationalIntegrator(finger, finger_muscles, H, compile="sometimes")


def test_bad_run_arguments(vi, flexors, finger_muscles):
    with pytest.raises(ParameterError, match="end time"):
        vi.run(flexors, H / 2)
    with pytest.raises(ParameterError) as exc:
        vi.run(flexors, 0.01, q0=np.zeros(5))
    assert exc.value.field == "q0"
    with pytest.raises(ParameterError):
        vi.run(flexors, 0.01, q0=np.full(6, np.nan))
    with pytest.raises(ParameterError) as exc:
        vi.run(flexors, 0.01, v0=np.zeros(3))
    assert exc.value.field == "v0"
    with pytest.raises(ParameterError) as exc:
        vi.run(flexors, 0.01, dl_cc0_m=np.zeros(2))
    assert exc.value.field == "dl_cc0_m"
    with pytest.raises(ParameterError) as exc:
        vi.run(ActivationSchedule.constant([1.0], finger_muscles.hill[:1]), 0.01)
    assert exc.value.field == "schedule"


@pytest.mark.parametrize("levels", [[1.0, 1.0, 0.001], [1.2, 1.0, 0.5], [np.nan, 1, 1]])
def test_activation_outside_range(finger_muscles, levels):
    with pytest.raises(ParameterError):
        ActivationSchedule.constant(levels, finger_muscles.hill)


def test_convergence_error_carries_partial_trajectory(finger, finger_muscles, flexors):
    strict = VariationalIntegrator(finger, finger_muscles, H, compile=False, tol=1e-30)
    with pytest.raises(ConvergenceError) as exc:
        strict.run(flexors, 0.01)
    err = exc.value
    assert err.step == 1 and err.time == pytest.approx(H)
    assert np.isfinite(err.residual) and err.residual > 1e-30
    tr = err.trajectory
    assert tr.converged is False and "step 1" in tr.message
    assert tr.t_s.size == 1 and tr.t_s[-1] < err.time


def test_convergence_error_mid_run(finger, finger_muscles, flexors):
    """An absurd step (5 ms) on the stiff muscle-driven finger fails after some steps."""
    coarse = VariationalIntegrator(finger, finger_muscles, 5e-3, compile=False)
    with pytest.raises(ConvergenceError) as exc:
        coarse.run(flexors, 0.5)
    err, tr = exc.value, exc.value.trajectory
    assert err.step >= 1 and err.time == pytest.approx(err.step * 5e-3)
    assert tr.converged is False
    assert tr.t_s.size == err.step and tr.t_s[-1] == pytest.approx(err.time - 5e-3)
    assert np.all(tr.residual <= 1e-9)
    assert tr.q.shape == (err.step, finger.nq) and np.all(np.isfinite(tr.q))


def test_literal_slot_derivatives_path_agrees(finger, finger_muscles, flexors, run):
    """Models outside INCREMENT_JOINTS (free flyer, planar) step with the literal d1/d2:
    forced on the finger, that path gives the same motion to solver tolerance."""
    from musclefinger.dynamics.discrete import DiscreteMechanics
    from musclefinger.symbolic import SymbolicModel

    sym = SymbolicModel(finger.pin)
    dm = DiscreteMechanics(sym, finger_muscles)
    dm.increment_form = False
    tr = VariationalIntegrator(finger, finger_muscles, H, compile=False, sym=sym,
                               mechanics=dm).run(flexors, 0.01)
    assert np.all(tr.residual <= 1e-9)
    assert np.allclose(tr.q, run.q[:101], rtol=0, atol=1e-10)
    assert np.allclose(tr.p, run.p[:101], rtol=1e-8, atol=1e-14)


# -------------------------------------------------------------- the CC rule between nodes
@pytest.fixture(scope="module")
def backward_euler(finger, finger_muscles, flexors):
    vi = VariationalIntegrator(finger, finger_muscles, H, compile=False,
                               muscle_rule="backward_euler")
    return vi.run(flexors, 0.05)


def test_backward_euler_rule_holds_and_balances(backward_euler, finger_muscles):
    """With the backward Euler rule the CC state obeys (dl1 - dl0)/h = v1 at every step,
    the steps settle, and the angular-momentum balance still holds to round-off (the rule
    changes the muscle discretisation, not the mechanics)."""
    tr = backward_euler
    assert tr.converged and np.all(tr.residual[1:] <= 1e-9)
    vmax = np.array([abs(m.hill.v_max_m_s) for m in finger_muscles.muscles])
    r = (np.diff(tr.dl_cc_m, axis=0) / H - tr.v_cc_m_s[1:]) / vmax
    assert np.max(np.abs(r)) < 1e-9
    b = balance(tr)
    assert b.momentum_max_rel <= 1e-10


def test_cc_rules_converge_to_the_same_motion(finger, finger_muscles, flexors, run,
                                              backward_euler):
    """Both rules discretise the same ODE: their gap is O(h) (backward Euler is first
    order in the muscle state) and halves with h; at 1e-4 s it is below a millimetre."""
    gaps = []
    for k in (1, 2):
        h = H / k
        tr_t = run if k == 1 else VariationalIntegrator(
            finger, finger_muscles, h, compile=False).run(flexors, 0.05)
        tr_b = backward_euler if k == 1 else VariationalIntegrator(
            finger, finger_muscles, h, compile=False, muscle_rule="backward_euler").run(
            flexors, 0.05)
        gaps.append(np.linalg.norm(tr_t.fingertip_m[-1] - tr_b.fingertip_m[-1]))
    assert gaps[0] < 1e-3
    assert 1.6 < gaps[0] / gaps[1] < 2.6, gaps


def test_unknown_cc_rule_refused(finger, finger_muscles):
    with pytest.raises(ParameterError, match="muscle_rule"):
        VariationalIntegrator(finger, finger_muscles, H, muscle_rule="midpoint")


def test_chunking_does_not_change_the_steps():
    """The run's chunks (one CasADi call each, shrinking after a fallback) only batch the
    steps: myoFinger at 1 ms, where steps fall back, gives the same trajectory bit for bit
    in chunks of one step and of the default size."""
    if not myo_available():
        pytest.skip("needs the myo extra (myo-sim)")
    model = mf.load_model("myofinger")
    muscles = mf.load_muscles(model, "myofinger")
    sched = ActivationSchedule.constant([1.0] * len(muscles), muscles.hill)
    runs = []
    for chunk in (2000, 1, 7):
        vi = VariationalIntegrator(model, muscles, 1e-3, compile=False, chunk=chunk)
        runs.append((vi.run(sched, 0.03), vi.fallback_steps))
    (ref, fallbacks), *others = runs
    assert fallbacks > 0  # the shrinking after a fallback is exercised
    for traj, n in others:
        assert n == fallbacks
        assert np.array_equal(traj.q, ref.q) and np.array_equal(traj.dl_cc_m, ref.dl_cc_m)
