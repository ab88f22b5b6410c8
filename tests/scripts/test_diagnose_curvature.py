"""The reduced-Hessian diagnosis script, run small (the grasp at 11 nodes).

Independent truths: the null-space basis annihilates the equality rows' Jacobian; at a
point where IPOPT stopped with ``Solve_Succeeded`` the barrier Lagrangian's Hessian is
positive definite on that null space (the second-order condition IPOPT's last, uncorrected
factorisation certified); on the central path the barrier parameter at the solution is
IPOPT's final one, of the order of its tolerance; eigenvector shares sum to one.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from scripts_loader import load_script

#: compiles the grasp's stage functions unless tests/ocp/test_ocp.py's cli_grasp tests ran
pytestmark = pytest.mark.slow


def test_diagnosis_small(tmp_path):
    diag = load_script("diagnose_curvature")
    out = diag.main(["--nodes", "11", "--iterations", "3", "--out", str(tmp_path / "d.json")])
    assert json.loads((tmp_path / "d.json").read_text()) == out
    assert out["status"] == "Solve_Succeeded"
    assert 0 <= out["inertia_corrections"] <= out["iterations"]
    for it in out["iterates"] + [out["solution"]]:
        assert it["null_space_residual"] < 1e-10
        assert it["null_space_dimension"] > 0
        assert it["equality_rank"] == it["equality_rows"]
    sol = out["solution"]
    assert sol["negative_eigenvalues"] == 0
    assert sol["reduced_eigenvalue_min"] > 0
    assert sol["barrier_parameter_estimate"] < 1e-8
    assert [it["iteration"] for it in out["iterates"]] == [3]
    for desc in out["iterates"][0]["most_negative"]:
        assert desc["eigenvalue"] < 0
        assert np.isclose(sum(desc["share_by_kind"].values()), 1.0)
    branch = out["regularised_branch"]
    assert set(branch) == {"MFDP", "MFDS", "MED"}
    for rec in branch.values():  # nodes after the first, each once
        nodes = rec["regularised_nodes"]
        assert nodes == sorted(set(nodes)) and all(1 <= n <= 10 for n in nodes)
