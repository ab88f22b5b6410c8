"""Benchmark fatrop (the structure-exploiting interior point solver in CasADi's wheel)
against IPOPT + MUMPS on torque-driven DMOCC swing-ups; prints JSON.

fatrop needs an optimal control structure: stage variables ``x_k, u_k`` in stage order and
explicit dynamics ``x_{k+1} = f(x_k, u_k)``. The DMOCC's forced discrete Euler-Lagrange
equations (eq. 8) are an *implicit* three-node stencil in the configurations, so they fit
only in a lifted form, written here with CasADi's Opti: the state ``x_k = (q_k, q_{k+1})``,
the control ``u_k = (q_{k+2}, tau_{k+1})``, the shift ``x_{k+1} = (q_{k+1}, q_{k+2})`` as
the dynamics and the DEL at node k+1 as a stage equality (the start and final discrete
Legendre transforms as the first and last stage's). The configurations appear twice.
Both solvers get the same lifted NLP (SX, expanded), the same start (the geodesic from
the start to the final configuration, zero torques) and tolerance 1e-8; the record holds
status, iterations, the solver's own wall time (``solve_s``, CasADi's ``t_wall_total``)
and with the solver's construction (``with_setup_s``: Opti builds it on the first
solve), medians of ``--repeat`` solves (the machine may be shared), and the optimum,
which must agree.

The problems are the benchmark battery's swing-ups (``scripts/bench/bench_ocp.py``): the
double pendulum (T = 1 s, N = 101 and 1001 nodes) and the cart-pole (T = 2 s, N = 201),
rest to rest, minimising ``sum_n h |tau_n|^2`` (the battery's ``torques`` objective up to
its constant scale), torques within the battery's bounds.

    python scripts/bench/bench_fatrop.py [--repeat 3] [--out docs/bench/fatrop.json]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time

import casadi as ca
import numpy as np

import musclefinger as mf
from musclefinger.dynamics.discrete import DiscreteMechanics
from musclefinger.fileio import atomic_write_json
from musclefinger.symbolic import SymbolicModel

PROBLEMS = (
    # name, model, actuated dofs, torque bound, T, nodes, final configuration
    ("double_pendulum_swingup_N101", "double_pendulum", (0, 1), 20.0, 1.0, 101, (math.pi, 0.0)),
    ("double_pendulum_swingup_N1001", "double_pendulum", (0, 1), 20.0, 1.0, 1001,
     (math.pi, 0.0)),
    ("cartpole_swingup_N201", "cartpole", (0,), 20.0, 2.0, 201, (0.0, math.pi)),
)


def prepare(model_name: str, dofs, bound: float, t_s: float, nodes: int, q_final,
            solver: str):
    """The lifted DMOCC swing-up as an Opti problem for ``solver``; (opti, objective)."""
    model = mf.load_model(model_name)
    dm = DiscreteMechanics(SymbolicModel(model.pin))
    nq = model.nq
    nu = len(dofs)
    h = t_s / (nodes - 1)
    sel = np.zeros((nq, nu))
    sel[list(dofs), np.arange(nu)] = 1.0
    q0 = model.neutral()
    q1 = np.asarray(q_final, dtype=float)
    path = [q0 + (q1 - q0) * k / (nodes - 1) for k in range(nodes)]
    opti = ca.Opti()
    stages = nodes - 1  # x_0 .. x_{N-1} = (q_{N-1}, q_N); controls u_0 .. u_{N-2}
    xs, us = [], []
    for _ in range(stages - 1):
        xs.append(opti.variable(2 * nq))
        us.append(opti.variable(nq + nu))
    xs.append(opti.variable(2 * nq))
    objective = 0
    for k in range(stages - 1):
        x, u = xs[k], us[k]
        qa, qb, qc, tau = x[:nq], x[nq:], u[:nq], u[nq:]
        opti.subject_to(xs[k + 1] == ca.vertcat(qb, qc))
        if k == 0:  # the start at rest: q_0 given, p-_0 = -D1 L_d - h/2 tau_0 = 0
            opti.subject_to(qa == q0)
            opti.subject_to(-dm.d1(qa, qb, h) == 0)
        opti.subject_to(dm.d2(qa, qb, h) + dm.d1(qb, qc, h) + h * ca.mtimes(sel, tau) == 0)
        opti.subject_to(opti.bounded(-bound, tau, bound))
        objective += h * ca.sumsqr(tau)
    qa, qb = xs[-1][:nq], xs[-1][nq:]
    opti.subject_to(qb == q1)  # final configuration, at rest: p+_N = D2 L_d = 0
    opti.subject_to(dm.d2(qa, qb, h) == 0)
    opti.minimize(objective)
    for k, x in enumerate(xs):
        opti.set_initial(x, np.concatenate([path[k], path[k + 1]]))
    for k, u in enumerate(us):
        opti.set_initial(u, np.concatenate([path[k + 2], np.zeros(nu)]))
    common = {"expand": True, "print_time": False, "record_time": True}
    if solver == "fatrop":
        opts = {**common, "structure_detection": "auto", "fatrop.print_level": 0,
                "fatrop.tol": 1e-8}
    else:
        opts = {**common, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-8,
                "ipopt.linear_solver": "mumps"}
    opti.solver(solver, opts)
    return opti, objective


def run(spec, solver: str, repeat: int) -> dict:
    """Solve one problem ``repeat`` times with ``solver``; the record."""
    name, model_name, dofs, bound, t_s, nodes, q_final = spec
    walls, inner, rec = [], [], {}
    for _ in range(max(1, repeat)):
        opti, objective = prepare(model_name, dofs, bound, t_s, nodes, q_final, solver)
        t0 = time.perf_counter()
        try:
            sol = opti.solve()
            stats, value, ok = sol.stats(), float(sol.value(objective)), True
        except RuntimeError:
            stats, value, ok = opti.stats(), float(opti.debug.value(objective)), False
        walls.append(time.perf_counter() - t0)
        inner.append(float(stats.get("t_wall_total", float("nan"))))
        rec = {"problem": name, "solver": solver, "nodes": nodes, "success": ok,
               "status": str(stats.get("return_status")),
               "iterations": int(stats.get("iter_count", -1)), "objective": value}
    rec["solve_s"] = statistics.median(inner)
    rec["solve_s_all"] = inner
    rec["with_setup_s"] = statistics.median(walls)
    return rec


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", default=None, help="also write the JSON here")
    args = ap.parse_args(argv)
    rows = []
    for spec in PROBLEMS:
        pair = [run(spec, s, args.repeat) for s in ("ipopt", "fatrop")]
        ipopt, fatrop = pair
        scale = max(abs(ipopt["objective"]), 1e-12)
        for r in pair:
            r["objective_rel_diff_to_ipopt"] = abs(r["objective"] - ipopt["objective"]) / scale
        fatrop["speedup_over_ipopt"] = ipopt["solve_s"] / fatrop["solve_s"]
        rows += pair
        print(json.dumps({k: fatrop[k] for k in ("problem", "status", "iterations",
                                                 "solve_s", "speedup_over_ipopt")}),
              flush=True)
    out = {"benchmark": "fatrop_vs_ipopt_lifted_del", "casadi": ca.__version__,
           "has_fatrop": bool(ca.has_nlpsol("fatrop")), "runs": rows}
    print(json.dumps(out, indent=2))
    if args.out is not None:
        from pathlib import Path


        atomic_write_json(Path(args.out), out)
    return out


if __name__ == "__main__":
    main()
