"""Optimal control (DMOCC), from problem declaration to verified results.

Declare (:mod:`.problem`, :mod:`.problem_file`, :mod:`.objectives`), transcribe
(:mod:`.transcription`, :mod:`.assembly`, :mod:`.compile`), solve (:mod:`.solver`),
verify (:mod:`.verify`); :mod:`.dmocc` ties them together from an initial guess
(:mod:`.guess`) into a :class:`~.solution.Solution`, and :mod:`.grasp` makes the paper's
grasp from its bundled file with overrides; :mod:`.spiral` analyses fingertip paths
against logarithmic spirals.
"""

from .dmocc import DMOCC, load_problem_models, solve_problem
from .grasp import grasp_problem, solve_grasp
from .objectives import (
    Node,
    Objective,
    Scales,
    get_objective,
    objective_names,
    register_objective,
    weighted,
)
from .problem import (
    AUTO_MOMENTA_NODES,
    ContactHold,
    FinalConfiguration,
    FinalRest,
    FramePathBounds,
    FrameTarget,
    Guess,
    Horizon,
    JointBounds,
    MuscleOptions,
    Problem,
    SolverOptions,
    Start,
    TorqueActuator,
    TranscriptionOptions,
)
from .problem_file import bundled_problems, dump_problem, load_problem, loads_problem
from .solution import Solution
from .solver import SolveReport
from .spiral import Spiral, fit_spiral, spiral_through_endpoints
from .verify import Verification

__all__ = [
    "DMOCC", "grasp_problem", "Solution",
    "load_problem_models", "solve_grasp", "solve_problem", "Node", "Objective", "Scales",
    "get_objective", "objective_names", "register_objective", "weighted",
    "FinalConfiguration", "FinalRest", "FramePathBounds", "ContactHold", "FrameTarget",
    "Guess", "Horizon",
    "JointBounds", "MuscleOptions", "Problem", "SolverOptions", "Start", "TorqueActuator",
    "TranscriptionOptions", "AUTO_MOMENTA_NODES",
    "bundled_problems", "dump_problem", "load_problem", "loads_problem", "SolveReport",
    "Spiral", "fit_spiral", "spiral_through_endpoints", "Verification",
]
