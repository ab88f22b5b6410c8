"""The ``[activation]`` table of muscle files: the muscles' excitation-activation
constants, read, checked, written, carried by the set, and taken by the DMOCC where the
problem leaves them unset (``MuscleOptions.activation_constants``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import musclefinger as mf
from musclefinger import errors
from musclefinger.muscles import load_muscles, save_muscles
from musclefinger.muscles.activation_dynamics import ActivationDynamics, step_residual
from musclefinger.muscles.io import read_activation
from musclefinger.ocp import DMOCC
from musclefinger.ocp.grasp import grasp_problem
from musclefinger.ocp.problem import FrameTarget, MuscleOptions
from musclefinger.ocp.problem_file import dump_problem, loads_problem

FINGER_FILE = Path(__file__).resolve().parents[2] / "models" / "urdf" / "finger_muscles.toml"
#: The set's constants of these tests: none of them a default.
SET = ActivationDynamics(tau_activation_s=0.02, tau_deactivation_s=0.08, smoothing=5.0)


def with_table(tmp_path: Path, table: str, name: str = "m.toml") -> Path:
    text = FINGER_FILE.read_text()
    assert text.count("\n[hill]\n") == 1
    path = tmp_path / name
    path.write_text(text.replace("\n[hill]\n", f"\n{table}\n\n[hill]\n"))
    return path


def test_bundled_files_state_none(finger_muscles):
    assert "[activation]" not in FINGER_FILE.read_text()
    assert finger_muscles.activation_dynamics is None and read_activation(FINGER_FILE) is None


def test_table_read_and_partial_table_takes_defaults(finger, tmp_path):
    full = with_table(tmp_path, "[activation]\ntau_activation_s = 0.02\n"
                      "tau_deactivation_s = 0.08\nsmoothing = 5")
    assert load_muscles(finger, full).activation_dynamics == SET
    part = with_table(tmp_path, "[activation]\ntau_deactivation_s = 0.1", "p.toml")
    assert load_muscles(finger, part).activation_dynamics == ActivationDynamics(
        tau_deactivation_s=0.1)
    empty = with_table(tmp_path, "[activation]", "e.toml")
    assert load_muscles(finger, empty).activation_dynamics == ActivationDynamics()


def test_round_trip(finger, finger_muscles, tmp_path):
    mset = finger_muscles.__class__(finger, finger_muscles.muscles, activation_dynamics=SET)
    path = save_muscles(mset, tmp_path / "a.toml", model_name="finger.urdf")
    assert "\n[activation]\ntau_activation_s = 0.02\ntau_deactivation_s = 0.08\n" \
           "smoothing = 5.0\n" in path.read_text()
    back = load_muscles(finger, path)
    assert back.activation_dynamics == SET and back.muscles == finger_muscles.muscles
    # the argument wins over the set's; without either there is no table
    other = ActivationDynamics(0.01)
    assert load_muscles(finger, save_muscles(mset, tmp_path / "b.toml",
                                             activation_dynamics=other)
                        ).activation_dynamics == other
    plain = save_muscles(finger_muscles, tmp_path / "c.toml")
    assert "[activation]" not in plain.read_text()
    assert load_muscles(finger, plain).activation_dynamics is None


@pytest.mark.parametrize("line, field, value, valid", [
    ("tau_activation_s = 0", "activation.tau_activation_s", "0", "a number > 0 [s]"),
    ("tau_deactivation_s = -0.06", "activation.tau_deactivation_s", "-0.06",
     "a number > 0 [s]"),
    ("smoothing = nan", "activation.smoothing", "nan", "a number > 0"),
    ("tau_activation_s = inf", "activation.tau_activation_s", "inf", "a number > 0 [s]"),
    ('smoothing = "10"', "activation.smoothing", "10", "a number > 0"),
    ("smoothing = true", "activation.smoothing", "True", "a number > 0"),
])
def test_bad_values(finger, tmp_path, line, field, value, valid):
    path = with_table(tmp_path, f"[activation]\n{line}")
    with pytest.raises(errors.MuscleFileError) as ei:
        load_muscles(finger, path)
    exc = ei.value
    assert exc.field == field and exc.file == str(path) and exc.valid == valid
    for part in (str(path), field, value, valid):
        assert part in str(exc), (part, str(exc))


def test_unknown_key_and_wrong_kind(finger, tmp_path):
    path = with_table(tmp_path, "[activation]\ntau_activation = 0.02")
    with pytest.raises(errors.MuscleFileError) as ei:
        load_muscles(finger, path)
    assert ei.value.field == "activation.tau_activation"
    for part in (str(path), "unknown field 'tau_activation'",
                 "did you mean 'tau_activation_s'?", "smoothing, tau_activation_s"):
        assert part in str(ei.value), (part, str(ei.value))
    path = with_table(tmp_path, "activation = 0.02", "k.toml")
    with pytest.raises(errors.MuscleFileError, match="activation must be a table") as ei:
        load_muscles(finger, path)
    assert ei.value.field == "activation"
    with pytest.raises(errors.ParameterError, match="ActivationDynamics") as ei:
        mf.MuscleSet(finger, [], activation_dynamics=0.02)
    assert ei.value.field == "activation_dynamics" and ei.value.value == "float"


def test_carried_through_locking_acting_and_passive(finger, finger_muscles):
    mset = mf.MuscleSet(finger, finger_muscles.muscles, activation_dynamics=SET)
    locked = mf.lock_joints(finger, {"pip": 0.3, "dip": 0.2})
    on = mset.on_model(locked)
    assert on.activation_dynamics == SET
    assert on.acting().activation_dynamics == SET
    assert mset.acting().activation_dynamics == SET
    assert mset.with_passive(None).activation_dynamics == SET


def test_precedence_problem_then_muscles_then_defaults(finger, finger_muscles):
    mset = mf.MuscleSet(finger, finger_muscles.muscles, activation_dynamics=SET)
    unset = MuscleOptions(activation_dynamics=True)
    assert unset.activation_constants() == ActivationDynamics()
    assert unset.activation_constants(finger_muscles) == ActivationDynamics()
    assert unset.activation_constants(mset) == SET
    assert unset.activation_constant_sources(mset) == dict.fromkeys(
        ("tau_activation_s", "tau_deactivation_s", "smoothing"), "muscles")
    some = MuscleOptions(activation_dynamics=True, tau_activation_s=0.01)
    assert some.activation_constants(mset) == ActivationDynamics(0.01, 0.08, 5.0)
    assert some.activation_constants(finger_muscles) == ActivationDynamics(0.01)
    assert some.activation_constant_sources(finger_muscles) == {
        "tau_activation_s": "problem", "tau_deactivation_s": "default",
        "smoothing": "default"}
    full = MuscleOptions(activation_dynamics=True, tau_activation_s=0.01,
                         tau_deactivation_s=0.03, activation_smoothing=0.1)
    assert full.activation_constants(mset) == ActivationDynamics(0.01, 0.03, 0.1)
    assert set(full.activation_constant_sources(mset).values()) == {"problem"}


def test_problem_file_leaves_unset_constants_unwritten():
    p = grasp_problem(activation_dynamics=True)
    text = dump_problem(p)
    assert "activation_dynamics = true" in text and "tau_activation_s" not in text
    back = loads_problem(text)
    assert back.muscle == p.muscle and back.muscle.tau_activation_s is None
    p = p.replace(muscle=MuscleOptions(activation_dynamics=True, tau_deactivation_s=0.05))
    text = dump_problem(p)
    assert "tau_deactivation_s = 0.05" in text and "tau_activation_s" not in text
    assert loads_problem(text).muscle == p.muscle


def _grasp_kw() -> dict:
    grasp = mf.load_problem("grasp")
    (x0, z0), (x1, z1) = grasp.terms_of(FrameTarget)[0].lower_m, \
        grasp.terms_of(FrameTarget)[0].upper_m
    return dict(nodes=11, dt_s=grasp.horizon.duration_s / 10, target_box_m=(x0, x1, z0, z1),
                compile=False, print_level=0)


def test_dmocc_takes_the_sets_constants_where_the_problem_leaves_them_unset(
        finger, finger_muscles):
    """One small solve: the problem sets tau_a, the set gives tau_d and b; the summary
    records them and their sources, and the solution obeys the rule with those constants
    (recomputed here from its arrays), not with the defaults."""
    mset = mf.MuscleSet(finger, finger_muscles.muscles, activation_dynamics=SET)
    problem = grasp_problem(activation_dynamics=True, **_grasp_kw())
    problem = problem.replace(muscle=MuscleOptions(
        **{**vars(problem.muscle), "tau_activation_s": 0.012}))
    sol = DMOCC(finger, mset, problem).solve()
    s = sol.summary()
    assert sol.success, s
    assert s["activation_constants"] == {
        "activation_rule": "backward_euler", "tau_activation_s": 0.012,
        "tau_deactivation_s": 0.08, "activation_smoothing": 5.0,
        "sources": {"tau_activation_s": "problem", "tau_deactivation_s": "muscles",
                    "smoothing": "muscles"}}
    tr = sol.trajectory
    h = np.diff(tr.t_s)[:, None]
    used = ActivationDynamics(0.012, 0.08, 5.0)
    res = step_residual(tr.activation[:-1], tr.activation[1:], tr.excitation[:-1],
                        tr.excitation[1:], h, used)
    assert np.max(np.abs(res)) < 1e-8
    other = step_residual(tr.activation[:-1], tr.activation[1:], tr.excitation[:-1],
                          tr.excitation[1:], h, ActivationDynamics())
    assert np.max(np.abs(other)) > 1e-4
    assert s["resim_activation_gap"] < 1e-8
