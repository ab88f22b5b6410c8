"""Benchmark contact in the forward integrators; prints one JSON object.

What it measures
----------------
* ``press``: the paper's finger (three muscles: flexors at A = 1, MED at A0, from rest,
  horizontal, gravity on) flexes onto a 30 g ball (radius 1 cm) resting on a table under
  its fingertip; two contact pairs (fingertip pad / ball with
  :meth:`ContactParameters.finger_pulp`, ball / table with a hard law), 50 ms. Per
  integrator: wall time per step of the run (the variational integrator in CasADi's
  virtual machine and compiled, beside the same finger without the ball, so the cost of
  contact is the difference; best of warm runs), its fallback steps, the peak normal forces and
  indentations, and the balance of the finger's angular momentum about the MCP
  (contact moment included); rk45 (SciPy, MATLAB's default tolerances) beside it with its
  accepted and rejected steps.
* ``collision``: two free spheres in an oblique impact with friction, no gravity: the
  drift of the total linear and angular momentum (Pinocchio's, from the nodes'
  velocities) over the run, the variational integrator against rk45 at MATLAB's default
  and at tight tolerances.
* ``ocp``: ``examples/push_ball.toml`` at 26 and 51 nodes: IPOPT's status and
  iterations, build and solve times, the re-simulation gaps, the peak contact force.

Usage: ``python scripts/bench/bench_contact.py [--quick] [--out FILE]``.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin

import musclefinger as mf
from musclefinger.codegen import has_compiler
from musclefinger.contact import (
    ContactPair,
    ContactParameters,
    ContactPlane,
    ContactSet,
    ContactSphere,
)
from musclefinger.dynamics import VariationalIntegrator, balance, simulate_classic
from musclefinger.dynamics.momentum import angular_momentum_about, linear_momentum
from musclefinger.dynamics.trajectory import ActivationSchedule
from musclefinger.experiments import STIMULATED
from musclefinger.fileio import atomic_write_text
from musclefinger.model import Model, SceneObject, add_objects
from musclefinger.muscles import load_muscles
from musclefinger.ocp import DMOCC, Horizon
from musclefinger.ocp.dmocc import load_checked_problem

warnings.filterwarnings("ignore", category=FutureWarning)

BALL_RADIUS_M, BALL_MASS_KG, PAD_RADIUS_M = 0.01, 0.03, 0.006
EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "push_ball.toml"
TABLE = ContactParameters(stiffness_pa=1e7, dissipation_s_per_m=5.0, static_friction=0.5,
                          dynamic_friction=0.4, indentation_smoothing_m2=1e-14,
                          indentation_sharpness_per_m=1e6, slip_smoothing_m2_per_s2=1e-8,
                          transition_velocity_m_s=5e-3)


def _resting_indentation(p: ContactParameters, radius: float, weight: float) -> float:
    """Hertz's static indentation [m] of a sphere under ``weight`` [N] (smoothing ignored)."""
    k = 0.5 * p.stiffness_pa ** (2 / 3)
    return (weight / (4 / 3 * k * np.sqrt(radius * k))) ** (2 / 3)


def press_scene():
    """The finger, its muscles, the scene with the ball and the contact set."""
    finger = mf.load_model("finger")
    muscles = load_muscles(finger)
    data = finger.create_data()
    pin.framesForwardKinematics(finger.pin, data, finger.neutral())
    tip = data.oMf[finger.frame_id(finger.fingertip_frame)].translation
    g = float(np.linalg.norm(finger.gravity))
    centre = tip + np.array([0.0, 0.0, -(PAD_RADIUS_M + BALL_RADIUS_M + 0.002)])
    table_z = centre[2] - BALL_RADIUS_M + _resting_indentation(TABLE, BALL_RADIUS_M,
                                                               BALL_MASS_KG * g)
    ball = SceneObject("ball", "sphere", (BALL_RADIUS_M,), BALL_MASS_KG, tuple(centre))
    scene = add_objects(finger, [ball])
    contacts = ContactSet(scene, [
        ContactPair(ContactSphere(finger.fingertip_frame, PAD_RADIUS_M, name="pad"),
                    ContactSphere("ball", BALL_RADIUS_M), ContactParameters.finger_pulp()),
        ContactPair(ContactSphere("ball", BALL_RADIUS_M),
                    ContactPlane(None, (0.0, 0.0, table_z), (0.0, 0.0, 1.0), "table"), TABLE),
    ])
    return finger, muscles, scene, muscles.in_scene(scene), contacts


def _per_step(run, repeats: int) -> tuple[float, object]:
    best, traj = np.inf, None
    for _ in range(repeats):
        t = time.perf_counter()
        traj = run()
        best = min(best, time.perf_counter() - t)
    return best, traj


def press(quick: bool) -> dict:
    finger, muscles, scene, scene_muscles, contacts = press_scene()
    dt, t_end = 1e-4, (0.02 if quick else 0.05)
    n = round(t_end / dt)
    act = [1.0 if m in STIMULATED else m_a0 for m, m_a0 in
           zip(muscles.names, [h.a0 for h in muscles.hill], strict=True)]
    repeats = 2 if quick else 3  # the first run builds the fallback step: best of warm runs
    out: dict = {"dt_s": dt, "t_end_s": t_end, "steps": n, "pairs": list(contacts.names)}
    runs = {}
    for compiled in ((False, True) if has_compiler() else (False,)):
        for label, model, mset, cs in (("finger alone", finger, muscles, None),
                                       ("finger + ball", scene, scene_muscles, contacts)):
            sched = ActivationSchedule.constant(act, mset.hill)
            vi = VariationalIntegrator(model, mset, dt, compile=compiled, contacts=cs)
            vi.run(sched, 10 * dt)  # build (and compile) outside the timing
            wall, traj = _per_step(lambda vi=vi, sched=sched: vi.run(sched, t_end), repeats)
            key = f"variational {'compiled' if compiled else 'virtual machine'}, {label}"
            row = {"per_step_us": 1e6 * wall / n, "fallback_steps": int(vi.fallback_steps),
                   "compile_s": float(vi.compile_time_s)}
            if cs is not None:
                b = balance(traj)
                row.update({
                    "peak_normal_force_n": dict(zip(contacts.names,
                                                    traj.contact_normal_force_n.max(axis=0)
                                                    .tolist(), strict=True)),
                    "peak_indentation_mm": dict(zip(contacts.names,
                                                    (1e3 * traj.contact_indentation_m.max(axis=0))
                                                    .tolist(), strict=True)),
                    "momentum_balance_max_rel": b.momentum_max_rel,
                    "energy_balance_max_rel": b.energy_max_rel,
                })
                runs[key] = traj
            out[key] = row
    sched = ActivationSchedule.constant(act, scene_muscles.hill)
    t = time.perf_counter()
    rk = simulate_classic(scene, scene_muscles, sched, method="rk45", t_end_s=t_end, dt_s=dt,
                          contacts=contacts)
    wall = time.perf_counter() - t
    out["rk45, finger + ball"] = {
        "per_node_us": 1e6 * wall / n, "accepted_steps": rk.info["n_steps"],
        "rejected_steps": rk.info["n_rejected"], "rhs_evaluations": rk.info["n_rhs"],
        "peak_normal_force_n": dict(zip(contacts.names,
                                        rk.contact_normal_force_n.max(axis=0).tolist(),
                                        strict=True)),
        "momentum_balance_max_rel": balance(rk).momentum_max_rel,
        # evaluations where the force balance left f_v's invertible range (v_CC clipped):
        # rk45 then solves another model than the variational integrator's regularised
        # balance, so their fingertips part even without contact
        "fv_out_of_domain_rhs_calls": rk.info["fv_out_of_domain_rhs_calls"],
    }
    vi_traj = next(iter(runs.values()))
    out["fingertip_gap_vi_rk45_max_m"] = float(np.max(np.linalg.norm(
        vi_traj.fingertip_m - rk.fingertip_m, axis=1)))
    return out


def collision(quick: bool) -> dict:
    a = SceneObject("a", "sphere", (0.01,), 0.02, (0.0, 0.0, 0.0))
    b = SceneObject("b", "sphere", (0.015,), 0.05, (0.03, 0.008, 0.002), (0.1, 0.2, 0.3, 0.9))
    model = add_objects(Model(pin.Model(), "world", None), [a, b]).with_gravity([0, 0, 0])
    contacts = ContactSet(model, [ContactPair(ContactSphere("a", 0.01), ContactSphere("b", 0.015),
                                              ContactParameters.finger_pulp(stiffness_pa=1e6))])
    v0 = np.zeros(12)
    v0[0], v0[4] = 0.4, 3.0
    t_end, dt = 0.03, 2e-5
    point = np.array([0.1, -0.2, 0.3])

    def drift(traj) -> dict:
        lin = linear_momentum(model, traj.q, traj.v)
        ang = angular_momentum_about(model, traj.q, traj.v, point)
        return {"linear_drift_rel": float(np.abs(lin - lin[0]).max() / np.abs(lin[0]).max()),
                "angular_drift_rel": float(np.abs(ang - ang[0]).max() / np.abs(ang).max()),
                "peak_normal_force_n": float(traj.contact_normal_force_n.max())}

    out = {"t_end_s": t_end, "dt_s": dt}
    vi = VariationalIntegrator(model, None, dt, contacts=contacts, compile=False)
    t = time.perf_counter()
    traj = vi.run(None, t_end, v0=v0)
    out["variational"] = {**drift(traj), "wall_s": time.perf_counter() - t,
                          "fallback_steps": int(vi.fallback_steps)}
    for label, rtol, atol in (("rk45 (rtol 1e-3, atol 1e-6)", 1e-3, 1e-6),
                              ("rk45 (rtol 1e-9, atol 1e-12)", 1e-9, 1e-12)):
        t = time.perf_counter()
        rk = simulate_classic(model, None, method="rk45", t_end_s=t_end, dt_s=1e-4, v0=v0,
                              contacts=contacts, rtol=rtol, atol=atol)
        out[label] = {**drift(rk), "wall_s": time.perf_counter() - t,
                      "accepted_steps": rk.info["n_steps"], "rejected_steps": rk.info["n_rejected"]}
    return out


def ocp(quick: bool) -> dict:
    """``examples/push_ball.toml`` (the finger pushes a free ball) at 26 and 51 nodes over
    the same 0.05 s, in the virtual machine: status, iterations, times, the re-simulation
    gaps (at the same step and at h/10) and the peak contact force."""
    problem, model, muscles = load_checked_problem(EXAMPLE)
    out = {}
    for nodes in ((26,) if quick else (26, 51)):
        p = problem.replace(horizon=Horizon(nodes=nodes, dt_s=0.05 / (nodes - 1)))
        t = time.perf_counter()
        solver = DMOCC(model, muscles, p)
        build = time.perf_counter() - t
        s = solver.solve().summary()
        out[f"push_ball_N{nodes}"] = {
            "status": s["status"], "iterations": s["iterations"],
            "restoration_iterations": s["restoration_iterations"], "build_s": build,
            "solve_s": s["wall_time_s"], "objective": s["objective"],
            "resim_gap_m": s["resim_gap_m"], "resim_fine_gap_m": s["resim_fine_gap_m"],
            "peak_normal_force_n": s["contacts"]["pad/ball"]["peak_normal_force_n"],
            "object_displacement_m": s["object_displacement_m"]["ball"]}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="a short press (20 ms), two repeats")
    ap.add_argument("--out", type=Path, help="write the JSON here (else print it)")
    args = ap.parse_args(argv)
    result = {
        "benchmark": "contact",
        "machine": {"python": platform.python_version(), "machine": platform.machine(),
                    "compiler": has_compiler()},
        "versions": {"musclefinger": mf.__version__, "pinocchio": pin.__version__},
        "quick": bool(args.quick),
        "press": press(args.quick),
        "collision": collision(args.quick),
        "ocp": ocp(args.quick),
    }
    text = json.dumps(result, indent=2)
    if args.out:
        atomic_write_text(args.out, text + "\n")
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
