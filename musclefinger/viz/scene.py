"""The scene: a model (Pinocchio's visualiser), its muscle paths, a fingertip trace, a target,
contact-force arrows.

What comes from where
---------------------
* The skeleton is Pinocchio's: :class:`pinocchio.visualize.MeshcatVisualizer` loads the
  URDF visual geometry (primitives and meshes) and places it; nothing here re-implements
  geometry loading. For a model without visual geometry the same visualiser draws the body
  frames as triads (``displayFrames``), and the scene says so (a warning and
  ``info["frames_drawn"]``).
* Hand-written, because neither Pinocchio nor meshcat provides them: the muscle paths
  (line segments with thin tubes along them and small spheres at the path points, coloured
  blue (low) to red (high) by activation or force; the segments follow
  ``MuscleSet.path_polylines``, arcs on wrapping cylinders included, with the path points'
  vertex indices that it returns), the fingertip trace, the target box and the camera
  framing. If the muscle set cannot draw its paths, the chords between the points are
  drawn instead, with a warning.

Meshcat and Pinocchio workarounds
---------------------------------
* Pinocchio's ``setCameraTarget``/``setCameraPosition`` call ``Visualizer.set_cam_target``
  and ``set_cam_pos``, which meshcat 0.3.2 lacks, and its orbit controls always look at the
  world origin (moving ``/Cameras/default`` moves the camera, not the point it looks at).
  So the scene root ``/meshcat`` is translated to put the framed box's centre at the
  origin, and the camera offset is the ``position`` property of
  ``/Cameras/default/rotated/<object>`` (in three.js's y-up frame). ``info["camera"]`` is
  in model coordinates.
* WebGL draws lines 1 px wide almost everywhere, whatever ``linewidth`` says; the spheres
  and tubes keep the muscles visible (also in headless renders).
* Pinocchio (4.1): ``MeshcatVisualizer.loadViewerModel`` calls ``displayVisuals(True)``,
  which updates the visual placements even when the visual model is None and fails; a
  model without visuals gets an empty ``GeometryModel`` instead.
"""

from __future__ import annotations

import itertools
import math
import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from ..errors import MuscleFingerError, ViewerError
from ..muscles.path import PathPoint

with warnings.catch_warnings():  # pyzmq deprecates an ioloop meshcat still imports
    warnings.simplefilter("ignore", DeprecationWarning)
    import meshcat.geometry as mg
    from pinocchio.visualize import MeshcatVisualizer

if TYPE_CHECKING:
    from ..model import Model
    from ..muscles.path import MuscleSet

__all__ = [
    "MuscleScene",
    "MuscleNodes",
    "level_color",
    "css_color",
    "LOW_COLOR",
    "HIGH_COLOR",
    "NO_DATA_COLOR",
    "BACKGROUND_COLOR",
    "ARC_SAMPLES",
    "CAMERA_FOV_DEG",
]

#: Colour of a muscle at level 0 (activation A0 / no force) and at level 1, RGB in [0, 1].
LOW_COLOR = (0.10, 0.30, 1.00)
HIGH_COLOR = (1.00, 0.10, 0.05)
#: Colour of a muscle the trajectory has no data for.
NO_DATA_COLOR = (0.45, 0.45, 0.50)
TRACE_COLOR = (0.05, 0.55, 0.20)
BOX_COLOR = (0.15, 0.75, 0.30)
#: colour of the contact-force arrows
CONTACT_COLOR = (0.95, 0.75, 0.05)
BOX_OPACITY = 0.25
#: Uniform background of the scene (both ends of meshcat's gradient).
BACKGROUND_COLOR = (0.92, 0.92, 0.92)

#: Vertical field of view of meshcat's default camera [deg] (PerspectiveCamera(75, ...)).
CAMERA_FOV_DEG = 75.0
#: Aspect ratio the framing assumes (wider windows only add margin).
_FRAMING_ASPECT = 4.0 / 3.0
#: Direction from the framed point to the camera: in front (-y), a little right and above.
_VIEW_DIRECTION = np.array([0.12, -1.0, 0.22])
_MIN_SIZE_M = 0.02
#: Samples of a wrapping arc (``MuscleSet.path_polylines``), tangent points included.
ARC_SAMPLES = 5
#: Why a muscle set may fail to draw its paths (then the chords are drawn).
_DRAW_ERRORS = (TypeError, ValueError, ArithmeticError, MuscleFingerError)

_EY = np.array([0.0, 1.0, 0.0])


# --------------------------------------------------------------------------------------
# small helpers
# --------------------------------------------------------------------------------------
def level_color(level: float) -> tuple[float, float, float]:
    """RGB colour of a level in [0, 1]: :data:`LOW_COLOR` (blue) to :data:`HIGH_COLOR` (red).

    NaN (no data) gives :data:`NO_DATA_COLOR`.
    """
    x = float(level)
    if not math.isfinite(x):
        return NO_DATA_COLOR
    x = min(1.0, max(0.0, x))
    return tuple(float((1.0 - x) * lo + x * hi) for lo, hi in zip(LOW_COLOR, HIGH_COLOR,
                                                                  strict=True))


def _hex(rgb: Sequence[float]) -> int:
    r, g, b = (int(round(255 * min(1.0, max(0.0, c)))) for c in rgb[:3])
    return (r << 16) + (g << 8) + b


def css_color(rgb: Sequence[float]) -> str:
    """CSS ``rgb(...)`` of an RGB colour in [0, 1]."""
    r, g, b = (int(round(255 * c)) for c in rgb[:3])
    return f"rgb({r},{g},{b})"


def translation_matrix(p: np.ndarray) -> np.ndarray:
    """4x4 homogeneous matrix of a translation [m]."""
    m = np.eye(4)
    m[:3, 3] = p
    return m


def segment_pose(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Midpoint, quaternion (x, y, z, w) turning +y onto a->b, and the length of a->b."""
    d = np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
    length = float(np.linalg.norm(d))
    if length < 1e-9:  # a repeated vertex: drawn as a (1 um) dot inside the sphere or tube
        return (a + b) / 2.0, np.array([0.0, 0.0, 0.0, 1.0]), 1e-6
    quat = pin.Quaternion.FromTwoVectors(_EY, d / length)
    return (a + b) / 2.0, quat.coeffs().copy(), length


def _segment_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    mid, quat, length = segment_pose(a, b)
    m = np.eye(4)
    m[:3, :3] = pin.Quaternion(quat[3], quat[0], quat[1], quat[2]).matrix() @ np.diag(
        [1.0, length, 1.0])
    m[:3, 3] = mid
    return m


def _span_sizes(muscle: Any, n_points: int) -> list[int]:
    """Count the vertices drawn per span between two path points.

    A span is 1 vertex (its first point), or a whole wrap when it has a wrapping cylinder:
    the point, two tangent points and the arc between them.
    """
    sizes: list[int] = []
    wrap = False
    for element in muscle.points[1:]:
        if isinstance(element, PathPoint):
            sizes.append(ARC_SAMPLES + 1 if wrap else 1)
            wrap = False
        else:
            wrap = True
    return sizes if len(sizes) == n_points - 1 else [1] * (n_points - 1)


def _fixed_polyline(points: np.ndarray, drawn: tuple[np.ndarray, np.ndarray] | None,
                    sizes: list[int]) -> np.ndarray:
    """Give the drawn path ``sum(sizes) + 1`` vertices, so that animation frames match.

    ``drawn`` is ``(polyline, point_indices)`` from ``MuscleSet.path_polylines``. Span j
    (from point j to point j + 1) gets ``sizes[j]`` vertices: the point and what the drawn
    polyline has before the next point. A wrap drawn without its arc (the tendon is off the
    cylinder, or runs as a pulley at a negative wrap angle, where the two tangent points
    cross over) is drawn as the chord between the points (the point repeated): at zero
    wrap angle the chord is the tangent path, so the drawing is continuous.
    """
    spans = []
    for j, n in enumerate(sizes):
        sub = None
        if drawn is not None:
            poly, idx = drawn
            sub = poly[idx[j]: idx[j + 1]]
        if sub is None or len(sub) != n:
            sub = np.repeat(points[j: j + 1], n, axis=0)
        spans.append(sub)
    spans.append(points[-1:])
    return np.vstack(spans)


def _node_name(name: str) -> str:
    """Make a scene-tree node name (meshcat paths split at '/')."""
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name) or "_"


@dataclass(frozen=True)
class MuscleNodes:
    """Scene-tree paths of one muscle's objects."""

    #: one sphere per path point
    spheres: tuple[str, ...]
    #: one segment (a line and a tube) per drawn polyline edge
    segments: tuple[str, ...]
    #: every object whose material colour shows the muscle's level
    leaves: tuple[str, ...]


# --------------------------------------------------------------------------------------
# the scene
# --------------------------------------------------------------------------------------
class MuscleScene:
    """The objects of a model, its muscles, a fingertip trace and a target box in meshcat.

    Parameters
    ----------
    vis:
        The ``meshcat.Visualizer`` to draw into.
    model:
        A :class:`musclefinger.Model`.
    muscles:
        A :class:`~musclefinger.muscles.MuscleSet` for ``model``, or None (skeleton only).
    bone_opacity:
        Opacity of the skeleton when muscles are drawn, in (0, 1].

    Attributes
    ----------
    viz:
        The ``pinocchio.visualize.MeshcatVisualizer`` drawing the skeleton.
    info:
        ``visual_geometry``, ``frames_drawn`` and ``camera`` (``target``, ``position``,
        ``up``, ``fov_deg``; model coordinates).
    size_m:
        Largest extent of the model at its neutral posture [m] (the objects scale with it).
    muscle_nodes:
        Per muscle, its :class:`MuscleNodes`.
    """

    def __init__(self, vis: Any, model: Model, muscles: MuscleSet | None, *,
                 bone_opacity: float = 0.5, warn_stacklevel: int = 2) -> None:
        self.vis = vis
        self.model = model
        self.muscles = muscles
        self.info: dict[str, Any] = {}
        self._colors: dict[str, tuple[float, ...]] = {}
        self._warned_chords = False
        geom = model.visual
        has_visual = geom is not None and len(geom.geometryObjects) > 0
        # an empty GeometryModel, not None: Pinocchio's displayVisuals(True), called by
        # loadViewerModel, updates the placements of the visual model even when it is None
        self.viz = MeshcatVisualizer(model.pin, None, geom if has_visual else pin.GeometryModel())
        self.viz.initViewer(viewer=vis)
        self.viz.loadViewerModel(rootNodeName="pinocchio")
        body_frames = [i for i, f in enumerate(model.pin.frames)
                       if f.type == pin.FrameType.BODY] or list(range(len(model.pin.frames)))
        self.info["visual_geometry"] = has_visual
        self.info["frames_drawn"] = not has_visual
        self._data = model.create_data()
        q0 = model.neutral()
        pts = self.scene_points(q0)
        self.size_m = max(_MIN_SIZE_M, float(np.max(pts.max(axis=0) - pts.min(axis=0))))
        #: the contact-force arrows drawn (:meth:`draw_contacts`)
        self.contact_nodes: tuple[str, ...] = ()
        if not has_visual:
            where = f" ({model.source})" if model.source else ""
            warnings.warn(
                f"model {model.name!r}{where} has no visual geometry: drawing the coordinate "
                f"frames of its {len(body_frames)} bodies instead",
                UserWarning, stacklevel=warn_stacklevel + 1,
            )
            self.viz.displayFrames(True, frame_ids=body_frames,
                                   axis_length=0.15 * self.size_m, axis_width=3)
        elif muscles is not None and bone_opacity < 1.0:
            for go in geom.geometryObjects:
                rgba = [float(c) for c in go.meshColor[:3]] + [float(bone_opacity)]
                vis[self.viz.getViewerNodeName(go, pin.GeometryType.VISUAL)].set_property(
                    "color", rgba)
        bg = list(BACKGROUND_COLOR)
        vis["/Background"].set_property("top_color", bg)
        vis["/Background"].set_property("bottom_color", bg)
        vis["/Grid"].set_property("visible", False)
        vis["/Axes"].set_property("visible", False)
        self._build_muscles(warn_stacklevel + 1)
        self.show(q0)
        self.frame_camera(pts)

    def _build_muscles(self, stacklevel: int) -> None:
        """Create the muscle objects: a sphere per point, a line and a tube per segment."""
        self.muscle_nodes: list[MuscleNodes] = []
        self._span_sizes: list[list[int]] = []
        if self.muscles is None:
            return
        self._polylines_ok = self._drawn_paths(self.model.neutral(), stacklevel + 1) is not None
        # sized by the muscles' own extent: a hand's tendons in a whole-body scene (the
        # MJCF models' torso) stay thin
        mpts = np.vstack(self.muscles.point_positions(self.model.neutral()))
        extent = float(np.max(mpts.max(axis=0) - mpts.min(axis=0))) if len(mpts) else 0.0
        r = 0.009 * min(self.size_m, max(extent, _MIN_SIZE_M))
        low = _hex(LOW_COLOR)
        line_geom = np.array([[0.0, -0.5, 0.0], [0.0, 0.5, 0.0]], dtype=np.float32).T
        for m, xyz in zip(self.muscles.muscles, self.muscles.point_positions(self.model.neutral()),
                          strict=True):
            sizes = _span_sizes(m, len(xyz)) if self._polylines_ok else [1] * (len(xyz) - 1)
            base = f"musclefinger/muscles/{_node_name(m.name)}"
            spheres = [f"{base}/p{i}" for i in range(len(xyz))]
            segments = [f"{base}/s{i}" for i in range(sum(sizes))]
            leaves = list(spheres)
            for node in spheres:
                self.vis[node].set_object(mg.Sphere(r), mg.MeshLambertMaterial(color=low))
            for node in segments:
                self.vis[f"{node}/line"].set_object(mg.Line(
                    mg.PointsGeometry(line_geom), mg.LineBasicMaterial(color=low, linewidth=4)))
                self.vis[f"{node}/tube"].set_object(mg.Cylinder(1.0, 0.35 * r),
                                                    mg.MeshLambertMaterial(color=low))
                leaves += [f"{node}/line", f"{node}/tube"]
            self.muscle_nodes.append(MuscleNodes(tuple(spheres), tuple(segments), tuple(leaves)))
            self._span_sizes.append(sizes)

    def _drawn_paths(self, q: np.ndarray, stacklevel: int) -> list | None:
        """``path_polylines`` with point indices, or None (with a warning, once)."""
        fn = getattr(self.muscles, "path_polylines", None)
        error: BaseException | str | None = None
        polys = None
        if fn is None:
            error = "the muscle set has no path_polylines"
        else:
            try:
                polys = list(fn(q, arc_samples=ARC_SAMPLES, point_indices=True))
            except _DRAW_ERRORS as exc:
                error = exc
            if polys is not None and len(polys) != len(self.muscles):
                error, polys = "path_polylines did not give one path per muscle", None
        if polys is None and not self._warned_chords:
            self._warned_chords = True
            warnings.warn(f"drawing straight chords between the muscle points instead of the "
                          f"muscle paths (wraps left out): {error}", UserWarning,
                          stacklevel=stacklevel + 1)
        return polys

    def muscle_geometry(self, q: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per muscle: its points (n, 3) and the drawn path with a fixed vertex count [m]."""
        if self.muscles is None:
            return []
        pts = self.muscles.point_positions(q)
        polys = self._drawn_paths(q, 2) if self._polylines_ok else None
        return [(xyz, _fixed_polyline(xyz, None if polys is None else polys[k],
                                      self._span_sizes[k]))
                for k, xyz in enumerate(pts)]

    def scene_points(self, q: np.ndarray) -> np.ndarray:
        """Points that bound the model at q: frame origins, geometry boxes, muscle points."""
        mdl, data = self.model.pin, self._data
        pin.framesForwardKinematics(mdl, data, q)
        pts = [np.array([data.oMf[i].translation for i in range(mdl.nframes)])]
        geom = self.viz.visual_model
        if geom is not None and len(geom.geometryObjects):
            gdata = self.viz.visual_data
            pin.updateGeometryPlacements(mdl, data, geom, gdata)
            for i, go in enumerate(geom.geometryObjects):
                placement = gdata.oMg[i]
                try:
                    go.geometry.computeLocalAABB()
                    box = go.geometry.aabb_local
                    lo, hi = np.asarray(box.min_), np.asarray(box.max_)
                    corners = np.array(list(itertools.product(*zip(lo, hi, strict=True))))
                    pts.append(corners @ placement.rotation.T + placement.translation)
                except (AttributeError, RuntimeError, TypeError):
                    pts.append(placement.translation[None, :])
        if self.muscles is not None:
            pts += self.muscles.point_positions(q)
        return np.vstack(pts)

    def frame_camera(self, pts: np.ndarray) -> None:
        """Frame the box around ``pts`` (model coordinates), seen from the front (-y), z up."""
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        centre = (lo + hi) / 2.0
        half = np.maximum((hi - lo) / 2.0, 0.25 * _MIN_SIZE_M)
        half_height = 1.15 * max(half[2], half[0] / _FRAMING_ASPECT)
        distance = half_height / math.tan(math.radians(CAMERA_FOV_DEG) / 2.0) + half[1]
        offset = distance * _VIEW_DIRECTION / np.linalg.norm(_VIEW_DIRECTION)
        # the orbit controls look at the world origin: move the scene, not the camera target
        self.vis["/meshcat"].set_transform(translation_matrix(-centre))
        # the camera sits in meshcat's y-up "rotated" frame: world (x, y, z) -> (x, z, -y)
        self.vis["/Cameras/default/rotated/<object>"].set_property(
            "position", [float(offset[0]), float(offset[2]), float(-offset[1])])
        self.info["camera"] = {
            "target": centre.tolist(), "position": (centre + offset).tolist(),
            "up": [0.0, 0.0, 1.0], "fov_deg": CAMERA_FOV_DEG,
        }

    # -- a posture ----------------------------------------------------------------------
    def check_q(self, q: Any) -> np.ndarray:
        """``q`` as a float vector of the model's nq (ViewerError otherwise)."""
        try:
            arr = np.asarray(q, dtype=float).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise ViewerError("the configuration must be numbers", field="q",
                              value=type(q).__name__) from exc
        if arr.size != self.model.nq or not np.all(np.isfinite(arr)):
            raise ViewerError(
                "the configuration does not fit the model", field="q", value=arr.size,
                valid=f"{self.model.nq} finite numbers (nq of model {self.model.name!r})",
            )
        return arr

    def show(self, q: Any, levels: Sequence[float] | None = None) -> None:
        """Show the posture q, the muscles coloured by ``levels`` (per muscle, in [0, 1])."""
        q = self.check_q(q)
        self.viz.display(q)
        if self.muscles is None:
            return
        lv = np.zeros(len(self.muscles)) if levels is None else \
            np.asarray(levels, dtype=float).reshape(-1)
        if lv.size != len(self.muscles):
            raise ViewerError("one level per muscle is needed", field="levels", value=lv.size,
                              valid=f"{len(self.muscles)} values in [0, 1]")
        for nodes, (xyz, poly), level in zip(self.muscle_nodes, self.muscle_geometry(q), lv,
                                             strict=True):
            for node, p in zip(nodes.spheres, xyz, strict=True):
                self.vis[node].set_transform(translation_matrix(p))
            for i, node in enumerate(nodes.segments):
                self.vis[node].set_transform(_segment_matrix(poly[i], poly[i + 1]))
            rgba = (*level_color(level), 1.0)
            for leaf in nodes.leaves:
                if self._colors.get(leaf) != rgba:
                    self.vis[leaf].set_property("color", list(rgba))
                    self._colors[leaf] = rgba

    def display_skeleton(self, target: Any, q: np.ndarray) -> None:
        """Place the skeleton at ``q`` in ``target`` (the visualizer or an animation frame)."""
        self.viz.viewer = target
        try:
            self.viz.display(q)
        finally:
            self.viz.viewer = self.vis

    # -- trace and target ---------------------------------------------------------------
    def draw_trace(self, tip: np.ndarray | None) -> None:
        """Draw the fingertip path (n, 3) [m] with a marker at its start; None removes it."""
        if tip is None:
            self.vis["musclefinger/fingertip"].delete()
            return
        step = max(1, tip.shape[0] // 1500)
        pts = np.vstack([tip[::step], tip[-1:]]).astype(np.float32)
        color = _hex(TRACE_COLOR)
        self.vis["musclefinger/fingertip/trace"].set_object(mg.Line(
            mg.PointsGeometry(pts.T), mg.LineBasicMaterial(color=color, linewidth=3)))
        dots = pts[:: max(1, pts.shape[0] // 60)]
        self.vis["musclefinger/fingertip/dots"].set_object(mg.Points(
            mg.PointsGeometry(dots.T, color=np.tile(np.array(TRACE_COLOR, np.float32),
                                                    (dots.shape[0], 1)).T),
            mg.PointsMaterial(size=0.008 * self.size_m)))
        self.vis["musclefinger/fingertip/marker"].set_object(
            mg.Sphere(0.012 * self.size_m), mg.MeshLambertMaterial(color=color))
        self.vis["musclefinger/fingertip/marker"].set_transform(translation_matrix(tip[0]))

    def draw_contacts(self, names: Sequence[str]) -> tuple[str, ...]:
        """One arrow (a unit tube along +y, placed and stretched per frame) per contact
        pair, for the force its sphere exerts on the other body (drawn from the contact
        point); no names remove them. Returns the node paths."""
        self.vis["musclefinger/contacts"].delete()
        nodes = []
        self.contact_nodes = ()
        for name in names:
            node = f"musclefinger/contacts/{_node_name(name)}"
            self.vis[node].set_object(mg.Cylinder(1.0, 0.008 * self.size_m),
                                      mg.MeshLambertMaterial(color=_hex(CONTACT_COLOR)))
            nodes.append(node)
        self.contact_nodes = tuple(nodes)
        return self.contact_nodes

    def draw_box(self, box: tuple[float, float, float, float] | None) -> None:
        """Draw the target box ``(xmin, xmax, zmin, zmax)`` [m]; None removes it."""
        node = self.vis["musclefinger/target_box"]
        if box is None:
            node.delete()
            return
        xmin, xmax, zmin, zmax = box
        thick = 0.1 * self.size_m
        centre = np.array([(xmin + xmax) / 2.0, 0.0, (zmin + zmax) / 2.0])
        node["fill"].set_object(
            mg.Box([xmax - xmin, thick, zmax - zmin]),
            mg.MeshLambertMaterial(color=_hex(BOX_COLOR), opacity=BOX_OPACITY,
                                   transparent=True))
        hx, hy, hz = (xmax - xmin) / 2.0, thick / 2.0, (zmax - zmin) / 2.0
        corners = np.array(list(itertools.product((-hx, hx), (-hy, hy), (-hz, hz))))
        edges = [(a, b) for a in range(8) for b in range(a + 1, 8)
                 if np.count_nonzero(corners[a] != corners[b]) == 1]
        seg = np.array([corners[e] for pair in edges for e in pair], dtype=np.float32)
        node["edges"].set_object(mg.LineSegments(
            mg.PointsGeometry(seg.T), mg.LineBasicMaterial(color=_hex(BOX_COLOR), linewidth=2)))
        node.set_transform(translation_matrix(centre))
