"""Reading MuJoCo MJCF files: the document, prepared for Pinocchio's parser.

One job: turning an MJCF file into an
:class:`~musclefinger.model.mjcf_document.MJCFDocument`, the flat XML that
``pinocchio.buildModelFromMJCF`` reads plus what Pinocchio drops (sites of the world body,
wrapping geoms, spatial tendons, muscle actuators), each placed in its body's frame.

What Pinocchio 4.1.0 needs around its MJCF parser (each measured on myoHand):

* ``<include file=...>`` is not followed: the included documents are inlined here
  (paths relative to the main file's folder, as MuJoCo resolves them), and repeated
  top-level sections (``worldbody``, ``tendon``, ``actuator``, ...) are merged;
* a ``<frame>`` element hides its children: each child's pose is composed with the
  frame's and the child moved up to the frame's parent;
* ``childclass`` is refused: it is replaced by an explicit ``class`` on every descendant
  element that has none (what ``childclass`` means), and removed;
* the root body's own pose is dropped and sites on bodies without joints lose rotations
  (both fixed after 4.1.0):
  :func:`~musclefinger.model.mjcf_pinocchio.pinocchio_mjcf_quirks` detects them on a
  two-body probe file, and :mod:`musclefinger.model.mjcf_pinocchio` places the sites from
  their bodies' frames, and inserts a pose-free wrapper body above a posed root body, only
  where they occur.

Written by hand because Pinocchio keeps none of the tendon data and has no public MJCF
document model; the XML is read with the standard library (no DTDs or entities: a
document type declaration is refused, so entity expansion cannot be abused).
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import MJCFParseError
from ..fileio import read_utf8
from .mjcf_document import (
    GEOM_TYPES,
    MJCFDocument,
    MJCFGeom,
    MJCFMuscle,
    MJCFSite,
    MJCFTendon,
    MJCFTendonElement,
)

__all__ = ["read_mjcf", "is_mjcf"]

#: Element types whose attributes come from ``<default>`` classes and whose pose a
#: ``<frame>`` moves.
_POSED = ("body", "geom", "site", "camera", "light", "frame")
_CLASSED = ("geom", "site", "joint", "camera", "light", "general", "muscle", "motor",
            "position", "velocity", "tendon", "spatial", "fixed", "mesh", "material",
            "equality", "pair")
_SECTIONS = ("worldbody", "tendon", "actuator", "asset", "contact", "equality", "sensor",
             "keyframe", "default", "extension", "custom", "deformable")


# --------------------------------------------------------------------------------------
# small numeric helpers (MuJoCo's conventions)
# --------------------------------------------------------------------------------------
def _floats(el: ET.Element, attr: str, n: int | None, path: Path, default=None):
    raw = el.get(attr)
    if raw is None:
        return default
    try:
        vals = tuple(float(x) for x in raw.split())
    except ValueError:
        vals = ()
    if (n is not None and len(vals) != n) or not vals or not all(map(math.isfinite, vals)):
        raise MJCFParseError(
            f"{attr} must be {n if n else 'some'} finite numbers", file=path,
            element=_describe(el), field=attr, value=raw,
            valid=f"{n} finite numbers" if n else "finite numbers")
    return vals


def _describe(el: ET.Element) -> str:
    name = el.get("name")
    return f"<{el.tag} name={name!r}>" if name else f"<{el.tag}>"


def quat_matrix(q) -> np.ndarray:
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def _matrix_quat(r: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    tr = np.trace(r)
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
        q = [0.0] * 4
        q[0] = (r[k, j] - r[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (r[j, i] + r[i, j]) / s
        q[1 + k] = (r[k, i] + r[i, k]) / s
    q = np.array(q)
    return q / np.linalg.norm(q)


def _axis_angle(axis, angle) -> np.ndarray:
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def _z_to(v) -> np.ndarray:
    """The minimal rotation taking the z axis to ``v`` (MuJoCo's ``zaxis``)."""
    v = np.asarray(v, dtype=float)
    v = v / np.linalg.norm(v)
    z = np.array([0.0, 0.0, 1.0])
    c = float(z @ v)
    axis = np.cross(z, v)
    s = float(np.linalg.norm(axis))
    if s < 1e-14:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    return _axis_angle(axis, math.atan2(s, c))


@dataclass(frozen=True)
class _Compiler:
    degree: bool = True
    eulerseq: str = "xyz"


def _orientation(el: ET.Element, comp: _Compiler, path: Path) -> np.ndarray | None:
    """The rotation an element's orientation attributes give (None if it has none)."""
    unit = math.pi / 180.0 if comp.degree else 1.0
    if el.get("quat") is not None:
        q = _floats(el, "quat", 4, path)
        if np.linalg.norm(q) < 1e-12:
            raise MJCFParseError("a quaternion must not be zero", file=path,
                                 element=_describe(el), field="quat", value=el.get("quat"))
        return quat_matrix(q)
    if el.get("axisangle") is not None:
        a = _floats(el, "axisangle", 4, path)
        return _axis_angle(a[:3], a[3] * unit)
    if el.get("euler") is not None:
        angles = _floats(el, "euler", 3, path)
        r = np.eye(3)
        for ch, ang in zip(comp.eulerseq, angles, strict=True):
            axis = np.eye(3)["xyzXYZ".index(ch) % 3]
            rot = _axis_angle(axis, ang * unit)
            r = r @ rot if ch.islower() else rot @ r
        return r
    if el.get("xyaxes") is not None:
        v = np.asarray(_floats(el, "xyaxes", 6, path))
        x = v[:3] / np.linalg.norm(v[:3])
        y = v[3:] - (v[3:] @ x) * x
        y = y / np.linalg.norm(y)
        return np.column_stack([x, y, np.cross(x, y)])
    if el.get("zaxis") is not None:
        return _z_to(_floats(el, "zaxis", 3, path))
    return None


_ORIENT_ATTRS = ("quat", "axisangle", "euler", "xyaxes", "zaxis")


# --------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------
def is_mjcf(path: Path) -> bool:
    """Whether a file looks like MJCF: an ``.xml`` / ``.mjcf`` file whose root is <mujoco>."""
    if path.suffix.lower() == ".mjcf":
        return True
    if path.suffix.lower() != ".xml":
        return False
    try:
        with open(path, "rb") as fh:
            head = fh.read(4096).decode("utf-8", errors="replace")
    except OSError:
        return False
    return "<mujoco" in head


def _parse(path: Path) -> ET.Element:
    text = read_utf8(path, MJCFParseError, "MJCF file", "an MJCF (XML) file encoded as UTF-8")
    if "<!DOCTYPE" in text or "<!ENTITY" in text:
        raise MJCFParseError(
            "MJCF files must not declare a document type or entities", file=path,
            field="<!DOCTYPE>", valid="a plain MJCF document (MuJoCo uses no DTD)")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        line, col = exc.position
        raise MJCFParseError(f"malformed XML: {exc}", file=path,
                             element=f"line {line}, column {col}",
                             valid="a well-formed MJCF document") from exc
    if root.tag != "mujoco":
        raise MJCFParseError("the root element is not <mujoco>", file=path,
                             element=f"<{root.tag}>",
                             valid="an MJCF document whose root element is <mujoco>")
    return root


def _inline_includes(root: ET.Element, base: Path, path: Path, seen: tuple[Path, ...]) -> None:
    """Replace every <include file=...> below ``root`` by the included document's children."""
    for parent in list(root.iter()):
        kids = list(parent)
        if not any(k.tag == "include" for k in kids):
            continue
        new: list[ET.Element] = []
        for k in kids:
            if k.tag != "include":
                new.append(k)
                continue
            fname = k.get("file")
            if not fname:
                raise MJCFParseError("<include> needs a file attribute", file=path,
                                     element="<include>", field="file")
            inc = (base / fname).resolve()
            if inc in seen:
                raise MJCFParseError("the includes form a cycle", file=path,
                                     element="<include>", field="file", value=fname)
            if not inc.is_file():
                raise MJCFParseError("the included file does not exist", file=path,
                                     element="<include>", field="file", value=fname,
                                     valid=f"a file relative to {base}")
            sub = _parse(inc)
            _inline_includes(sub, base, inc, seen + (inc,))
            new.extend(list(sub))
        for k in kids:
            parent.remove(k)
        parent.extend(new)


def _merge_sections(root: ET.Element) -> None:
    """One element per top-level section (MuJoCo allows repeats, Pinocchio reads one)."""
    first: dict[str, ET.Element] = {}
    for k in list(root):
        if k.tag == "compiler" and "compiler" in first:
            first["compiler"].attrib.update(k.attrib)
            root.remove(k)
        elif k.tag in _SECTIONS and k.tag != "default" and k.tag in first:
            first[k.tag].extend(list(k))
            root.remove(k)
        elif k.tag not in first:
            first[k.tag] = k
    defaults = [k for k in root if k.tag == "default"]
    if len(defaults) > 1:
        keep = defaults[0]
        for d in defaults[1:]:
            keep.extend(list(d))
            root.remove(d)


def _compiler(root: ET.Element, path: Path) -> tuple[_Compiler, ET.Element | None]:
    comp = root.find("compiler")
    if comp is None:
        return _Compiler(), None
    angle = comp.get("angle", "degree")
    if angle not in ("degree", "radian"):
        raise MJCFParseError("unknown compiler angle unit", file=path, element="<compiler>",
                             field="angle", value=angle, valid="degree or radian")
    seq = comp.get("eulerseq", "xyz")
    if len(seq) != 3 or any(c not in "xyzXYZ" for c in seq):
        raise MJCFParseError("invalid eulerseq", file=path, element="<compiler>",
                             field="eulerseq", value=seq, valid="three of x, y, z, X, Y, Z")
    return _Compiler(angle == "degree", seq), comp


class _Defaults:
    """Attributes of ``<default>`` classes, by class and element type, inherited."""

    def __init__(self, root: ET.Element) -> None:
        self.table: dict[str, dict[str, dict[str, str]]] = {}
        top = root.find("default")
        self.table["main"] = {}
        if top is not None:
            self._walk(top, "main", {})

    def _walk(self, el: ET.Element, name: str, inherited: dict[str, dict[str, str]]) -> None:
        own = {k: dict(v) for k, v in inherited.items()}
        for k in el:
            if k.tag != "default":
                own.setdefault(k.tag, {}).update(k.attrib)
        self.table[name] = own
        for k in el:
            if k.tag == "default":
                self._walk(k, k.get("class", ""), own)

    def attrs(self, tag: str, cls: str) -> dict[str, str]:
        return self.table.get(cls, {}).get(tag, {})


def _propagate_childclass(root: ET.Element, path: Path, classes: set[str]) -> None:
    """Write ``childclass`` as explicit ``class`` on the elements it governs, then drop it."""

    def walk(el: ET.Element, cls: str | None) -> None:
        own = el.get("childclass")
        if own is not None:
            if own not in classes:
                raise MJCFParseError("childclass names an unknown default class", file=path,
                                     element=_describe(el), field="childclass", value=own,
                                     valid=", ".join(sorted(classes)))
            cls = own
            del el.attrib["childclass"]
        for k in el:
            if cls is not None and k.tag in _CLASSED and "class" not in k.attrib:
                k.set("class", cls)
            if k.tag in ("body", "frame"):
                walk(k, cls)

    wb = root.find("worldbody")
    if wb is not None:
        walk(wb, None)


def _pose(el: ET.Element, comp: _Compiler, path: Path, defaults: dict[str, str] | None = None
          ) -> tuple[np.ndarray, np.ndarray]:
    merged = ET.Element(el.tag, {**(defaults or {}), **el.attrib})
    if any(a in el.attrib for a in _ORIENT_ATTRS):
        for a in _ORIENT_ATTRS:
            if a not in el.attrib:
                merged.attrib.pop(a, None)
    pos = np.asarray(_floats(merged, "pos", 3, path, (0.0, 0.0, 0.0)))
    rot = _orientation(merged, comp, path)
    return pos, (np.eye(3) if rot is None else rot)


def _set_pose(el: ET.Element, pos: np.ndarray, rot: np.ndarray) -> None:
    for a in _ORIENT_ATTRS:
        el.attrib.pop(a, None)
    el.set("pos", " ".join(repr(float(x)) for x in pos))
    el.set("quat", " ".join(repr(float(x)) for x in _matrix_quat(rot)))


def _fold_frames(root: ET.Element, comp: _Compiler, defaults: _Defaults, path: Path) -> None:
    """Compose every <frame>'s pose into its children and lift them to the frame's parent."""

    def fold(parent: ET.Element) -> None:
        changed = True
        while changed:
            changed = False
            kids = list(parent)
            for i, k in enumerate(kids):
                if k.tag != "frame":
                    continue
                fp, fr = _pose(k, comp, path)
                cls = k.get("childclass")
                lifted = []
                for c in k:
                    if cls is not None and c.tag in _CLASSED + ("body", "frame") \
                            and "class" not in c.attrib and c.tag not in ("body", "frame"):
                        c.set("class", cls)
                    if cls is not None and c.tag in ("body", "frame") \
                            and "childclass" not in c.attrib:
                        c.set("childclass", cls)
                    if c.tag == "joint":
                        jd = defaults.attrs("joint", c.get("class", "main"))
                        jp = np.asarray(_floats(c, "pos", 3, path, None)
                                        or _floats(ET.Element("j", jd), "pos", 3, path,
                                                   (0.0, 0.0, 0.0)))
                        ja = np.asarray(_floats(c, "axis", 3, path, None)
                                        or _floats(ET.Element("j", jd), "axis", 3, path,
                                                   (0.0, 0.0, 1.0)))
                        c.set("pos", " ".join(repr(float(x)) for x in fp + fr @ jp))
                        c.set("axis", " ".join(repr(float(x)) for x in fr @ ja))
                    elif c.tag in _POSED:
                        if c.get("fromto") is not None:
                            ft = np.asarray(_floats(c, "fromto", 6, path))
                            a, b = fp + fr @ ft[:3], fp + fr @ ft[3:]
                            c.set("fromto", " ".join(repr(float(x)) for x in (*a, *b)))
                        else:
                            d = (defaults.attrs(c.tag, c.get("class", "main"))
                                 if c.tag in ("geom", "site") else None)
                            cp, cr = _pose(c, comp, path, d)
                            _set_pose(c, fp + fr @ cp, fr @ cr)
                    lifted.append(c)
                parent.remove(k)
                for j, c in enumerate(lifted):
                    parent.insert(i + j, c)
                changed = True
                break
        for k in parent:
            if k.tag == "body":
                fold(k)

    wb = root.find("worldbody")
    if wb is not None:
        fold(wb)


def _geom_pose(el: ET.Element, d: dict[str, str], comp: _Compiler, path: Path
               ) -> tuple[np.ndarray, np.ndarray]:
    ft_el = el if el.get("fromto") is not None else (
        ET.Element("g", d) if d.get("fromto") is not None and el.get("pos") is None else None)
    if ft_el is not None:
        ft = np.asarray(_floats(ft_el, "fromto", 6, path))
        a, b = ft[:3], ft[3:]
        if np.linalg.norm(b - a) < 1e-12:
            raise MJCFParseError("fromto needs two distinct points", file=path,
                                 element=_describe(el), field="fromto", value=ft_el.get("fromto"))
        return 0.5 * (a + b), _z_to(b - a)
    return _pose(el, comp, path, d)


def _muscle_of(el: ET.Element, d: dict[str, str], path: Path) -> MJCFMuscle | None:
    attrs = {**d, **el.attrib}
    tendon = attrs.get("tendon")
    probe = ET.Element(el.tag, attrs)
    if el.tag == "muscle":
        rng = _floats(probe, "range", 2, path, (0.75, 1.05))
        vals = {k: _floats(probe, k, 1, path, (dv,))[0] for k, dv in (
            ("force", -1.0), ("scale", 200.0), ("lmin", 0.5), ("lmax", 1.6), ("vmax", 1.5),
            ("fpmax", 1.3), ("fvmax", 1.2))}
        tc = _floats(probe, "timeconst", 2, path, (0.01, 0.04))
    elif el.tag == "general" and attrs.get("gaintype") == "muscle":
        gp = list(_floats(probe, "gainprm", None, path, ()))
        full = [0.75, 1.05, -1.0, 200.0, 0.5, 1.6, 1.5, 1.3, 1.2]
        gp = gp + full[len(gp):] if len(gp) < 9 else gp[:9]
        rng = (gp[0], gp[1])
        vals = dict(zip(("force", "scale", "lmin", "lmax", "vmax", "fpmax", "fvmax"), gp[2:9],
                        strict=True))
        tc = tuple(_floats(probe, "dynprm", None, path, (0.01, 0.04))[:2])
    else:
        return None
    if tendon is None:
        raise MJCFParseError("a muscle actuator must act on a tendon", file=path,
                             element=_describe(el), field="tendon",
                             valid="tendon=<a spatial tendon's name>")
    lr = _floats(probe, "lengthrange", 2, path, (0.0, 0.0))
    return MJCFMuscle(el.get("name", tendon), tendon, (float(rng[0]), float(rng[1])),
                      float(vals["force"]), float(vals["scale"]), float(vals["lmin"]),
                      float(vals["lmax"]), float(vals["vmax"]), float(vals["fpmax"]),
                      float(vals["fvmax"]), (float(tc[0]), float(tc[1])),
                      (float(lr[0]), float(lr[1])))


def read_mjcf(path: str | os.PathLike) -> MJCFDocument:
    """Read an MJCF file: inline includes, fold frames, make classes explicit, collect the
    sites, geoms, spatial tendons and muscle actuators (see the module docstring).

    Raises
    ------
    MJCFParseError
        Malformed XML, a missing include, an unknown geom type, bad numbers, a tendon
        naming a site or geom the file lacks.
    """
    path = Path(path).resolve()
    root = _parse(path)
    _inline_includes(root, path.parent, path, (path,))
    _merge_sections(root)
    comp, comp_el = _compiler(root, path)
    defaults = _Defaults(root)
    _propagate_childclass(root, path, set(defaults.table))
    _fold_frames(root, comp, defaults, path)
    # folding may have moved a frame's childclass onto bodies: make those explicit too
    _propagate_childclass(root, path, set(defaults.table))

    meshdir = path.parent
    if comp_el is not None:
        for key in ("assetdir", "meshdir"):
            if comp_el.get(key):
                meshdir = (path.parent / comp_el.get(key)).resolve()
        comp_el.set("meshdir", str(meshdir))
        comp_el.attrib.pop("assetdir", None)
        comp_el.attrib.pop("texturedir", None)

    bodies: dict[str, str] = {}
    sites: dict[str, MJCFSite] = {}
    geoms: dict[str, MJCFGeom] = {}
    root_poses: dict[str, tuple] = {}
    counter: dict[str, int] = {}
    wb = root.find("worldbody")

    def collect(el: ET.Element, body: str) -> None:
        for k in el:
            cls = k.get("class", "main")
            if k.tag == "site" and k.get("name"):
                d = defaults.attrs("site", cls)
                pos, _ = _pose(k, comp, path, d)
                sites[k.get("name")] = MJCFSite(k.get("name"), body,
                                                tuple(float(x) for x in pos))
            elif k.tag == "geom":
                d = defaults.attrs("geom", cls)
                gtype = k.get("type", d.get("type", "sphere"))
                if gtype not in GEOM_TYPES:
                    raise MJCFParseError("unknown geom type", file=path, element=_describe(k),
                                         field="type", value=gtype,
                                         valid=", ".join(GEOM_TYPES))
                if not k.get("name"):  # a name of its own, to place its drawing later
                    counter[body] = counter.get(body, 0) + 1
                    k.set("name", f"{body}__geom{counter[body]}")
                if k.get("name"):
                    size = _floats(ET.Element("g", {**d, **k.attrib}), "size", None, path,
                                   (0.0,))
                    pos, rot = _geom_pose(k, d, comp, path)
                    geoms[k.get("name")] = MJCFGeom(
                        k.get("name"), body, gtype, tuple(float(x) for x in size),
                        tuple(float(x) for x in pos),
                        tuple(tuple(float(x) for x in row) for row in rot))
            elif k.tag == "body":
                name = k.get("name")
                if not name:
                    raise MJCFParseError("every body needs a name (tendons and frames are "
                                         "found by it)", file=path, element="<body>",
                                         field="name")
                bodies[name] = body
                if el is wb:
                    root_poses[name] = _pose(k, comp, path)
                collect(k, name)

    if wb is not None:
        collect(wb, "world")

    tendons: dict[str, MJCFTendon] = {}
    fixed: list[str] = []
    for sec in root.findall("tendon"):
        for t in sec:
            if t.tag == "fixed":
                fixed.append(t.get("name", ""))
                continue
            if t.tag != "spatial":
                continue
            name = t.get("name")
            if not name:
                raise MJCFParseError("a spatial tendon needs a name", file=path,
                                     element="<spatial>", field="name")
            elems = []

            def known(e, attr, names, verb, name=name):
                """The element's ``attr``, which must name one of ``names``."""
                v = e.get(attr, "")
                if v not in names:
                    raise MJCFParseError(
                        f"tendon {name!r} {verb} {attr} the model lacks", file=path,
                        element=f"tendon {name!r}", field=attr, value=v,
                        valid=f"one of the {len(names)} named {attr}s")
                return v

            for e in t:
                if e.tag == "site":
                    elems.append(MJCFTendonElement("site", known(e, "site", sites,
                                                                 "passes a")))
                elif e.tag == "geom":
                    g = known(e, "geom", geoms, "wraps a")
                    side = e.get("sidesite", "")
                    if side and side not in sites:
                        raise MJCFParseError(
                            f"tendon {name!r} names a side site the model lacks", file=path,
                            element=f"tendon {name!r}", field="sidesite", value=side)
                    elems.append(MJCFTendonElement("geom", g, side))
                elif e.tag == "pulley":
                    div = _floats(e, "divisor", 1, path, (1.0,))[0]
                    if not div > 0:
                        raise MJCFParseError("a pulley divisor must be positive", file=path,
                                             element=f"tendon {name!r}", field="divisor",
                                             value=e.get("divisor"), valid="> 0")
                    elems.append(MJCFTendonElement("pulley", divisor=float(div)))
            tendons[name] = MJCFTendon(name, tuple(elems))

    muscles = []
    for sec in root.findall("actuator"):
        for a in sec:
            m = _muscle_of(a, defaults.attrs(a.tag, a.get("class", "main")), path)
            if m is not None:
                muscles.append(m)

    _split_multi_joint_bodies(wb)
    top = root.find("default")
    if top is not None and top.get("class") is None:
        top.set("class", "main")  # the name MuJoCo gives it, for the explicit classes
    xml = ET.tostring(root, encoding="unicode")
    return MJCFDocument(path, root.get("model") or path.stem, xml, bodies, sites, geoms,
                        tendons, tuple(fixed), tuple(muscles), meshdir, root_poses)


# --------------------------------------------------------------------------------------
# Pinocchio
# --------------------------------------------------------------------------------------
_JOINT_TAGS = ("joint", "freejoint")


def _split_multi_joint_bodies(wb: ET.Element | None) -> None:
    """Give every joint its own body: a body with joints j1..jn becomes n-1 massless
    wrapper bodies ``<name>__<j_k>`` (one joint each, the first one posed as the body)
    around the body itself, which keeps the last joint, its name, inertia, geoms, sites
    and children at the identity pose.

    MuJoCo composes a body's joints in order, each about its axis in the frame left by
    the previous ones; nested bodies at the identity pose do exactly that. Pinocchio
    would build a ``JointModelComposite``, which the CasADi mirror does not support.
    """
    if wb is None:
        return
    for body in list(wb.iter("body")):
        joints = [k for k in body if k.tag in _JOINT_TAGS]
        if len(joints) < 2:
            continue
        parent = next(p for p in wb.iter() if body in list(p))
        idx = list(parent).index(body)
        parent.remove(body)
        outer = None
        inner_parent = parent
        for j in joints[:-1]:
            body.remove(j)
            w = ET.Element("body", {"name": f"{body.get('name')}__{j.get('name', 'joint')}"})
            if outer is None:
                for a in ("pos",) + _ORIENT_ATTRS:
                    if a in body.attrib:
                        w.set(a, body.attrib.pop(a))
                outer = w
                inner_parent.insert(idx, w)
            else:
                inner_parent.append(w)
            w.append(j)
            inner_parent = w
        inner_parent.append(body)
