"""Scenes: a skeletal model plus free rigid objects (spheres, boxes, cylinders).

One job: :class:`SceneObject` (shape, size, mass, initial pose, colour) and
:func:`add_objects`, which returns a :class:`~musclefinger.model.Model` whose
``pinocchio.Model`` has one free-flyer joint per object, attached to the world, carrying
the object's body with its closed-form inertia (Pinocchio's ``Inertia.FromSphere``,
``FromBox``, ``FromCylinder``, about the centre of the shape). An object's configuration
is ``[position (3) [m], quaternion (x, y, z, w)]``; it is integrated on SE(3) like any
free flyer, and :meth:`Model.neutral` places every object at its initial pose. Its
visual geometry (``coal`` primitives, which Pinocchio's Meshcat visualiser draws) joins
the model's own.

The joint and the body frame of an object take the object's name.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import coal
import numpy as np
import pinocchio as pin

from ..checks import finite_array, positive_number
from ..errors import ModelError, ParameterError

__all__ = ["SceneObject", "OBJECT_SHAPES", "add_objects", "object_geometry"]

#: Shape -> what ``size_m`` holds [m].
OBJECT_SHAPES = {
    "sphere": ("radius",),
    "box": ("length_x", "length_y", "length_z"),
    "cylinder": ("radius", "length"),  # axis along the object's z
}


@dataclass(frozen=True)
class SceneObject:
    """A free rigid object of uniform density.

    Attributes
    ----------
    name:
        Name of the object: its joint and body frame in the model.
    shape:
        ``"sphere"``, ``"box"`` or ``"cylinder"`` (:data:`OBJECT_SHAPES`).
    size_m:
        Sphere: ``(radius,)``; box: the full edge lengths ``(x, y, z)``; cylinder:
        ``(radius, length)``, its axis along the object's z [m].
    mass_kg:
        Mass [kg].
    position_m:
        Initial position of the centre (world frame) [m].
    quaternion_xyzw:
        Initial orientation (normalised here).
    color_rgba:
        Colour in the viewer, four numbers in [0, 1].
    """

    name: str
    shape: str
    size_m: tuple[float, ...]
    mass_kg: float
    position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quaternion_xyzw: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    color_rgba: tuple[float, float, float, float] = (0.85, 0.55, 0.2, 1.0)

    def __post_init__(self) -> None:
        field = "object"
        if not isinstance(self.name, str) or not self.name:
            raise ParameterError("an object needs a name", field="object.name",
                                 value=self.name, valid="a non-empty string")
        if self.shape not in OBJECT_SHAPES:
            raise ParameterError("unknown object shape", field=f"{field}.shape",
                                 value=self.shape, valid=", ".join(OBJECT_SHAPES))
        want = OBJECT_SHAPES[self.shape]
        size = finite_array(self.size_m, f"{field}.size_m", (len(want),), unit="m",
                            what=f"({', '.join(want)})")
        if np.any(size <= 0):
            raise ParameterError("object sizes must be positive", field=f"{field}.size_m",
                                 value=tuple(size), valid=f"({', '.join(want)}) > 0 [m]")
        positive_number(self.mass_kg, f"{field}.mass_kg", unit="kg")
        pos = finite_array(self.position_m, f"{field}.position_m", (3,), unit="m")
        quat = finite_array(self.quaternion_xyzw, f"{field}.quaternion_xyzw", (4,))
        norm = float(np.linalg.norm(quat))
        if norm < 1e-9:
            raise ParameterError("the orientation quaternion is zero",
                                 field=f"{field}.quaternion_xyzw", value=tuple(quat),
                                 valid="four numbers (x, y, z, w), not all zero")
        rgba = finite_array(self.color_rgba, f"{field}.color_rgba", (4,))
        if np.any(rgba < 0) or np.any(rgba > 1):
            raise ParameterError("colour components must lie in [0, 1]",
                                 field=f"{field}.color_rgba", value=tuple(rgba),
                                 valid="four numbers in [0, 1]")
        object.__setattr__(self, "size_m", tuple(float(x) for x in size))
        object.__setattr__(self, "position_m", tuple(float(x) for x in pos))
        object.__setattr__(self, "quaternion_xyzw", tuple(float(x) / norm for x in quat))
        object.__setattr__(self, "color_rgba", tuple(float(x) for x in rgba))

    @property
    def inertia(self) -> pin.Inertia:
        """Spatial inertia about the shape's centre (uniform density), Pinocchio's forms."""
        m, s = float(self.mass_kg), self.size_m
        if self.shape == "sphere":
            return pin.Inertia.FromSphere(m, s[0])
        if self.shape == "box":
            return pin.Inertia.FromBox(m, s[0], s[1], s[2])
        return pin.Inertia.FromCylinder(m, s[0], s[1])

    @property
    def configuration(self) -> np.ndarray:
        """Initial configuration of its free flyer: position [m] and quaternion (7)."""
        return np.array(self.position_m + self.quaternion_xyzw)

    def summary(self) -> dict[str, Any]:
        """JSON-ready description."""
        return {"name": self.name, "shape": self.shape, "size_m": list(self.size_m),
                "mass_kg": float(self.mass_kg), "position_m": list(self.position_m),
                "quaternion_xyzw": list(self.quaternion_xyzw)}


def object_geometry(obj: SceneObject) -> coal.CollisionGeometry:
    """The ``coal`` primitive of an object (drawn by Pinocchio's Meshcat visualiser)."""
    s = obj.size_m
    if obj.shape == "sphere":
        return coal.Sphere(s[0])
    if obj.shape == "box":
        return coal.Box(s[0], s[1], s[2])
    return coal.Cylinder(s[0], s[1])


def add_objects(model, objects: Sequence[SceneObject]):
    """The model with free objects added (module docstring); ``model`` is not changed.

    Raises
    ------
    ParameterError
        Not a sequence of :class:`SceneObject`, or two objects of one name.
    ModelError
        An object's name is already a joint or frame of the model.
    """
    objs = tuple(objects) if isinstance(objects, (list, tuple)) else (objects,)
    for o in objs:
        if not isinstance(o, SceneObject):
            raise ParameterError("objects must be SceneObject instances", field="objects",
                                 value=type(o).__name__, valid="SceneObject(...)")
    names = [o.name for o in objs]
    if len(set(names)) != len(names):
        raise ParameterError("two objects have the same name", field="objects",
                             value=names, valid="distinct names")
    pm = pin.Model(model.pin)
    taken = set(model.joint_names) | set(model.frame_names)
    for o in objs:
        if o.name in taken:
            raise ModelError(f"the object name {o.name!r} is already a joint or frame of "
                             f"model {model.name!r}", field="object.name", value=o.name,
                             valid="a name not in the model", file=model.source)
        jid = pm.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), o.name)
        pm.appendBodyToJoint(jid, o.inertia, pin.SE3.Identity())
        pm.addBodyFrame(o.name, jid, pin.SE3.Identity(), 0)
    return dataclasses.replace(model, pin=pm, objects=model.objects + objs)
