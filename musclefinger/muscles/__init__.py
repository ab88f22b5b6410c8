"""Muscles: routing over the bones (:mod:`.path`), the Hill-type [CC] model (:mod:`.hill`)
the muscle-set file (:mod:`.io`), MuJoCo-style conditional wraps (:mod:`.wrapping`) and
MJCF tendons (:mod:`.mjcf_tendons`); De Groote et al. (2016)'s muscle
(:class:`DeGrooteParameters`, its curves in :mod:`.degroote2016`) and excitation-activation
dynamics (:mod:`.activation_dynamics`, reached through its module)."""

from .cc_state import (
    MuscleNode,
    evaluate_node,
    force_balance_residual,
    isometric_cc_state,
    trapezoidal_residual,
)
from .degroote2016 import MUSCLE_MODELS, DeGrooteParameters
from .hill import (
    DEFAULT_SMOOTHING,
    HillParameters,
    HillSmoothing,
    activation,
    force_length,
    force_velocity,
    force_velocity_inverse,
    force_velocity_inverse_in_domain,
    pec_elongation,
    pec_energy,
    pec_force,
    sec_elongation,
    sec_energy,
    sec_force,
    with_muscle_model,
)
from .io import (
    BUNDLED_PASSIVE_SETS,
    default_muscle_file,
    load_muscles,
    load_passive,
    read_muscle_file,
    save_muscles,
    save_passive,
)
from .mjcf_tendons import hill_from_mujoco, mjcf_muscles
from .path import Muscle, MuscleSet, PathPoint, Pulley, SymbolicMuscles, WrapCylinder
from .wrapping import WrapSurface, wrap_state_changes

__all__ = [
    "DEFAULT_SMOOTHING",
    "HillParameters",
    "DeGrooteParameters",
    "MUSCLE_MODELS",
    "with_muscle_model",
    "HillSmoothing",
    "MuscleNode",
    "Muscle",
    "MuscleSet",
    "PathPoint",
    "WrapCylinder",
    "WrapSurface",
    "Pulley",
    "wrap_state_changes",
    "mjcf_muscles",
    "hill_from_mujoco",
    "SymbolicMuscles",
    "activation",
    "default_muscle_file",
    "load_passive",
    "BUNDLED_PASSIVE_SETS",
    "save_passive",
    "evaluate_node",
    "force_balance_residual",
    "force_length",
    "force_velocity",
    "force_velocity_inverse",
    "force_velocity_inverse_in_domain",
    "isometric_cc_state",
    "load_muscles",
    "pec_elongation",
    "pec_energy",
    "pec_force",
    "read_muscle_file",
    "save_muscles",
    "sec_elongation",
    "sec_energy",
    "sec_force",
    "trapezoidal_residual",
]
