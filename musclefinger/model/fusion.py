"""Ball-joint fusion: three revolute joints at one point become one spherical joint.

One job: detecting the chains of revolute joints that qualify and rebuilding the
``pinocchio.Model`` with one joint in place of each.

URDF has no ball joint. A ball joint is conventionally written as three revolute joints
whose origins coincide, about mutually orthogonal axes, linked by massless links that
carry nothing else. Pinocchio reads that as three revolute joints (a gimbal, singular
when the middle angle reaches +-pi/2). :func:`~musclefinger.model.load_model` detects
such chains (:func:`find_ball_chains`) and rebuilds the model with one
``pinocchio.JointModelSpherical`` in their place (:func:`fuse_chains`; unit quaternion,
nq = 4, nv = 3: the tangent is the angular velocity of the chain's last body in its own
frame). The spherical joint's frame is placed where the last revolute joint's frame is at
zero angles, so the bodies, inertias, child joints and frames after it are unchanged. The
rebuild is written here because Pinocchio has no model-surgery routine that replaces
joints (``buildReducedModel`` only locks them); all numerics stay Pinocchio's.

The mechanism is generic: it applies to any URDF, and ``fuse_ball_joints`` switches it
off (``False``) or makes it strict (``"require"``: a chain of three coincident revolute
joints that does not qualify is an error instead of staying three revolutes).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import BallJointFusionError
from ..joints import JointKind, joint_axis, joint_kind
from .core import FusedBallJoint

__all__ = ["find_ball_chains", "fuse_chains"]

_TOL = 1e-9


def _is_zero_inertia(inertia: pin.Inertia) -> bool:
    return inertia.mass <= 0.0 and float(np.abs(inertia.inertia).max()) <= 0.0


def _axis_in_joint_frame(jmodel: pin.JointModel) -> np.ndarray | None:
    return joint_axis(jmodel) if joint_kind(jmodel) is JointKind.REVOLUTE else None


def find_ball_chains(
    model: pin.Model, visual_links: set[str], path: Path, *, strict: bool
) -> list[tuple[int, int, int]]:
    """Chains (j1, j2, j3) of revolute joints that qualify for fusion."""
    chains: list[tuple[int, int, int]] = []
    used: set[int] = set()
    problems: list[str] = []
    for j1 in range(1, model.njoints):
        if j1 in used:
            continue
        chain = [j1]
        while len(chain) < 3:
            kids = list(model.children[chain[-1]])
            if len(kids) != 1:
                break
            k = kids[0]
            if _axis_in_joint_frame(model.joints[k]) is None:
                break
            if np.linalg.norm(model.jointPlacements[k].translation) > _TOL:
                break
            chain.append(k)
        if len(chain) < 3 or _axis_in_joint_frame(model.joints[j1]) is None:
            continue
        a, b, c = chain
        names = [model.names[j] for j in chain]
        reasons = []
        for j in (a, b):
            if not _is_zero_inertia(model.inertias[j]):
                reasons.append(
                    f"the link after joint {model.names[j]!r} has mass "
                    f"{model.inertias[j].mass:g} kg (must be massless)"
                )
            for f in model.frames:
                if f.parentJoint == j and f.type not in (pin.FrameType.JOINT, pin.FrameType.BODY):
                    reasons.append(f"frame {f.name!r} is attached to joint {model.names[j]!r}")
                if f.parentJoint == j and f.type == pin.FrameType.BODY and f.name in visual_links:
                    reasons.append(f"link {f.name!r} between the joints has visual geometry")
        r12 = model.jointPlacements[b].rotation
        r23 = model.jointPlacements[c].rotation
        axes = [
            _axis_in_joint_frame(model.joints[a]),
            r12 @ _axis_in_joint_frame(model.joints[b]),
            r12 @ r23 @ _axis_in_joint_frame(model.joints[c]),
        ]
        for i in range(3):
            for k in range(i + 1, 3):
                d = abs(float(axes[i] @ axes[k]))
                if d > 1e-9:
                    reasons.append(
                        f"axes of {names[i]!r} and {names[k]!r} are not orthogonal "
                        f"(|cos| = {d:.3g})"
                    )
        if reasons:
            if strict:
                raise BallJointFusionError(
                    "this chain of three revolute joints at one point cannot be fused into a "
                    "ball joint: " + "; ".join(reasons),
                    file=path, element=", ".join(names),
                    valid="three revolute joints at one point, mutually orthogonal axes, "
                    "massless intermediate links without geometry or frames",
                )
            problems += reasons
            continue
        chains.append((a, b, c))
        used.update(chain)
    if strict and not chains:
        raise BallJointFusionError(
            "fusion was required but the model has no chain of three revolute joints at one "
            "point", file=path,
            valid="three revolute joints at one point joined by massless links",
        )
    return chains


def _ball_name(model: pin.Model, chain: tuple[int, int, int]) -> str:
    names = [model.names[j] for j in chain]
    prefix = os.path.commonprefix(names).rstrip("_-. ")
    if not prefix or model.existJointName(prefix):
        prefix = names[0] + "_ball"
    return prefix


def fuse_chains(
    src: pin.Model, chains: list[tuple[int, int, int]]
) -> tuple[pin.Model, tuple[FusedBallJoint, ...]]:
    """Rebuild ``src`` with each chain replaced by one spherical joint."""
    first = {c[0]: c for c in chains}
    inner = {j for c in chains for j in c[:2]}
    dst = pin.Model()
    dst.name = src.name
    dst.gravity = src.gravity
    jmap = {0: 0}  # src joint -> dst joint
    records = []
    limits = []  # (dst joint, src joint or None)
    for j in range(1, src.njoints):
        if j in inner:
            continue
        if any(j == c[2] for c in chains):
            chain = next(c for c in chains if c[2] == j)
            a, b, c = chain
            placement = src.jointPlacements[a] * src.jointPlacements[b] * src.jointPlacements[c]
            name = _ball_name(src, chain)
            jid = dst.addJoint(jmap[src.parents[a]], pin.JointModelSpherical(), placement, name)
            r12 = src.jointPlacements[b].rotation
            r23 = src.jointPlacements[c].rotation
            axes = (
                _axis_in_joint_frame(src.joints[a]),
                r12 @ _axis_in_joint_frame(src.joints[b]),
                r12 @ r23 @ _axis_in_joint_frame(src.joints[c]),
            )
            records.append(
                FusedBallJoint(name, tuple(src.names[k] for k in chain), axes, r12 @ r23)
            )
            for k in chain:
                jmap[k] = jid
            limits.append((jid, None))
        else:
            jid = dst.addJoint(jmap[src.parents[j]], src.joints[j], src.jointPlacements[j],
                               src.names[j])
            jmap[j] = jid
            limits.append((jid, j))
        dst.appendBodyToJoint(jid, src.inertias[j], pin.SE3.Identity())
    _copy_limits(src, dst, limits)

    fmap: dict[int, int] = {0: 0}
    dropped_parent: dict[int, int] = {}
    for fi, f in enumerate(src.frames):
        if fi == 0:
            continue
        if f.parentJoint in inner or (f.type == pin.FrameType.JOINT and f.parentJoint in first):
            # frames of the intermediate joints and links disappear with them
            dropped_parent[fi] = f.parentFrame
            continue
        parent_frame = f.parentFrame
        while parent_frame in dropped_parent:
            parent_frame = dropped_parent[parent_frame]
        if f.type == pin.FrameType.JOINT:
            new = dst.addJointFrame(jmap[f.parentJoint], fmap.get(parent_frame, 0))
            fmap[fi] = new
            continue
        frame = pin.Frame(f.name, jmap[f.parentJoint], fmap.get(parent_frame, 0), f.placement,
                          f.type, f.inertia)
        fmap[fi] = dst.addFrame(frame, False)
    return dst, tuple(records)


def _copy_limits(src: pin.Model, dst: pin.Model, pairs: list[tuple[int, int | None]]) -> None:
    lo_q, hi_q = dst.lowerPositionLimit.copy(), dst.upperPositionLimit.copy()
    vel, eff = dst.velocityLimit.copy(), dst.effortLimit.copy()
    for jd, js in pairs:
        d = dst.joints[jd]
        if js is None:
            lo_q[d.idx_q : d.idx_q + 4] = -1.0
            hi_q[d.idx_q : d.idx_q + 4] = 1.0
            continue
        s = src.joints[js]
        lo_q[d.idx_q : d.idx_q + d.nq] = src.lowerPositionLimit[s.idx_q : s.idx_q + s.nq]
        hi_q[d.idx_q : d.idx_q + d.nq] = src.upperPositionLimit[s.idx_q : s.idx_q + s.nq]
        vel[d.idx_v : d.idx_v + d.nv] = src.velocityLimit[s.idx_v : s.idx_v + s.nv]
        eff[d.idx_v : d.idx_v + d.nv] = src.effortLimit[s.idx_v : s.idx_v + s.nv]
    dst.lowerPositionLimit, dst.upperPositionLimit = lo_q, hi_q
    dst.velocityLimit, dst.effortLimit = vel, eff
