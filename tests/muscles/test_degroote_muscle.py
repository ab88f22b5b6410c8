"""De Groote et al. (2016)'s muscle in SI units, in the [CC] arrangement, as a muscle model.

What is checked, against closed forms, independent root finding and balance laws:

* the element functions in SI against the published curves written out here with the
  reference constants (OpenSim's checks: the tendon at 4.9 % strain and the passive fibre
  at ``l = 1 + e0`` pull ``F_iso``, ``f_act(1) = 1``, ``f_v(0) = 1``, ``f_v(v_max) = 0``);
* the tendon and passive-fibre energies: their derivatives are the forces (central
  differences), their values the integrals (scipy's quad);
* the mapping from a [CC] muscle: the active curves' full widths at half maximum in metres
  equal (found by Brent's method on both curves), ``l_opt + l_slack = l_m``;
* the force balance (13): the isometric state solves De Groote's equation written
  directly; the node evaluation's ``v_CC`` zeroes the residual; the clipped inverse
  saturates at ``|v_max|`` (OpenSim's fibre-velocity bound);
* CasADi and numpy evaluate the same;
* the finger driven by De Groote muscles in both elastic forms: the variational
  integrator's momentum balance at round-off, the forms agreeing at a small step, the
  potential form converging to the fine motion as the step shrinks; the classic
  integrator's energy balance; a small grasp solved, verified and replayed; MJCF muscles
  mapped near MuJoCo's lengths;
* selection: problem files, muscle files and the API, with typed errors.
"""

from __future__ import annotations

import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

import musclefinger as mf
from musclefinger.dynamics.balance import balance
from musclefinger.errors import (
    MuscleFileError,
    OCPError,
    ParameterError,
    ProblemFileError,
    UnknownNameError,
)
from musclefinger.experiments import prepare_experiment, simulate
from musclefinger.model.myo import myo_available
from musclefinger.muscles import hill, load_muscles, save_muscles
from musclefinger.muscles.cc_state import (
    evaluate_node,
    force_balance_residual,
    isometric_cc_state,
)
from musclefinger.muscles.degroote2016 import DeGrooteCurves, DeGrooteParameters
from musclefinger.ocp.dmocc import DMOCC
from musclefinger.ocp.grasp import grasp_problem
from musclefinger.ocp.problem import MuscleOptions
from musclefinger.ocp.problem_file import dump_problem, load_problem, loads_problem

needs_myo = pytest.mark.skipif(not myo_available(), reason="needs the myo extra (myo-sim)")

# OpenSim's constants (reference file, section 3), written out independently of the module
B = [(0.8150671134243542, 1.055033428970575, 0.162384573599574, 0.063303448465465),
     (0.433004984392647, 0.716775413397760, -0.029947116970696, 0.200356847296188),
     (0.1, 1.0, 0.353553390593274, 0.0)]
D = (-0.3211346127989808, -8.149, -0.374, 0.8825327733249912)
C1, C2, C3 = 0.2, 1.0, 0.2
KT = math.log((1 + C3) / C1) / (1 + 0.049 - C2)
S_PE = math.exp(4.0 * (0.2 - 1.0) / 0.6)

P = DeGrooteParameters(f_im_n=2.4, l_opt_m=0.02, l_slack_m=0.03, v_max_m_s=-0.2)


def f_act(x):
    return sum(b1 * np.exp(-0.5 * (x - b2) ** 2 / (b3 + b4 * x) ** 2) for b1, b2, b3, b4 in B)


def f_pe(x):
    return (np.exp(4.0 * (x - 1.0) / 0.6) - S_PE) / (np.exp(4.0) - S_PE)


def f_t(lt):
    return C1 * np.exp(KT * (lt - C2)) - C3


def f_v(v):
    return D[0] * np.arcsinh(D[1] * v + D[2]) + D[3]


# ------------------------------------------------------------------- element functions
def test_element_functions_are_the_published_curves_in_si():
    rng = np.random.default_rng(3)
    dl = rng.uniform(-0.5, 0.5, 20) * P.l_opt_m
    ds = rng.uniform(-0.03, 0.06, 20) * P.l_slack_m
    v = rng.uniform(-1.2, 1.2, 20) * abs(P.v_max_m_s)
    assert hill.force_length(dl, P) == pytest.approx(f_act(1 + dl / P.l_opt_m), rel=1e-14)
    assert hill.pec_force(dl, P) == pytest.approx(2.4 * f_pe(1 + dl / P.l_opt_m), rel=1e-12)
    assert hill.sec_force(ds, P) == pytest.approx(2.4 * f_t(1 + ds / P.l_slack_m), rel=1e-12,
                                                  abs=1e-14)
    assert hill.force_velocity(v, P) == pytest.approx(f_v(v / 0.2), rel=1e-13, abs=1e-15)
    # OpenSim's checks, in newtons and metres
    assert hill.sec_force(0.049 * P.l_slack_m, P) == pytest.approx(2.4, rel=1e-12)
    assert hill.sec_force(0.0, P) == pytest.approx(0.0, abs=1e-14)
    assert hill.pec_force(0.6 * P.l_opt_m, P) == pytest.approx(2.4, rel=1e-12)
    assert hill.force_length(0.0, P) == pytest.approx(1.0, abs=2e-3)
    assert hill.force_velocity(0.0, P) == pytest.approx(1.0, abs=1e-12)
    assert hill.force_velocity(P.v_max_m_s, P) == pytest.approx(0.0, abs=1e-12)
    # the tendon's stiffness at F_iso, the derivative of the curve
    eps = 1e-9
    x = 0.049 * P.l_slack_m
    slope = (hill.sec_force(x + eps, P) - hill.sec_force(x - eps, P)) / (2 * eps)
    assert P.sec_stiffness_n_per_m == pytest.approx(slope, rel=1e-6)


def test_force_velocity_inverse_is_exact_and_clips_at_v_max():
    v = np.linspace(-1.5, 1.5, 31) * abs(P.v_max_m_s)
    f = hill.force_velocity(v, P)
    assert hill.force_velocity_inverse(f, P) == pytest.approx(v, abs=1e-14)
    clipped = hill.force_velocity_inverse(f, P, clip=True)
    assert clipped == pytest.approx(np.clip(v, -0.2, 0.2), abs=1e-14)
    inside = hill.force_velocity_inverse_in_domain(f, P)
    assert np.array_equal(inside, np.abs(v) <= 0.2 * (1 + 1e-12))


_SPRINGS = {"tendon": (hill.sec_energy, hill.sec_force, P.l_slack_m),
            "passive fibre": (hill.pec_energy, hill.pec_force, P.l_opt_m)}


@pytest.mark.parametrize("spring, dl_fraction", [
    *(("tendon", x) for x in (-0.03, -0.01, 0.0, 0.02, 0.049, 0.07)),
    *(("passive fibre", x) for x in (-0.6, -0.2, 0.0, 0.3, 0.6))])
def test_spring_energy_is_the_integral_of_its_force(spring, dl_fraction):
    energy, force, length = _SPRINGS[spring]
    x = dl_fraction * length
    eps = 1e-8
    fd = (energy(x + eps, P) - energy(x - eps, P)) / (2 * eps)
    assert fd == pytest.approx(force(x, P), rel=1e-6, abs=1e-9)
    integral = quad(lambda s: force(s, P), 0.0, x, epsabs=1e-16, epsrel=1e-13)[0]
    assert energy(x, P) == pytest.approx(integral, rel=1e-10, abs=1e-16)


def test_casadi_and_numpy_agree():
    x = ca.SX.sym("x")
    rng = np.random.default_rng(5)
    pts = rng.uniform(-0.004, 0.004, 7)
    for fn in (hill.force_length, hill.pec_force, hill.sec_force, hill.sec_energy,
               hill.pec_energy, hill.force_velocity):
        f = ca.Function("f", [x], [fn(x, P)])
        for a in pts:
            assert float(f(a)) == pytest.approx(fn(float(a), P), rel=1e-13, abs=1e-16)


# ------------------------------------------------------------------------- the mapping
def _half_width(fn, lo, peak, hi):
    top = fn(peak)
    return (brentq(lambda x: fn(x) - 0.5 * top, peak, hi, xtol=1e-15)
            - brentq(lambda x: fn(x) - 0.5 * top, lo, peak, xtol=1e-15))


def test_from_hill_matches_the_active_curves_width():
    table1 = hill.HillParameters.finger()
    dg = DeGrooteParameters.from_hill(table1)
    cc_width = _half_width(lambda x: float(hill.force_length(x, table1)), -7e-3, 5e-4, 20e-3)
    dg_peak = dg.l_opt_m * 0.013  # f_act peaks at l = 1.013 l_opt
    dg_width = _half_width(lambda x: float(hill.force_length(x, dg)), -0.5 * dg.l_opt_m,
                           dg_peak, 0.8 * dg.l_opt_m)
    assert dg_width == pytest.approx(cc_width, rel=1e-6)
    assert dg.l_opt_m + dg.l_slack_m == pytest.approx(table1.l_m_m, rel=1e-14)
    assert dg.l_opt_m == pytest.approx(22.28e-3, abs=5e-6)  # the docstring's value
    assert (dg.f_im_n, dg.v_max_m_s, dg.a0, dg.tau_s) == (2.4, table1.v_max_m_s, table1.a0,
                                                          table1.tau_s)
    assert hill.with_muscle_model(table1, "maas2011") is table1
    assert hill.with_muscle_model(dg, "degroote2016") is dg


# ------------------------------------------------------------------- the force balance
def test_isometric_state_solves_de_grootes_equation():
    dg = DeGrooteParameters.from_hill(hill.HillParameters.finger())
    for l_mtc, a in ((dg.l_m_m + 1e-3, 0.5), (dg.l_m_m - 2e-3, 1.0), (dg.l_m_m + 4e-3, 0.01)):
        dl = isometric_cc_state(l_mtc, a, dg)
        lm = (dg.l_opt_m + dl) / dg.l_opt_m
        lt = (l_mtc - dg.l_opt_m - dl) / dg.l_slack_m
        resid = f_t(lt) - f_pe(lm) - a * f_act(lm)
        assert abs(resid) < 1e-9


def test_node_velocity_zeroes_the_balance():
    dg = DeGrooteParameters.from_hill(hill.HillParameters.finger())
    l_mtc, a = dg.l_m_m + 1e-3, 0.6
    dl0 = isometric_cc_state(l_mtc, a, dg)
    for dl in (dl0 - 2e-4, dl0 + 1e-4):
        node = evaluate_node(l_mtc, dl, a, dg)
        assert node.in_domain
        assert abs(force_balance_residual(l_mtc, dl, node.v_cc_m_s, a, dg)) < 1e-12
    # far from equilibrium the inverse is clipped at |v_max| and flagged
    node = evaluate_node(l_mtc + 2e-3, dl0, a, dg)
    assert not node.in_domain and node.v_cc_m_s == pytest.approx(-dg.v_max_m_s)


# ------------------------------------------------------------------------ typed errors
def test_bad_parameters_are_typed_errors():
    with pytest.raises(ParameterError) as exc:
        DeGrooteParameters(f_im_n=2.4, l_opt_m=-0.01, l_slack_m=0.02)
    assert exc.value.field == "l_opt_m"
    with pytest.raises(ParameterError):
        DeGrooteParameters(f_im_n=2.4, l_opt_m=0.01, l_slack_m=0.02, v_max_m_s=0.1)
    with pytest.raises(UnknownNameError):
        P.replace(l_optimal_m=0.01)
    with pytest.raises(ParameterError) as exc:
        DeGrooteParameters.from_hill(hill.HillParameters.finger(l_m_m=0.02,
                                                                l_mslack_m=0.02))
    assert exc.value.field == "l_m_m"
    with pytest.raises(ParameterError):
        hill.with_muscle_model(P, "maas2011")
    with pytest.raises(UnknownNameError):
        hill.with_muscle_model(hill.HillParameters(), "thelen2003")
    assert DeGrooteParameters(f_im_n=1.0, l_opt_m=0.01, l_slack_m=0.02).v_max_m_s == -0.1
    assert DeGrooteParameters(f_im_n=1.0, l_opt_m=0.01, l_slack_m=0.02,
                              curves=DeGrooteCurves.paper()).curves.tendon_kt == 35.0


def test_selection_in_problem_files_and_options():
    assert MuscleOptions().model == "maas2011"
    assert "model = " not in dump_problem(grasp_problem()).split("[muscle]")[1].split("[")[0]
    text = dump_problem(grasp_problem(muscle_model="degroote2016"))
    assert 'model = "degroote2016"' in text
    assert loads_problem(text).muscle.model == "degroote2016"
    with pytest.raises(OCPError) as exc:
        MuscleOptions(model="degroote")
    assert "model" in str(exc.value.field)


def test_selection_in_muscle_files(tmp_path, finger):
    src = (mf.load_model("finger").source.with_name("finger_muscles.toml")).read_text()
    (tmp_path / "dg.toml").write_text(src.replace(
        'format = "musclefinger-muscles"',
        'format = "musclefinger-muscles"\nmuscle_model = "degroote2016"'))
    dg = load_muscles(finger, tmp_path / "dg.toml")
    assert dg.muscle_model == "degroote2016"
    cc = load_muscles(finger, "finger")
    # the whole tendon compliant: the unit's length at an optimal fibre and a slack tendon
    # is the [CC] unit's with its inextensible tendon
    assert dg.hill == tuple(DeGrooteParameters.from_hill(m.hill, m.tendon_length_m)
                            for m in cc.muscles)
    assert np.all(dg.tendon_lengths_m == 0.0)
    for a, b in zip(cc.muscles, dg.muscles, strict=True):
        assert b.hill.l_m_m == pytest.approx(a.hill.l_m_m + a.tendon_length_m, rel=1e-14)
    q = finger.neutral()
    assert dg.lengths(q) == pytest.approx(cc.lengths(q) + cc.tendon_lengths_m, rel=1e-14)
    assert cc.with_muscle_model("degroote2016").hill == dg.hill
    (tmp_path / "bad.toml").write_text(src.replace(
        'format = "musclefinger-muscles"',
        'format = "musclefinger-muscles"\nmuscle_model = "degrote2016"'))
    with pytest.raises(MuscleFileError) as exc:
        load_muscles(finger, tmp_path / "bad.toml")
    assert exc.value.field == "muscle_model" and exc.value.file == str(tmp_path / "bad.toml")
    with pytest.raises(MuscleFileError, match="muscle_model"):
        save_muscles(dg, tmp_path / "out.toml")


def test_a_problem_file_names_its_model(tmp_path):
    grasp = Path(load_problem("grasp").source).read_text()
    (tmp_path / "p.toml").write_text(grasp.replace("[muscle]", '[muscle]\nmodel = "hill"'))
    with pytest.raises(ProblemFileError) as exc:
        load_problem(tmp_path / "p.toml")
    assert "model" in str(exc.value.field) and str(exc.value.file) == str(tmp_path / "p.toml")


# ------------------------------------------------------------- the finger, forward and OCP
@pytest.fixture(scope="module")
def experiment():
    return prepare_experiment("finger", muscle_model="degroote2016")


@pytest.fixture(scope="module")
def fine(experiment):
    return simulate(experiment, "variational", dt_s=1e-4, compile=False, elastic="potential")


def test_forward_balances_and_forms(experiment, fine):
    assert fine.info["muscle_model"] == "degroote2016"
    assert balance(fine).momentum_max_rel < 1e-12
    forcing = simulate(experiment, "variational", dt_s=1e-4, compile=False)
    assert balance(forcing).momentum_max_rel < 1e-12
    assert np.max(np.abs(forcing.fingertip_m - fine.fingertip_m)) < 1e-4  # O(h), as for [CC]
    # coarser steps converge to the fine motion (first order: the CC state's rule)
    err = []
    for h in (1e-3, 5e-4):
        coarse = simulate(experiment, "variational", dt_s=h, compile=False,
                          elastic="potential")
        assert coarse.converged and balance(coarse).momentum_max_rel < 1e-8
        k = int(round(h / 1e-4))
        err.append(np.max(np.linalg.norm(coarse.fingertip_m - fine.fingertip_m[::k], axis=1)))
    assert err[0] < 3e-3 and err[1] / err[0] < 0.6


def test_classic_integrator_energy_balance(experiment):
    tr = simulate(experiment, "rk45", dt_s=1e-4)
    assert tr.info["muscle_model"] == "degroote2016"
    assert balance(tr).energy_max_rel < 5e-3


def test_small_grasp_solves_and_replays(finger, finger_muscles):
    grasp = load_problem("grasp")
    problem = grasp_problem(nodes=11, dt_s=grasp.horizon.duration_s / 10, compile=False,
                            print_level=0, muscle_model="degroote2016", elastic="potential")
    dm = DMOCC(finger, finger_muscles, problem)
    assert dm.muscles.muscle_model == "degroote2016"
    s = dm.solve().summary()
    assert s["status"] == "Solve_Succeeded" and s["verification_ok"]
    assert s["resim_converged"] and s["resim_gap_m"] < 1e-8
    assert s["force_balance_residual_max"] < 1e-8



@needs_myo
def test_mjcf_muscles_map_near_mujocos_lengths():
    """MuJoCo's optimal fibre length L0 and rigid tendon LT: the mapped l_opt is within 15 %
    of L0 and l_opt + l_slack = L0 + LT (the unit's length at optimal fibre length); a
    muscle with MuJoCo's negative LT (a fibre-length offset, no tendon) has no compliant
    tendon and is a typed error naming it."""
    model = mf.load_model("myofinger")
    cc = load_muscles(model, "myofinger")
    mapped = 0
    for m in cc.muscles:
        if m.role != "muscle" or "folded" in m.description:
            continue
        b = DeGrooteParameters.from_hill(m.hill, m.tendon_length_m)
        assert b.l_opt_m == pytest.approx(m.hill.l_m_m, rel=0.15)
        assert b.l_opt_m + b.l_slack_m == pytest.approx(m.hill.l_m_m + m.tendon_length_m,
                                                        rel=1e-14)
        mapped += 1
    assert mapped == 1  # extn (the others have MuJoCo's negative LT)
    with pytest.raises(ParameterError) as exc:
        cc.with_muscle_model("degroote2016")
    assert exc.value.element == "mflx"
