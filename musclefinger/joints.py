"""One joint taxonomy: the kind of a Pinocchio joint, its axis and its quaternion.

Pinocchio names its joint types (``joint.shortname()``: ``JointModelRX``,
``JointModelRevoluteUnboundedUnaligned``, ...); every part of musclefinger that treats
joints by kind asks :func:`joint_kind` instead of comparing those names.

=====================  ==================================================  ===========
kind                   Pinocchio types                                     nq / nv
=====================  ==================================================  ===========
``revolute``           ``RX``, ``RY``, ``RZ``, ``RevoluteUnaligned``         1 / 1
``revolute_unbounded`` ``RUBX``, ``RUBY``, ``RUBZ``,                         2 / 1
                       ``RevoluteUnboundedUnaligned`` (``[cos, sin]``)
``prismatic``          ``PX``, ``PY``, ``PZ``, ``PrismaticUnaligned``        1 / 1
``spherical``          ``Spherical`` (quaternion ``[x, y, z, w]``)          4 / 3
``free_flyer``         ``FreeFlyer`` (``[p, quaternion]``)                  7 / 6
``planar``             ``Planar`` (``[x, y, cos, sin]``)                    4 / 3
``translation``        ``Translation``                                      3 / 3
=====================  ==================================================  ===========

Any other type (helical, universal, composite, mimic, ...) has no kind (None).
"""

from __future__ import annotations

from enum import Enum
from typing import Any

import numpy as np
import pinocchio as pin

__all__ = ["JointKind", "joint_kind", "joint_axis", "quaternion_slice", "SUPPORTED_TYPES",
           "ONE_DOF_KINDS"]


class JointKind(str, Enum):
    """The kind of a joint (compares equal to its string value, e.g. ``"revolute"``)."""

    REVOLUTE = "revolute"
    REVOLUTE_UNBOUNDED = "revolute_unbounded"
    PRISMATIC = "prismatic"
    SPHERICAL = "spherical"
    FREE_FLYER = "free_flyer"
    PLANAR = "planar"
    TRANSLATION = "translation"

    def __str__(self) -> str:
        return self.value


#: Pinocchio type name -> (kind, basis axis letter or None for an unaligned axis).
_TYPES: dict[str, tuple[JointKind, str | None]] = {
    "JointModelRX": (JointKind.REVOLUTE, "X"),
    "JointModelRY": (JointKind.REVOLUTE, "Y"),
    "JointModelRZ": (JointKind.REVOLUTE, "Z"),
    "JointModelRevoluteUnaligned": (JointKind.REVOLUTE, None),
    "JointModelRUBX": (JointKind.REVOLUTE_UNBOUNDED, "X"),
    "JointModelRUBY": (JointKind.REVOLUTE_UNBOUNDED, "Y"),
    "JointModelRUBZ": (JointKind.REVOLUTE_UNBOUNDED, "Z"),
    "JointModelRevoluteUnboundedUnaligned": (JointKind.REVOLUTE_UNBOUNDED, None),
    "JointModelPX": (JointKind.PRISMATIC, "X"),
    "JointModelPY": (JointKind.PRISMATIC, "Y"),
    "JointModelPZ": (JointKind.PRISMATIC, "Z"),
    "JointModelPrismaticUnaligned": (JointKind.PRISMATIC, None),
    "JointModelSpherical": (JointKind.SPHERICAL, None),
    "JointModelFreeFlyer": (JointKind.FREE_FLYER, None),
    "JointModelPlanar": (JointKind.PLANAR, None),
    "JointModelTranslation": (JointKind.TRANSLATION, None),
}

#: Pinocchio type names (``joint.shortname()``) that have a kind.
SUPPORTED_TYPES: tuple[str, ...] = tuple(_TYPES)

#: Kinds whose configuration is the coordinate itself (angle [rad] or displacement [m]).
ONE_DOF_KINDS = frozenset({JointKind.REVOLUTE, JointKind.PRISMATIC})

_BASIS = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}


def _shortname(joint: Any) -> str:
    return joint if isinstance(joint, str) else joint.shortname()


def joint_kind(joint: pin.JointModel | str) -> JointKind | None:
    """The kind of a joint (a ``pinocchio.JointModel`` or its type name); None if it has none."""
    entry = _TYPES.get(_shortname(joint))
    return None if entry is None else entry[0]


def joint_axis(joint: pin.JointModel) -> np.ndarray | None:
    """Unit axis (3,) of a revolute, unbounded revolute or prismatic joint, in its frame.

    Basis-axis types give the exact basis vector. ``RevoluteUnaligned`` and
    ``PrismaticUnaligned`` expose ``axis``; Pinocchio 4.1 does not expose it for
    ``RevoluteUnboundedUnaligned``, so it is read from the joint's motion subspace ``S``
    (``[linear; angular]``), which stores the axis. None for the other kinds.
    """
    short = _shortname(joint)
    entry = _TYPES.get(short)
    if entry is None or entry[0] not in (JointKind.REVOLUTE, JointKind.REVOLUTE_UNBOUNDED,
                                         JointKind.PRISMATIC):
        return None
    kind, letter = entry
    if letter is not None:
        return np.array(_BASIS[letter])
    axis = getattr(joint.extract(), "axis", None)
    if axis is None:
        jdata = joint.createData()
        q = np.zeros(int(joint.idx_q) + int(joint.nq))
        q[int(joint.idx_q)] = 1.0  # the unbounded joint's neutral [cos, sin] = [1, 0]
        joint.calc(jdata, q)
        part = slice(0, 3) if kind is JointKind.PRISMATIC else slice(3, 6)
        axis = np.asarray(jdata.S, dtype=float).reshape(6)[part]
    return np.array(axis, dtype=float).reshape(3)


def quaternion_slice(joint: pin.JointModel) -> slice | None:
    """Where a joint's unit quaternion is in ``q`` (spherical, free flyer), else None."""
    kind = joint_kind(joint)
    if kind is JointKind.SPHERICAL:
        return slice(int(joint.idx_q), int(joint.idx_q) + 4)
    if kind is JointKind.FREE_FLYER:
        return slice(int(joint.idx_q) + 3, int(joint.idx_q) + 7)
    return None
