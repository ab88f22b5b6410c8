"""Where a DMOCC problem's Lagrangian Hessian is indefinite, measured variable block by block.

IPOPT regularises the Hessian (adds ``delta_w I``; the ``inertia_corrections`` of a solve
report) at an iteration whose KKT matrix has the wrong inertia: the Hessian of the barrier
Lagrangian is then not positive definite on the null space of the equality constraints.
This script stops IPOPT after k iterations (IPOPT is deterministic, so that is the k-th
iterate of the full solve), and at that iterate forms

* ``W``: the Lagrangian Hessian at IPOPT's multipliers, plus the primal-dual barrier terms
  of the variable bounds (``|lam_x| / distance to the bound``) and of the inequality rows
  (``J_i^T (|lam_g_i| / distance) J_i``, the slacks eliminated). CasADi returns one
  multiplier per variable (``z_U - z_L``), so a variable with both bounds near is
  approximated (the problems here have no such variable); an inequality row whose value
  lies outside its bounds (early iterates: its slack, which CasADi does not return, is
  inside) gets the central-path value ``lam_g^2 / mu``, with ``mu`` estimated as the
  median of ``|multiplier| x distance`` over the bounds the iterate is inside (a rough
  estimate far from the central path: such iterates are flagged ``approximate``, their
  eigenvalues indicative only);
* ``Z``: an orthonormal basis of the null space of the free variables' equality-row
  Jacobian (dense SVD);
* the eigenvalues of ``Z^T W Z`` (and of ``Z^T H Z``, the Lagrangian's alone), and for the
  most negative ones the share of the eigenvector's squared norm in each kind of node
  variable (configuration ``d``, SEC elongation ``sec``, CC velocity ``vcc``, activation
  ``act``, torque ``tau``) and the nodes that carry most of it.

At the solution it lists, per muscle, the nodes where the force balance (13) uses its
regularised branch (``musclefinger.muscles.cc_state.regularization_active``: a CC shortening
faster than v_max), and the largest CC shortening speed over v_max.

Dense linear algebra on purpose (this is a diagnosis, not a solver): meant for up to a
few hundred nodes.

    python scripts/diagnose/diagnose_curvature.py                      # the grasp at 51 nodes
    python scripts/diagnose/diagnose_curvature.py --problem grasp.toml --nodes 26 --iterations 5 40
    python scripts/diagnose/diagnose_curvature.py --without-joint-bounds   # the bounds left out
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np

import musclefinger as mf
from musclefinger.fileio import atomic_write_json
from musclefinger.muscles.cc_state import regularization_active
from musclefinger.ocp.dmocc import DMOCC, load_problem_models
from musclefinger.ocp.problem import JointBounds
from musclefinger.ocp.solver import solve_nlp

#: Eigenvalues counted as negative: below this share of the largest magnitude.
NEGATIVE_TOL = 1e-12
#: IPOPT's default ``bound_relax_factor``.
BOUND_RELAX = 1e-8
#: Most negative eigenvalues described per iterate.
DESCRIBED = 3


def prepare(problem: str = "grasp", nodes: int | None = 51,
            without_joint_bounds: bool = False) -> DMOCC:
    """The built DMOCC of a problem file or bundled name, at ``nodes`` nodes over the same
    duration (None: as the file says), optionally with its joint bounds left out."""
    prob = mf.load_problem(problem)
    if without_joint_bounds:
        prob = replace(prob, terms=tuple(t for t in prob.terms
                                         if not isinstance(t, JointBounds)),
                       name=f"{prob.name}_without_joint_bounds")
    if nodes is not None:
        T = prob.horizon.duration_s
        prob = replace(prob, horizon=mf.Horizon(int(nodes), T / (int(nodes) - 1)),
                       name=f"{prob.name}_N{int(nodes)}")
    prob = replace(prob, solver=replace(prob.solver, print_level=0))
    model, muscles = load_problem_models(prob)
    return DMOCC(model, muscles, prob)


def start(oc: DMOCC) -> tuple[np.ndarray, np.ndarray]:
    """(x0, parameters) of the problem's own initial guess."""
    return oc.start_point(*oc.initial_guess())


def _sym(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    return np.triu(a) + np.triu(a, 1).T


def _distance(v: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Distance to the nearer bound as IPOPT sees it: each bound relaxed by
    ``BOUND_RELAX * max(1, |bound|)`` (IPOPT's ``bound_relax_factor``), so an iterate on an
    original bound stays at a positive distance; 1e-300 for a value outside."""
    with np.errstate(invalid="ignore"):
        d_lo = v - lo + BOUND_RELAX * np.maximum(1.0, np.abs(lo))
        d_hi = hi - v + BOUND_RELAX * np.maximum(1.0, np.abs(hi))
    d = np.fmin(np.where(np.isfinite(lo), d_lo, np.inf), np.where(np.isfinite(hi), d_hi, np.inf))
    return np.maximum(d, 1e-300)


def reduced_curvature(oc: DMOCC, x: np.ndarray, par: np.ndarray, lam_g: np.ndarray,
                      lam_x: np.ndarray) -> dict:
    """The reduced-Hessian analysis of one iterate (see the module docstring)."""
    fn, tr = oc.nlp, oc.tr
    lbx, ubx = np.asarray(oc.lbx, float), np.asarray(oc.ubx, float)
    lbg, ubg = np.asarray(oc.lbg, float), np.asarray(oc.ubg, float)
    H = _sym(fn.hess_lag(x, par, 1.0, lam_g))
    J = np.array(fn.jac_g(x, par)[1], dtype=float)
    g = np.array(fn.g(x, par), dtype=float).ravel()
    fixed = lbx == ubx
    eq = lbg == ubg
    dist_x, dist_g = _distance(x, lbx, ubx), _distance(g, lbg, ubg)
    bounded_x = np.isfinite(dist_x) & ~fixed
    bounded_g = np.isfinite(dist_g) & ~eq
    # on the central path z * distance = mu for every bound: mu from the entries whose
    # value is inside its bounds; an inequality row outside them (its slack, which CasADi
    # does not return, is inside) gets the central-path z^2 / mu
    z = np.concatenate([np.abs(lam_x)[bounded_x], np.abs(lam_g)[bounded_g]])
    d = np.concatenate([dist_x[bounded_x], dist_g[bounded_g]])
    inside = (d > 1e-250) & (z > 0)
    mu = float(np.median(z[inside] * d[inside])) if inside.any() else 1e-9
    outside = bounded_g & (dist_g <= 1e-250)
    sx = np.where(bounded_x, np.abs(lam_x) / dist_x, 0.0)
    sg = np.where(bounded_g, np.abs(lam_g) / dist_g, 0.0)
    sg[outside] = lam_g[outside] ** 2 / mu
    W = H + np.diag(sx) + J[~eq].T @ (sg[~eq, None] * J[~eq])
    free = ~fixed
    _, s, vt = np.linalg.svd(J[eq][:, free])
    rank = int(np.count_nonzero(s > s[0] * 1e-12))
    Z = vt[rank:].T
    ev, vec = np.linalg.eigh(Z.T @ W[np.ix_(free, free)] @ Z)
    ev_h = np.linalg.eigvalsh(Z.T @ H[np.ix_(free, free)] @ Z)
    neg = ev < -NEGATIVE_TOL * np.abs(ev).max()
    kinds = {k: sl for k, sl in tr.layout.items() if sl.stop > sl.start}
    described = []
    for j in range(min(DESCRIBED, int(neg.sum()))):
        v = np.zeros(x.size)
        v[free] = Z @ vec[:, j]
        v = v.reshape(-1, tr.nw) ** 2  # node-major
        per_node = v.sum(axis=1)
        described.append({
            "eigenvalue": float(ev[j]),
            "share_by_kind": {k: float(v[:, sl].sum()) for k, sl in kinds.items()},
            "nodes_most_weight": [int(n) for n in np.argsort(per_node)[::-1][:5]],
        })
    return {"null_space_dimension": int(Z.shape[1]), "equality_rank": rank,
            "equality_rows": int(eq.sum()), "barrier_parameter_estimate": mu,
            "inequality_rows_outside_bounds": int(outside.sum()),
            "approximate": bool(outside.any()), "null_space_residual": float(
                np.abs(J[eq][:, free] @ Z).max()) if Z.size else 0.0,
            "reduced_eigenvalue_min": float(ev[0]), "reduced_eigenvalue_max": float(ev[-1]),
            "negative_eigenvalues": int(neg.sum()),
            "lagrangian_alone_negative_eigenvalues": int(np.count_nonzero(
                ev_h < -NEGATIVE_TOL * np.abs(ev_h).max())),
            "most_negative": described}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--problem", default="grasp", help="a problem file or bundled name")
    ap.add_argument("--nodes", type=int, default=51)
    ap.add_argument("--iterations", type=int, nargs="+", default=[5, 30, 80, 120])
    ap.add_argument("--without-joint-bounds", action="store_true",
                    help="leave the problem's joint bounds out (is a bound the cause?)")
    ap.add_argument("--out", type=Path, default=None, help="also write the JSON here")
    args = ap.parse_args(argv)
    oc = prepare(args.problem, args.nodes, args.without_joint_bounds)
    x0, par = start(oc)
    opts = oc.problem.solver
    full = solve_nlp(oc.nlp, x0, par, oc.lbx, oc.ubx, oc.lbg, oc.ubg, opts)
    iterates = []
    for k in sorted(set(args.iterations)):
        if k >= full.iterations:
            continue
        r = solve_nlp(oc.nlp, x0, par, oc.lbx, oc.ubx, oc.lbg, oc.ubg,
                      replace(opts, max_iter=int(k)))
        iterates.append({"iteration": int(k), **reduced_curvature(oc, r.x, par, r.lam_g,
                                                                   r.lam_x)})
    final = {"iteration": full.iterations, **reduced_curvature(oc, full.x, par, full.lam_g,
                                                               full.lam_x)}
    branch = {}
    if oc.muscles is not None:
        traj, _ = oc.trajectory(full.x, par)
        for k, m in enumerate(oc.muscles.muscles):
            act = regularization_active(traj.dl_cc_m[1:, k], traj.v_cc_m_s[1:, k], m.hill)
            branch[m.name] = {
                "regularised_nodes": [int(n) + 1 for n in np.flatnonzero(act)],
                "shortening_speed_over_v_max_max": float(np.max(
                    traj.v_cc_m_s[:, k] / m.hill.v_max_m_s))}
    out = {"diagnosis": "dmocc_reduced_hessian", "problem": oc.problem.name,
           "nodes": oc.problem.horizon.nodes, "status": full.status,
           "iterations": full.iterations,
           "restoration_iterations": full.restoration_iterations,
           "inertia_corrections": full.inertia_corrections,
           "objective_scaling_factor": full.objective_scaling_factor,
           "iterates": iterates, "solution": final, "regularised_branch": branch}
    print(json.dumps(out, indent=2))
    if args.out is not None:
        atomic_write_json(args.out, out)
    return out


if __name__ == "__main__":
    main()
