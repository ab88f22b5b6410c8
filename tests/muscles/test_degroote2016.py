"""De Groote et al. (2016)'s curves and activation dynamics against their closed forms.

Truths: the values OpenSim's constants are chosen to give (``f_act(1) = 1``,
``f_v(0) = 1``, ``f_v(-1) = 0``, ``f_T(1) = 0``, 4.9 % tendon strain at one normalised
force); the values the paper's rounded constants give (0.99933, 1.0023, -0.0118, as
collected with the model's sources); the inverses' round trips; CasADi against numpy;
the activation dynamics' time constants at ``a = 0.5`` (about 26 and 28 ms with
``b = 0.1``, 19 and 48 ms with ``b = 10``) and its step response against the closed
form of the saturated blend, ``t(a) = tau_a (-3a/2 - 2 ln(1 - a))`` from ``a = 0``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from musclefinger.errors import ParameterError
from musclefinger.muscles import activation_dynamics as act
from musclefinger.muscles import degroote2016 as dg

OPENSIM = dg.DeGrooteCurves()
PAPER = dg.DeGrooteCurves.paper()


def test_opensim_constants_give_the_normalised_values():
    assert dg.active_force_length(1.0) == pytest.approx(1.0, abs=1e-12)
    assert dg.force_velocity(0.0) == pytest.approx(1.0, abs=1e-12)
    assert dg.force_velocity(-1.0) == pytest.approx(0.0, abs=1e-12)
    assert dg.tendon_force_length(1.0) == pytest.approx(0.0, abs=1e-15)
    assert dg.tendon_force_length(1.049) == pytest.approx(1.0, abs=1e-12)
    assert dg.tendon_force_length_inverse(1.0) == pytest.approx(1.049, abs=1e-12)
    # the active curve peaks near l = 1 (the optimal fibre length)
    ls = np.linspace(0.5, 1.5, 20001)
    assert abs(ls[np.argmax(dg.active_force_length(ls))] - 1.0) < 0.02


def test_paper_constants_give_the_published_values():
    assert dg.active_force_length(1.0, PAPER) == pytest.approx(0.99933, abs=5e-6)
    assert dg.force_velocity(0.0, PAPER) == pytest.approx(1.0023, abs=5e-5)
    assert dg.tendon_force_length(1.0, PAPER) == pytest.approx(-0.0118, abs=5e-5)


@pytest.mark.parametrize("c", [OPENSIM, PAPER], ids=["opensim", "paper"])
def test_inverses_round_trip(c):
    v = np.linspace(-1.0, 1.0, 101)
    assert np.max(np.abs(dg.force_velocity_inverse(dg.force_velocity(v, c), c) - v)) < 1e-12
    lt = np.linspace(0.98, 1.08, 101)
    back = dg.tendon_force_length_inverse(dg.tendon_force_length(lt, c), c)
    assert np.max(np.abs(back - lt)) < 1e-12
    assert np.isnan(dg.tendon_force_length_inverse(-1.0, c))


def test_passive_curves():
    plain = dg.DeGrooteCurves(passive_min_length=None)
    assert dg.passive_force_length(1.0, plain) == pytest.approx(0.0, abs=1e-15)
    assert dg.passive_force_length(1.6, plain) == pytest.approx(1.0, abs=1e-12)
    assert dg.passive_force_length(0.2, OPENSIM) == pytest.approx(0.0, abs=1e-15)
    assert dg.passive_force_length(1.6, OPENSIM) == pytest.approx(1.0, abs=1e-12)
    assert dg.passive_force_length(1.0, OPENSIM) > 0.0   # OpenSim's shift: not zero at 1


def test_casadi_equals_numpy_and_derivatives_match_differences():
    x = ca.SX.sym("x")
    rng = np.random.default_rng(0)
    pts = {"active": rng.uniform(0.4, 1.8, 8), "velocity": rng.uniform(-1, 1, 8),
           "passive": rng.uniform(0.4, 1.8, 8), "tendon": rng.uniform(0.99, 1.06, 8)}
    curves = {"active": dg.active_force_length, "velocity": dg.force_velocity,
              "passive": dg.passive_force_length, "tendon": dg.tendon_force_length}
    for name, curve in curves.items():
        fun = ca.Function(name, [x], [curve(x), ca.jacobian(curve(x), x)])
        for p in pts[name]:
            value, slope = (float(o) for o in fun(p))
            assert value == pytest.approx(curve(p), rel=1e-14, abs=1e-15)
            h = 1e-6
            fd = (curve(p + h) - curve(p - h)) / (2 * h)
            assert slope == pytest.approx(fd, rel=1e-7, abs=1e-8)


def test_bad_input_is_a_typed_error():
    with pytest.raises(ParameterError, match="l_norm"):
        dg.active_force_length("one")
    with pytest.raises(ParameterError, match="velocity_d"):
        dg.DeGrooteCurves(velocity_d=(1.0, 2.0))
    with pytest.raises(ParameterError, match="passive_e0"):
        dg.DeGrooteCurves(passive_e0=0.0)
    with pytest.raises(ParameterError, match="broadcast"):
        act.activation_rate(np.zeros(3), np.zeros(2))
    with pytest.raises(ParameterError, match="smoothing"):
        act.ActivationDynamics(smoothing=-1.0)
    with pytest.raises(ParameterError, match="excitation"):
        act.activation_rate("high", 0.5)


@pytest.mark.parametrize("b, rise_ms, fall_ms", [(0.1, 26.4, 27.6), (10.0, 18.75, 48.0)])
def test_time_constants_at_half_activation(b, rise_ms, fall_ms):
    p = act.ActivationDynamics(smoothing=b)
    assert act.time_constant_s(1.0, 0.5, p) * 1e3 == pytest.approx(rise_ms, abs=0.1)
    assert act.time_constant_s(0.0, 0.5, p) * 1e3 == pytest.approx(fall_ms, abs=0.1)


def test_step_response_matches_the_closed_form_of_the_saturated_blend():
    # b large: f = 1/2 wherever e - a is not tiny, so da/dt = (1 - a)/(tau_a (1/2 + 3a/2))
    # for e = 1, whose solution from a = 0 is t(a) = tau_a (-3a/2 - 2 ln(1 - a)).
    p = act.ActivationDynamics(smoothing=1e4)
    a_end = 0.95
    t_end = p.tau_activation_s * (-1.5 * a_end - 2.0 * np.log(1.0 - a_end))
    sol = solve_ivp(lambda t, a: [act.activation_rate(1.0, a[0], p)], (0.0, t_end), [0.0],
                    rtol=1e-11, atol=1e-13, dense_output=True)
    assert sol.success
    for a in (0.1, 0.5, 0.9):
        t = p.tau_activation_s * (-1.5 * a - 2.0 * np.log(1.0 - a))
        assert sol.sol(t)[0] == pytest.approx(a, abs=1e-6)
    assert sol.y[0, -1] == pytest.approx(a_end, abs=1e-6)


def test_activation_moves_towards_the_excitation_and_cannot_leave_0_1():
    p = act.ActivationDynamics()
    rng = np.random.default_rng(1)
    e, a = rng.uniform(0, 1, 200), rng.uniform(0, 1, 200)
    rate = act.activation_rate(e, a, p)
    assert np.all(np.sign(rate) == np.sign(e - a))
    assert act.activation_rate(0.3, 0.3, p) == 0.0
    assert np.all(act.activation_rate(e, 0.0, p) >= 0.0)   # a = 0 is not crossed downwards
    assert np.all(act.activation_rate(e, 1.0, p) <= 0.0)   # nor a = 1 upwards


# ------------------------------------------------------------- on the nodes
def test_rate_decreases_in_the_activation():
    """What makes each step's root unique (module docstring of activation_dynamics)."""
    e, a = np.meshgrid(np.linspace(0, 1, 201), np.linspace(0, 1, 201), indexing="ij")
    for b in (0.1, 10.0, 1e3):
        p = act.ActivationDynamics(smoothing=b)
        h = 1e-7
        slope = (act.activation_rate(e, a + h, p) - act.activation_rate(e, a - h, p)) / (2 * h)
        assert slope.max() < 0
        assert np.max(np.abs(act._rate_slope(e, a, p) - slope)) < 1e-5 * np.abs(slope).max()


@pytest.mark.parametrize("rule, order", [("backward_euler", 1), ("trapezoid", 2)])
def test_rules_converge_at_their_order_to_a_fine_reference(rule, order):
    p = act.ActivationDynamics()
    t_end = 0.1

    def excitation(t):          # a smooth rise and fall, in [0.01, 1]
        return 0.01 + 0.99 * np.sin(np.pi * t / t_end) ** 2

    ref = solve_ivp(lambda t, a: [act.activation_rate(excitation(t), a[0], p)],
                    (0.0, t_end), [0.01], rtol=1e-12, atol=1e-14)
    errors = []
    for n in (50, 100, 200, 400):
        t = np.linspace(0.0, t_end, n + 1)
        a = act.integrate_activation(t, excitation(t)[:, None], 0.01, p, rule)
        assert np.all(np.abs(act.step_residual(a[:-1, 0], a[1:, 0], excitation(t[:-1]),
                                               excitation(t[1:]), t[1] - t[0], p, rule))
                      <= 1e-14)
        errors.append(abs(a[-1, 0] - ref.y[0, -1]))
    rates = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(np.abs(rates - order) < 0.15), rates


def test_backward_euler_stays_between_start_and_excitation_at_any_step():
    p = act.ActivationDynamics()
    rng = np.random.default_rng(2)
    t = np.cumsum(np.r_[0.0, rng.uniform(1e-4, 0.5, 60)])      # steps up to 500 ms
    e = rng.uniform(0.01, 1.0, (t.size, 3))
    a = act.integrate_activation(t, e, 0.01, p)
    lo = np.minimum(a[:-1], e[1:]) - 1e-15
    hi = np.maximum(a[:-1], e[1:]) + 1e-15
    assert np.all((a[1:] >= lo) & (a[1:] <= hi))


def test_schedule_from_excitation_feeds_the_integrators(finger, finger_muscles):
    from musclefinger.dynamics.trajectory import ActivationSchedule

    hill = finger_muscles.hill
    t = np.linspace(0.0, 0.05, 51)
    e = np.tile([1.0, 1.0, 0.01], (t.size, 1))
    sched = ActivationSchedule.from_excitation(t, e, hill)
    a = sched(t)
    assert np.allclose(a[0], [1.0, 1.0, 0.01])         # at rest: the first excitation
    sched = ActivationSchedule.from_excitation(t, e, hill, a_start=0.01)
    a = sched(t)
    expected = act.integrate_activation(t, e, 0.01)
    assert np.array_equal(a, expected)
    assert np.all(np.diff(a[:, 0]) > 0) and np.allclose(a[:, 2], 0.01)
    # the variational integrator driven by it sees the node activations
    from musclefinger.dynamics.variational import VariationalIntegrator

    t_run = np.linspace(0.0, 0.005, 51)
    sched = ActivationSchedule.from_excitation(t_run, np.tile([1.0, 1.0, 0.01], (51, 1)),
                                               hill, a_start=0.01)
    traj = VariationalIntegrator(finger, finger_muscles, 1e-4, compile=False).run(sched,
                                                                                 0.005)
    assert traj.converged
    assert np.allclose(traj.activation, sched(traj.t_s), rtol=0, atol=1e-15)
    with pytest.raises(ParameterError, match="excitation"):
        ActivationSchedule.from_excitation(t, np.zeros((t.size, 3)), hill)   # below A0
    with pytest.raises(ParameterError, match="rule"):
        act.integrate_activation(t, e, 0.01, rule="euler")
