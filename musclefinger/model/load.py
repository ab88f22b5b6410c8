"""Loading skeletal models from URDF or MJCF into Pinocchio.

One job: turning a model file (or a bundled, robot or MyoSuite name) into a checked
:class:`~musclefinger.model.Model`.

:func:`load_model` reads a URDF file (or a bundled model, or an example-robot-data robot
by name) with Pinocchio's own URDF parser, checked before and after
(:mod:`musclefinger.model.urdf`), and fuses chains of three revolute joints into ball
joints (:mod:`musclefinger.model.fusion`); an MJCF file (or a MyoSuite name,
:mod:`musclefinger.model.myo`) goes through Pinocchio's MJCF parser
(:mod:`musclefinger.model.mjcf_pinocchio`).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Literal

import pinocchio as pin

from ..checks import boolean
from ..errors import ModelError, ModelFileError, UnknownNameError, URDFParseError
from .core import FusedBallJoint, Model
from .fusion import find_ball_chains, fuse_chains
from .locking import lock_joints
from .mjcf import is_mjcf
from .mjcf_pinocchio import build_mjcf_model
from .myo import MYO_MODELS, myo_model_path
from .sources import resolve_source
from .urdf import check_built_model, links_with_visuals, read_urdf

__all__ = ["load_model"]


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
        spherical joint (:mod:`musclefinger.model.fusion`); chains that do not qualify stay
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
        ``lock_joints(load_model(...), locked)``
        (:func:`~musclefinger.model.locking.lock_joints`). None: none.

    Returns
    -------
    Model
    """
    if locked is not None:
        return lock_joints(load_model(path_or_name, fuse_ball_joints=fuse_ball_joints,
                                      free_flyer=free_flyer, fingertip_frame=fingertip_frame,
                                      check_inertia=check_inertia), locked)
    if fuse_ball_joints not in (True, False, "require"):
        raise ModelError(
            "invalid fuse_ball_joints", field="fuse_ball_joints", value=fuse_ball_joints,
            valid="True, False or 'require'",
        )
    boolean(free_flyer, "free_flyer")
    boolean(check_inertia, "check_inertia")
    if not isinstance(path_or_name, (str, os.PathLike)):
        raise ModelFileError("a model is a URDF path or a model name", field="path_or_name",
                             value=type(path_or_name).__name__,
                             valid="a str or path: a .urdf file, finger, arm, a robot name")
    if os.fspath(path_or_name) in MYO_MODELS:
        path, bundled = myo_model_path(os.fspath(path_or_name)), os.fspath(path_or_name)
    else:
        path, bundled = resolve_source(path_or_name)
    if is_mjcf(path):
        if free_flyer:
            raise ModelError("free_flyer is for URDF models; an MJCF model declares its "
                             "root joint itself (<freejoint/>)", file=path,
                             field="free_flyer", value=True, valid="False for MJCF")
        return _load_mjcf(path, bundled, fingertip_frame, bool(check_inertia))
    xml = read_urdf(path, bool(check_inertia))
    try:
        if free_flyer:
            unfused = pin.buildModelFromXML(xml, pin.JointModelFreeFlyer())
        else:
            unfused = pin.buildModelFromXML(xml)
    except (RuntimeError, ValueError, IndexError) as exc:
        raise URDFParseError(
            f"Pinocchio rejected the URDF: {exc}", file=path, valid="a URDF Pinocchio can read"
        ) from exc

    check_built_model(unfused, path, bool(check_inertia))
    fused: tuple[FusedBallJoint, ...] = ()
    model = unfused
    if fuse_ball_joints:
        visual_links = links_with_visuals(xml)
        chains = find_ball_chains(unfused, visual_links, path,
                                   strict=fuse_ball_joints == "require")
        if chains:
            model, fused = fuse_chains(unfused, chains)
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


def _load_mjcf(path: Path, name: str | None, fingertip_frame: str | None,
               check_inertia: bool) -> Model:
    """An MJCF model through Pinocchio's parser, with the workarounds of
    :func:`~musclefinger.model.mjcf_pinocchio.build_mjcf_model`."""
    pm, doc, xml = build_mjcf_model(path, check_inertia)
    label = name or doc.name
    tip = fingertip_frame
    if tip is not None and not pm.existFrame(tip):
        raise UnknownNameError("frame", tip, [f.name for f in pm.frames], file=path)
    pm.name = label
    return Model(pin=pm, name=label, source=path, fingertip_frame=tip, mjcf=doc, _mjcf_xml=xml)
