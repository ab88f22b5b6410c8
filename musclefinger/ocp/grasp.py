"""The grasp of the paper (section 6) in short form: :class:`GraspProblem`, :func:`solve_grasp`.

:class:`GraspProblem` states the bundled finger's grasp by a few fields and stands for a
general :class:`~.problem.Problem` (:meth:`GraspProblem.to_problem`), which
:class:`~.dmocc.DMOCC` builds and solves.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from ..errors import OCPError
from .dmocc import DMOCC
from .objectives import Objective, get_objective, register_objective
from .problem import (
    FinalRest,
    FrameTarget,
    Guess,
    Horizon,
    JointBounds,
    MuscleOptions,
    Problem,
    SolverOptions,
    TranscriptionOptions,
    _bool,
)
from .solution import Solution

__all__ = ["GraspProblem", "solve_grasp", "DEFAULT_TARGET_BOX_M", "PAPER_GUESS_ACTIVATION"]

#: Default target for the fingertip at the final node, (x_min, x_max, z_min, z_max) [m]:
#: 6 mm squares below and in front of the straight fingertip (0.0946, 0, 0), reached by
#: flexing all three joints within the default 0.05 s. The horizon matters: the CC shortens
#: at most at |v_max| = 0.18 m/s, about 9 mm of tendon excursion in 0.05 s, which with the
#: flexors' moment arms (26 mm/rad for MFDP over three joints) bounds how far the finger
#: can curl in that time; the paper's forward experiment (flexors fully on) ends near
#: (0.068, -0.045) m.
DEFAULT_TARGET_BOX_M = (0.070, 0.076, -0.046, -0.040)

#: The paper's guess on the bundled finger (MFDP, MFDS, MED): flexors fully activated, the
#: extensor at A0 (section 5).
PAPER_GUESS_ACTIVATION = (1.0, 1.0, 0.01)


@dataclass(frozen=True)
class GraspProblem:
    """The grasp of the paper in short form (see :meth:`to_problem`).

    Attributes
    ----------
    nodes, dt_s:
        Time nodes and step [s]; the horizon is ``(nodes - 1) dt_s``.
    target_box_m:
        (x_min, x_max, z_min, z_max) of the fingertip at the final node [m].
    objective:
        A registered objective name or an :class:`Objective`.
    rest_to_rest:
        Also require zero discrete momentum at the final node.
    activation_rate_limit:
        ``|A(n+1) - A(n)| <= h / tau`` per muscle (eq. 14's fastest rise).
    activation_regularization:
        Weight of the ``activations`` term beside the objective (each term normalised by
        its nominal scale, see :mod:`.objectives`): 1e-2 makes a fully active muscle cost
        1 % of a muscle pulling with F_im. Eq. (24) alone leaves activations undetermined
        where they hardly change the forces; 0 gives the bare objective.
    joint_bounds:
        ``"model"`` (the URDF ranges), a mapping ``joint -> (lo, hi)`` [rad], or None.
    smooth:
        The C2 Hill curves (IPOPT's exact Hessian needs them).
    muscle_rule:
        The CC state between nodes (:class:`~.problem.MuscleOptions`): ``backward_euler``
        (default) or the paper's ``trapezoid`` (eq. 22).
    guess, guess_activation:
        ``"forward"`` or a previous ``solution.npz``; the forward guess's constant
        activations, or with ``guess_fit`` where its search starts (default: the paper's,
        flexors fully on and the extensor at A0).
    guess_fit:
        Search the forward guess's constant activations for the run that best meets the
        target and the joint bounds (:attr:`~.problem.Guess.fit`; the default). False keeps
        ``guess_activation`` as it is: the paper's guess, which overshoots the box and drives
        the DIP past its bound. Applies to a forward guess only (a ``solution.npz`` guess
        is taken as it is).
    passive:
        Passive joint properties (:attr:`~.problem.Problem.passive`): None (the default,
        the paper's finger without them) or e.g. ``"finger"`` (``finger_passive.toml``).
    max_shortening:
        :attr:`~.problem.MuscleOptions.max_shortening` (None: CC velocities unbounded).
    momenta:
        The discrete momenta as variables: ``True``, ``False`` or ``"auto"`` (the default:
        above 501 nodes; :class:`~.problem.TranscriptionOptions`).
    max_iter, tol, print_level, hessian, compile, ipopt_options:
        Solver settings (:class:`~.problem.SolverOptions`).
    objective_scaling, objective_scaling_target:
        IPOPT's objective scaling (:class:`~.problem.SolverOptions`): by default scaled to
        magnitude 2 at the guess (``"guess"``, 2.0). The grasp's weighted objective is of
        order 1e-3, far below the barrier terms of the first barrier problems. With the
        fitted guess and this scaling the benchmark battery's finger problems take fewest
        iterations of the settings measured (``docs/bench/ocp.json``; targets 1, 1.5, 3
        and 10 in ``docs/bench/ocp_target_*.json``; scaled without the fit, the weighted
        objective ended in a false infeasibility, ``docs/bench/ocp_scaled.json``). 1.0
        leaves the objective as it is (with ``guess_fit=False``: the defaults before the
        fit, ``docs/bench/ocp_paper_guess.json``).
    """

    nodes: int = 101
    dt_s: float = 5e-4
    target_box_m: tuple[float, float, float, float] = DEFAULT_TARGET_BOX_M
    objective: str | Objective = "forces"
    rest_to_rest: bool = False
    activation_rate_limit: bool = True
    activation_regularization: float = 1e-2
    joint_bounds: str | Mapping[str, tuple[float, float]] | None = "model"
    smooth: bool = True
    muscle_rule: str = "backward_euler"
    guess: str | Path = "forward"
    guess_activation: tuple[float, ...] | None = PAPER_GUESS_ACTIVATION
    guess_fit: bool = True
    passive: str | None = None
    max_shortening: float | None = None
    momenta: bool | str = "auto"
    max_iter: int = 1000
    tol: float = 1e-9
    print_level: int = 0
    hessian: str = "exact"
    objective_scaling: float | str = "guess"
    objective_scaling_target: float = 2.0
    compile: bool | str = "auto"
    ipopt_options: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        box = self.target_box_m
        if isinstance(box, (str, bytes)) or not hasattr(box, "__len__") or len(box) != 4:
            raise OCPError("the target box needs four numbers", field="target",
                           value=box, valid="XMIN XMAX ZMIN ZMAX in metres")
        self.to_problem()  # every field validated once, here

    @property
    def horizon_s(self) -> float:
        """Duration T = (nodes - 1) h [s]."""
        return (self.nodes - 1) * self.dt_s

    def to_problem(self) -> Problem:
        """The general :class:`Problem` this short form stands for."""
        b = self.target_box_m
        target = FrameTarget.box("fingertip", {"x": (b[0], b[1]), "z": (b[2], b[3])})
        if target.lower_m[0] >= target.upper_m[0] or target.lower_m[1] >= target.upper_m[1]:
            raise OCPError("the target box is empty", field="target", value=tuple(b),
                           valid="XMIN < XMAX and ZMIN < ZMAX")
        terms: list = [target]
        if self.rest_to_rest:
            terms.append(FinalRest())
        jb = self.joint_bounds
        if jb == "model":
            terms.append(JointBounds("model"))
        elif isinstance(jb, Mapping):
            terms.append(JointBounds(None, dict(jb)))
        elif jb is not None:
            raise OCPError("joint_bounds must be 'model', a mapping or None",
                           field="joint_bounds", value=jb, valid="'model', a mapping, None")
        obj = self.objective
        if isinstance(obj, Objective):
            register_objective(obj.name, obj.integrand, obj.description, replace=True,
                               scale=obj.scale)
            obj = obj.name
        get_objective(obj)
        reg = self.activation_regularization
        if isinstance(reg, bool) or not isinstance(reg, (int, float)) or not math.isfinite(reg) \
                or reg < 0:
            raise OCPError("must be a finite number >= 0", field="activation_regularization",
                           value=reg, valid=">= 0")
        weights = {obj: 1.0}
        if reg > 0 and obj != "activations":
            weights["activations"] = float(reg)
        return Problem(
            model="finger", muscles="finger", passive=self.passive,
            horizon=Horizon(self.nodes, self.dt_s), terms=tuple(terms), objective=weights,
            muscle=MuscleOptions(smooth=self.smooth, rate_limit=self.activation_rate_limit,
                                 rule=self.muscle_rule, max_shortening=self.max_shortening),
            transcription=TranscriptionOptions(momenta=self.momenta),
            guess=Guess(kind=str(self.guess), activation=self.guess_activation,
                        fit=_bool(self.guess_fit, "guess_fit")
                        and str(self.guess) == "forward"),
            solver=SolverOptions(max_iter=self.max_iter, tol=self.tol,
                                 print_level=self.print_level, hessian=self.hessian,
                                 objective_scaling=self.objective_scaling,
                                 objective_scaling_target=self.objective_scaling_target,
                                 compile=self.compile, ipopt=dict(self.ipopt_options)),
            name="grasp")


def solve_grasp(model, muscles, problem: GraspProblem | None = None,
                **changes: Any) -> Solution:
    """Build and solve the grasp (``changes`` override ``problem``'s fields)."""
    problem = problem or GraspProblem()
    if changes:
        problem = replace(problem, **changes)
    return DMOCC(model, muscles, problem).solve()
