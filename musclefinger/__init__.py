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
4. muscles, contact: paths and wraps, the Hill-type model, muscle-set files; contact geometry
   and the smooth contact law
5. dynamics: discrete mechanics, variational and classic integrators, balances
6. ocp: problems, transcription, solving, verification, solutions
7. coordination: analysis of joint coordination
8. viz: plots, the Meshcat scene and animation, result folders read back
9. runs, experiments, batch: solves and simulations written to folders, sweeps
10. commands, cli: the command line
11. __init__: this public API
"""

import warnings as _warnings

from . import checks as _checks
from . import errors
from ._version import __version__

# before anything imports Pinocchio's or CasADi's API: a version known not to work is a
# clear MissingDependencyError here, not an AttributeError deep inside (E402 below)
for _note in _checks.check_dependency_versions():
    _warnings.warn(_note, RuntimeWarning, stacklevel=2)
from .contact import (  # noqa: E402
    ContactPair,
    ContactParameters,
    ContactPlane,
    ContactSet,
    ContactSphere,
)
from .dynamics import (  # noqa: E402
    ActivationSchedule,
    ExternalWrenchSchedule,
    JointTorqueSchedule,
    Trajectory,
    VariationalIntegrator,
    balance,
    simulate_classic,
    simulate_variational,
)
from .model import Model, SceneObject, add_objects, load_model, lock_joints  # noqa: E402
from .muscles import (  # noqa: E402
    DeGrooteParameters,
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
    solve_problem,
)
from .passive import PassiveJoints  # noqa: E402
from .symbolic import SymbolicModel  # noqa: E402

#: The public API, chosen for users: load a model, route muscles, simulate, declare and
#: solve a problem. Everything else is reachable in its module (result folders and views
#: in :mod:`musclefinger.runs` and :mod:`musclefinger.viz`, sweeps in
#: :mod:`musclefinger.batch`, the problem's further pieces in :mod:`musclefinger.ocp`).
__all__ = [
    "__version__", "errors",
    # model
    "load_model", "Model", "lock_joints", "SceneObject", "add_objects",
    # muscles
    "load_muscles", "MuscleSet", "Muscle", "PathPoint", "WrapCylinder", "WrapSurface",
    "Pulley", "HillParameters", "DeGrooteParameters", "load_passive", "PassiveJoints",
    # contact
    "ContactSet", "ContactPair", "ContactSphere", "ContactPlane", "ContactParameters",
    # the CasADi mirror
    "SymbolicModel",
    # forward dynamics
    "simulate_variational", "simulate_classic", "VariationalIntegrator", "Trajectory",
    "ActivationSchedule", "JointTorqueSchedule", "ExternalWrenchSchedule", "balance",
    # optimal control
    "load_problem", "grasp_problem", "solve_problem", "Problem", "Solution", "DMOCC",
    "Horizon", "Start", "FrameTarget", "FinalConfiguration", "FinalRest", "JointBounds",
    "FramePathBounds", "TorqueActuator", "MuscleOptions", "TranscriptionOptions", "Guess",
    "SolverOptions",
]
