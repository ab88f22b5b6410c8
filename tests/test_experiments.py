"""The paper's forward experiments end to end: the scripts, ``musclefinger simulate``, failures.

* ``scripts/experiments/arm_lift.py`` and ``scripts/experiments/finger_forward.py``
  (section 4 and 5) run with ``--quick`` and write what they promise, with the paper's
  claim: the variational integrator's angular-momentum balance holds to round-off, rk45's
  visibly not;
* ``python -m musclefinger.cli simulate finger`` with each integrator writes
  ``trajectory.npz`` and ``summary.json`` with the documented keys, reproducibly;
* bad input exits non-zero with one clear line and no traceback; a Newton failure keeps
  the partial trajectory on disk (API and command line).
"""

from __future__ import annotations

import io
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scripts_loader import load_script

import musclefinger as mf
from musclefinger.dynamics.trajectory import ActivationSchedule, Trajectory
from musclefinger.errors import ConvergenceError, ParameterError, UnknownNameError
from musclefinger.experiments import (
    ProgressBar,
    prepare_experiment,
    run_simulation,
    simulate,
)

REPO = Path(__file__).resolve().parents[1]

SUMMARY_KEYS = {"model", "integrator", "dt", "steps", "t_end", "wall_time_s",
                "energy_balance_max_abs", "momentum_balance_max_abs", "converged",
                "energy_balance_max_rel", "momentum_balance_max_rel"}
#: A setting where Newton fails mid-run (as in tests/dynamics/test_variational.py): 5 ms steps on
#: the stiff muscle-driven finger.
FAIL_DT, FAIL_T_END = 5e-3, 0.5




def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "musclefinger.cli", "simulate", *args],
                          capture_output=True, text=True, cwd=cwd, check=False, timeout=300)


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and np.isfinite(x)


# --------------------------------------------------------------------------------------
# scripts
# --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def arm_quick(tmp_path_factory):
    mod = load_script("arm_lift")
    out = tmp_path_factory.mktemp("arm")
    summary = mod.main(["--quick", "--quiet", "--out", str(out)])
    return out, summary


@pytest.fixture(scope="module")
def finger_quick(tmp_path_factory):
    mod = load_script("finger_forward")
    out = tmp_path_factory.mktemp("finger")
    summary = mod.main(["--quick", "--quiet", "--out", str(out)])
    return out, summary


def test_arm_lift_quick_files(arm_quick):
    out, summary = arm_quick
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["integrators"].keys() == summary["integrators"].keys() \
        == {"variational", "rk45", "rk8"}
    for f in on_disk["files"]:
        assert (out / f).is_file() and (out / f).stat().st_size > 0, f
    for f in ("fig3_muscle.png", "fig3_deviation.png", "fig4_balance.png",
              "trajectory_reference.npz"):
        assert f in on_disk["files"]
    n = int(round(on_disk["t_end_s"] / on_disk["dt_s"]))
    for name in ("variational", "rk45", "rk8"):
        tr = Trajectory.load(out / f"trajectory_{name}.npz")
        assert tr.integrator == name and tr.steps == n and tr.converged
        assert np.allclose(tr.t_s, on_disk["dt_s"] * np.arange(n + 1), rtol=0, atol=1e-12)
    ref = Trajectory.load(out / "trajectory_reference.npz")
    assert ref.t_s.size == n + 1 == on_disk["reference"]["stored_nodes"]  # on the dt grid
    assert np.allclose(ref.t_s, on_disk["dt_s"] * np.arange(n + 1), rtol=0, atol=1e-12)


def test_arm_lift_quick_numbers(arm_quick):
    _, s = arm_quick
    ref = s["reference"]
    assert ref["dt_s"] == ref["dt_requested_s"] == 1e-5 and "requested" in ref["choice"]
    assert ref["steps"] == round(s["t_end_s"] / ref["dt_s"])
    assert ref["momentum_balance_max_rel"] <= 1e-10
    rows = s["integrators"]
    for name, row in rows.items():
        assert row["converged"] and row["dt"] == s["dt_s"], name
        for k in ("energy_balance_max_abs", "energy_balance_max_rel",
                  "momentum_balance_max_abs", "momentum_balance_max_rel", "wall_time_s",
                  "f_mtc_max_dev_n", "f_mtc_max_dev_rel", "v_cc_max_dev_m_s",
                  "l_mtc_max_dev_mm"):
            assert _finite(row[k]) and row[k] >= 0, (name, k)
        # every integrator follows the reference's force to 1 % of its peak at h = 1e-4
        assert row["f_mtc_max_dev_rel"] < 1e-2, name
    vi, rk45 = rows["variational"], rows["rk45"]
    assert vi["momentum_balance_max_rel"] <= 1e-10
    # energy: the variational method's per-step balance error is far below ode45's
    assert vi["energy_balance_max_rel"] < 1e-2 * rk45["energy_balance_max_rel"]
    # and its force follows the reference far closer than ode45 at default tolerances
    assert vi["f_mtc_max_dev_n"] < 0.1 * rk45["f_mtc_max_dev_n"]


def _radial_rms_mm(xz: np.ndarray, spiral: dict) -> float:
    """RMS of r - a exp(b theta) [mm] about a spiral's centre (angles unwrapped along the
    path, as the fits take them)."""
    d = xz - np.asarray(spiral["centre_m"])
    r = np.hypot(d[:, 0], d[:, 1])
    th = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    return float(1e3 * np.sqrt(np.mean((r - spiral["a_m"] * np.exp(spiral["b"] * th)) ** 2)))


def test_finger_forward_quick(finger_quick):
    out, s = finger_quick
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["integrators"].keys() == {"variational", "rk45"}
    for f in ("fig6_fingertip.png", "fig6_balance.png", "fig7_muscle.png",
              "trajectory_variational.npz", "trajectory_rk45.npz", "summary.json"):
        assert (out / f).is_file() and (out / f).stat().st_size > 0, f
    setting = on_disk["setting"]
    assert setting["matches_paper"]
    assert [m["f_im_n"] for m in setting["muscles"]] == [2.4, 2.4, 2.4]
    acts = {m["name"]: m["activation"] for m in setting["muscles"]}
    assert acts == {"MFDP": 1.0, "MFDS": 1.0, "MED": 0.01}
    assert on_disk["t_end_s"] == 0.05 and on_disk["dt_s"] == 1e-4
    vi, rk45 = on_disk["integrators"]["variational"], on_disk["integrators"]["rk45"]
    for row in (vi, rk45):
        assert row["converged"] and row["steps"] == 500
        sp = row["spiral"]["through_endpoints"]
        assert _finite(sp["rms_mm"]) and 0 < sp["rms_mm"] <= sp["max_mm"] < 5.0
    # the free fit minimises the radial residuals r - a exp(b theta) and starts from the
    # spiral through the end points, so its radial residuals are no larger (the distance
    # to the curve, rms_mm, is another measure: either spiral may be the closer by it)
    for name, row in (("variational", vi), ("rk45", rk45)):
        tip = Trajectory.load(out / f"trajectory_{name}.npz").fingertip_m[:, [0, 2]]
        radial = {k: _radial_rms_mm(tip, row["spiral"][k])
                  for k in ("least_squares", "through_endpoints")}
        assert radial["least_squares"] <= radial["through_endpoints"] + 1e-9
    # the paper's claim (Fig. 6 right): the balance (4) holds to round-off for the
    # variational integrator, not for ode45
    assert vi["momentum_balance_max_rel"] <= 1e-10
    assert rk45["momentum_balance_max_rel"] > 1e-8
    tr = Trajectory.load(out / "trajectory_variational.npz")
    assert np.allclose(tr.fingertip_m[-1], vi["fingertip_final_m"], rtol=0, atol=0)
    assert tr.fingertip_m[-1, 2] < tr.fingertip_m[0, 2] - 0.01  # flexed downwards


def test_scripts_reject_bad_steps(capsys, tmp_path):
    arm = load_script("arm_lift")
    for argv in (["--dt", "0"], ["--dt", "1e-4", "--ref-dt", "1e-3"],
                 ["--t-end", "0.00015"], ["--integrators", "euler"]):
        with pytest.raises(SystemExit) as exc:
            arm.main([*argv, "--out", str(tmp_path / "never")])
        assert exc.value.code == 2, argv
        err = capsys.readouterr().err
        assert "error:" in err and "Traceback" not in err and err.count("\n") == 1, argv
    finger = load_script("finger_forward")
    with pytest.raises(SystemExit) as exc:
        finger.main(["--dt", "-1", "--out", str(tmp_path / "never")])
    assert exc.value.code == 2
    assert not (tmp_path / "never").exists()
    capsys.readouterr()
    (tmp_path / "a-file").write_text("x")
    for script in (arm, finger):  # --out a file: refused before any simulation
        with pytest.raises(SystemExit) as exc:
            script.main(["--quick", "--out", str(tmp_path / "a-file")])
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert "a-file" in err and "not a folder" in err and err.count("\n") == 1


# --------------------------------------------------------------------------------------
# musclefinger simulate
# --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def cli_variational(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli")
    proc = _cli("finger", "--out", "run1", "--no-html", "--quiet", cwd=root)
    return root, proc


@pytest.mark.parametrize("extra", [(), ("--integrator", "rk45"),
                                   ("--integrator", "rk8", "--dt", "1e-5", "--t-end", "0.005")],
                         ids=["variational", "rk45", "rk8"])
def test_cli_simulate_finger(cli_variational, tmp_path, extra):
    if extra:
        root, proc = tmp_path, _cli("finger", *extra, "--out", "run1", "--no-html", "--quiet",
                                    cwd=tmp_path)
    else:
        root, proc = cli_variational
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    out = root / "run1"
    assert (out / "trajectory.npz").is_file()
    s = json.loads((out / "summary.json").read_text())
    assert SUMMARY_KEYS | {"fingertip_final"} <= s.keys()
    integrator = extra[1] if extra else "variational"
    dt = float(extra[3]) if len(extra) > 2 else 1e-4
    t_end = float(extra[5]) if len(extra) > 2 else 0.05
    assert s["model"] == "finger" and s["integrator"] == integrator
    assert s["dt"] == dt and s["steps"] == round(t_end / dt)
    assert s["t_end"] == pytest.approx(t_end, rel=1e-12) and s["converged"] is True
    for k in SUMMARY_KEYS - {"model", "integrator", "converged", "steps"}:
        assert _finite(s[k]) and s[k] >= 0, k
    assert len(s["fingertip_final"]) == 3
    # the printed JSON is the summary's
    printed = json.loads(proc.stdout[:proc.stdout.rindex("}") + 1])
    assert printed["steps"] == s["steps"] and printed["integrator"] == integrator
    tr = Trajectory.load(out / "trajectory.npz")
    assert tr.steps == s["steps"] and np.allclose(tr.fingertip_m[-1], s["fingertip_final"])


def test_cli_simulate_reproducible(cli_variational):
    root, first = cli_variational
    assert first.returncode == 0, first.stderr
    second = _cli("finger", "--out", "run2", "--no-html", "--quiet", cwd=root)
    assert second.returncode == 0, second.stderr
    with np.load(root / "run1" / "trajectory.npz") as a, \
            np.load(root / "run2" / "trajectory.npz") as b:
        assert set(a.files) == set(b.files)
        for k in a.files:
            assert np.array_equal(a[k], b[k]), k


@pytest.mark.parametrize("args, code", [
    (("finger", "--dt", "0"), 2),
    (("finger", "--dt", "-1"), 2),
    (("finger", "--t-end", "1e-5"), 2),         # shorter than one step of 1e-4 s
    (("finger", "--t-end", "0.00015"), 2),      # not a whole number of steps
    (("finger", "--dt", "nan"), 2),
    (("hand",), 2),                              # argparse choice error
    (("finger", "--integrator", "euler"), 2),    # argparse choice error
    (("finger", "--passive", "no_such_passive.toml"), 2),
], ids=["dt0", "dt-neg", "t_end<dt", "t_end-not-multiple", "dt-nan", "model", "integrator",
        "passive-file-missing"])
def test_cli_simulate_bad_input(tmp_path, args, code):
    proc = _cli(*args, "--out", "bad", "--no-html", "--quiet", cwd=tmp_path)
    assert proc.returncode == code, (proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert lines and lines[-1].startswith("musclefinger simulate: error: ")
    if args[0] == "finger" and "--integrator" not in args:  # ours, not argparse's: one line
        assert len(lines) == 1, proc.stderr
    assert not (tmp_path / "bad").exists()


def test_cli_simulate_passive_keeps_the_dip_in_range(cli_variational, tmp_path):
    """``--passive finger`` turns the paper's finger's bundled passive joint properties on:
    the summary lists them, and the forward experiment (flexors on) keeps the DIP inside
    its URDF range [-0.3, 1.5] rad throughout, which it leaves without them."""
    proc = _cli("finger", "--passive", "finger", "--out", "p", "--no-html", "--no-plots",
                "--quiet", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    s = json.loads((tmp_path / "p" / "summary.json").read_text())
    assert {d["joint"] for d in s["passive"]} == {"mcp", "pip", "dip"}
    model = mf.load_model("finger")
    lo = model.pin.lowerPositionLimit[-1]
    dip = Trajectory.load(tmp_path / "p" / "trajectory.npz").q[:, -1]
    assert lo == pytest.approx(-0.3) and dip.min() > lo
    root, _ = cli_variational
    assert json.loads((root / "run1" / "summary.json").read_text())["passive"] == []
    assert Trajectory.load(root / "run1" / "trajectory.npz").q[:, -1].min() < lo


def test_cli_simulate_newton_failure(tmp_path):
    proc = _cli("finger", "--dt", str(FAIL_DT), "--t-end", str(FAIL_T_END), "--out", "fail",
                "--no-html", "--no-plots", "--quiet", cwd=tmp_path)
    assert proc.returncode == 1, (proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("musclefinger simulate: error: ")
    s = json.loads((tmp_path / "fail" / "summary.json").read_text())
    assert s["converged"] is False
    step = int(re.search(r"at step (\d+)", s["message"]).group(1))
    assert f"at step {step} " in lines[0] and s["steps"] == step - 1
    tr = Trajectory.load(tmp_path / "fail" / "trajectory.npz")
    assert tr.converged is False and tr.steps == step - 1


def test_cli_simulate_classic_early_stop_exits_1(tmp_path):
    """rk8 at 5 ms blows up (non-finite rate): exit 1, not a silent success."""
    proc = _cli("finger", "--integrator", "rk8", "--dt", str(FAIL_DT), "--t-end",
                str(FAIL_T_END), "--out", "stop", "--no-html", "--no-plots", "--quiet",
                cwd=tmp_path)
    assert proc.returncode == 1, (proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines()[-1].startswith("musclefinger simulate: error: rk8")
    s = json.loads((tmp_path / "stop" / "summary.json").read_text())
    assert s["converged"] is False and s["t_end"] < FAIL_T_END


# --------------------------------------------------------------------------------------
# the API
# --------------------------------------------------------------------------------------
def test_run_simulation_newton_failure_keeps_partial(tmp_path):
    out = tmp_path / "partial"
    with pytest.raises(ConvergenceError) as exc:
        run_simulation("finger", dt_s=FAIL_DT, t_end_s=FAIL_T_END, out=out, html=False,
                       plots=False, progress=False, compile=False)
    err = exc.value
    assert 1 <= err.step < round(FAIL_T_END / FAIL_DT)
    assert err.time == pytest.approx(err.step * FAIL_DT)
    assert f"step {err.step}" in str(err)
    assert (out / "trajectory.npz").is_file() and (out / "summary.json").is_file()
    s = json.loads((out / "summary.json").read_text())
    assert s["converged"] is False and f"step {err.step}" in s["message"]
    assert s["steps"] == err.step - 1
    assert s["t_end"] == pytest.approx((err.step - 1) * FAIL_DT)
    tr = Trajectory.load(out / "trajectory.npz")
    assert tr.converged is False and tr.steps == err.step - 1
    assert np.all(np.isfinite(tr.q))


def test_activation_outside_range_is_rejected():
    hill = prepare_experiment("finger").muscles.hill
    for levels in ([1.0, 1.0, 0.001], [1.2, 1.0, 0.5], [np.nan, 1.0, 1.0], [1.0, 1.0, -0.1]):
        with pytest.raises(ParameterError) as exc:
            ActivationSchedule.constant(levels, hill)
        assert exc.value.field == "activation"
    ActivationSchedule.constant([1.0, 1.0, hill[2].a0], hill)  # the bounds themselves
    with pytest.raises(UnknownNameError):
        prepare_experiment("finger", activation="ramp")
    with pytest.raises(UnknownNameError):
        prepare_experiment("hand")


@pytest.mark.parametrize("integrator", ["variational", "rk45", "rk8"])
def test_simulate_rejects_partial_last_step(integrator):
    """Every integrator refuses a t_end that is not a whole number of steps (the
    variational one used to round it silently)."""
    exp = prepare_experiment("finger")
    with pytest.raises(ParameterError) as exc:
        simulate(exp, integrator, dt_s=1e-4, t_end_s=1.5e-4)
    assert exc.value.field in ("t_end", "t_end_s")
    with pytest.raises(UnknownNameError):
        simulate(exp, "euler")


def test_progress_bar_quiet_for_short_runs():
    s = io.StringIO()
    bar = ProgressBar("x", delay_s=60.0, stream=s)
    for k in range(11):
        bar(k, 10)
    bar.close()
    assert s.getvalue() == ""  # a run shorter than the delay draws nothing, not even 100 %
    s = io.StringIO()
    bar = ProgressBar("x", delay_s=0.0, stream=s, lines=False)  # a terminal: one bar
    bar(5, 10)
    bar(10, 10)
    bar.close()
    assert "100.0%" in s.getvalue() and s.getvalue().endswith("\n")
    assert s.getvalue().count("\r") == 2 and s.getvalue().count("\n") == 1
    s = io.StringIO()  # not a terminal (a log): one line per tenth of the run
    bar = ProgressBar("x", delay_s=0.0, stream=s)
    for k in range(101):
        bar(k / 100, 1.0)
    bar.close()
    lines = s.getvalue().splitlines()
    assert "\r" not in s.getvalue() and len(lines) == 11
    assert lines[0].startswith("x:   0.0%") and lines[-1].startswith("x: 100.0%")


def test_cli_simulate_potential_form_at_two_milliseconds(tmp_path):
    """``--elastic potential``: the finger at 2 ms (unstable in the paper's form) runs,
    says its form, and its momentum balance holds to the solver's tolerance."""
    proc = _cli("finger", "--elastic", "potential", "--dt", "0.002", "--out", "pot",
                "--no-html", "--no-plots", "--quiet", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    s = json.loads((tmp_path / "pot" / "summary.json").read_text())
    assert s["converged"] and s["info"]["elastic"] == "potential" and s["steps"] == 25
    assert s["momentum_balance_max_rel"] < 1e-8


def test_classic_integrators_refuse_the_potential_form():
    exp = prepare_experiment("finger")
    with pytest.raises(ParameterError, match="elastic"):
        simulate(exp, "rk45", t_end_s=1e-3, elastic="potential")
