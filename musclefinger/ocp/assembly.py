"""Sparse derivatives of a DMOCC NLP, assembled stage by stage.

Every constraint and the objective are sums of small stage functions of one to three
consecutive nodes (:class:`~.transcription.Block`). Their Jacobians and Lagrangian
Hessians are differentiated once per stage *as sparse SX matrices*, only their structural
nonzeros are evaluated (mapped over the horizon), and a constant index map scatters them
into the global sparse matrices. So an evaluation costs N small stage evaluations, the
NLP's sparsity is the true one (no densified blocks), and nothing depends on N but the map
counts.

Why by hand: CasADi's automatic sparse Jacobian and Hessian of the whole mapped NLP graph
colour the global pattern and sweep the graph once per colour, each sweep through every
stage; the stage structure is known here and used directly.

The Lagrangian Hessian of the families mapped over the horizon is taken node window by
node window (:func:`lagrangian_windows`): each family gives its rows as terms of fewer
nodes (``Block.parts``), and the multiplier-weighted terms of all families over the same
``s`` consecutive nodes make one function, differentiated once and mapped over the
windows (the Jacobians are taken of the same terms, summed per stage). The DEL's
three-node stencil so becomes D2 L_d and D1 L_d of each step (with the multipliers of the
two stages that share the step; the slot derivatives in the increment form) and the
muscles' generalised force at each node, summed there with the force balance and the CC
rule's node terms, which need the same path kinematics. On the grasp this
halves the Hessian's instructions (19.7M to 9.6M per evaluation at 101 nodes), which
matters most in CasADi's virtual machine (no C compiler).

The functions returned (``f``, ``g``, ``grad_f``, ``jac_g``, ``hess_lag``) take
``(x, p)`` with ``p = (vec(references), h)``: one build serves every guess and step.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import OCPError
from .transcription import Transcription

__all__ = ["NLPFunctions", "assemble", "lagrangian_windows", "stage_derivatives"]


@dataclass
class NLPFunctions:
    """The NLP's functions and sizes (every function takes ``x`` and ``p``)."""

    nx: int
    ng: int
    np: int
    f: ca.Function
    g: ca.Function
    grad_f: ca.Function
    jac_g: ca.Function
    hess_lag: ca.Function
    hess_objective: ca.Function
    x: ca.MX
    p: ca.MX
    nnz_jac: int
    nnz_hess: int
    stage_functions: dict[str, ca.Function]


def _nz_function(name: str, inputs: list, expr: ca.SX, upper: bool = False):
    """A function of the structural nonzeros of a sparse SX matrix, with their indices."""
    if upper:
        expr = ca.triu(expr)
    sp = expr.sparsity()
    rows, cols = sp.get_triplet()
    nz = ca.vertcat(*[expr.nz[k] for k in range(expr.nnz())]) if expr.nnz() else ca.SX(0, 1)
    return ca.Function(name, inputs, [nz]), np.asarray(rows, dtype=np.int64), \
        np.asarray(cols, dtype=np.int64)


def _global_matrix(vals: list, rows: list, cols: list, n_rows: int, n_cols: int) -> ca.MX:
    """Sum the triplets (duplicates add) into an MX of the union sparsity."""
    rows_a = np.concatenate(rows) if rows else np.zeros(0, dtype=np.int64)
    cols_a = np.concatenate(cols) if cols else np.zeros(0, dtype=np.int64)
    v = ca.vertcat(*vals) if vals else ca.MX(0, 1)
    key = cols_a * n_rows + rows_a  # column-major order, as CasADi stores nonzeros
    uniq, inv = np.unique(key, return_inverse=True)
    sp = ca.Sparsity.triplet(n_rows, n_cols, (uniq % n_rows).tolist(),
                             (uniq // n_rows).tolist())
    if uniq.size == rows_a.size:  # no duplicates: a permutation (gather)
        order = np.argsort(key, kind="stable")
        return ca.MX(sp, v[order.tolist()])
    scatter = ca.DM(ca.Sparsity.triplet(uniq.size, rows_a.size, inv.tolist(),
                                        list(range(rows_a.size))), 1.0)
    return ca.MX(sp, ca.mtimes(scatter, v))


def lagrangian_windows(tr: Transcription) -> dict[int, list[tuple]]:
    """The constraint terms whose Hessians are summed node window by node window.

    Every nonlinear family mapped over the horizon (``Block.over_horizon``) contributes its
    :meth:`~.transcription.Block.hessian_parts`; the terms of ``s`` nodes make one
    function per ``s``, the multiplier-weighted sum of all of them over a window of ``s``
    consecutive nodes, mapped over the ``N + 2 - s`` windows. A term's multipliers in a
    window are those of the family's stage that places the term there, zero in windows
    no stage reaches. So the second derivatives of what several families (and the
    stages of one family: the DEL's D2 L_d and D1 L_d of one step) compute at the same
    nodes are taken once, of one expression.

    Returns span -> [(block, part), ...] in a fixed order (blocks, then parts).
    """
    out: dict[int, list[tuple]] = {}
    for b in tr.blocks:
        if b.linear or not b.over_horizon:
            continue
        for part in b.hessian_parts():
            out.setdefault(part.span, []).append((b, part))
    return dict(sorted(out.items()))


def _lagrangian_window(span: int, terms: list[tuple], nw: int, nq: int):
    """The upper-triangle nonzeros of one window's Lagrangian Hessian, and their indices.

    Inputs ``(w_0.., r_0.., h, lam_1, ..)``, one multiplier vector per term. The sum is
    reduced to common subexpressions (``casadi.cse``) before it is differentiated: the
    terms of one window share their kinematics.
    """
    w = [ca.SX.sym(f"w{a}", nw) for a in range(span)]
    r = [ca.SX.sym(f"r{a}", nq) for a in range(span)]
    h = ca.SX.sym("h")
    lams = [ca.SX.sym(f"lam{k}", b.m) for k, (b, _) in enumerate(terms)]
    lag = 0
    for (_, part), lam in zip(terms, lams, strict=True):
        lag = lag + ca.dot(lam, part.fn(*w, *r, h))
    hess = ca.hessian(ca.cse(ca.SX(lag)), ca.vertcat(*w))[0]
    return _nz_function(f"lagrangian{span}_hess", [*w, *r, h, *lams], hess, upper=True)


def _part_sum(b, w: list, r: list, h) -> ca.SX:
    """A family's rows at the stage nodes ``w, r`` as the expression to differentiate.

    The sum of its :class:`~.transcription.Part` terms (the same function as ``b.fn``,
    cheaper to differentiate), reduced to common subexpressions; ``b.fn`` itself if it has
    none.
    """
    if not b.parts:
        return b.fn(*w, *r, h)
    out = 0
    for part in b.parts:
        nodes = slice(part.offset, part.offset + part.span)
        out = out + part.fn(*w[nodes], *r[nodes], h)
    return ca.cse(ca.SX(out))


def stage_derivatives(tr: Transcription) -> tuple[list[ca.Function], dict[str, tuple]]:
    """The stage functions and their sparse derivative functions (SX), in a fixed order.

    Returns the functions (each block's values, the structural nonzeros of its Jacobian
    and, unless linear or summed by node windows (:func:`lagrangian_windows`), of the
    upper triangle of its Lagrangian Hessian; the windows' Lagrangian Hessians; then the
    objective's node integrand, gradient and Hessian) and, per derivative function, the
    (rows, cols) of its nonzeros within the stage or window.
    """
    nw, nq = tr.nw, tr.nq
    fns: list[ca.Function] = []
    idx: dict[str, tuple] = {}
    for b in tr.blocks:
        w = [ca.SX.sym(f"w{a}", nw) for a in range(b.span)]
        r = [ca.SX.sym(f"r{a}", nq) for a in range(b.span)]
        h = ca.SX.sym("h")
        out = b.fn(*w, *r, h)
        wv = ca.vertcat(*w)
        jf, jr, jc = _nz_function(f"{b.name}_jac", [*w, *r, h],
                                  ca.jacobian(_part_sum(b, w, r, h), wv))
        fns += [b.fn, jf]
        idx[jf.name()] = (jr, jc)
        if not b.linear and not b.over_horizon:
            lam = ca.SX.sym("lam", b.m)
            hess = ca.hessian(ca.dot(lam, out), wv)[0]
            hf, hr, hc = _nz_function(f"{b.name}_hess", [*w, *r, h, lam], hess, upper=True)
            fns.append(hf)
            idx[hf.name()] = (hr, hc)
    for span, terms in lagrangian_windows(tr).items():
        hf, hr, hc = _lagrangian_window(span, terms, nw, nq)
        fns.append(hf)
        idx[hf.name()] = (hr, hc)
    w0, r0, h0 = ca.SX.sym("w", nw), ca.SX.sym("r", nq), ca.SX.sym("h")
    sig = ca.SX.sym("sig")
    phi = tr.phi(w0, r0, h0)
    of = ca.Function("objective_node", [w0, r0, h0], [phi])
    ogf = ca.Function("objective_grad", [w0, r0, h0], [ca.gradient(phi, w0)])
    ohf, ohr, ohc = _nz_function("objective_hess", [w0, r0, h0, sig],
                                 ca.hessian(sig * phi, w0)[0], upper=True)
    fns += [of, ogf, ohf]
    idx["objective_hess"] = (ohr, ohc)
    # objective terms of consecutive nodes: one window function per span, with its
    # gradient and Hessian nonzeros (as the constraint blocks)
    for span, fn in getattr(tr, "windows", {}).items():
        w = [ca.SX.sym(f"w{a}", nw) for a in range(span)]
        r = [ca.SX.sym(f"r{a}", nq) for a in range(span)]
        h = ca.SX.sym("h")
        out = fn(*w, *r, h)
        wv = ca.vertcat(*w)
        gf, gr, _ = _nz_function(f"{fn.name()}_grad", [*w, *r, h], ca.gradient(out, wv))
        hf, hr, hc = _nz_function(f"{fn.name()}_hess", [*w, *r, h, sig],
                                  ca.hessian(sig * out, wv)[0], upper=True)
        fns += [fn, gf, hf]
        idx[gf.name()] = (gr, np.zeros_like(gr))
        idx[hf.name()] = (hr, hc)
    return fns, idx


def assemble(tr: Transcription, *, compile_fn: Callable[[list[ca.Function]],
                                                         list[ca.Function]] | None = None,
             stages: tuple[dict[str, ca.Function], dict[str, tuple]] | None = None
             ) -> NLPFunctions:
    """The NLP functions of a transcription.

    ``stages``: the stage functions by name and their index arrays, as
    :func:`stage_derivatives` gives them (e.g. compiled libraries loaded from the cache by
    :func:`.compile.compiled_stages`, with no SX derivative built); without it they are
    built here (and passed through ``compile_fn`` if given).
    """
    N, nw, nq = tr.N, tr.nw, tr.nq
    nx = nw * (N + 1)
    X = ca.MX.sym("x", nx)
    P = ca.MX.sym("p", nq * (N + 1) + 1)
    W = ca.reshape(X, nw, N + 1)
    R = ca.reshape(P[:nq * (N + 1)], nq, N + 1)
    H = P[nq * (N + 1)]
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", tr.ng)

    if stages is None:
        fns, index = stage_derivatives(tr)
        names = [f.name() for f in fns]
        if compile_fn is not None:
            fns = compile_fn(fns)
        compiled = dict(zip(names, fns, strict=True))
    else:
        compiled, index = stages
    ohr, ohc = index["objective_hess"]
    windows = []
    for span, fn in getattr(tr, "windows", {}).items():
        count = N + 2 - span
        if count < 1:
            raise OCPError(f"an objective over {span} consecutive nodes needs at least "
                           f"{span} nodes", field="horizon.nodes", value=N + 1,
                           valid=f">= {span}")
        windows.append((span, count, fn.name()))

    def call(fn: ca.Function, first: int, span: int, count: int, *extra):
        args = [W[:, first + a:first + a + count] for a in range(span)]
        args += [R[:, first + a:first + a + count] for a in range(span)]
        args.append(ca.repmat(H, 1, count) if count > 1 else H)
        args += list(extra)
        return fn.map(count)(*args) if count > 1 else fn(*args)

    # the values from the same (compiled) stage functions as the derivatives: the solver
    # is told not to differentiate them (its derivatives are the ones assembled here)
    g_parts, jac_vals, jac_rows, jac_cols = [], [], [], []
    hes_vals, hes_rows, hes_cols = [], [], []
    for b in tr.blocks:
        jr, jc = index[f"{b.name}_jac"]
        g_parts.append(ca.vec(call(compiled[b.name], b.first, b.span, b.count)))
        jv = call(compiled[f"{b.name}_jac"], b.first, b.span, b.count)  # nnz x count
        jac_vals.append(ca.vec(jv))
        c = np.arange(b.count)[:, None]
        jac_rows.append((b.row0 + c * b.m + jr[None, :]).ravel())
        jac_cols.append(((b.first + c) * nw + jc[None, :]).ravel())
        if not b.linear and not b.over_horizon:
            hr, hc = index[f"{b.name}_hess"]
            lam_stage = ca.reshape(lam_g[b.row0:b.row0 + b.m * b.count], b.m, b.count)
            hv = call(compiled[f"{b.name}_hess"], b.first, b.span, b.count, lam_stage)
            hes_vals.append(ca.vec(hv))
            hes_rows.append(((b.first + c) * nw + hr[None, :]).ravel())
            hes_cols.append(((b.first + c) * nw + hc[None, :]).ravel())
    # the families mapped over the horizon: one Lagrangian Hessian per window of nodes
    for span, terms in lagrangian_windows(tr).items():
        count = N + 2 - span
        lams = []
        for b, part in terms:
            lead = b.first + part.offset  # the window of the family's first stage
            lam_stage = ca.reshape(lam_g[b.row0:b.row0 + b.m * b.count], b.m, b.count)
            pieces = [ca.MX.zeros(b.m, lead)] if lead else []
            pieces.append(lam_stage)
            if count - lead - b.count:
                pieces.append(ca.MX.zeros(b.m, count - lead - b.count))
            lams.append(ca.horzcat(*pieces) if len(pieces) > 1 else lam_stage)
        name = f"lagrangian{span}_hess"
        hr, hc = index[name]
        hv = call(compiled[name], 0, span, count, *lams)
        c = np.arange(count)[:, None]
        hes_vals.append(ca.vec(hv))
        hes_rows.append((c * nw + hr[None, :]).ravel())
        hes_cols.append((c * nw + hc[None, :]).ravel())
    # objective: h sum_n w_n phi_n
    wq = ca.DM(tr.quadrature).T
    phis = call(compiled["objective_node"], 0, 1, N + 1)
    f_expr = H * ca.mtimes(phis, wq.T)
    grads = call(compiled["objective_grad"], 0, 1, N + 1)  # nw x (N+1)
    grad_expr = ca.vec(grads * ca.repmat(H * wq, nw, 1))
    sig_n = lam_f * H * wq
    hv = call(compiled["objective_hess"], 0, 1, N + 1, sig_n)
    c = np.arange(N + 1)[:, None]
    hes_vals.append(ca.vec(hv))
    hes_rows.append((c * nw + ohr[None, :]).ravel())
    hes_cols.append((c * nw + ohc[None, :]).ravel())
    for span, count, name in windows:
        f_expr = f_expr + H * ca.sum2(call(compiled[name], 0, span, count))
        gr, _ = index[f"{name}_grad"]
        gv = call(compiled[f"{name}_grad"], 0, span, count)  # nnz x count
        c = np.arange(count)[:, None]
        rows_g = (c * nw + gr[None, :]).ravel()
        grad_expr = grad_expr + H * ca.densify(_global_matrix(
            [ca.vec(gv)], [rows_g], [np.zeros_like(rows_g)], nx, 1))
        hr, hc = index[f"{name}_hess"]
        hv = call(compiled[f"{name}_hess"], 0, span, count, ca.repmat(lam_f * H, 1, count)
                  if count > 1 else lam_f * H)
        hes_vals.append(ca.vec(hv))
        hes_rows.append((c * nw + hr[None, :]).ravel())
        hes_cols.append((c * nw + hc[None, :]).ravel())

    g_expr = ca.vertcat(*g_parts)
    jac = _global_matrix(jac_vals, jac_rows, jac_cols, tr.ng, nx)
    hes = _global_matrix(hes_vals, hes_rows, hes_cols, nx, nx)
    # the objective's part alone, on the full pattern (Gauss-Newton-like Hessian)
    n_objective = 1 + len(windows)  # the node integrand's and each window's Hessian
    hes_o = _global_matrix([ca.DM.zeros(sum(v.numel() for v in hes_vals[:-n_objective]), 1),
                            *hes_vals[-n_objective:]], hes_rows, hes_cols, nx, nx)
    f = ca.Function("nlp_f", [X, P], [f_expr], ["x", "p"], ["f"])
    g = ca.Function("nlp_g", [X, P], [g_expr], ["x", "p"], ["g"])
    grad_f = ca.Function("nlp_grad_f", [X, P], [f_expr, grad_expr], ["x", "p"],
                         ["f", "grad_f_x"])
    jac_g = ca.Function("nlp_jac_g", [X, P], [g_expr, jac], ["x", "p"], ["g", "jac_g_x"])
    hess_lag = ca.Function("nlp_hess_l", [X, P, lam_f, lam_g], [hes],
                           ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
    hess_objective = ca.Function("nlp_hess_l", [X, P, lam_f, lam_g], [hes_o],
                                 ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
    return NLPFunctions(nx, tr.ng, int(P.numel()), f, g, grad_f, jac_g, hess_lag,
                        hess_objective, X, P, jac.nnz(), hes.nnz(), compiled)


def parameters(tr: Transcription, references: np.ndarray) -> np.ndarray:
    """The NLP parameter vector ``(vec(references), h)``."""
    return np.concatenate([np.asarray(references, dtype=float).ravel("F"), [tr.h]])

