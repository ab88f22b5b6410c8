"""Locked joints: a model with some joints held at given values, and its muscles.

One job: reducing a :class:`~musclefinger.Model` to its free joints and carrying what is
bound to it (visual geometry, muscle set, passive properties) over to the reduced model.

A locked joint is welded at its value: its degrees of freedom leave the configuration and
tangent spaces, and the bodies after it move with its parent joint. The numerics are
Pinocchio's ``buildReducedModel`` (the inertias of a welded body are merged into its
parent's, every frame is kept with its name and placement, the locked joints' frames
become fixed-joint frames), applied to the ``pinocchio.Model`` and to the visual
geometry alike; nothing of the full model is changed. Frames keep their order and names,
so a muscle path that names its points by frame acts on the reduced model unchanged.

Muscles on a locked model are the full model's (:func:`transfer_muscles`): a muscle set
loaded for a locked model is loaded for the full model first, so that parameters derived
from the model (MuJoCo's ``acc0`` normalisation of F0 and estimated length ranges,
:mod:`musclefinger.muscles.mjcf_tendons`) do not depend on which joints are locked;
passive properties of locked joints are dropped. A muscle every one of whose path frames
moves with one joint of the reduced model has a constant length: its moment arms vanish
on every free degree of freedom at every configuration, and :func:`acting_muscles`
leaves it out (its force would do no work and move nothing).

Values are those of the full model's configuration vector for the joint (an angle [rad]
for a revolute joint, a position [m] for a prismatic one, ``nq`` numbers otherwise) and
must lie within the joint's range where the model has one.
"""

from __future__ import annotations

import collections
import dataclasses
import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from .checks import QUATERNION_NORM_TOL
from .errors import ModelError, ParameterError, UnknownNameError

if TYPE_CHECKING:  # pragma: no cover
    from .model import Model
    from .muscles.path import MuscleSet

__all__ = ["lock_joints", "transfer_muscles", "acting_muscles", "locked_values"]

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
    reduced = _reduce(full.pin, ids, q_ref)
    reduced.name = full.pin.name
    kept_balls = tuple(b for b in full.fused if b.name not in table)
    return dataclasses.replace(
        full, pin=reduced, fused=kept_balls,
        unfused=full.unfused if kept_balls else None,
        full=full, locked_joints=dict(sorted(table.items(), key=lambda kv: full.joint_id(kv[0]))))


def _unique_names(pm: pin.Model) -> dict[int, str]:
    """Rename (in place) frames whose name another frame shares, but for BODY frames;
    returns frame index -> original name.

    Pinocchio's reduction finds frames by name alone and refuses a name that two frames
    carry (MJCF keeps bodies, sites and geoms in separate namespaces, so a site may share
    its body's name)."""
    counts = collections.Counter(f.name for f in pm.frames)
    renamed = {}
    for i, f in enumerate(pm.frames):
        if counts[f.name] > 1 and f.type != pin.FrameType.BODY:
            renamed[i] = f.name
            frame = pm.frames[i]
            frame.name = f"{f.name}\x00{i}"
            pm.frames[i] = frame
    return renamed


def _restore_names(pm: pin.Model, renamed: dict[int, str]) -> None:
    for i, name in renamed.items():
        frame = pm.frames[i]
        frame.name = name
        pm.frames[i] = frame


def _symmetric_lower_limits(pm: pin.Model) -> None:
    """Where a lower velocity or effort limit exceeds its upper one (Pinocchio 4 leaves the
    lower limits of joints added one by one at +max, as the ball-joint fusion does), take
    the negated upper limit; Pinocchio's reduction refuses such limits otherwise."""
    for lower, upper in (("lowerVelocityLimit", "upperVelocityLimit"),
                         ("lowerEffortLimit", "upperEffortLimit")):
        if not hasattr(pm, lower):
            continue
        lo, hi = np.array(getattr(pm, lower)), np.array(getattr(pm, upper))
        bad = lo > hi
        if bad.any():
            lo[bad] = -hi[bad]
            setattr(pm, lower, lo)


def _reduce(pm: pin.Model, ids: list[int], q_ref: np.ndarray,
            geom: pin.GeometryModel | None = None):
    src = pin.Model(pm)
    renamed = _unique_names(src)
    _symmetric_lower_limits(src)
    try:
        if geom is None:
            out = pin.buildReducedModel(src, ids, q_ref)
            reduced = out
        else:
            reduced, out_geom = pin.buildReducedModel(src, geom, ids, q_ref)
    except (RuntimeError, ValueError) as exc:
        raise ModelError(f"Pinocchio could not lock the joints: {exc}",
                         field="locked", value=[pm.names[i] for i in ids]) from exc
    if reduced.nframes != pm.nframes:  # pragma: no cover - Pinocchio keeps every frame
        raise ModelError("locking the joints changed the number of frames", field="locked",
                         value=(pm.nframes, reduced.nframes), valid="the same frames")
    _restore_names(reduced, renamed)
    return reduced if geom is None else (reduced, out_geom)


def reduced_geometry(model: Model, geom: pin.GeometryModel) -> pin.GeometryModel:
    """The full model's geometry ``geom`` placed on the locked ``model``'s joints."""
    full = model.full
    ids = sorted(full.joint_id(n) for n in model.locked_joints)
    return _reduce(full.pin, ids, model.full_configuration(model.neutral()), geom.copy())[1]


def transfer_muscles(mset: MuscleSet, model: Model) -> MuscleSet:
    """The muscle set ``mset`` of a full model acting on its locked ``model``.

    Same muscles and parameters; passive properties of locked joints are dropped.
    """
    from .muscles.path import MuscleSet

    if model.full is None or not mset.fits(model.full):
        raise ModelError("the muscle set was loaded for another model than this locked "
                         "model's full model", field="muscles", value=mset.model.name,
                         valid=f"muscles loaded for model {model.name!r} without locks")
    passive = None
    if mset.passive is not None:
        passive = [d for d in mset.passive.dofs if d.joint not in model.locked_joints]
        passive = passive or None
    return MuscleSet(model, mset.muscles, passive=passive)


def acting_muscles(mset: MuscleSet) -> MuscleSet:
    """The muscles of ``mset`` whose path crosses at least one joint of its model.

    A muscle all of whose frames (points, wrapping surfaces, side points) move with one
    joint has a constant path length, so zero moment arms on every degree of freedom at
    every configuration; it is left out. The result's ``omitted`` names them (after any
    the set had omitted already). Returns ``mset`` itself when nothing is left out.
    """
    from .muscles.path import MuscleSet

    frames = mset.model.pin.frames
    keep, drop = [], []
    for m in mset.muscles:
        joints = {frames[mset.model.frame_id(name)].parentJoint for name in _path_frames(m)}
        (keep if len(joints) > 1 else drop).append(m)
    if not drop:
        return mset
    if not keep:
        raise ModelError("no muscle of the set crosses a free joint of the model",
                         field="muscles", value=list(mset.names),
                         valid="a muscle set with a muscle spanning two moving bodies")
    passive = mset.passive.dofs if mset.passive is not None else None
    return MuscleSet(mset.model, keep, passive=passive,
                     omitted=tuple(mset.omitted) + tuple(m.name for m in drop))


def _path_frames(muscle) -> list[str]:
    names = []
    for p in muscle.points:
        frame = getattr(p, "frame", None)
        if frame:
            names.append(frame)
        side = getattr(p, "side_frame", None)
        if side:
            names.append(side)
    return names
