"""MJCF models through Pinocchio's parser: the model, its frames, its visual geometry.

One job: building the ``pinocchio.Model`` and geometry of an MJCF document
(:mod:`musclefinger.model.mjcf`), with the workarounds the installed Pinocchio needs
(:func:`pinocchio_mjcf_quirks`, measured on a probe file): sites of the world body and
wrapping geoms become frames, misplaced sites and geoms are placed from their bodies'
frames, posed root bodies get a pose-free wrapper body.
"""

from __future__ import annotations

import functools
import tempfile
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import MJCFParseError
from .mjcf import quat_matrix, read_mjcf
from .mjcf_document import MJCFDocument
from .urdf import check_built_model

__all__ = [
    "build_pinocchio",
    "build_pinocchio_geometry",
    "pinocchio_xml",
    "pinocchio_mjcf_quirks",
    "build_mjcf_model",
    "mjcf_geometry",
]


def pinocchio_xml(xml: str, wrap_roots: tuple[str, ...] = ()) -> str:
    """The document as Pinocchio is given it: ``wrap_roots`` (top-level bodies) each put
    inside a pose-free wrapper body ``<name>__world`` (the root pose quirk of 4.1.0)."""
    if wrap_roots:
        root = ET.fromstring(xml)
        wb = root.find("worldbody")
        for i, k in enumerate(list(wb)):
            if k.tag == "body" and k.get("name") in wrap_roots:
                wrapper = ET.Element("body", {"name": f"{k.get('name')}__world"})
                wb.remove(k)
                wrapper.append(k)
                wb.insert(i, wrapper)
        xml = ET.tostring(root, encoding="unicode")
    return xml


def build_pinocchio(xml: str, path: Path, wrap_roots: tuple[str, ...] = ()):
    """``pinocchio.buildModelFromMJCF`` on an XML text (Pinocchio reads files only)."""
    xml = pinocchio_xml(xml, wrap_roots)
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "model.xml"
        f.write_text(xml, encoding="utf-8")
        try:
            return pin.buildModelFromMJCF(str(f))
        except (RuntimeError, ValueError, IndexError, TypeError) as exc:
            raise MJCFParseError(f"Pinocchio rejected the MJCF: {exc}", file=path,
                                 valid="an MJCF model Pinocchio's parser reads") from exc


def build_pinocchio_geometry(model, xml: str, path: Path):
    """The visual geometry (meshes and primitives) of an MJCF model, by Pinocchio.

    Meshes in MuJoCo's own binary format (``.msh``), which Pinocchio's mesh loader does
    not read, are left out with a warning (myoHand's scene has two), and so are planes
    and height fields (floors: unbounded in Pinocchio's geometry).
    """
    root = ET.fromstring(xml)
    dropped = set()
    for asset in root.findall("asset"):
        for mesh in list(asset.findall("mesh")):
            if mesh.get("file", "").lower().endswith(".msh"):
                dropped.add(mesh.get("name") or Path(mesh.get("file")).stem)
                asset.remove(mesh)
    n = 0
    for parent in list(root.iter()):
        for g in list(parent):
            if g.tag == "geom" and g.get("type") in ("plane", "hfield"):
                parent.remove(g)
            elif g.tag == "geom" and g.get("mesh") in dropped:
                parent.remove(g)
                n += 1
    if dropped:
        warnings.warn(f"{n} geoms with MuJoCo .msh meshes ({', '.join(sorted(dropped))}) are "
                      "not drawn: Pinocchio does not read that format", RuntimeWarning,
                      stacklevel=3)
    xml = ET.tostring(root, encoding="unicode")
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / "model.xml"
        f.write_text(xml, encoding="utf-8")
        try:
            return pin.buildGeomFromMJCF(model, str(f), pin.GeometryType.VISUAL)
        except (RuntimeError, ValueError, IndexError, TypeError) as exc:
            raise MJCFParseError(f"Pinocchio could not build the geometry: {exc}", file=path,
                                 valid="an MJCF model whose meshes Pinocchio reads") from exc


_Q1 = (0.9238795325112867, 0.3826834323650898, 0.0, 0.0)
_Q2 = (0.9238795325112867, 0.0, 0.3826834323650898, 0.0)
_Q3 = (0.9238795325112867, 0.0, 0.0, 0.3826834323650898)


def _q(q) -> str:
    return " ".join(repr(x) for x in q)


#: a posed root body, a jointed body, and two nested bodies without joints carrying a site
_PROBE = f"""<mujoco><compiler angle="radian"/><worldbody>
<body name="a" pos="0.1 0.2 0.3" quat="{_q(_Q1)}">
  <body name="c" pos="0 0 0.1" quat="{_q(_Q2)}"><joint name="j" type="hinge" axis="0 0 1"/>
    <geom type="sphere" size="0.01" mass="1"/>
    <body name="b" pos="0 0.1 0" quat="{_q(_Q3)}">
      <body name="e" pos="0 0.1 0" quat="{_q(_Q1)}"><site name="s" pos="0.01 0.02 0.03"/></body>
    </body>
  </body>
</body></worldbody></mujoco>"""


@functools.lru_cache(maxsize=1)
def pinocchio_mjcf_quirks() -> dict[str, bool]:
    """Which known MJCF-parser bugs the installed Pinocchio has, measured on a probe file.

    ``root_pose_dropped``: the root body's own pos/quat is ignored (Pinocchio 4.1.0,
    upstream issue 2782); ``sites_misplaced``: a site on a body without joints below
    another such body loses the intermediate rotations (4.1.0). Both are fixed upstream
    after 4.1.0 (pull request 2934); measuring rather than comparing version strings
    keeps each workaround off wherever it is not needed.
    """
    m = build_pinocchio(_PROBE, Path("<probe>"))
    d = m.createData()
    pin.framesForwardKinematics(m, d, pin.neutral(m))
    got_a = d.oMf[m.getFrameId("a", pin.FrameType.BODY)].translation
    root_dropped = bool(np.linalg.norm(got_a - np.array([0.1, 0.2, 0.3])) > 1e-9)
    # the site relative to the jointed body c, independent of the root quirk
    oc = d.oMf[m.getFrameId("c", pin.FrameType.BODY)]
    os_ = d.oMf[m.getFrameId("s")]
    r3, r1 = quat_matrix(_Q3), quat_matrix(_Q1)
    want = np.array([0, 0.1, 0]) + r3 @ (np.array([0, 0.1, 0])
                                         + r1 @ np.array([0.01, 0.02, 0.03]))
    rel = oc.rotation.T @ (os_.translation - oc.translation)
    sites_bad = bool(np.linalg.norm(rel - want) > 1e-9)
    return {"root_pose_dropped": root_dropped, "sites_misplaced": sites_bad}


def _body_frame(pm: pin.Model, body: str) -> tuple[int, int, pin.SE3]:
    """(parent joint, frame id, placement) of an MJCF body's frame ("world": universe)."""
    if body == "world":
        return 0, 0, pin.SE3.Identity()
    fid = pm.getFrameId(body, pin.FrameType.BODY)
    return pm.frames[fid].parentJoint, fid, pm.frames[fid].placement


def mjcf_geometry(pm: pin.Model, xml: str, path: Path, doc: MJCFDocument
                  ) -> pin.GeometryModel:
    """Pinocchio's visual geometry of an MJCF model (``pm`` built from ``xml``, the
    document ``doc`` read from ``path``); where the installed Pinocchio misplaces sites it
    misplaces geoms too, so each is placed from its body's frame."""
    geom = build_pinocchio_geometry(pm, xml, path)
    quirks = pinocchio_mjcf_quirks()
    if quirks["sites_misplaced"] or quirks["root_pose_dropped"]:
        for go in geom.geometryObjects:
            g = doc.geoms.get(go.name)
            if g is None:
                continue
            parent, fid, body = _body_frame(pm, g.body)
            go.parentJoint = parent
            go.parentFrame = fid
            go.placement = body * pin.SE3(np.array(g.rotation), np.array(g.position_m))
    return geom


def build_mjcf_model(path: Path, check_inertia: bool
                     ) -> tuple[pin.Model, MJCFDocument, str]:
    """An MJCF file through Pinocchio's parser: the ``pinocchio.Model``, the document and
    the XML Pinocchio was given.

    With the workarounds of :mod:`musclefinger.model.mjcf`: sites of the world body (which
    Pinocchio drops) are added as frames of the universe, wrapping geoms become frames of
    their bodies, and, where :func:`pinocchio_mjcf_quirks` finds the installed Pinocchio
    misplaces them, sites are placed from their bodies' frames and posed root bodies get a
    pose-free wrapper body. The built inertias are checked
    (:func:`~musclefinger.model.urdf.check_built_model`)."""
    doc = read_mjcf(path)
    quirks = pinocchio_mjcf_quirks()
    wrap = ()
    if quirks["root_pose_dropped"]:
        wrap = tuple(b for b, (pos, rot) in doc.root_poses.items()
                     if np.linalg.norm(pos) > 0 or np.linalg.norm(rot - np.eye(3)) > 0)
    xml = pinocchio_xml(doc.xml, wrap)
    pm = build_pinocchio(xml, path)
    check_built_model(pm, path, check_inertia)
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
    return pm, doc, xml
