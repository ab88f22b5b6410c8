"""Reading URDF files and checking the numbers of a model before and after Pinocchio.

One job: the URDF text Pinocchio is given (well-formed XML with a ``<robot>`` root, the
physical numbers checked, relative mesh paths made absolute) and the check of the
inertias Pinocchio built from a URDF or MJCF file.
"""

from __future__ import annotations

import os
import re
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import ModelFileError, URDFParseError
from ..fileio import read_utf8

__all__ = ["read_urdf", "check_built_model", "links_with_visuals"]


_MESH_RE = re.compile(r'(<mesh\b[^>]*?\bfilename\s*=\s*")([^"]+)(")')


def _absolute_mesh_paths(xml: str, base: Path) -> str:
    """Rewrite relative mesh file names to absolute ones (relative to the URDF's folder)."""

    def fix(m: re.Match) -> str:
        fn = m.group(2)
        if "://" in fn or os.path.isabs(fn):
            return m.group(0)
        return m.group(1) + str((base / fn).resolve()) + m.group(3)

    return _MESH_RE.sub(fix, xml)


def read_urdf(path: Path, check_inertia: bool = True) -> str:
    """The text of a URDF file as Pinocchio is given it: well-formed XML with a ``<robot>``
    root, its numbers checked (:func:`_check_urdf_numbers`), relative mesh paths made
    absolute. A :class:`~musclefinger.errors.URDFParseError` names what is wrong."""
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


def check_built_model(model: pin.Model, path: Path, check_inertia: bool = True) -> None:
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


def links_with_visuals(xml: str) -> set[str]:
    """Names of the links of a URDF text that have ``<visual>`` geometry."""
    root = ET.fromstring(xml)
    return {ln.get("name", "") for ln in root.iter("link") if ln.find("visual") is not None}
