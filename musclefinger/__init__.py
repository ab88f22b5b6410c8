"""musclefinger: structure-preserving simulation and optimal control of muscle-driven movement.

The data flow runs one way: :mod:`.model` (URDF -> Pinocchio, ball-joint fusion) ->
:mod:`.symbolic` (CasADi mirror) -> :mod:`.muscles` (paths, Hill [CC] model, muscle files)
-> :mod:`.dynamics` (discrete mechanics, variational and classic integrators, balances) ->
:mod:`.ocp` (DMOCC problems) -> :mod:`.results` -> :mod:`.viz` (viewer, plots) / :mod:`.cli`.
"""

from . import errors
from .dynamics import (
    ActivationSchedule,
    DiscreteMechanics,
    Trajectory,
    VariationalIntegrator,
    balance,
    simulate_classic,
    simulate_variational,
)
from .model import FusedBallJoint, Model, load_model
from .muscles import HillParameters, Muscle, MuscleSet, PathPoint, WrapCylinder, load_muscles
from .ocp import (
    DMOCC,
    FinalConfiguration,
    FinalRest,
    FramePathBounds,
    FrameTarget,
    GraspProblem,
    GraspSolution,
    Guess,
    Horizon,
    JointBounds,
    MuscleOptions,
    Problem,
    Solution,
    SolverOptions,
    Start,
    TorqueActuator,
    load_problem,
    run_grasp,
    run_problem,
    solve_grasp,
    solve_problem,
)
from .symbolic import SymbolicModel

__version__ = "0.1.0"

__all__ = [
    "errors", "Model", "FusedBallJoint", "load_model", "SymbolicModel", "HillParameters",
    "Muscle", "MuscleSet", "PathPoint", "WrapCylinder", "load_muscles", "ActivationSchedule",
    "DiscreteMechanics", "Trajectory", "VariationalIntegrator", "balance", "simulate_classic",
    "simulate_variational", "DMOCC", "GraspProblem", "GraspSolution", "run_grasp",
    "solve_grasp", "Problem", "Horizon", "Start", "TorqueActuator", "FrameTarget",
    "FinalConfiguration", "FinalRest", "JointBounds", "FramePathBounds", "MuscleOptions",
    "Guess", "SolverOptions", "Solution", "load_problem", "solve_problem", "run_problem",
    "__version__",
]
