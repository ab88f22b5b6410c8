"""The grasp NLP's equality rows at the forward guess: well posed and scaled as documented.

Independent truths: (1) given the activations, the forward variational integrator (which
made the guess) solves the same discrete equations node by node, so the equality rows'
block in the state variables (configuration increments, SEC elongations, CC velocities;
the fixed ones left out) is square and nonsingular; (2) the DEL rows (eq. 8) are divided
by ``h tau_scale``, and ``D1 L_d(q_n, q_n+1)`` is ``-M (q_n+1 - q_n) / h`` to first order,
so a DEL row's derivative in the next node's configuration is ``-M(q) / (h^2 tau_scale)``
up to terms of relative order ``h`` (the step's increment, the muscles' force map), with
M from Pinocchio's CRBA. (2) is what makes the equality Jacobian's largest singular value
grow as 1/h^2 with the nodes (scripts/diagnose/diagnose_kkt.py).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest
import scipy.sparse as sp

from musclefinger.ocp.dmocc import DMOCC
from musclefinger.ocp.grasp import grasp_problem

NODES, DT = 21, 5e-4


@pytest.fixture(scope="module")
def start(finger, finger_muscles):
    oc = DMOCC(finger, finger_muscles, grasp_problem(nodes=NODES, dt_s=DT, compile=False))
    x0, par = oc.start_point(*oc.initial_guess())
    jac = oc.nlp.jac_g(x0, par)[1]
    spy = jac.sparsity()
    J = sp.csc_matrix((np.asarray(jac.nonzeros(), dtype=float), spy.row(), spy.colind()),
                      shape=jac.shape).toarray()
    return oc, x0, par, J


def test_state_block_square_and_nonsingular(start):
    oc, _, _, J = start
    tr = oc.tr
    eq = np.asarray(oc.lbg) == np.asarray(oc.ubg)
    free = np.asarray(oc.lbx) != np.asarray(oc.ubx)
    state = np.zeros((tr.N + 1, tr.nw), dtype=bool)
    for kind in ("d", "sec", "vcc"):
        state[:, tr.layout[kind]] = True
    cols = state.ravel() & free
    block = J[eq][:, cols]
    assert block.shape[0] == block.shape[1]
    s = np.linalg.svd(block, compute_uv=False)
    assert s[-1] > 1e-9 * s[0]
    # the activations are the remaining freedom: the whole equality Jacobian has full rank
    assert np.linalg.matrix_rank(J[eq][:, free]) == int(eq.sum())


def test_del_rows_scale_with_mass_over_h_squared(start, finger):
    oc, x0, par, J = start
    tr = oc.tr
    block = next(b for b in tr.blocks if b.name == "del")
    refs = np.asarray(par[:-1]).reshape(tr.nq, tr.N + 1, order="F")
    W = np.asarray(x0).reshape(tr.nw, tr.N + 1, order="F")
    integrate = tr.sym.integrate
    data = finger.pin.createData()
    for n in (1, tr.N // 2, tr.N - 1):  # DEL at node n: rows of the stencil n-1, n, n+1
        rows = block.row0 + (n - 1) * tr.nv + np.arange(tr.nv)
        cols = (n + 1) * tr.nw + np.arange(tr.nv)
        q = np.asarray(ca.DM(integrate(ca.DM(refs[:, n]), ca.DM(W[:tr.nv, n])))).ravel()
        mass = pin.crba(finger.pin, data, q)
        mass = np.triu(mass) + np.triu(mass, 1).T
        expected = -mass / (tr.h ** 2 * tr.tau_scale)
        got = J[np.ix_(rows, cols)]
        assert np.linalg.norm(got - expected) < 0.02 * np.linalg.norm(expected)
