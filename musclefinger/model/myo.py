"""MyoSuite's hand models by name, from the ``myo-sim`` wheel (the optional ``myo`` extra).

``myofinger`` is the wheel's legacy finger (``models/legacy/finger/myofinger_v0.xml``;
its maintainers call it a dummy, non-physiological model). ``myohand`` has no static
file since myo-sim 0.2.0: it is assembled with ``myo_sim.load_spec("myohand")`` (a MuJoCo
``MjSpec``) and written once, as flat MJCF, to the cache folder
(``$MUSCLEFINGER_CACHE_DIR`` or ``~/.cache/musclefinger``, under
``myo/<version>-<hash of the installation folder>/``: its mesh paths point into that
installation).

MuJoCo's XML writer (``MjSpec.to_xml``) prints numbers to six significant digits, which
moves some of myoHand's sites, geoms, quaternions and inertias by up to 5e-7 against the
spec itself. The flat file is therefore written at full precision: every numeric
attribute of a named body (and its inertial), site, geom, joint, mesh and tendon that the
writer rounded is written again from the spec's own double (the shortest text that reads
back to the same double; orientations given as Euler angles are turned into the
quaternion MuJoCo's compiler makes of them). ``tests/muscles/test_mjcf_tendons.py`` compares the
model compiled from the file with the spec's own.
Nothing of the wheel is copied into this package; both are Apache-2.0 (derived from
MoBL-ARMS and 2nd-Hand).
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import os
import tempfile
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from ..codegen import cache_dir
from ..errors import MissingDependencyError, UnknownNameError
from ..fileio import atomic_write_text

__all__ = ["MYO_MODELS", "myo_model_path", "myo_available"]

MYO_MODELS = ("myofinger", "myohand")
MYO_HINT = "install the optional extra: pip install 'musclefinger[myo]'"

#: Version of the flat file's writing (part of its cache key): 2 = full precision.
FLAT_FORMAT = 2

#: XML tag -> (the spec's collection, {XML attribute: the spec element's attribute}).
_FULL_PRECISION = {
    "body": ("bodies", {"pos": "pos", "quat": "quat"}),
    "site": ("sites", {"pos": "pos", "quat": "quat", "size": "size"}),
    "geom": ("geoms", {"pos": "pos", "quat": "quat", "size": "size", "mass": "mass",
                       "margin": "margin"}),
    "joint": ("joints", {"pos": "pos", "axis": "axis", "range": "range",
                         "armature": "armature", "damping": "damping"}),
    "mesh": ("meshes", {"scale": "scale"}),
    "spatial": ("tendons", {"springlength": "springlength", "width": "width"}),
}
#: A body's ``<inertial>``: XML attribute -> the compiled body's inertial quantity.
_INERTIAL = {"pos": "ipos", "quat": "iquat", "mass": "mass", "diaginertia": "inertia"}


def myo_available() -> bool:
    """Whether the ``myo-sim`` wheel is installed."""
    try:
        importlib.metadata.version("myo-sim")
    except importlib.metadata.PackageNotFoundError:
        return False
    return True


def _cache_root() -> Path:
    """The package's cache folder (:func:`musclefinger.codegen.cache_dir`); with the disk
    cache turned off (``MUSCLEFINGER_CACHE_DIR=""``) a per-user temporary folder, since the
    flat file must exist for MuJoCo and Pinocchio to read it."""
    folder = cache_dir()
    return folder if folder is not None else \
        Path(tempfile.gettempdir()) / f"musclefinger-{os.getuid()}"


def _exact_values(spec, obj, attr: str) -> np.ndarray:
    """The spec element's value of ``attr`` as doubles (a quaternion from Euler angles
    where the element's orientation is given so; NaN where it cannot be had exactly);
    ``spec`` None: ``obj`` is a mapping of compiled values."""
    if spec is None:
        return np.atleast_1d(np.asarray(obj[attr], dtype=float)).ravel()
    if attr == "quat" and hasattr(obj, "alt"):
        import mujoco

        kind = obj.alt.type
        if kind == mujoco.mjtOrientation.mjORIENTATION_EULER and not spec.compiler.degree:
            quat = np.zeros(4)
            mujoco.mju_euler2Quat(quat, np.asarray(obj.alt.euler, float),
                                  "".join(spec.compiler.eulerseq))
            return quat
        if kind != mujoco.mjtOrientation.mjORIENTATION_QUAT:
            return np.full(4, np.nan)
    return np.atleast_1d(np.asarray(getattr(obj, attr), dtype=float)).ravel()


def _rewrite(el, spec, obj, fields: dict[str, str]) -> None:
    """Write ``el``'s numeric attributes again from ``obj`` at full precision, where the
    written text is the spec's value rounded (within 1e-5 relative)."""
    for attr, name in fields.items():
        text = el.get(attr)
        if text is None:
            continue
        written = np.array([float(x) for x in text.split()])
        exact = _exact_values(spec, obj, name)[:written.size]
        if exact.size == written.size and np.allclose(written, exact, rtol=1e-5, atol=1e-9):
            el.set(attr, " ".join(repr(float(x)) for x in exact))


def _element_pairs(root, spec):
    """``(XML element, spec element)`` pairs: named elements by name; a body's unnamed
    geoms and sites with the spec body's unnamed ones, in order."""
    named = {tag: {o.name: o for o in getattr(spec, coll) if o.name}
             for tag, (coll, _) in _FULL_PRECISION.items()}
    for el in root.iter():
        obj = named.get(el.tag, {}).get(el.get("name"))
        if obj is not None:
            yield el, obj
        body = spec.worldbody if el.tag == "worldbody" else \
            named["body"].get(el.get("name")) if el.tag == "body" else None
        if body is None:
            continue
        for tag, coll in (("geom", "geoms"), ("site", "sites")):
            xml_unnamed = [c for c in el.findall(tag) if not c.get("name")]
            spec_unnamed = [o for o in getattr(body, coll) if not o.name]
            if len(xml_unnamed) == len(spec_unnamed):
                yield from zip(xml_unnamed, spec_unnamed, strict=True)


def full_precision_xml(spec, xml: str) -> str:
    """``xml`` (``spec.to_xml()``) with the numbers the writer rounded written again from
    the MuJoCo ``MjSpec`` ``spec`` at full precision (module docstring)."""
    root = ET.fromstring(xml)
    # inertials as MuJoCo's compiler makes them (a full inertia diagonalised: the writer
    # prints its principal axes and moments rounded)
    model = spec.compile()
    compiled_inertials = {
        model.body(i).name: {"ipos": model.body_ipos[i], "iquat": model.body_iquat[i],
                             "mass": model.body_mass[i], "inertia": model.body_inertia[i]}
        for i in range(model.nbody)}
    for el, obj in _element_pairs(root, spec):
        _rewrite(el, spec, obj, _FULL_PRECISION[el.tag][1])
        fromto = np.asarray(getattr(obj, "fromto", [np.nan]), dtype=float)
        if el.tag == "geom" and np.all(np.isfinite(fromto)) and "size" in el.attrib:
            # a geom given by its end points: the writer turned them into a rounded
            # centre, orientation and half-length; write the end points instead
            for attr in ("pos", "quat"):
                el.attrib.pop(attr, None)
            el.set("size", el.get("size").split()[0])
            el.set("fromto", " ".join(repr(float(x)) for x in fromto))
        if el.tag == "spatial" and np.all(np.asarray(obj.springlength) == -1.0):
            # the spring length is MuJoCo's to compute (the length at qpos0); the writer
            # prints the computed one rounded
            el.attrib.pop("springlength", None)
        if el.tag == "body":
            for inertial in el.findall("inertial"):
                _rewrite(inertial, None, compiled_inertials[el.get("name")], _INERTIAL)
    return ET.tostring(root, encoding="unicode")


def myo_model_path(name: str) -> Path:
    """The MJCF file of a MyoSuite model by name (``"myofinger"``, ``"myohand"``)."""
    if name not in MYO_MODELS:
        raise UnknownNameError("MyoSuite model", name, MYO_MODELS)
    if not myo_available():
        raise MissingDependencyError(
            f"{name!r} comes from MyoSuite's myo-sim wheel, which is not installed",
            value=name, valid=", ".join(MYO_MODELS), hint=MYO_HINT)
    import myo_sim

    root = Path(myo_sim.__file__).resolve().parent / "models"
    if name == "myofinger":
        return root / "legacy" / "finger" / "myofinger_v0.xml"
    version = importlib.metadata.version("myo-sim")
    # the flat XML names its meshes by absolute path into this installation: key it on
    # the installation too, so a removed or moved environment is never referenced
    where = hashlib.sha256(str(root).encode()).hexdigest()[:12]
    out = _cache_root() / "myo" / f"{version}-{where}-{FLAT_FORMAT}" / f"{name}.xml"
    if not out.is_file():
        import mujoco

        # myo-sim attaches its fragments with an empty prefix, which MuJoCo warns about:
        # as a Python warning (ignored here) and, unless a warning handler is installed,
        # in a MUJOCO_LOG.TXT it writes into the working directory (a handler that drops
        # the message for the call writes none)
        previous = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(lambda message: None)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                spec = myo_sim.load_spec(name)
                xml = full_precision_xml(spec, spec.to_xml())
        finally:
            mujoco.set_mju_user_warning(previous)
        atomic_write_text(out, xml)
    return out
