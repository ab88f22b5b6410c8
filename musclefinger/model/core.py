"""The model object: a ``pinocchio.Model`` with the names users need, and its fused ball joints.

One job: :class:`Model`, what :func:`~musclefinger.model.load_model` returns (the
``pinocchio.Model``, its visual geometry, names, configurations of a model with fused
ball joints (:mod:`musclefinger.model.fusion`) or locked joints
(:mod:`musclefinger.model.locking`)), and :class:`FusedBallJoint`, the record of one ball
joint fused from three revolute joints.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..checks import finite_array
from ..errors import ModelError, UnknownNameError
from .mjcf_document import MJCFDocument
from .mjcf_pinocchio import mjcf_geometry
from .reduction import build_reduced
from .scene import SceneObject, object_geometry
from .sources import package_dirs

__all__ = ["Model", "FusedBallJoint"]


@dataclass(frozen=True)
class FusedBallJoint:
    """Record of one ball joint fused from three revolute joints.

    Attributes
    ----------
    name:
        Name of the spherical joint in the fused model.
    revolute_joints:
        Names of the three revolute joints it replaces, in chain order.
    axes:
        Their unit axes, each expressed in the frame of the first joint at zero angles.
    offset_rotation:
        Rotation from the first joint's frame to the spherical joint's frame (the last
        revolute frame at zero angles).
    """

    name: str
    revolute_joints: tuple[str, str, str]
    axes: tuple[np.ndarray, np.ndarray, np.ndarray]
    offset_rotation: np.ndarray

    def rotation(self, angles: Sequence[float]) -> np.ndarray:
        """Rotation of the spherical joint for the three revolute angles [rad]."""
        r = np.eye(3)
        for axis, angle in zip(self.axes, angles, strict=True):
            r = r @ pin.exp3(np.asarray(axis) * float(angle))
        return self.offset_rotation.T @ r @ self.offset_rotation

    def quaternion(self, angles: Sequence[float]) -> np.ndarray:
        """The configuration (quaternion x, y, z, w) for three revolute angles [rad]."""
        return pin.Quaternion(self.rotation(angles)).coeffs().copy()


@dataclass(frozen=True, eq=False)
class Model:
    """A loaded skeletal model: the ``pinocchio.Model`` and the names users need.

    Attributes
    ----------
    pin:
        The ``pinocchio.Model`` (after ball-joint fusion, if any). Treat as read-only:
        create your own ``pin.Data`` with :meth:`create_data`.
    name:
        Model name (the URDF robot name, or the bundled name).
    source:
        The URDF file it was loaded from.
    fused:
        The ball joints created by fusion.
    unfused:
        The ``pinocchio.Model`` as Pinocchio read the URDF (None when nothing was fused).
    fingertip_frame:
        Name of the fingertip frame, if the model has one.
    free_flyer:
        Whether a free-flyer root joint was added.
    full:
        For a model with locked joints (:func:`~musclefinger.model.locking.lock_joints`):
        the model without them (None otherwise). Muscle sets and visual geometry are built
        on it and carried over.
    locked_joints:
        Joint name -> its values in the full model's configuration [rad or m], for the
        joints :func:`~musclefinger.model.locking.lock_joints` welded (empty otherwise).
    objects:
        Free objects added by :func:`~musclefinger.model.scene.add_objects`, each on a
        free-flyer joint of its name (empty otherwise).
    """

    pin: pin.Model
    name: str
    source: Path | None
    fused: tuple[FusedBallJoint, ...] = ()
    unfused: pin.Model | None = None
    fingertip_frame: str | None = None
    free_flyer: bool = False
    _urdf_xml: str = field(default="", repr=False)
    mjcf: MJCFDocument | None = field(default=None, repr=False)
    _mjcf_xml: str = field(default="", repr=False)
    full: Model | None = field(default=None, repr=False)
    locked_joints: Mapping[str, tuple[float, ...]] = field(default_factory=dict)
    objects: tuple[SceneObject, ...] = ()

    # -- names ---------------------------------------------------------------------------
    @property
    def nq(self) -> int:
        """Dimension of the configuration vector."""
        return int(self.pin.nq)

    @property
    def nv(self) -> int:
        """Dimension of the tangent (velocity) space."""
        return int(self.pin.nv)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names, universe excluded."""
        return tuple(self.pin.names)[1:]

    @property
    def joint_types(self) -> dict[str, str]:
        """Joint name -> Pinocchio short name (e.g. ``JointModelSpherical``)."""
        return {self.pin.names[i]: self.pin.joints[i].shortname()
                for i in range(1, self.pin.njoints)}

    @property
    def frame_names(self) -> tuple[str, ...]:
        """All frame names."""
        return tuple(f.name for f in self.pin.frames)

    @property
    def body_names(self) -> tuple[str, ...]:
        """Names of the links (Pinocchio BODY frames), including the fixed base link."""
        return tuple(f.name for f in self.pin.frames if f.type == pin.FrameType.BODY)

    @property
    def mass_kg(self) -> float:
        """Total mass of the moving bodies [kg]."""
        return float(sum(self.pin.inertias[i].mass for i in range(1, self.pin.njoints)))

    def frame_id(self, name: str) -> int:
        """Index of a frame by name; an :class:`UnknownNameError` suggests the closest name."""
        if not self.pin.existFrame(name):
            raise UnknownNameError("frame", name, self.frame_names, file=self.source)
        return int(self.pin.getFrameId(name))

    def joint_id(self, name: str) -> int:
        """Index of a joint by name."""
        if not self.pin.existJointName(name):
            raise UnknownNameError("joint", name, self.joint_names, file=self.source)
        return int(self.pin.getJointId(name))

    def create_data(self) -> pin.Data:
        """A fresh ``pinocchio.Data`` for this model."""
        return self.pin.createData()

    def neutral(self) -> np.ndarray:
        """The neutral configuration (the straight finger / horizontal arm), with every
        object (:attr:`objects`) at its initial pose."""
        q = pin.neutral(self.pin)
        for o in self.objects:
            j = self.pin.joints[self.pin.getJointId(o.name)]
            q[j.idx_q:j.idx_q + 7] = o.configuration
        return q

    def joint_tangent_slices(self) -> dict[str, slice]:
        """Joint name -> slice of the tangent (velocity) vector."""
        out = {}
        for i in range(1, self.pin.njoints):
            j = self.pin.joints[i]
            out[self.pin.names[i]] = slice(j.idx_v, j.idx_v + j.nv)
        return out

    def with_gravity(self, gravity_m_s2) -> Model:
        """A copy of this model with another gravity vector (world frame) [m/s^2].

        The ``pinocchio.Model`` is copied; this model is not changed.
        """
        g = finite_array(gravity_m_s2, "gravity", (3,), unit="m/s^2")
        pm = pin.Model(self.pin)
        pm.gravity = pin.Motion(np.concatenate([g, np.zeros(3)]))
        return dataclasses.replace(self, pin=pm)

    # -- locked joints -------------------------------------------------------------------
    def full_configuration(self, q: np.ndarray) -> np.ndarray:
        """The full model's configuration for a configuration ``q`` of this model (the
        locked joints at their values); ``q`` itself without locked joints."""
        q = finite_array(q, "q", (self.nq,), unit="rad or m")
        if self.full is None:
            return q
        out = self.full.neutral()
        for i in range(1, self.pin.njoints):
            j = self.pin.joints[i]
            jf = self.full.pin.joints[self.full.joint_id(self.pin.names[i])]
            out[jf.idx_q:jf.idx_q + jf.nq] = q[j.idx_q:j.idx_q + j.nq]
        for name, vals in self.locked_joints.items():
            jf = self.full.pin.joints[self.full.joint_id(name)]
            out[jf.idx_q:jf.idx_q + jf.nq] = vals
        return out

    def free_configuration(self, q_full: np.ndarray) -> np.ndarray:
        """The configuration of this model from one of the full model (locked joints
        dropped)."""
        if self.full is None:
            return finite_array(q_full, "q_full", (self.nq,), unit="rad or m")
        q_full = finite_array(q_full, "q_full", (self.full.nq,), unit="rad or m")
        out = self.neutral()
        for i in range(1, self.pin.njoints):
            j = self.pin.joints[i]
            jf = self.full.pin.joints[self.full.joint_id(self.pin.names[i])]
            out[j.idx_q:j.idx_q + j.nq] = q_full[jf.idx_q:jf.idx_q + jf.nq]
        return out

    @property
    def gravity(self) -> np.ndarray:
        """The model's gravity vector (world frame) [m/s^2]."""
        return np.array(self.pin.gravity.linear, dtype=float)

    # -- geometry ------------------------------------------------------------------------
    @functools.cached_property
    def visual(self) -> pin.GeometryModel | None:
        """Visual geometry from the URDF or MJCF (None if the file has no visuals), and the
        objects' primitives."""
        geom = self._file_visual()
        if not self.objects:
            return geom
        geom = pin.GeometryModel() if geom is None else geom.copy()
        for o in self.objects:
            jid = self.pin.getJointId(o.name)
            go = pin.GeometryObject(f"object_{o.name}", jid, self.pin.getFrameId(o.name),
                                    pin.SE3.Identity(), object_geometry(o))
            go.meshColor = np.array(o.color_rgba)
            geom.addGeometryObject(go)
        return geom

    def _file_visual(self) -> pin.GeometryModel | None:
        if self.full is not None:
            geom = self.full.visual
            if geom is None:
                return None
            # the full model's geometry placed on this model's joints
            ids = sorted(self.full.joint_id(n) for n in self.locked_joints)
            return build_reduced(self.full.pin, ids, self.full_configuration(self.neutral()),
                                 geom.copy())[1]
        if self._mjcf_xml:
            return mjcf_geometry(self.pin, self._mjcf_xml, self.source, self.mjcf)
        if not self._urdf_xml or "<visual" not in self._urdf_xml:
            return None
        try:
            geom = pin.buildGeomFromUrdfString(
                self.pin, self._urdf_xml, pin.GeometryType.VISUAL,
                package_dirs=package_dirs(self.source) if self.source else [],
            )
        except (RuntimeError, ValueError) as exc:
            raise ModelError(
                f"could not build the visual geometry: {exc}", file=self.source
            ) from exc
        return geom

    # -- fusion bookkeeping --------------------------------------------------------------
    def fuse_configuration(self, q_unfused: np.ndarray) -> np.ndarray:
        """Map a configuration of :attr:`unfused` (revolute angles) to one of :attr:`pin`."""
        if self.full is not None:
            return self.free_configuration(self.full.fuse_configuration(q_unfused))
        if self.unfused is None:
            return np.array(q_unfused, dtype=float)
        q_unfused = np.asarray(q_unfused, dtype=float)
        q = pin.neutral(self.pin)
        done = set()
        for ball in self.fused:
            ids = [self.unfused.getJointId(n) for n in ball.revolute_joints]
            angles = [q_unfused[self.unfused.joints[i].idx_q] for i in ids]
            jf = self.pin.joints[self.pin.getJointId(ball.name)]
            q[jf.idx_q : jf.idx_q + 4] = ball.quaternion(angles)
            done.update(ball.revolute_joints)
        for i in range(1, self.unfused.njoints):
            name = self.unfused.names[i]
            if name in done:
                continue
            ju = self.unfused.joints[i]
            jf = self.pin.joints[self.pin.getJointId(name)]
            q[jf.idx_q : jf.idx_q + jf.nq] = q_unfused[ju.idx_q : ju.idx_q + ju.nq]
        return q

    # -- summary -------------------------------------------------------------------------
    def summary(self) -> dict:
        """A JSON-ready description: nq, nv, mass, joints with types, frames."""
        return {
            "name": self.name,
            "source": str(self.source) if self.source else None,
            "nq": self.nq,
            "nv": self.nv,
            "mass_kg": self.mass_kg,
            "joints": [{"name": n, "type": t} for n, t in self.joint_types.items()],
            "frames": [
                {"name": f.name, "type": str(f.type).split(".")[-1],
                 "parent_joint": self.pin.names[f.parentJoint]}
                for f in self.pin.frames
            ],
            "fused_ball_joints": [
                {"name": b.name, "from": list(b.revolute_joints)} for b in self.fused
            ],
            "fingertip_frame": self.fingertip_frame,
            "free_flyer": self.free_flyer,
            "locked_joints": {k: list(v) for k, v in self.locked_joints.items()},
            "objects": [o.summary() for o in self.objects],
        }


def model_identity(model: Model) -> dict[str, str | None]:
    """Which model file a model was loaded from: ``name``, ``file`` and its ``sha256``.

    ``file`` is the absolute path of the URDF (None for a model built in memory) and
    ``sha256`` the hex SHA-256 of its bytes (None without a readable file), so that a
    result can tell a custom URDF from a bundled one whose robot has the same name.
    """
    source = getattr(model, "source", None)
    path = None if source is None else Path(source).resolve()
    digest = None
    if path is not None and path.is_file():
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
    return {"name": model.name, "file": None if path is None else str(path), "sha256": digest}

