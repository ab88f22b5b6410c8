"""The start-sensitivity benchmark (scripts/bench/bench_sensitivity.py), run small.

Truths: IPOPT is deterministic, so a perturbation of size zero reproduces the
unperturbed solve's iterations exactly; a perturbation stays within the variable bounds
and within its relative size of the start; the summary counts what the records say.
"""

from __future__ import annotations

import numpy as np
import pytest
from scripts_loader import load_script


@pytest.fixture(scope="module")
def sens():
    return load_script("bench/bench_sensitivity")


def test_perturbation_is_seeded_relative_and_within_bounds(sens):
    x0 = np.array([0.0, 1.0, -2.0, 0.5, 1.0])
    lb = np.array([-1.0, 1.0, -3.0, 0.0, 0.0])
    ub = np.array([1.0, 2.0, 3.0, 1.0, 1.0])
    a = sens.perturbed(x0, lb, ub, 1e-3, seed=7)
    assert np.array_equal(a, sens.perturbed(x0, lb, ub, 1e-3, seed=7))
    assert not np.array_equal(a, sens.perturbed(x0, lb, ub, 1e-3, seed=8))
    assert np.all(a >= lb) and np.all(a <= ub)
    assert a[0] == 0.0  # relative: a zero entry stays zero
    assert np.all(np.abs(a - x0) <= 6e-3 * np.abs(x0))  # 6 sigma of a 1e-3 normal
    assert np.array_equal(sens.perturbed(x0, lb, ub, 0.0, seed=3), x0)


def test_zero_perturbation_reproduces_the_solve(sens):
    problem = sens.bench_ocp.grasp(26)
    row = sens.run(problem, seeds=[0], eps=0.0, compile=False)
    its = {s["iterations"] for s in row["starts"]}
    assert len(its) == 1, row["starts"]  # IPOPT is deterministic
    assert all(s["start_change_max"] == 0.0 for s in row["starts"])
    assert all(s["status"] == "Solve_Succeeded" for s in row["starts"])
    assert row["objective_spread_rel"] == 0.0  # the same solve twice
    small = sens.run(problem, seeds=[0], eps=1e-12, compile=False)
    assert 0.0 < small["starts"][1]["start_change_max"] <= 1e-10
    s = sens.summary([row, small])
    assert s["problems"] == 2 and s["starts"] == 4
    assert s["within_target_unperturbed"] == sum(sens.within_target(r["starts"][0])
                                                 for r in (row, small))
