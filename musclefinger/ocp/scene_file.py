"""The ``[[object]]`` and ``[[contact]]`` tables of problem files.

One job: reading a problem's free objects and contact pairs from their tables and writing
them back (the rest of the problem file is :mod:`.problem_file`'s)::

    [[object]]                           # a free rigid body on a free-flyer joint
    name = "ball"                        # its joint and body frame
    shape = "sphere"                     # "sphere", "box" or "cylinder"
    size_m = [0.01]                      # sphere [r]; box [x, y, z]; cylinder [r, length]
    mass_kg = 0.01
    position_m = [0.09, 0.0, -0.02]      # initial pose (world frame)
    quaternion_xyzw = [0.0, 0.0, 0.0, 1.0]

    [[contact]]                          # a sphere on a frame against ...
    sphere_frame = "fingertip"
    sphere_radius_m = 0.006
    sphere_center_m = [0.0, 0.0, 0.0]    # in the frame (default its origin)
    name = "pad"                         # the sphere's name (default the frame's)
    other_frame = "ball"                 # ... a sphere on another frame (other_radius_m,
    other_radius_m = 0.01                # other_center_m), or a plane (plane_point_m,
    # plane_point_m = [0, 0, 0]          # plane_normal) on a frame or, without
    # plane_normal = [0, 0, 1]           # other_frame, the world
    other_name = "ball"
    law = "finger_pulp"                  # a preset, or a table of ContactParameters
    # law = { preset = "finger_pulp", stiffness_pa = 1e6 }   # fields (preset optional)

Errors are :class:`~musclefinger.errors.ProblemFileError`, raised by the problem file's
reader with the field path (``contact[0].law.stiffness_pa``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from ..contact.geometry import ContactPair, ContactPlane, ContactSphere
from ..contact.law import ContactParameters
from ..errors import MuscleFingerError, ProblemFileError
from ..model.scene import SceneObject

__all__ = ["OBJECT_KEYS", "CONTACT_KEYS", "LAW_PRESETS", "read_object", "read_contact",
           "read_law", "scene_sections"]

OBJECT_KEYS = ("name", "shape", "size_m", "mass_kg", "position_m", "quaternion_xyzw",
               "color_rgba")
CONTACT_KEYS = ("name", "sphere_frame", "sphere_radius_m", "sphere_center_m", "other_frame",
                "other_radius_m", "other_center_m", "plane_point_m", "plane_normal",
                "other_name", "law")
#: Named constants of the contact law.
LAW_PRESETS: dict[str, Callable[..., ContactParameters]] = {
    "finger_pulp": ContactParameters.finger_pulp,
}
_LAW_FIELDS = tuple(ContactParameters.__dataclass_fields__)


def read_object(t: dict, where: str, require: Callable[[dict, str, str], Any]) -> SceneObject:
    """An ``[[object]]`` table (``require(t, key, where)`` fetches a required key)."""
    kw = {k: t[k] for k in ("position_m", "quaternion_xyzw", "color_rgba") if k in t}
    return SceneObject(require(t, "name", where), require(t, "shape", where),
                       require(t, "size_m", where), require(t, "mass_kg", where), **kw)


def read_contact(t: dict, where: str, require: Callable[[dict, str, str], Any],
                 error: Callable[..., Exception], law: ContactParameters) -> ContactPair:
    """A ``[[contact]]`` table with its law (:func:`read_law`); ``error(message, field,
    value, valid)`` makes the error."""
    sphere = _built(lambda: ContactSphere(
        require(t, "sphere_frame", where), require(t, "sphere_radius_m", where),
        t.get("sphere_center_m", (0.0, 0.0, 0.0)), t.get("name", "")), where, "sphere_", error)
    plane = [k for k in ("plane_point_m", "plane_normal") if k in t]
    ball = [k for k in ("other_radius_m", "other_center_m") if k in t]
    if plane and ball:
        raise error("a contact's other body is a sphere or a plane, not both", where,
                    sorted(plane + ball), "other_radius_m (a sphere on other_frame), or "
                    "plane_point_m and plane_normal")
    if not ball and not plane and "other_frame" in t:
        raise error("a contact on other_frame names its sphere or its plane", where,
                    t["other_frame"], "other_radius_m (a sphere), or plane_normal (and "
                    "plane_point_m) for a plane on that frame")
    if ball:
        frame = require(t, "other_frame", where)
        other = _built(lambda: ContactSphere(
            frame, require(t, "other_radius_m", where), t.get("other_center_m", (0.0, 0.0, 0.0)),
            t.get("other_name", "")), where, "other_", error)
    else:
        other = _built(lambda: ContactPlane(
            t.get("other_frame"), t.get("plane_point_m", (0.0, 0.0, 0.0)),
            t.get("plane_normal", (0.0, 0.0, 1.0)), t.get("other_name", "")), where, "plane_",
            error)
    return ContactPair(sphere, other, law)


def _built(make: Callable[[], Any], where: str, prefix: str,
           error: Callable[..., Exception]) -> Any:
    """``make()``, its validation error renamed to the table's key (``sphere.radius_m`` ->
    ``contact[0].sphere_radius_m``)."""
    try:
        return make()
    except ProblemFileError:
        raise
    except MuscleFingerError as exc:
        key = str(exc.field).rsplit(".", 1)[-1]
        raise error(exc.message, f"{where}.{prefix}{key}", exc.value, exc.valid) from exc


def read_law(value: Any, where: str, error: Callable[..., Exception]) -> ContactParameters:
    """A contact's ``law``: a preset name, or a table of constants (and a preset)."""
    valid = (f"a preset ({', '.join(LAW_PRESETS)}) or a table of {', '.join(_LAW_FIELDS)} "
             "with an optional preset")
    if isinstance(value, str):
        value = {"preset": value}
    if not isinstance(value, dict):
        raise error("must be a preset name or a table", where, value, valid)
    fields = dict(value)
    preset = fields.pop("preset", None)
    for key in fields:
        if key not in _LAW_FIELDS:
            raise error(f"unknown constant {key!r} of the contact law", f"{where}.{key}", key,
                        ", ".join(_LAW_FIELDS))
    if preset is None:
        return ContactParameters(**fields)
    if preset not in LAW_PRESETS:
        raise error("unknown preset of the contact law", f"{where}.preset", preset,
                    ", ".join(LAW_PRESETS))
    return LAW_PRESETS[preset](**fields)


def scene_sections(objects, contacts) -> list[tuple[str, str, list[tuple[str, Any, str]]]]:
    """``(header, comment, entries)`` of the ``[[object]]`` and ``[[contact]]`` tables."""
    out = []
    for o in objects:
        out.append(("[[object]]", f"free object {o.name}", [
            ("name", o.name, ""), ("shape", o.shape, ""), ("size_m", list(o.size_m), "[m]"),
            ("mass_kg", o.mass_kg, "[kg]"), ("position_m", list(o.position_m), "[m]"),
            ("quaternion_xyzw", list(o.quaternion_xyzw), ""),
            ("color_rgba", list(o.color_rgba), "")]))
    for p in contacts:
        s, o = p.sphere, p.other
        entries = [("name", s.name, ""), ("sphere_frame", s.frame, ""),
                   ("sphere_radius_m", s.radius_m, "[m]"),
                   ("sphere_center_m", list(s.center_m), "[m] in the frame")]
        if isinstance(o, ContactSphere):
            entries += [("other_frame", o.frame, ""), ("other_radius_m", o.radius_m, "[m]"),
                        ("other_center_m", list(o.center_m), "[m] in the frame")]
        else:
            if o.frame is not None:
                entries.append(("other_frame", o.frame, ""))
            entries += [("plane_point_m", list(o.point_m), "[m]"),
                        ("plane_normal", list(o.normal), "outward")]
        entries += [("other_name", o.name, ""),
                    ("law", p.parameters.summary(), "ContactParameters (SI)")]
        out.append(("[[contact]]", f"contact {p.name}", entries))
    return out
