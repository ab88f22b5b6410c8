"""The grasp of the paper (section 6): :func:`grasp_problem` and :func:`solve_grasp`.

The grasp is stated once, in the bundled problem file ``models/problems/grasp.toml``: the
bundled finger, driven by its three muscles, curls its fingertip into a target box in
0.05 s at the least muscle effort. :func:`grasp_problem` loads that file and applies the
short-form overrides it is given (``grasp_problem(nodes=51, rest_to_rest=True)``), so
everything not named is the file's; the result is a plain :class:`~.problem.Problem`,
which :class:`~.dmocc.DMOCC`, :func:`~.dmocc.solve_problem` and
:func:`~musclefinger.runs.run_problem` take as they take any other.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace
from typing import Any

from ..errors import OCPError, closest
from .dmocc import solve_problem
from .objectives import get_objective
from .problem import (
    FinalRest,
    FrameTarget,
    Guess,
    Horizon,
    JointBounds,
    Problem,
)
from .problem_file import load_problem
from .solution import Solution
from .validation import check_bool

__all__ = ["grasp_problem", "solve_grasp", "GRASP_OVERRIDES"]

#: The overrides :func:`grasp_problem` takes, and the part of the problem each sets.
GRASP_OVERRIDES: dict[str, str] = {
    "nodes": "horizon.nodes", "dt_s": "horizon.dt_s",
    "target_box_m": "target (the fingertip's x and z box)",
    "objective": "objective (the main term, weight 1)",
    "activation_regularization": "objective.activations",
    "rest_to_rest": "final (rest)", "joint_bounds": "joint_bounds",
    "smooth": "muscle.smooth", "activation_rate_limit": "muscle.rate_limit",
    "muscle_rule": "muscle.rule", "max_shortening": "muscle.max_shortening",
    "activation_dynamics": "muscle.activation_dynamics",
    "activation_rule": "muscle.activation_rule", "elastic": "muscle.elastic",
    "muscle_model": "muscle.model",
    "guess": "guess.kind", "guess_activation": "guess.activation", "guess_fit": "guess.fit",
    "passive": "passive", "momenta": "transcription.momenta",
    "max_iter": "solver.max_iter", "tol": "solver.tol", "print_level": "solver.print_level",
    "hessian": "solver.hessian", "objective_scaling": "solver.objective_scaling",
    "objective_scaling_target": "solver.objective_scaling_target",
    "compile": "solver.compile", "ipopt_options": "solver.ipopt",
}

_MUSCLE = {"smooth": "smooth", "activation_rate_limit": "rate_limit", "muscle_rule": "rule",
           "max_shortening": "max_shortening", "activation_dynamics": "activation_dynamics",
           "activation_rule": "activation_rule", "elastic": "elastic",
           "muscle_model": "model"}
_SOLVER = {"max_iter": "max_iter", "tol": "tol", "print_level": "print_level",
           "hessian": "hessian", "objective_scaling": "objective_scaling",
           "objective_scaling_target": "objective_scaling_target", "compile": "compile"}


def grasp_problem(**overrides: Any) -> Problem:
    """The grasp: the bundled ``grasp.toml`` with ``overrides`` applied.

    Without overrides this is ``load_problem("grasp")``; each override changes only the
    part of the problem it names (:data:`GRASP_OVERRIDES`), and an unknown name is an
    :class:`~musclefinger.errors.OCPError` with a suggestion. With overrides the problem
    has no ``source`` (it is no longer the file's: paths in the overrides are taken as
    given, and errors name no file).

    Parameters
    ----------
    **overrides:
        Any of the names below (the keys of :data:`GRASP_OVERRIDES`).

    Other Parameters
    ----------------
    nodes, dt_s:
        Time nodes and step [s]; the horizon is ``(nodes - 1) dt_s``.
    target_box_m:
        (x_min, x_max, z_min, z_max) of the fingertip at the final node [m].
    objective:
        A registered objective's name (:func:`~.objectives.register_objective`: a Python
        objective is registered by its user, not here), weighted 1 in place of the file's
        main term (``forces``).
    activation_regularization:
        Weight of the ``activations`` term beside the objective (each term normalised by
        its nominal scale, see :mod:`.objectives`): 1e-2 makes a fully active muscle cost
        1 % of a muscle pulling with F_im. Eq. (24) alone leaves activations undetermined
        where they hardly change the forces; 0 gives the bare objective.
    rest_to_rest:
        Also require zero discrete momentum at the final node.
    joint_bounds:
        ``"model"`` (the URDF ranges), a mapping ``joint -> (lo, hi)`` [rad], or None.
    smooth, activation_rate_limit, muscle_rule, max_shortening:
        :class:`~.problem.MuscleOptions`: the C2 Hill curves (IPOPT's exact Hessian needs
        them); ``|A(n+1) - A(n)| <= h / tau`` per muscle (eq. 14's fastest rise); the CC
        state between nodes, ``backward_euler`` or the paper's ``trapezoid`` (eq. 22); the
        bound on CC shortening velocities (None: unbounded).
    activation_dynamics, activation_rule:
        :class:`~.problem.MuscleOptions`: the excitations as the controls, the activations
        following them by first-order dynamics (off in the file), and the rule of their
        step (``backward_euler`` or ``trapezoid``).
    elastic:
        :class:`~.problem.MuscleOptions`: ``"forcing"`` (the paper's, the file's) or
        ``"potential"`` (the SEC and PEC as springs in the discrete Lagrangian).
    guess, guess_activation:
        ``"forward"`` or a previous ``solution.npz``; the forward guess's constant
        activations, or with ``guess_fit`` where its search starts (the file's: the
        paper's, flexors fully on and the extensor at A0).
    guess_fit:
        Search the forward guess's constant activations for the run that best meets the
        target and the joint bounds (:attr:`~.problem.Guess.fit`; the file's). False keeps
        ``guess_activation`` as it is: the paper's guess, which overshoots the box and drives
        the DIP past its bound. Applies to a forward guess only (a ``solution.npz`` guess
        is taken as it is).
    passive:
        Passive joint properties (:attr:`~.problem.Problem.passive`): None (the file's,
        the paper's finger without them) or e.g. ``"finger"`` (``finger_passive.toml``).
    momenta:
        The discrete momenta as variables: ``True``, ``False`` or ``"auto"`` (the file's:
        above 501 nodes; :class:`~.problem.TranscriptionOptions`).
    max_iter, tol, print_level, hessian, compile, ipopt_options:
        Solver settings (:class:`~.problem.SolverOptions`; ``ipopt_options`` its ``ipopt``).
    objective_scaling, objective_scaling_target:
        IPOPT's objective scaling (:class:`~.problem.SolverOptions`): the file scales it to
        magnitude 2 at the guess (``"guess"``, 2.0). The grasp's weighted objective is of
        order 1e-3, far below the barrier terms of the first barrier problems. With the
        fitted guess and this scaling the benchmark battery's finger problems take fewest
        iterations of the settings measured (``docs/bench/ocp.json``; targets 1, 1.5, 3
        and 10 in ``b7b5705:docs/bench/ocp_target_*.json``; scaled without the fit, the weighted
        objective ended in a false infeasibility, ``304eb60:docs/bench/ocp_scaled.json``). 1.0
        leaves the objective as it is (with ``guess_fit=False``: the defaults before the
        fit, ``34f7ecb:docs/bench/ocp_paper_guess.json``).
    """
    for k in overrides:
        if k not in GRASP_OVERRIDES:
            hint = closest(k, GRASP_OVERRIDES)
            raise OCPError("is not an override of the grasp", field=k, value=overrides[k],
                           valid=", ".join(GRASP_OVERRIDES),
                           hint=f"did you mean {hint!r}?" if hint else None)
    p = load_problem("grasp")
    if not overrides:
        return p
    o = overrides
    changes: dict[str, Any] = {}
    if "nodes" in o or "dt_s" in o:
        changes["horizon"] = Horizon(o.get("nodes", p.horizon.nodes),
                                     o.get("dt_s", p.horizon.dt_s))
    terms = list(p.terms)
    if "target_box_m" in o:
        terms = [t for t in terms if not isinstance(t, FrameTarget)] + [_box(o["target_box_m"])]
    if "rest_to_rest" in o:
        terms = [t for t in terms if not isinstance(t, FinalRest)]
        if o["rest_to_rest"]:
            terms.append(FinalRest())
    if "joint_bounds" in o:
        terms = [t for t in terms if not isinstance(t, JointBounds)]
        jb = o["joint_bounds"]
        if isinstance(jb, str) and jb == "model":
            terms.append(JointBounds("model"))
        elif isinstance(jb, Mapping):
            terms.append(JointBounds(None, dict(jb)))
        elif jb is not None:
            raise OCPError("joint_bounds must be 'model', a mapping or None",
                           field="joint_bounds", value=jb, valid="'model', a mapping, None")
    if terms != list(p.terms):
        changes["terms"] = tuple(terms)  # Problem orders the terms by kind
    if "objective" in o or "activation_regularization" in o:
        changes["objective"] = _weights(p, o)
    muscle = {v: o[k] for k, v in _MUSCLE.items() if k in o}
    if muscle:
        changes["muscle"] = replace(p.muscle, **muscle)
    if "momenta" in o:
        changes["transcription"] = replace(p.transcription, momenta=o["momenta"])
    if {"guess", "guess_activation", "guess_fit"} & o.keys():
        kind = str(o.get("guess", p.guess.kind))
        fit = check_bool(o.get("guess_fit", p.guess.fit), "guess_fit") and kind == "forward"
        changes["guess"] = Guess(kind=kind, activation=o.get("guess_activation",
                                                             p.guess.activation),
                                 torque=p.guess.torque, fit=fit)
    solver = {v: o[k] for k, v in _SOLVER.items() if k in o}
    if "ipopt_options" in o:
        solver["ipopt"] = dict(o["ipopt_options"])
    if solver:
        changes["solver"] = replace(p.solver, **solver)
    if "passive" in o:
        changes["passive"] = o["passive"]
    # no longer the file's problem: paths in the overrides are the caller's, and errors
    # in them name no file (as for any Problem built in Python)
    return p.replace(source=None, **changes)


def _box(box: Any) -> FrameTarget:
    """The fingertip's target from (x_min, x_max, z_min, z_max) [m]."""
    if isinstance(box, (str, bytes)) or not hasattr(box, "__len__") or len(box) != 4:
        raise OCPError("the target box needs four numbers", field="target",
                       value=box, valid="XMIN XMAX ZMIN ZMAX in metres")
    target = FrameTarget.box("fingertip", {"x": (box[0], box[1]), "z": (box[2], box[3])})
    if target.lower_m[0] >= target.upper_m[0] or target.lower_m[1] >= target.upper_m[1]:
        raise OCPError("the target box is empty", field="target", value=tuple(box),
                       valid="XMIN < XMAX and ZMIN < ZMAX")
    return target


def _weights(p: Problem, o: Mapping[str, Any]) -> dict[str, float]:
    """The objective's weights: ``objective`` weighted 1, ``activations`` weighted
    ``activation_regularization`` beside it (each as the file's unless overridden)."""
    main = [k for k in p.objective if k != "activations"]
    obj = o.get("objective", main[0] if main else "activations")
    if not isinstance(obj, str):
        raise OCPError("names a registered objective", field="objective",
                       value=type(obj).__name__,
                       valid="a name given to register_objective (register it first)")
    get_objective(obj)  # unknown names fail with a suggestion
    reg = o.get("activation_regularization", p.objective.get("activations", 0.0)
                if main else 0.0)
    if isinstance(reg, bool) or not isinstance(reg, (int, float)) or not math.isfinite(reg) \
            or reg < 0:
        raise OCPError("must be a finite number >= 0", field="activation_regularization",
                       value=reg, valid=">= 0")
    weights = {obj: 1.0}
    if reg > 0 and obj != "activations":
        weights["activations"] = float(reg)
    return weights


def solve_grasp(problem: Problem | None = None, *, model=None, muscles=None) -> Solution:
    """Build, solve and verify the grasp (default :func:`grasp_problem`), as
    :func:`~.dmocc.solve_problem` (its model and muscles loaded unless given)."""
    return solve_problem(grasp_problem() if problem is None else problem, model=model,
                         muscles=muscles)
