"""musclefinger: structure-preserving simulation and optimal control of muscle-driven movement.

The data flow runs one way: :mod:`.model` (URDF -> Pinocchio, ball-joint fusion) ->
:mod:`.symbolic` (CasADi mirror) -> :mod:`.muscles` (paths, Hill [CC] model, muscle files)
-> :mod:`.dynamics` (discrete mechanics, variational and classic integrators, balances) ->
:mod:`.ocp` (DMOCC grasp) -> :mod:`.results` -> :mod:`.plots` / :mod:`.viewer` / :mod:`.cli`.
"""

import warnings as _warnings

from . import checks, errors

# before anything imports Pinocchio's or CasADi's API: a version known not to work is a
# clear MissingDependencyError here, not an AttributeError deep inside (E402 below)
for _note in checks.check_dependency_versions():
    _warnings.warn(_note, RuntimeWarning, stacklevel=2)
from .dynamics import (  # noqa: E402
    ActivationSchedule,
    DiscreteMechanics,
    ExternalWrenchSchedule,
    JointTorqueSchedule,
    Trajectory,
    VariationalIntegrator,
    balance,
    generalized_force_scale,
    simulate_classic,
    simulate_variational,
)
from .errors import ConvergenceError  # noqa: E402
from .model import FusedBallJoint, Model, load_model  # noqa: E402
from .muscles import HillParameters, Muscle, MuscleSet, PathPoint, WrapCylinder, load_muscles  # noqa: E402
from .ocp import DMOCC, GraspProblem, GraspSolution, run_grasp, solve_grasp  # noqa: E402
from .symbolic import SymbolicModel  # noqa: E402

__version__ = "0.1.0"

__all__ = [
    "errors", "Model", "FusedBallJoint", "load_model", "SymbolicModel", "HillParameters",
    "Muscle", "MuscleSet", "PathPoint", "WrapCylinder", "load_muscles", "ActivationSchedule",
    "DiscreteMechanics", "Trajectory", "VariationalIntegrator", "balance", "simulate_classic",
    "simulate_variational", "DMOCC", "GraspProblem", "GraspSolution", "run_grasp",
    "solve_grasp", "__version__", "checks", "JointTorqueSchedule", "generalized_force_scale",
    "ConvergenceError", "ExternalWrenchSchedule",
]
