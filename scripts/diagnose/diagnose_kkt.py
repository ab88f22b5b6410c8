"""Scaling and rank of the grasp NLP at its initial point, against the number of nodes.

For the grasp (the bundled problem at T = 0.05 s, as in scripts/bench/bench_ocp.py) at
each node count this builds the DMOCC, evaluates the constraint Jacobian J and the
Lagrangian Hessian H at the forward-simulation guess (the NLP functions IPOPT is given),
and prints one JSON object with, per constraint family, the row norms and largest
entries, per variable kind the column norms of J and H; the largest nonzero counts of a
row and of a column (dense rows or columns would ruin a fill-reducing ordering); the
guess itself (finite, unit quaternions, joint speeds, constraint violations); IPOPT's
least-squares multipliers; the extreme singular values of the equality rows on the free
variables, unscaled and with IPOPT's gradient-based row scaling (rows whose largest
entry exceeds 100 scaled to 100), and where the weakest mode lives (families, variable
kinds, how many nodes carry it); and, up to ``--dense-limit`` rows, the inertia of the
KKT matrix of IPOPT's first iteration

    [[H + Sigma + delta_w I, J^T], [J, 0]]

(inequality rows with their slacks, Sigma the barrier terms of the bounds at mu_init)
from its dense eigenvalues.

    python scripts/diagnose/diagnose_kkt.py --nodes 26 101 1001
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace

import casadi as ca
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

GRASP_T_S = 0.05


def prepare(nodes: int, changes: dict | None = None):
    """The DMOCC of the grasp at ``nodes`` nodes (``changes``: grasp_problem overrides), in
    the positions-only form unless ``changes`` says otherwise: the form whose
    conditioning this script diagnoses (the default ``momenta = "auto"`` would switch to
    the momentum form above 501 nodes)."""
    changes = {"momenta": False, **(changes or {})}

    import musclefinger as mf  # noqa: F401  (registers the bundled models)
    from musclefinger.ocp.dmocc import DMOCC, load_problem_models
    from musclefinger.ocp.grasp import grasp_problem

    problem = replace(grasp_problem(nodes=nodes, dt_s=GRASP_T_S / (nodes - 1), **changes),
                      name=f"grasp_N{nodes}")
    problem = replace(problem, solver=replace(problem.solver, print_level=0))
    model, muscles = load_problem_models(problem)
    return DMOCC(model, muscles, problem)


def to_scipy(m: ca.DM) -> sp.csc_matrix:
    """A CasADi sparse DM as a scipy CSC matrix."""
    sparsity = m.sparsity()
    colind, row = sparsity.colind(), sparsity.row()
    return sp.csc_matrix((np.asarray(m.nonzeros(), dtype=float), row, colind),
                         shape=m.shape)


def family_rows(oc) -> dict[str, np.ndarray]:
    """Constraint family -> its row indices."""
    return {b.name: np.arange(b.row0, b.row0 + b.m * b.count) for b in oc.tr.blocks}


def kind_columns(oc) -> dict[str, np.ndarray]:
    """Variable kind (d, sec, vcc, act, tau) -> its column indices (node-major)."""
    tr = oc.tr
    out = {}
    for name, sl in tr.layout.items():
        idx = np.arange(tr.nw)[sl]
        if idx.size:
            out[name] = (np.arange(tr.N + 1)[:, None] * tr.nw + idx[None, :]).ravel()
    return out


def stats(v: np.ndarray) -> dict[str, float]:
    v = np.asarray(v, dtype=float)
    if not v.size:
        return {}
    return {"min": float(v.min()), "median": float(np.median(v)), "max": float(v.max())}


def guess_report(oc, guess) -> dict:
    traj, _ = guess
    q = np.asarray(traj.q)
    out = {"finite": bool(np.all(np.isfinite(q)))}
    mdl = oc.model.pin
    quat_err = 0.0
    for j in mdl.joints[1:]:
        if j.nq == 4:
            quat_err = max(quat_err, float(np.max(np.abs(
                np.linalg.norm(q[:, j.idx_q:j.idx_q + 4], axis=1) - 1.0))))
    out["quaternion_norm_error_max"] = quat_err
    v = np.asarray(traj.v) if getattr(traj, "v", None) is not None else None
    if v is not None:
        out["joint_speed_max_rad_s"] = float(np.max(np.abs(v)))
    out["activation_range"] = [float(np.min(traj.activation)), float(np.max(traj.activation))]
    out["v_cc_max_m_s"] = float(np.max(np.abs(traj.v_cc_m_s)))
    return out


def extreme_singular_values(J: sp.spmatrix, k: int = 3):
    """The k smallest singular values of J (rows <= columns, full row rank candidate),
    from the smallest eigenvalues of J J^T (shift-invert about 0), their left vectors
    (row space), and the largest singular value."""
    JJ = (J @ J.T).tocsc()
    if JJ.shape[0] <= 3000:
        ev, vec = np.linalg.eigh(JJ.toarray())
        ev, vec = ev[:k], vec[:, :k]
    else:
        ev, vec = spla.eigsh(JJ, k=k, sigma=0.0, which="LM")
    order = np.argsort(ev)
    top = spla.svds(J.astype(float), k=1, which="LM", return_singular_vectors=False)
    return np.sqrt(np.maximum(ev[order], 0.0)), vec[:, order], float(top[0])


def mode_location(oc, J_eq: sp.spmatrix, u: np.ndarray, eq: np.ndarray,
                  free: np.ndarray) -> dict:
    """Where a left singular vector u of the equality rows lives: its weight per
    constraint family, the weight of its right vector J^T u per variable kind, and the
    number of nodes holding 90 % of each (a smooth, global mode spreads over many)."""
    ng, nx = eq.size, free.size
    uf = np.zeros(ng)
    uf[np.nonzero(eq)[0]] = u
    v = J_eq.T @ u
    v = v / max(np.linalg.norm(v), 1e-300)
    vf = np.zeros(nx)
    vf[np.nonzero(free)[0]] = v
    node_v = (vf.reshape(oc.tr.N + 1, oc.tr.nw) ** 2).sum(axis=1)
    node_u = np.zeros(oc.tr.N + 1)
    for b in oc.tr.blocks:
        for s_ in range(b.count):
            node_u[b.first + s_] += np.sum(uf[b.row0 + s_ * b.m:b.row0 + (s_ + 1) * b.m] ** 2)

    def spread(w):
        return int(np.searchsorted(np.cumsum(np.sort(w)[::-1]), 0.9 * w.sum()) + 1)

    return {"rows": {name: round(float(np.sum(uf[r] ** 2)), 4)
                     for name, r in family_rows(oc).items()},
            "columns": {name: round(float(np.sum(vf[c] ** 2)), 4)
                        for name, c in kind_columns(oc).items()},
            "row_nodes_90pct": spread(node_u), "column_nodes_90pct": spread(node_v)}


def kkt(oc, J, H, x0, delta_w: float, delta_c: float, mu: float = 1e-3):
    """IPOPT's KKT matrix at x0 (free variables; inequality rows with slacks)."""
    lbx, ubx = np.asarray(oc.lbx), np.asarray(oc.ubx)
    lbg, ubg = np.asarray(oc.lbg), np.asarray(oc.ubg)
    free = ~(lbx == ubx)
    # barrier terms at mu with z = mu / s (the primal-dual start), s = distance to bound
    sig = np.zeros(x0.size)
    for bound, sign in ((lbx, 1.0), (ubx, -1.0)):
        fin = np.isfinite(bound)
        s = np.maximum(sign * (x0 - bound), 1e-2)  # IPOPT pushes x inside by ~1e-2
        sig[fin] += mu / s[fin] ** 2
    eq = lbg == ubg
    Jf = J[:, free]
    Jc, Jd = Jf[eq], Jf[~eq]
    Hf = H[free][:, free]
    Hf = Hf + sp.triu(Hf, 1).T  # H is the upper triangle
    nd = Jd.shape[0]
    nx = Hf.shape[0]
    W = Hf + sp.diags(sig[free] + delta_w)
    Ss = sp.diags(np.full(nd, mu / 1e-2 ** 2 + delta_w))  # slack barrier, rough
    K = sp.bmat([[W, None, Jc.T, Jd.T],
                 [None, Ss, None, -sp.eye(nd)],
                 [Jc, None, -delta_c * sp.eye(Jc.shape[0]), None],
                 [Jd, -sp.eye(nd), None, -delta_c * sp.eye(nd)]]).tocsc()
    return K, nx + nd, Jc.shape[0] + nd, Jc


def inertia_dense(K: sp.spmatrix) -> tuple[int, int, int]:
    from scipy.linalg import eigvalsh

    ev = eigvalsh(K.toarray())
    tol = 1e-12 * max(abs(ev).max(), 1.0)
    return int(np.sum(ev > tol)), int(np.sum(ev < -tol)), int(np.sum(abs(ev) <= tol))


def analyse(nodes: int, dense_limit: int = 4000, changes: dict | None = None) -> dict:
    from musclefinger.ocp.solver import objective_scaling_factor

    oc = prepare(nodes, changes)
    guess = oc.initial_guess()
    x0, par = oc.start_point(*guess)
    fns = oc.nlp
    J = to_scipy(fns.jac_g(x0, par)[1])
    g0 = np.asarray(fns.g(x0, par)).ravel()
    grad = np.asarray(fns.grad_f(x0, par)[1]).ravel()
    obj_scale = objective_scaling_factor(fns, x0, par, oc.problem.solver)
    lbg, ubg = np.asarray(oc.lbg), np.asarray(oc.ubg)
    eq = lbg == ubg
    free = ~(np.asarray(oc.lbx) == np.asarray(oc.ubx))
    # IPOPT's least-squares multipliers: min |grad f + J^T lam| (equality rows)
    Jce = J[eq][:, free]
    lam = np.zeros(J.shape[0])
    try:
        A = sp.bmat([[sp.eye(int(free.sum())), Jce.T], [Jce, None]]).tocsc()
        rhs = np.concatenate([-obj_scale * grad[free], np.zeros(Jce.shape[0])])
        sol = spla.spsolve(A, rhs)
        lam[eq] = sol[int(free.sum()):]
    except RuntimeError:
        pass
    lam_max = float(np.max(np.abs(lam)))
    lam_used = lam if lam_max <= 1e3 else np.zeros_like(lam)  # constr_mult_init_max
    H = to_scipy(fns.hess_lag(x0, par, obj_scale, lam_used))
    H0 = to_scipy(fns.hess_lag(x0, par, obj_scale, np.zeros_like(lam)))
    rows, cols = family_rows(oc), kind_columns(oc)
    Jr = J.tocsr()
    row_norm = np.sqrt(np.asarray(Jr.multiply(Jr).sum(axis=1)).ravel())
    row_max = np.asarray(abs(Jr).max(axis=1).todense()).ravel()
    col_norm = np.sqrt(np.asarray(J.multiply(J).sum(axis=0)).ravel())
    Hs = H + sp.triu(H, 1).T
    h_col = np.sqrt(np.asarray(Hs.multiply(Hs).sum(axis=0)).ravel())
    h_diag = np.abs(H.diagonal())
    out: dict = {"nodes": nodes, "dt_s": oc.tr.h, "momenta_variables": oc.tr.momenta,
                 "nx": J.shape[1], "ng": J.shape[0],
                 "nnz_jac": int(J.nnz), "nnz_hess": int(H.nnz),
                 "objective_scaling": obj_scale, "tau_scale_n_m": oc.tr.tau_scale,
                 "guess": guess_report(oc, guess),
                 "constraint_violation_at_guess": {
                     name: float(np.max(np.maximum(lbg[r] - g0[r], 0) + np.maximum(
                         g0[r] - ubg[r], 0))) for name, r in rows.items()},
                 "row_norms": {name: stats(row_norm[r]) for name, r in rows.items()},
                 "row_max_entry": {name: stats(row_max[r]) for name, r in rows.items()},
                 "column_norms_J": {name: stats(col_norm[c]) for name, c in cols.items()},
                 "column_norms_H": {name: stats(h_col[c]) for name, c in cols.items()},
                 "hessian_diagonal": {name: stats(h_diag[c]) for name, c in cols.items()},
                 "hessian_objective_only_max": float(abs(H0).max()),
                 "max_nnz_row_J": int(np.diff(Jr.indptr).max()),
                 "max_nnz_col_J": int(np.diff(J.indptr).max()),
                 "max_nnz_col_H": int(np.diff(Hs.tocsc().indptr).max()),
                 "least_squares_multipliers": {
                     "max_abs": lam_max, "used": lam_max <= 1e3,
                     "per_family_max": {name: float(np.max(np.abs(lam[r])))
                                        for name, r in rows.items()}}}
    # IPOPT's gradient-based scaling: rows whose largest entry exceeds 100 -> 100 / max
    d = np.where(row_max > 100.0, 100.0 / np.maximum(row_max, 1e-300), 1.0)
    for label, rows_scale in (("unscaled", np.ones_like(d)), ("ipopt_scaled", d)):
        Jeq = (sp.diags(rows_scale) @ J.tocsr())[eq][:, free].tocsc()
        small, vecs, top = extreme_singular_values(Jeq)
        out[f"equality_jacobian_{label}"] = {
            "sigma_min": [float(x) for x in small], "sigma_max": top,
            "condition": top / float(small[0]) if small[0] > 0 else float("inf"),
            "weakest_mode": mode_location(oc, Jeq, vecs[:, 0], eq, free)}
    for dw in (0.0, 1.0):
        K, npos, nneg, _ = kkt(oc, J, H, x0, dw, 0.0)
        rec = {"size": K.shape[0], "wanted_positive": npos, "wanted_negative": nneg}
        if K.shape[0] <= dense_limit:
            p_, n_, z_ = inertia_dense(K)
            rec.update(positive=p_, negative=n_, zero=z_)
        out.setdefault("kkt_inertia", {})[f"delta_w={dw:g}"] = rec
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nodes", type=int, nargs="+", default=[26, 51, 101, 201, 501, 1001])
    ap.add_argument("--dense-limit", type=int, default=4000,
                    help="largest KKT size whose inertia is computed (dense eigenvalues)")
    args = ap.parse_args(argv)
    out = {"diagnosis": "grasp_kkt_scaling", "runs": [analyse(n, args.dense_limit)
                                                        for n in args.nodes]}
    print(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
