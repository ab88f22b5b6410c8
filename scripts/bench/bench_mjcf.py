"""Benchmark the MJCF models against MuJoCo and time them; prints one JSON object.

What it measures
----------------
* ``tendons``: for myoFinger, myoHand (the ``myo`` extra) and the hand-written wrap-case
  file of the tests, at ``postures`` seeded random postures within the joint ranges, the
  largest difference of our tendon lengths from MuJoCo's ``ten_length`` [m], of our
  ``dl/dq`` from MuJoCo's ``ten_J`` [m], and of both from central differences (h = 1e-6)
  of MuJoCo's lengths [m] at every ``fd_every``-th posture; and the time to load the
  model and its muscles and one numeric evaluation of all lengths and Jacobians.
* ``symbolic``: the CasADi expression sizes of myoHand's lengths and generalised force,
  the time to build them, and the largest difference from the numeric form.
* ``forward``: with ``--forward``, the myoHand experiment (``musclefinger simulate
  myohand``: index FDP and FDS at A = 1, the other 37 muscles at A0) by the variational
  integrator, compiled: set-up (symbolic model, code generation, compilation or cache
  load), wall time per step, and the energy balance.

Usage: ``python scripts/bench/bench_mjcf.py [--postures 200] [--forward | --forward-only]
[--t-end 0.05] [--dt 1e-3] [--no-compile]``.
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

import musclefinger as mf
from musclefinger.dynamics.variational import VariationalIntegrator
from musclefinger.experiments import prepare_experiment

ROOT = Path(__file__).resolve().parents[2]
WRAPS = ROOT / "tests" / "data" / "mjcf" / "wraps.xml"


def prepare(name: str):
    """The model, its muscles and the MuJoCo twin of an MJCF model by name or path."""
    import mujoco

    t0 = time.perf_counter()
    model = mf.load_model(name)
    muscles = mf.load_muscles(model, name)
    load_s = time.perf_counter() - t0
    mj = mujoco.MjModel.from_xml_path(str(model.source))
    tendon_of = {a.name: a.tendon for a in model.mjcf.muscles}
    tids = [mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_TENDON, tendon_of.get(n, n))
            for n in muscles.names]
    joints = []
    for j in range(mj.njnt):
        jm = model.pin.joints[model.joint_id(mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_JOINT,
                                                               j))]
        joints.append((mj.jnt_qposadr[j], mj.jnt_dofadr[j], jm.idx_q, jm.idx_v,
                       mj.jnt_range[j]))
    return model, muscles, mj, tids, joints, load_s


def compare_tendons(name: str, postures: int, fd_every: int, seed: int = 0) -> dict:
    """Largest length and Jacobian differences from MuJoCo over seeded postures."""
    import mujoco

    model, muscles, mj, tids, joints, load_s = prepare(name)
    data = mujoco.MjData(mj)

    def lengths(qpos):
        data.qpos[:] = qpos
        mujoco.mj_fwdPosition(mj, data)
        return data.ten_length[tids].copy()

    rng = np.random.default_rng(seed)
    worst = {"length_m": 0.0, "jacobian_vs_ten_J_m": 0.0, "ours_vs_fd_m": 0.0,
             "ten_J_vs_fd_m": 0.0}
    eval_s = []
    for i in range(postures):
        qpos = mj.qpos0.copy()
        q = model.neutral()
        for qa, _, iq, _, (lo, hi) in joints:
            qpos[qa] = q[iq] = rng.uniform(lo, hi)
        t0 = time.perf_counter()
        ours = muscles.path_lengths(q)
        jac = muscles.length_jacobian(q)
        eval_s.append(time.perf_counter() - t0)
        theirs = lengths(qpos)
        dense = np.zeros((mj.ntendon, mj.nv))
        mujoco.mju_sparse2dense(dense, data.ten_J, mj.ten_J_rownnz, mj.ten_J_rowadr,
                                mj.ten_J_colind)
        ten_j = np.zeros_like(jac)
        for _, da, _, iv, _ in joints:
            ten_j[:, iv] = dense[tids, da]
        worst["length_m"] = max(worst["length_m"], float(np.abs(ours - theirs).max()))
        worst["jacobian_vs_ten_J_m"] = max(worst["jacobian_vs_ten_J_m"],
                                           float(np.abs(jac - ten_j).max()))
        if fd_every and i % fd_every == 0:
            fd = np.zeros_like(jac)
            for qa, _, _, iv, _ in joints:
                up, dn = qpos.copy(), qpos.copy()
                up[qa] += 1e-6
                dn[qa] -= 1e-6
                fd[:, iv] = (lengths(up) - lengths(dn)) / 2e-6
            worst["ours_vs_fd_m"] = max(worst["ours_vs_fd_m"], float(np.abs(jac - fd).max()))
            worst["ten_J_vs_fd_m"] = max(worst["ten_J_vs_fd_m"],
                                         float(np.abs(ten_j - fd).max()))
    n_wraps = sum(1 for m in muscles.muscles for p in m.points
                  if isinstance(p, mf.WrapSurface))
    return {"model": str(name) if not isinstance(name, Path) else name.name,
            "tendons": len(muscles), "wraps": n_wraps, "nv": model.nv,
            "postures": postures, "seed": seed, **worst, "load_s": load_s,
            "numeric_eval_ms": 1e3 * float(np.median(eval_s))}


def symbolic(name: str = "myohand") -> dict:
    """Expression sizes and build time of the CasADi form, and its agreement."""
    model = mf.load_model(name)
    muscles = mf.load_muscles(model, name)
    t0 = time.perf_counter()
    sym = muscles.symbolic
    build_s = time.perf_counter() - t0
    rng = np.random.default_rng(1)
    lo, hi = model.pin.lowerPositionLimit, model.pin.upperPositionLimit
    err_l = err_q = 0.0
    for _ in range(20):
        q = rng.uniform(lo, hi)
        f = rng.uniform(0.0, 10.0, len(muscles))
        err_l = max(err_l, float(np.abs(np.array(sym.lengths(q)).ravel()
                                        - muscles.lengths(q)).max()))
        gq = np.array(sym.generalized_force(q, f)).ravel()
        if not np.all(np.isfinite(gq)):
            err_q = float("inf")
        else:
            err_q = max(err_q, float(np.abs(gq - muscles.generalized_force(q, f)).max()))
    return {"model": name, "build_s": build_s, "nodes_lengths": sym.lengths.n_nodes(),
            "nodes_generalized_force": sym.generalized_force.n_nodes(),
            "lengths_vs_numeric_m": err_l, "generalized_force_vs_numeric_nm": err_q}


def forward(t_end_s: float, dt_s: float, compile: bool = True) -> dict:
    """The myoHand forward experiment by the variational integrator (compiled, or on
    CasADi's virtual machine)."""

    exp = prepare_experiment("myohand")
    t0 = time.perf_counter()
    vi = VariationalIntegrator(exp.model, exp.muscles, dt_s, compile=compile)
    first = vi.run(exp.schedule, dt_s)  # builds, generates and compiles (or loads) the step
    setup_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    traj = vi.run(exp.schedule, t_end_s)
    run_s = time.perf_counter() - t0
    bal = mf.balance(traj).summary()
    steps = traj.q.shape[0] - 1
    del first
    return {"model": "myohand", "compiled": compile, "muscles": len(exp.muscles),
            "nv": exp.model.nv,
            "dt_s": dt_s, "t_end_s": t_end_s, "steps": steps, "converged": traj.converged,
            "setup_s": setup_s, "run_s": run_s, "per_step_ms": 1e3 * run_s / steps,
            "energy_balance_max_rel": bal["energy_balance_max_rel"],
            "energy_scale_j": bal["energy_scale_j"],
            "final_q_rad": [float(x) for x in traj.q[-1]]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--postures", type=int, default=200)
    ap.add_argument("--fd-every", type=int, default=20)
    ap.add_argument("--forward", action="store_true")
    ap.add_argument("--t-end", type=float, default=0.05)
    ap.add_argument("--dt", type=float, default=1e-3)
    ap.add_argument("--no-compile", action="store_true",
                    help="the forward run on CasADi's virtual machine")
    ap.add_argument("--forward-only", action="store_true")
    args = ap.parse_args(argv)
    import importlib.metadata as md

    import mujoco
    import pinocchio

    warnings.filterwarnings("ignore")
    out = {"python": sys.version.split()[0], "machine": platform.machine(),
           "mujoco": mujoco.__version__, "pinocchio": pinocchio.__version__,
           "myo_sim": md.version("myo-sim")}
    if not args.forward_only:
        out["tendons"] = [compare_tendons(n, args.postures, args.fd_every)
                          for n in (WRAPS, "myofinger", "myohand")]
        out["symbolic"] = symbolic()
    if args.forward or args.forward_only:
        out["forward"] = forward(args.t_end, args.dt, compile=not args.no_compile)
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
