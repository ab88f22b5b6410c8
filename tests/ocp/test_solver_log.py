"""IPOPT's log as the solver driver reads it: restoration and inertia-corrected iterations.

The truths are mathematical: on a convex quadratic IPOPT never needs to regularise the
Hessian; at a point where the objective's second derivative is negative (and nothing
constrains the step) the KKT matrix has the wrong inertia, so IPOPT must; an infeasible
equality drives IPOPT into its restoration phase.
"""

from __future__ import annotations

import os
import tempfile

import casadi as ca
import pytest

from musclefinger.ocp.solver import log_counts


def _ipopt_log(f, g=None, x0=0.01):
    x = ca.SX.sym("x")
    nlp = {"x": x, "f": f(x)}
    if g is not None:
        nlp["g"] = g(x)
    fd, log = tempfile.mkstemp(suffix=".log")
    os.close(fd)
    try:
        solver = ca.nlpsol("s", "ipopt", nlp, {
            "ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
            "ipopt.output_file": log, "ipopt.file_print_level": 5})
        solver(x0=x0, **({"lbg": 0.0, "ubg": 0.0} if g is not None else {}))
        with open(log, encoding="utf-8") as fh:
            return solver.stats(), fh.read()
    finally:
        os.unlink(log)


def test_convex_quadratic_needs_no_correction():
    stats, text = _ipopt_log(lambda x: (x - 1) ** 2)
    assert stats["return_status"] == "Solve_Succeeded"
    assert log_counts(text) == (0, 0)


def test_negative_curvature_is_corrected():
    # (x^2 - 1)^2 has f'' = 12 x^2 - 4 < 0 at x = 0.01: the first KKT matrix has the
    # wrong inertia, so at least the first iteration is corrected; near x = 1 (f'' = 8)
    # the last ones are not
    stats, text = _ipopt_log(lambda x: (x ** 2 - 1) ** 2)
    assert stats["return_status"] == "Solve_Succeeded"
    resto, corrected = log_counts(text)
    assert resto == 0
    assert 1 <= corrected < stats["iter_count"]


def test_info_string_changes_no_count():
    # IPOPT appends an info string to each iteration line when asked; the counts stay
    plain = _ipopt_log(lambda x: (x ** 2 - 1) ** 2)[1]
    x = ca.SX.sym("x")
    fd, log = tempfile.mkstemp(suffix=".log")
    os.close(fd)
    try:
        ca.nlpsol("s", "ipopt", {"x": x, "f": (x ** 2 - 1) ** 2}, {
            "ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
            "ipopt.output_file": log, "ipopt.file_print_level": 5,
            "ipopt.print_info_string": "yes"})(x0=0.01)
        with open(log, encoding="utf-8") as fh:
            tagged = fh.read()
    finally:
        os.unlink(log)
    assert log_counts(tagged) == log_counts(plain)


def test_infeasible_equality_enters_restoration():
    stats, text = _ipopt_log(lambda x: x ** 2, lambda x: x ** 2 + 1.0, x0=0.5)
    assert stats["return_status"] == "Infeasible_Problem_Detected"
    resto, _ = log_counts(text)
    assert 1 <= resto <= stats["iter_count"]


@pytest.mark.parametrize("line, expected", [
    ("   0  2.09e-02 2.05e+00 6.12e-04  -3.0 0.00e+00    -  0.00e+00 0.00e+00   0", (0, 0)),
    ("  17  1.1e-02 1.65e-01 1.71e+03  -3.0 7.58e-01   1.7 3.26e-01 3.29e-01h  1", (0, 1)),
    ("  23r 2.9e+00 1.0e+00 9.9e+02  -0.3 0.00e+00  20.0 0.00e+00 0.00e+00R  1", (1, 1)),
    # with IPOPT's info string (print_info_string = yes)
    ("   1  1.1e-02 1.65e-01 1.71e+03  -3.0 7.58e-01   1.7 3.26e-01 3.29e-01h  1 Nhj", (0, 1)),
    ("   4r 1.1e-02 1.65e-01 1.71e+03  -3.0 7.58e-01    -  3.26e-01 3.29e-01h  1 q", (1, 0)),
])
def test_iteration_lines(line, expected):
    assert log_counts("header\n" + line + "\n") == expected
