"""musclefinger: structure-preserving simulation and optimal control of muscle-driven movement.

The data flow runs one way, model -> muscles -> dynamics -> optimal control -> results ->
views, and so do the imports. Layers, lowest first (a module imports from its own layer
and the ones below, never from one above; no import cycles, an import inside a function
counting like one at the top; ``tests/test_layers.py`` reads this list and checks every
import statement of the package against it):

0. errors, fileio, _version: the exception hierarchy, files written atomically and read safely
1. checks, lie, joints, codegen: shared validation, Lie groups, joint kinds, compiled functions
2. model: sources (bundled, URDF, MJCF, MyoSuite), ball-joint fusion, locking
3. symbolic, passive: the CasADi mirror of a model, passive joint elements
4. muscles: paths and wraps, the Hill-type model, muscle-set files
5. dynamics: discrete mechanics, variational and classic integrators, balances
6. ocp: problems, transcription, solving, verification, solutions
7. coordination: analysis of joint coordination
8. viz: plots, the Meshcat scene and animation, result folders read back
9. runs, experiments, batch: solves and simulations written to folders, sweeps
10. commands, cli: the command line
11. __init__: this public API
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
from .model import FusedBallJoint, Model, load_model, lock_joints  # noqa: E402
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
]
