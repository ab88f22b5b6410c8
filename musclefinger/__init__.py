"""musclefinger: structure-preserving simulation and optimal control of muscle-driven movement.

The data flow runs one way: :mod:`.model` (URDF or MJCF -> Pinocchio, ball-joint fusion) ->
:mod:`.symbolic` (CasADi mirror) -> :mod:`.muscles` (paths, Hill [CC] model, muscle files)
-> :mod:`.dynamics` (discrete mechanics, variational and classic integrators, balances) ->
:mod:`.ocp` (DMOCC problems) -> :mod:`.results` -> :mod:`.viz` (viewer, plots) / :mod:`.cli`.
"""

import warnings as _warnings

from . import checks, errors

# before anything imports Pinocchio's or CasADi's API: a version known not to work is a
# clear MissingDependencyError here, not an AttributeError deep inside (E402 below)
for _note in checks.check_dependency_versions():
    _warnings.warn(_note, RuntimeWarning, stacklevel=2)
from .batch import SweepResult, sweep  # noqa: E402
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
from .locking import acting_muscles, lock_joints  # noqa: E402
from .model import FusedBallJoint, Model, load_model  # noqa: E402
from .muscles import (  # noqa: E402
    HillParameters,
    Muscle,
    MuscleSet,
    PathPoint,
    Pulley,
    WrapCylinder,
    WrapSurface,
    load_muscles,
    load_passive,
)
from .ocp import (  # noqa: E402
    AUTO_MOMENTA_NODES,
    DMOCC,
    FinalConfiguration,
    FinalRest,
    FramePathBounds,
    FrameTarget,
    Guess,
    Horizon,
    JointBounds,
    MuscleOptions,
    Problem,
    Solution,
    SolverOptions,
    Start,
    TorqueActuator,
    TranscriptionOptions,
    grasp_problem,
    load_problem,
    solve_grasp,
    solve_problem,
)
from .passive import PassiveDof, PassiveJoints  # noqa: E402
from .runs import run_grasp, run_problem  # noqa: E402
from .symbolic import SymbolicModel  # noqa: E402

__version__ = "0.1.0"

__all__ = [
    "errors", "Model", "FusedBallJoint", "load_model", "SymbolicModel", "HillParameters",
    "Muscle", "MuscleSet", "PathPoint", "WrapCylinder", "load_muscles", "ActivationSchedule",
    "DiscreteMechanics", "Trajectory", "VariationalIntegrator", "balance", "simulate_classic",
    "simulate_variational", "DMOCC", "grasp_problem", "run_grasp",
    "solve_grasp", "Problem", "Horizon", "Start", "TorqueActuator", "FrameTarget",
    "FinalConfiguration", "FinalRest", "JointBounds", "FramePathBounds", "MuscleOptions",
    "TranscriptionOptions", "AUTO_MOMENTA_NODES", "Guess", "SolverOptions", "Solution",
    "load_problem",
    "solve_problem", "run_problem",
    "__version__", "checks", "JointTorqueSchedule", "generalized_force_scale",
    "ConvergenceError", "ExternalWrenchSchedule", "PassiveDof", "PassiveJoints",
    "load_passive", "sweep", "SweepResult", "WrapSurface", "Pulley", "lock_joints",
    "acting_muscles",
]
