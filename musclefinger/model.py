"""Loading skeletal models from URDF into Pinocchio, with ball-joint fusion.

One job: turning a model file (or a bundled or robot name) into a checked
:class:`Model`; the URDF checks before and after Pinocchio reads it are part of that.

:func:`load_model` reads a URDF file (or a bundled model, or an example-robot-data robot
by name) with Pinocchio's own URDF parser and returns a :class:`Model`: the
``pinocchio.Model``, its visual geometry, and the names users need.

Ball-joint fusion
-----------------
URDF has no ball joint. A ball joint is conventionally written as three revolute joints
whose origins coincide, about mutually orthogonal axes, linked by massless links that
carry nothing else. Pinocchio reads that as three revolute joints (a gimbal, singular
when the middle angle reaches +-pi/2). :func:`load_model` detects such chains and rebuilds
the model with one ``pinocchio.JointModelSpherical`` in their place (unit quaternion,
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

import dataclasses
import functools
import importlib.metadata
import os
import re
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Literal

import numpy as np
import pinocchio as pin

from .errors import (
    BallJointFusionError,
    MissingDependencyError,
    MJCFParseError,
    ModelError,
    ModelFileError,
    UnknownNameError,
    URDFParseError,
)
from .joints import JointKind, joint_axis, joint_kind
from .mjcf import (
    MJCFDocument,
    build_pinocchio,
    build_pinocchio_geometry,
    is_mjcf,
    pinocchio_mjcf_quirks,
    pinocchio_xml,
    read_mjcf,
)
from .myo import MYO_MODELS, myo_model_path

__all__ = [
    "Model",
    "FusedBallJoint",
    "load_model",
    "bundled_models",
    "bundled_path",
    "bundled_dir",
    "example_robot_names",
    "example_robot_urdf",
]

BUNDLED = ("finger", "arm", "cartpole", "double_pendulum", "index7")
_TOL = 1e-9
ROBOTS_HINT = "install the optional extra: pip install 'musclefinger[robots]'"


# --------------------------------------------------------------------------------------
# finding files
# --------------------------------------------------------------------------------------
def bundled_dir() -> Path:
    """The folder of the bundled URDFs, in an installed package or in the source tree.

    Installed, the top-level ``models/`` folder is the package ``musclefinger.bundled``;
    when the source tree itself is imported (``python -m pytest`` in a checkout puts it
    first on ``sys.path``) that package does not exist and ``models/urdf`` is used.
    """
    try:
        return Path(str(resources.files("musclefinger.bundled") / "urdf"))
    except ModuleNotFoundError:
        return Path(__file__).resolve().parents[1] / "models" / "urdf"


def bundled_models() -> tuple[str, ...]:
    """Names of the models shipped with musclefinger."""
    return BUNDLED


def bundled_path(name: str, suffix: str = ".urdf") -> Path:
    """Path of a bundled file: ``bundled_path("finger")``, ``("finger", "_muscles.toml")``."""
    if name not in BUNDLED:
        raise UnknownNameError("bundled model", name, BUNDLED)
    return bundled_dir() / f"{name}{suffix}"


@functools.lru_cache(maxsize=1)
def _example_robot_index() -> tuple[Path, dict[str, Path]] | None:
    """The example-robot-data ``share`` folder and its URDFs by name, or None if absent.

    The wheel installs data only (no Python module), so the files are found from the
    installed distribution's file list. A URDF is named by its file stem; stems that occur
    more than once are also reachable as ``<description>/<stem>``.
    """
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return None
    urdfs = [f for f in (dist.files or []) if str(f).endswith(".urdf") and "robots/" in str(f)]
    if not urdfs:
        return None
    index: dict[str, Path] = {}
    counts: dict[str, int] = {}
    for f in urdfs:
        counts[Path(str(f)).stem] = counts.get(Path(str(f)).stem, 0) + 1
    share: Path | None = None
    for f in sorted(urdfs, key=str):
        path = Path(str(dist.locate_file(f)))
        parts = Path(str(f)).parts
        desc = parts[parts.index("robots") + 1]
        stem = path.stem
        index[f"{desc}/{stem}"] = path
        if counts[stem] == 1:
            index[stem] = path
        if share is None:
            share = Path(*path.parts[: len(path.parts) - len(parts) + parts.index("robots") - 1])
    assert share is not None  # noqa: S101 - internal invariant, not input checking
    return share, index


def example_robot_names() -> tuple[str, ...]:
    """Names of the example-robot-data URDFs (empty if the ``robots`` extra is absent)."""
    idx = _example_robot_index()
    return tuple(sorted(idx[1])) if idx else ()


def example_robot_urdf(name: str) -> Path:
    """Path of an example-robot-data URDF by name (e.g. ``"panda"``, ``"solo12"``)."""
    idx = _example_robot_index()
    if idx is None:
        raise MissingDependencyError(
            f"{name!r} is not a bundled model or an existing file, and example-robot-data "
            "is not installed",
            value=name,
            valid=", ".join(BUNDLED) + ", a URDF path, or an example-robot-data name",
            hint=ROBOTS_HINT,
        )
    if name not in idx[1]:
        raise UnknownNameError("model", name, list(BUNDLED) + list(idx[1]))
    return idx[1][name]


def _package_dirs(urdf: Path) -> list[str]:
    dirs = [str(urdf.parent)]
    idx = _example_robot_index()
    if idx is not None:
        dirs.append(str(idx[0]))
    dirs += [d for d in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if d]
    return dirs


# --------------------------------------------------------------------------------------
# the model object
# --------------------------------------------------------------------------------------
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
        For a model with locked joints (:meth:`lock`): the model without them (None
        otherwise). Muscle sets and visual geometry are built on it and carried over.
    locked_joints:
        Joint name -> its values in the full model's configuration [rad or m], for the
        joints :meth:`lock` welded (empty otherwise).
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
        """The neutral configuration (the straight finger / horizontal arm)."""
        return pin.neutral(self.pin)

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
        from .checks import finite_array

        g = finite_array(gravity_m_s2, "gravity", (3,), unit="m/s^2")
        pm = pin.Model(self.pin)
        pm.gravity = pin.Motion(np.concatenate([g, np.zeros(3)]))
        return dataclasses.replace(self, pin=pm)

    # -- locked joints -------------------------------------------------------------------
    def lock(self, locked: Mapping[str, float | Sequence[float]]) -> Model:
        """A copy with the joints of ``locked`` (name -> value [rad or m]) welded there.

        Pinocchio's ``buildReducedModel`` does the numerics; see
        :mod:`musclefinger.locking`. The configuration and tangent vectors of the result
        hold the free joints only.
        """
        from .locking import lock_joints

        return lock_joints(self, locked)

    def full_configuration(self, q: np.ndarray) -> np.ndarray:
        """The full model's configuration for a configuration ``q`` of this model (the
        locked joints at their values); ``q`` itself without locked joints."""
        from .checks import finite_array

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
        from .checks import finite_array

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
        """Visual geometry from the URDF or MJCF (None if the file has no visuals)."""
        if self.full is not None:
            from .locking import reduced_geometry

            geom = self.full.visual
            return None if geom is None else reduced_geometry(self, geom)
        if self._mjcf_xml:
            return _mjcf_visual(self)
        if not self._urdf_xml or "<visual" not in self._urdf_xml:
            return None
        try:
            geom = pin.buildGeomFromUrdfString(
                self.pin, self._urdf_xml, pin.GeometryType.VISUAL,
                package_dirs=_package_dirs(self.source) if self.source else [],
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
        }


# --------------------------------------------------------------------------------------
# loading
# --------------------------------------------------------------------------------------
def _resolve(path_or_name: str | os.PathLike) -> tuple[Path, str | None]:
    """A URDF path and, for bundled models, their name."""
    s = os.fspath(path_or_name)
    if s in BUNDLED:
        return bundled_path(s), s
    p = Path(s).expanduser()
    if p.suffix.lower() in (".urdf", ".xml", ".mjcf") or os.sep in s or p.exists():
        if not p.exists():
            raise ModelFileError(
                "model file not found", file=p,
                valid="an existing .urdf or MJCF .xml file, or a bundled name: "
                + ", ".join(BUNDLED),
            )
        if p.is_dir():
            raise ModelFileError("expected a URDF file, got a folder", file=p)
        return p.resolve(), None
    return example_robot_urdf(s), None


_MESH_RE = re.compile(r'(<mesh\b[^>]*?\bfilename\s*=\s*")([^"]+)(")')


def _absolute_mesh_paths(xml: str, base: Path) -> str:
    """Rewrite relative mesh file names to absolute ones (relative to the URDF's folder)."""

    def fix(m: re.Match) -> str:
        fn = m.group(2)
        if "://" in fn or os.path.isabs(fn):
            return m.group(0)
        return m.group(1) + str((base / fn).resolve()) + m.group(3)

    return _MESH_RE.sub(fix, xml)


def _read_urdf(path: Path, check_inertia: bool = True) -> str:
    from .checks import read_utf8

    text = read_utf8(path, ModelFileError, "model file", "a URDF (XML) file encoded as UTF-8")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        line, col = exc.position
        raise URDFParseError(
            f"malformed XML: {exc}", file=path, element=f"line {line}, column {col}",
            valid="a well-formed URDF document",
        ) from exc
    if root.tag != "robot":
        raise URDFParseError(
            "the root element is not <robot>", file=path, element=f"<{root.tag}>",
            valid="a URDF document whose root element is <robot>",
        )
    _check_urdf_numbers(root, path, check_inertia)
    return _absolute_mesh_paths(text, path.parent)


_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def _numbers(text: str | None, n: int, path: Path, element: str, field: str,
             valid: str) -> np.ndarray:
    """``n`` finite numbers from an attribute's text; URDFParseError naming it otherwise."""
    try:
        vals = np.array([float(x) for x in (text or "").split()], dtype=float)
    except ValueError:
        vals = None
    if vals is None or vals.size != n or not np.all(np.isfinite(vals)):
        raise URDFParseError(
            f"{field} must be {n} finite number{'s' if n > 1 else ''}", file=path,
            element=element, field=field, value=text, valid=valid)
    return vals


def _check_origin(parent: ET.Element, path: Path, element: str, prefix: str) -> None:
    origin = parent.find("origin")
    if origin is None:
        return
    for attr in ("xyz", "rpy"):
        if origin.get(attr) is not None:
            _numbers(origin.get(attr), 3, path, element, f"{prefix}origin@{attr}",
                     "three finite numbers [m or rad]")


def _check_urdf_numbers(root: ET.Element, path: Path, check_inertia: bool = True) -> None:
    """Check the physical numbers of a URDF before Pinocchio parses it.

    Pinocchio's parser drops a NaN, inf or non-numeric mass or inertia with only a log
    line (the body then has mass 0) and accepts negative masses, inertias that are not
    positive semi-definite and zero-length joint axes (a singular mass matrix). Each is a
    :class:`URDFParseError` here naming the file, the link or joint, the attribute and
    its value. ``check_inertia=False`` turns the positive semi-definiteness check into a
    warning (some published robot descriptions violate it in tiny links).
    """
    for link in root.iter("link"):
        name = link.get("name", "?")
        inertial = link.find("inertial")
        if inertial is None:
            continue
        el = f"link {name!r}"
        _check_origin(inertial, path, el, "inertial/")
        mass_el = inertial.find("mass")
        if mass_el is None or mass_el.get("value") is None:
            raise URDFParseError("an <inertial> element needs <mass value=...>", file=path,
                                 element=el, field="inertial/mass@value",
                                 valid="a finite number >= 0 [kg]")
        mass = float(_numbers(mass_el.get("value"), 1, path, el, "inertial/mass@value",
                              "a finite number >= 0 [kg]")[0])
        if mass < 0:
            raise URDFParseError("a mass must not be negative", file=path, element=el,
                                 field="inertial/mass@value", value=mass_el.get("value"),
                                 valid="a finite number >= 0 [kg]")
        inertia_el = inertial.find("inertia")
        if inertia_el is None:
            continue
        vals = {}
        for key in _INERTIA_KEYS:
            raw = inertia_el.get(key, "0")
            vals[key] = float(_numbers(raw, 1, path, el, f"inertial/inertia@{key}",
                                       "a finite number [kg m^2]")[0])
        mat = np.array([[vals["ixx"], vals["ixy"], vals["ixz"]],
                        [vals["ixy"], vals["iyy"], vals["iyz"]],
                        [vals["ixz"], vals["iyz"], vals["izz"]]])
        eig = np.linalg.eigvalsh(mat)
        if eig[0] < -1e-12 * max(float(np.abs(eig).max()), 1e-300):
            err = URDFParseError(
                "the rotational inertia is not positive semi-definite", file=path,
                element=el, field="inertial/inertia",
                value={k: vals[k] for k in _INERTIA_KEYS},
                valid=f"a symmetric matrix with eigenvalues >= 0 (these: {eig.tolist()})",
                hint="load_model(..., check_inertia=False) accepts it with a warning")
            if check_inertia:
                raise err
            warnings.warn(str(err), RuntimeWarning, stacklevel=4)
    for joint in root.iter("joint"):
        name = joint.get("name", "?")
        el = f"joint {name!r}"
        _check_origin(joint, path, el, "")
        axis = joint.find("axis")
        if axis is not None and joint.get("type") in ("revolute", "continuous", "prismatic"):
            xyz = _numbers(axis.get("xyz", "1 0 0"), 3, path, el, "axis@xyz",
                           "three finite numbers, not all zero")
            if not np.linalg.norm(xyz) > 1e-12:
                raise URDFParseError("the joint axis has zero length", file=path, element=el,
                                     field="axis@xyz", value=axis.get("xyz"),
                                     valid="a non-zero direction, e.g. '0 0 1'")


def _check_built_model(model: pin.Model, path: Path, check_inertia: bool = True) -> None:
    """Check the inertias Pinocchio built (finite, mass >= 0, positive semi-definite)."""
    for i in range(1, model.njoints):
        body = model.inertias[i]
        mat = np.asarray(body.inertia, dtype=float)
        bad = (not np.isfinite(body.mass) or body.mass < 0
               or not np.all(np.isfinite(mat)) or not np.all(np.isfinite(body.lever)))
        if not bad and check_inertia:
            eig = np.linalg.eigvalsh(0.5 * (mat + mat.T))
            bad = eig[0] < -1e-12 * max(float(np.abs(eig).max()), 1e-300)
        if bad:
            raise URDFParseError(
                "the model Pinocchio built has a non-physical body inertia", file=path,
                element=f"the bodies of joint {model.names[i]!r}",
                value={"mass": float(body.mass), "inertia": mat.tolist()},
                valid="a finite mass >= 0 and a positive semi-definite inertia")


def load_model(
    path_or_name: str | os.PathLike,
    *,
    fuse_ball_joints: bool | Literal["require"] = True,
    free_flyer: bool = False,
    fingertip_frame: str | None = None,
    check_inertia: bool = True,
    locked: Mapping[str, float | Sequence[float]] | None = None,
) -> Model:
    """Load a skeletal model from URDF into Pinocchio.

    Parameters
    ----------
    path_or_name:
        A URDF file, a bundled model name (``"finger"``, ``"arm"``), or, with the
        ``robots`` extra installed, an example-robot-data robot name (``"panda"``, ...).
    fuse_ball_joints:
        ``True`` (default): fuse every qualifying chain of three revolute joints into one
        spherical joint (see the module docstring); chains that do not qualify stay
        revolute. ``False``: never fuse. ``"require"``: every chain of three revolute
        joints with coincident origins must qualify, and at least one must exist;
        otherwise :class:`~musclefinger.errors.BallJointFusionError`.
    free_flyer:
        Add a free-flyer root joint (``JointModelFreeFlyer``).
    fingertip_frame:
        Name of the fingertip frame; defaults to a frame named ``fingertip`` if any.
    check_inertia:
        Refuse (default) a link whose rotational inertia is not positive semi-definite;
        ``False``: accept it with a warning. NaN, infinite, non-numeric or negative
        masses and inertias and zero-length joint axes are always refused
        (:class:`~musclefinger.errors.URDFParseError` naming the link or joint).
    locked:
        Joints to weld at given values, name -> value [rad or m] (``nq`` numbers for a
        joint with more than one coordinate): the model returned is
        ``load_model(...).lock(locked)`` (:mod:`musclefinger.locking`). None: none.

    Returns
    -------
    Model
    """
    if locked is not None:
        return load_model(path_or_name, fuse_ball_joints=fuse_ball_joints,
                          free_flyer=free_flyer, fingertip_frame=fingertip_frame,
                          check_inertia=check_inertia).lock(locked)
    if fuse_ball_joints not in (True, False, "require"):
        raise ModelError(
            "invalid fuse_ball_joints", field="fuse_ball_joints", value=fuse_ball_joints,
            valid="True, False or 'require'",
        )
    from .checks import boolean

    boolean(free_flyer, "free_flyer")
    boolean(check_inertia, "check_inertia")
    if not isinstance(path_or_name, (str, os.PathLike)):
        raise ModelFileError("a model is a URDF path or a model name", field="path_or_name",
                             value=type(path_or_name).__name__,
                             valid="a str or path: a .urdf file, finger, arm, a robot name")
    if os.fspath(path_or_name) in MYO_MODELS:
        path, bundled = myo_model_path(os.fspath(path_or_name)), os.fspath(path_or_name)
    else:
        path, bundled = _resolve(path_or_name)
    if is_mjcf(path):
        if free_flyer:
            raise ModelError("free_flyer is for URDF models; an MJCF model declares its "
                             "root joint itself (<freejoint/>)", file=path,
                             field="free_flyer", value=True, valid="False for MJCF")
        return _load_mjcf(path, bundled, fingertip_frame, bool(check_inertia))
    xml = _read_urdf(path, bool(check_inertia))
    try:
        if free_flyer:
            unfused = pin.buildModelFromXML(xml, pin.JointModelFreeFlyer())
        else:
            unfused = pin.buildModelFromXML(xml)
    except (RuntimeError, ValueError, IndexError) as exc:
        raise URDFParseError(
            f"Pinocchio rejected the URDF: {exc}", file=path, valid="a URDF Pinocchio can read"
        ) from exc

    _check_built_model(unfused, path, bool(check_inertia))
    fused: tuple[FusedBallJoint, ...] = ()
    model = unfused
    if fuse_ball_joints:
        visual_links = _links_with_visuals(xml)
        chains = _find_ball_chains(unfused, visual_links, path,
                                   strict=fuse_ball_joints == "require")
        if chains:
            model, fused = _fuse(unfused, chains)
    name = bundled or unfused.name or path.stem
    tip = fingertip_frame
    if tip is None and model.existFrame("fingertip"):
        tip = "fingertip"
    elif tip is not None and not model.existFrame(tip):
        raise UnknownNameError("frame", tip, [f.name for f in model.frames], file=path)
    model.name = name
    return Model(
        pin=model,
        name=name,
        source=path,
        fused=fused,
        unfused=unfused if fused else None,
        fingertip_frame=tip,
        free_flyer=free_flyer,
        _urdf_xml=xml,
    )


def _body_frame(pm: pin.Model, body: str) -> tuple[int, int, pin.SE3]:
    """(parent joint, frame id, placement) of an MJCF body's frame ("world": universe)."""
    if body == "world":
        return 0, 0, pin.SE3.Identity()
    fid = pm.getFrameId(body, pin.FrameType.BODY)
    return pm.frames[fid].parentJoint, fid, pm.frames[fid].placement


def _mjcf_visual(model: Model) -> pin.GeometryModel:
    """Pinocchio's geometry of an MJCF model; where the installed Pinocchio misplaces
    sites it misplaces geoms too, so each is placed from its body's frame."""
    geom = build_pinocchio_geometry(model.pin, model._mjcf_xml, model.source)
    quirks = pinocchio_mjcf_quirks()
    if quirks["sites_misplaced"] or quirks["root_pose_dropped"]:
        for go in geom.geometryObjects:
            g = model.mjcf.geoms.get(go.name)
            if g is None:
                continue
            parent, fid, body = _body_frame(model.pin, g.body)
            go.parentJoint = parent
            go.parentFrame = fid
            go.placement = body * pin.SE3(np.array(g.rotation), np.array(g.position_m))
    return geom


def _load_mjcf(path: Path, name: str | None, fingertip_frame: str | None,
               check_inertia: bool) -> Model:
    """An MJCF model through Pinocchio's parser, with the workarounds of
    :mod:`musclefinger.mjcf`: sites of the world body (which Pinocchio drops) are added as
    frames of the universe, and, where :func:`~musclefinger.mjcf.pinocchio_mjcf_quirks`
    finds the installed Pinocchio misplaces them, sites are placed from their bodies'
    frames and posed root bodies get a pose-free wrapper body."""
    doc = read_mjcf(path)
    quirks = pinocchio_mjcf_quirks()
    wrap = ()
    if quirks["root_pose_dropped"]:
        wrap = tuple(b for b, (pos, rot) in doc.root_poses.items()
                     if np.linalg.norm(pos) > 0 or np.linalg.norm(rot - np.eye(3)) > 0)
    xml = pinocchio_xml(doc.xml, wrap)
    pm = build_pinocchio(xml, path)
    _check_built_model(pm, path, check_inertia)
    for site in doc.sites.values():
        if site.body == "world":
            parent, frame_id = 0, 0
            body_placement = pin.SE3.Identity()
        else:
            frame_id = pm.getFrameId(site.body, pin.FrameType.BODY)
            parent = pm.frames[frame_id].parentJoint
            body_placement = pm.frames[frame_id].placement
        placement = body_placement * pin.SE3(np.eye(3), np.array(site.position_m))
        if pm.existFrame(site.name, pin.FrameType.OP_FRAME):
            fid = pm.getFrameId(site.name, pin.FrameType.OP_FRAME)
            if quirks["sites_misplaced"]:
                frame = pm.frames[fid]
                frame.placement = placement
                pm.frames[fid] = frame
        else:
            pm.addFrame(pin.Frame(site.name, parent, frame_id, placement,
                                  pin.FrameType.OP_FRAME), False)
    wrap_geoms = {e.name for t in doc.tendons.values() for e in t.elements if e.kind == "geom"}
    for gname in sorted(wrap_geoms):
        geom = doc.geoms[gname]
        if pm.existFrame(gname):
            raise MJCFParseError(
                "a wrapping geom's name is also the name of a body, joint or site (the "
                "geom's frame is found by its name)", file=path, element=f"geom {gname!r}",
                field="name", value=gname, valid="a name no other element of the model has")
        if geom.body == "world":
            parent, frame_id, body_placement = 0, 0, pin.SE3.Identity()
        else:
            frame_id = pm.getFrameId(geom.body, pin.FrameType.BODY)
            parent = pm.frames[frame_id].parentJoint
            body_placement = pm.frames[frame_id].placement
        placement = body_placement * pin.SE3(np.array(geom.rotation), np.array(geom.position_m))
        pm.addFrame(pin.Frame(gname, parent, frame_id, placement, pin.FrameType.OP_FRAME), False)
    label = name or doc.name
    tip = fingertip_frame
    if tip is not None and not pm.existFrame(tip):
        raise UnknownNameError("frame", tip, [f.name for f in pm.frames], file=path)
    pm.name = label
    return Model(pin=pm, name=label, source=path, fingertip_frame=tip, mjcf=doc, _mjcf_xml=xml)


def _links_with_visuals(xml: str) -> set[str]:
    root = ET.fromstring(xml)
    return {ln.get("name", "") for ln in root.iter("link") if ln.find("visual") is not None}


def _is_zero_inertia(inertia: pin.Inertia) -> bool:
    return inertia.mass <= 0.0 and float(np.abs(inertia.inertia).max()) <= 0.0


def _axis_in_joint_frame(jmodel: pin.JointModel) -> np.ndarray | None:
    return joint_axis(jmodel) if joint_kind(jmodel) is JointKind.REVOLUTE else None


def _find_ball_chains(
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


def _fuse(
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


def model_identity(model: Model) -> dict[str, str | None]:
    """Which model file a model was loaded from: ``name``, ``file`` and its ``sha256``.

    ``file`` is the absolute path of the URDF (None for a model built in memory) and
    ``sha256`` the hex SHA-256 of its bytes (None without a readable file), so that a
    result can tell a custom URDF from a bundled one whose robot has the same name.
    """
    import hashlib

    source = getattr(model, "source", None)
    path = None if source is None else Path(source).resolve()
    digest = None
    if path is not None and path.is_file():
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
    return {"name": model.name, "file": None if path is None else str(path), "sha256": digest}
