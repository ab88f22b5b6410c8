"""Pinocchio's model reduction with the workarounds it needs: welding joints at values.

One job: ``pinocchio.buildReducedModel`` applied to a ``pinocchio.Model`` (and its visual
geometry) such that frames keep their order and names. The locked model
(:mod:`musclefinger.model.locking`) and its visual geometry
(:attr:`musclefinger.model.Model.visual`) are built with it.
"""

from __future__ import annotations

import collections

import numpy as np
import pinocchio as pin

from ..errors import ModelError

__all__ = ["build_reduced"]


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


def build_reduced(pm: pin.Model, ids: list[int], q_ref: np.ndarray,
                  geom: pin.GeometryModel | None = None):
    """Pinocchio's ``buildReducedModel`` of ``pm`` with the joints ``ids`` welded at their
    values in ``q_ref``: the reduced ``pinocchio.Model``, or (model, geometry) when the
    visual geometry ``geom`` is given. ``pm`` is not changed; frames keep their order and
    names. A :class:`~musclefinger.errors.ModelError` if Pinocchio refuses."""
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
