"""Locked joints: a model with some joints held at given values.

One job: reducing a :class:`~musclefinger.Model` to its free joints
(:func:`lock_joints`); its visual geometry follows (:attr:`~musclefinger.Model.visual`),
and muscle sets are carried over by :meth:`musclefinger.MuscleSet.on_model`.

A locked joint is welded at its value: its degrees of freedom leave the configuration and
tangent spaces, and the bodies after it move with its parent joint. The numerics are
Pinocchio's ``buildReducedModel`` (the inertias of a welded body are merged into its
parent's, every frame is kept with its name and placement, the locked joints' frames
become fixed-joint frames), applied to the ``pinocchio.Model`` and to the visual
geometry alike (:mod:`musclefinger.model.reduction`); nothing of the full model is
changed. Frames keep their order and names, so a muscle path that names its points by
frame acts on the reduced model unchanged.

Muscles on a locked model are the full model's (:meth:`~musclefinger.MuscleSet.on_model`):
a muscle set loaded for a locked model is loaded for the full model first, so that
parameters derived from the model (MuJoCo's ``acc0`` normalisation of F0 and estimated
length ranges, :mod:`musclefinger.muscles.mjcf_tendons`) do not depend on which joints
are locked; passive properties of locked joints are dropped. A muscle every one of whose
path frames moves with one joint of the reduced model has a constant length: its moment
arms vanish on every free degree of freedom at every configuration, and
:meth:`~musclefinger.MuscleSet.acting` leaves it out (its force would do no work and move
nothing).

Values are those of the full model's configuration vector for the joint (an angle [rad]
for a revolute joint, a position [m] for a prismatic one, ``nq`` numbers otherwise) and
must lie within the joint's range where the model has one.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..checks import QUATERNION_NORM_TOL
from ..errors import ParameterError, UnknownNameError
from .core import Model
from .reduction import build_reduced

__all__ = ["lock_joints", "locked_values"]

#: slack on a joint range for a locked value [rad or m]
_RANGE_TOL = 1e-9


def locked_values(model: Model, locked: Any, *, field: str = "locked"
                  ) -> dict[str, tuple[float, ...]]:
    """``locked`` checked against ``model``: joint name -> its configuration values.

    A one-coordinate joint takes a number (or a list of one), others a list of ``nq``
    numbers (a spherical joint's unit quaternion x, y, z, w). Unknown joints, wrong
    lengths, non-finite values and values outside the joint's range are errors naming
    ``field.<joint>``.
    """
    if not isinstance(locked, Mapping) or not locked:
        raise ParameterError("locked joints are a non-empty table joint -> value",
                             field=field, value=locked,
                             valid="{joint: value [rad or m], ...}")
    names = model.joint_names
    out: dict[str, tuple[float, ...]] = {}
    for joint, value in locked.items():
        where = f"{field}.{joint}"
        if not isinstance(joint, str) or joint not in names:
            raise UnknownNameError("joint", str(joint), names, field=where,
                                   file=model.source)
        j = model.pin.joints[model.joint_id(joint)]
        vals = value if isinstance(value, (list, tuple, np.ndarray)) else [value]
        ok = len(vals) == j.nq and all(
            isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool)
            and math.isfinite(float(x)) for x in vals)
        if not ok:
            raise ParameterError(
                f"joint {joint!r} has {j.nq} configuration coordinate"
                f"{'s' if j.nq > 1 else ''}", field=where, value=value,
                valid="a finite number [rad or m]" if j.nq == 1
                else f"{j.nq} finite numbers (its part of the configuration vector)")
        vals = tuple(float(x) for x in vals)
        lo = model.pin.lowerPositionLimit[j.idx_q:j.idx_q + j.nq]
        hi = model.pin.upperPositionLimit[j.idx_q:j.idx_q + j.nq]
        if j.nq == 1 and math.isfinite(lo[0]) and math.isfinite(hi[0]) and lo[0] < hi[0] \
                and not lo[0] - _RANGE_TOL <= vals[0] <= hi[0] + _RANGE_TOL:
            raise ParameterError(f"the value is outside joint {joint!r}'s range", field=where,
                                 value=vals[0], valid=f"[{lo[0]:.6g}, {hi[0]:.6g}]")
        short = j.shortname()
        if short in ("JointModelSpherical", "JointModelFreeFlyer"):
            quat = np.array(vals[-4:])
            if not abs(float(np.linalg.norm(quat)) - 1.0) <= QUATERNION_NORM_TOL:
                raise ParameterError(f"the quaternion of joint {joint!r} is not of unit norm",
                                     field=where, value=list(vals),
                                     valid=f"|quat| = 1 +- {QUATERNION_NORM_TOL:g} "
                                     "([x, y, z, w])")
        out[joint] = vals
    if len(out) == len(names):
        raise ParameterError("every joint is locked: nothing would move", field=field,
                             value=sorted(out), valid="at least one joint left free")
    return out


def lock_joints(model: Model, locked: Mapping[str, Any]) -> Model:
    """A copy of ``model`` with the joints of ``locked`` welded at their values.

    ``locked`` maps joint names to values (see :func:`locked_values`). Locking a model
    that already has locked joints locks its full model at the union of both tables (the
    new values win). The result's ``full`` is the model without locked joints and its
    ``locked_joints`` the table; its configurations are the free joints' only
    (:meth:`~musclefinger.Model.full_configuration` maps them back).
    """
    full = model.full if model.full is not None else model
    table = dict(model.locked_joints) if model.full is not None else {}
    table.update(locked_values(full, locked))
    if len(table) == len(full.joint_names):
        raise ParameterError("every joint is locked: nothing would move", field="locked",
                             value=sorted(table), valid="at least one joint left free")
    q_ref = full.neutral()
    for joint, vals in table.items():
        j = full.pin.joints[full.joint_id(joint)]
        q_ref[j.idx_q:j.idx_q + j.nq] = vals
    ids = sorted(full.joint_id(n) for n in table)
    reduced = build_reduced(full.pin, ids, q_ref)
    reduced.name = full.pin.name
    kept_balls = tuple(b for b in full.fused if b.name not in table)
    return dataclasses.replace(
        full, pin=reduced, fused=kept_balls,
        unfused=full.unfused if kept_balls else None,
        full=full, locked_joints=dict(sorted(table.items(), key=lambda kv: full.joint_id(kv[0]))))
