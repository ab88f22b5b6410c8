"""musclefinger: structure-preserving simulation and optimal control of muscle-driven movement.

The data flow runs one way: :mod:`.model` (URDF -> Pinocchio, ball-joint fusion) ->
:mod:`.symbolic` (CasADi mirror) -> :mod:`.muscles` (paths, Hill [CC] model, muscle files)
-> :mod:`.dynamics` (discrete mechanics, variational and classic integrators, balances) ->
:mod:`.ocp` (DMOCC grasp) -> :mod:`.results` -> :mod:`.plots` / :mod:`.viewer` / :mod:`.cli`.
"""

from . import checks, errors
from .dynamics import (
    ActivationSchedule,
    DiscreteMechanics,
    JointTorqueSchedule,
    Trajectory,
    VariationalIntegrator,
    balance,
    generalized_force_scale,
    simulate_classic,
    simulate_variational,
)
from .errors import ConvergenceError
from .model import FusedBallJoint, Model, load_model
from .muscles import HillParameters, Muscle, MuscleSet, PathPoint, WrapCylinder, load_muscles
from .ocp import DMOCC, GraspProblem, GraspSolution, run_grasp, solve_grasp
from .symbolic import SymbolicModel

__version__ = "0.1.0"

__all__ = [
    "errors", "Model", "FusedBallJoint", "load_model", "SymbolicModel", "HillParameters",
    "Muscle", "MuscleSet", "PathPoint", "WrapCylinder", "load_muscles", "ActivationSchedule",
    "DiscreteMechanics", "Trajectory", "VariationalIntegrator", "balance", "simulate_classic",
    "simulate_variational", "DMOCC", "GraspProblem", "GraspSolution", "run_grasp",
    "solve_grasp", "__version__", "checks", "JointTorqueSchedule", "generalized_force_scale",
    "ConvergenceError",
]
