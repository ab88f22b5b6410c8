"""The model layer: skeletal models from URDF or MJCF in Pinocchio.

One module per job, lowest first (each imports only those before it):

* :mod:`~musclefinger.model.sources`: the bundled models and example-robot-data's robots
  by name; :mod:`~musclefinger.model.myo`: MyoSuite's models by name;
* :mod:`~musclefinger.model.urdf`: reading a URDF and checking its numbers, and the
  inertias Pinocchio built;
* :mod:`~musclefinger.model.mjcf_document`: the records of an MJCF document;
  :mod:`~musclefinger.model.mjcf`: reading one;
  :mod:`~musclefinger.model.mjcf_pinocchio`: building it with Pinocchio's parser;
* :mod:`~musclefinger.model.reduction`: Pinocchio's model reduction (welded joints);
* :mod:`~musclefinger.model.scene`: free objects (:class:`SceneObject`) added to a model
  on free-flyer joints (:func:`add_objects`);
* :mod:`~musclefinger.model.core`: :class:`Model`, :class:`FusedBallJoint` and
  :func:`model_identity` (which file a model came from);
* :mod:`~musclefinger.model.fusion`: three revolute joints at one point -> a ball joint;
* :mod:`~musclefinger.model.locking`: a model with joints locked at values
  (:func:`lock_joints`);
* :mod:`~musclefinger.model.load`: :func:`load_model`.
"""

from .core import FusedBallJoint, Model, model_identity
from .load import load_model
from .locking import lock_joints
from .scene import OBJECT_SHAPES, SceneObject, add_objects
from .sources import (
    BUNDLED,
    bundled_dir,
    bundled_models,
    bundled_path,
    example_robot_names,
    example_robot_urdf,
)

__all__ = [
    "Model",
    "FusedBallJoint",
    "load_model",
    "lock_joints",
    "SceneObject",
    "OBJECT_SHAPES",
    "add_objects",
    "model_identity",
    "BUNDLED",
    "bundled_models",
    "bundled_path",
    "bundled_dir",
    "example_robot_names",
    "example_robot_urdf",
]
