"""The animation of a trajectory in a :class:`~musclefinger.viz.scene.MuscleScene`.

Hand-written parts: the choice of the slow-down factor, the down-sampled playback (the
frames are the trajectory nodes nearest to evenly spaced times; three.js interpolates
between them), and the colour levels of the muscles. Meshcat's animation frames record
position and quaternion only; segments also need a scale, so their tracks are written
explicitly. (Pinocchio geometry with a non-uniform ``meshScale`` would need the same;
uniform scales are fine.)
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from ..checks import check_target_box
from ..errors import ViewerError
from .scene import MuscleScene, level_color, segment_pose

with warnings.catch_warnings():  # pyzmq deprecates an ioloop meshcat still imports
    warnings.simplefilter("ignore", DeprecationWarning)
    from meshcat.animation import Animation

if TYPE_CHECKING:
    from ..dynamics.trajectory import Trajectory

__all__ = ["choose_slowdown", "animate_scene", "Playback", "COLOR_BY", "DEFAULT_FPS",
           "MAX_FPS", "MAX_FRAMES", "MAX_COLOR_KEYS", "TARGET_PLAYBACK_S", "colored_by"]

#: What the muscles' colours can show: the activation A, the excitation e (where the
#: trajectory has excitations; else the activation, the excitation of a muscle without
#: activation dynamics, as in ``musclefinger export``) or the force F_MTC / F_im.
COLOR_BY = ("activation", "excitation", "force")

#: Playback: default and largest frames per second of playback, and frames in total (three.js
#: interpolates between frames, so 30 keys a second play smoothly).
DEFAULT_FPS = 30.0
MAX_FPS = 60.0
MAX_FRAMES = 400
#: Colour keys per muscle element (colours change slowly; this keeps the page small).
MAX_COLOR_KEYS = 30
#: The automatic slow-down makes a trajectory play in at least this long [s].
TARGET_PLAYBACK_S = 3.0
_NICE = (1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0)
_REPEAT_FOREVER = 1_000_000


def choose_slowdown(duration_s: float, target_s: float = TARGET_PLAYBACK_S) -> float:
    """Choose the slow-down factor: a nice number (1, 1.5, 2, 3, 4, 5, 6, 8 x 10^k).

    It is the smallest such number that makes the trajectory play for at least
    ``target_s`` (so between ``target_s`` and 1.5 ``target_s``), and at least 1 (a long
    trajectory plays in real time). A 0.05 s grasp gets 60: it plays in 3 s.

    Parameters
    ----------
    duration_s:
        Real duration of the trajectory [s], > 0.
    target_s:
        Wanted playback duration [s], > 0.
    """
    d, t = float(duration_s), float(target_s)
    if not (math.isfinite(d) and d > 0):
        raise ViewerError("the trajectory duration must be positive and finite",
                          field="duration_s", value=duration_s, valid="> 0 s")
    if not (math.isfinite(t) and t > 0):
        raise ViewerError("the playback target must be positive and finite",
                          field="target_s", value=target_s, valid="> 0 s")
    raw = t / d
    if raw <= 1.0:
        return 1.0
    exponent = math.floor(math.log10(raw))
    mantissa = raw / 10.0**exponent
    nice = next(n for n in _NICE if n >= mantissa * (1.0 - 1e-9))
    return float(f"{nice * 10.0**exponent:.6g}")


@dataclass(frozen=True)
class Playback:
    """What an animation plays: times in seconds of the trajectory and of playback."""

    slowdown: float
    duration_s: float
    playback_s: float
    n_frames: int
    fps: float
    t0_s: float
    target_box: tuple[float, float, float, float] | None
    #: whether the muscles are coloured by the trajectory's data
    colored: bool

    @property
    def label(self) -> str:
        """``real time`` or ``slowed down 60x``."""
        return "real time" if self.slowdown == 1.0 else \
            f"slowed down {self.slowdown:g}\N{MULTIPLICATION SIGN}"


def _check_trajectory(model_nq: int, model_name: str,
                      traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    q = np.asarray(traj.q, dtype=float)
    if q.ndim != 2 or q.shape[1] != model_nq:
        raise ViewerError(
            "the trajectory's configurations do not fit the model", field="q",
            value=f"shape {q.shape}",
            valid=f"(n_nodes, {model_nq}): nq of model {model_name!r}",
            hint=f"the trajectory says its model is {traj.model!r}",
        )
    t = np.asarray(traj.t_s, dtype=float).reshape(-1)
    if t.size != q.shape[0]:
        raise ViewerError("the trajectory has not one time per configuration",
                          field="t_s", value=t.size, valid=f"{q.shape[0]} times")
    finite = np.all(np.isfinite(q), axis=1) & np.isfinite(t)
    n = int(np.argmin(finite)) if not finite.all() else t.size
    if n < t.size:
        warnings.warn(f"the trajectory is not finite from node {n} on "
                      f"(t = {t[n]:.6g} s); showing nodes 0..{n - 1}", UserWarning,
                      stacklevel=4)
    if n < 2:
        raise ViewerError("a trajectory needs at least two finite nodes to be played",
                          field="t_s", value=n, valid=">= 2 nodes")
    q, t = q[:n], t[:n]
    if np.any(np.diff(t) <= 0):
        raise ViewerError("the trajectory times must increase", field="t_s",
                          valid="strictly increasing times")
    return q, t


def colored_by(traj: Trajectory, color_by: str) -> str:
    """What ``color_by`` shows of ``traj``: ``"excitation"`` falls back to
    ``"activation"`` for a trajectory without excitations (:data:`COLOR_BY`)."""
    if color_by == "excitation" and getattr(traj, "excitation", None) is None:
        return "activation"
    return color_by


def _levels(scene: MuscleScene, traj: Trajectory, n: int, color_by: str) -> np.ndarray | None:
    """Colour levels (n, n_muscles) from the trajectory, NaN where it has no data."""
    muscles = scene.muscles
    if muscles is None:
        return None
    arr = {"activation": traj.activation, "excitation": traj.excitation,
           "force": traj.f_mtc_n}[colored_by(traj, color_by)]
    if arr is None:
        return None
    arr = np.asarray(arr, dtype=float)
    if arr.ndim != 2 or arr.shape[0] < n or arr.shape[1] == 0:
        return None
    names = list(traj.muscle_names)
    if not names and arr.shape[1] == len(muscles):
        names = list(muscles.names)
    if len(names) != arr.shape[1]:
        return None
    out = np.full((n, len(muscles)), np.nan)
    for k, name in enumerate(muscles.names):
        if name in names:
            col = arr[:n, names.index(name)]
            if color_by == "force":
                col = col / muscles.hill[k].f_im_n
            out[:, k] = col
    if np.all(np.isnan(out)):
        return None
    return np.clip(out, 0.0, 1.0)


def _fingertip(scene: MuscleScene, traj: Trajectory, q: np.ndarray) -> np.ndarray | None:
    """The trajectory's fingertip path (n, 3) [m], else the model's fingertip frame's."""
    tip = traj.fingertip_m
    if tip is not None:
        tip = np.asarray(tip, dtype=float)
        if tip.shape == (q.shape[0], 3) or (tip.ndim == 2 and tip.shape[0] >= q.shape[0]
                                            and tip.shape[1] == 3):
            tip = tip[: q.shape[0]]
            if np.all(np.isfinite(tip)):
                return tip
    model = scene.model
    if model.fingertip_frame is None:
        return None
    fid = model.frame_id(model.fingertip_frame)
    data = model.create_data()
    out = np.empty((q.shape[0], 3))
    for i, qi in enumerate(q):
        pin.framesForwardKinematics(model.pin, data, qi)
        out[i] = data.oMf[fid].translation
    return out


def _contact_arrows(scene: MuscleScene, traj: Trajectory):
    """``(nodes, m per N)`` of the contact-force arrows (the largest force as long as a
    third of the scene), or None for a trajectory without contacts."""
    if not traj.contact_names or traj.contact_force_n is None:
        if scene.contact_nodes:  # arrows of an earlier trajectory
            scene.draw_contacts(())
        return None
    peak = float(np.max(np.linalg.norm(traj.contact_force_n, axis=2)))
    return scene.draw_contacts(traj.contact_names), (scene.size_m / 3.0) / max(peak, 1e-9)


def animate_scene(
    scene: MuscleScene,
    traj: Trajectory,
    *,
    color_by: str = "activation",
    slowdown: float | None = None,
    target_box: Sequence[float] | None = None,
    play: bool = True,
    loop: bool = True,
    fps: float = DEFAULT_FPS,
) -> tuple[Animation, Playback]:
    """Record the animation of ``traj`` in ``scene`` and set it on the scene's visualizer.

    The arguments are those of :meth:`musclefinger.viz.MuscleViewer.animate`; the trace and
    target box are drawn (or removed), the camera reframed for the whole motion.

    Returns
    -------
    tuple
        The ``meshcat.animation.Animation`` and its :class:`Playback`.
    """
    q, t = _check_trajectory(scene.model.nq, scene.model.name, traj)
    duration = float(t[-1] - t[0])
    s = choose_slowdown(duration) if slowdown is None else float(slowdown)
    if not (math.isfinite(s) and s > 0):
        raise ViewerError("the slow-down factor must be positive", field="slowdown",
                          value=slowdown, valid="> 0 (1 = real time)")
    fps = float(fps)
    if not (math.isfinite(fps) and 1.0 <= fps <= MAX_FPS):
        raise ViewerError("invalid frame rate", field="fps", value=fps,
                          valid=f"1 to {MAX_FPS:g} frames per second of playback")
    box = None if target_box is None else check_target_box(target_box, error=ViewerError)
    playback = duration * s
    n_target = int(min(MAX_FRAMES, max(2, math.floor(playback * fps) + 1)))
    targets = np.linspace(t[0], t[-1], n_target)
    right = np.clip(np.searchsorted(t, targets), 1, t.size - 1)
    left = right - 1
    idx = np.unique(np.where(targets - t[left] <= t[right] - targets, left, right))
    color_at = set(idx[np.unique(np.round(
        np.linspace(0, idx.size - 1, min(idx.size, MAX_COLOR_KEYS))).astype(int))].tolist())
    levels = _levels(scene, traj, q.shape[0], color_by)
    tip = _fingertip(scene, traj, q)

    pts = [scene.scene_points(scene.model.neutral())]
    pts += [scene.scene_points(q[i]) for i in idx[:: max(1, idx.size // 40)]]
    pts.append(scene.scene_points(q[idx[-1]]))
    scene.draw_trace(tip)
    if tip is not None:
        pts.append(tip)
    scene.draw_box(box)
    arrows = _contact_arrows(scene, traj)
    if box is not None:
        pts.append(np.array([[box[0], 0.0, box[2]], [box[1], 0.0, box[3]]]))
    scene.show(q[0], None if levels is None else levels[0])
    scene.frame_camera(np.vstack(pts))

    vis = scene.vis
    anim = Animation(default_framerate=int(MAX_FPS))  # key times in 1/60 s of playback
    for i in idx:
        frame = anim.at_frame(vis, float((t[i] - t[0]) * s * MAX_FPS))
        scene.display_skeleton(frame, q[i])
        if tip is not None:
            frame["musclefinger/fingertip/marker"].set_property(
                "position", "vector3", [float(x) for x in tip[i]])
        if arrows is not None:
            nodes, per_newton = arrows
            for k, node in enumerate(nodes):
                a = traj.contact_point_m[i, k]
                # the push of the pair's sphere on the other body, from the contact point
                mid, quat, length = segment_pose(a, a - per_newton * traj.contact_force_n[i, k])
                arrow = frame[node]
                arrow.set_property("position", "vector3", mid.tolist())
                arrow.set_property("quaternion", "quaternion", quat.tolist())
                arrow.set_property("scale", "vector3", [1.0, length, 1.0])
        for k, (nodes, (xyz, poly)) in enumerate(
                zip(scene.muscle_nodes, scene.muscle_geometry(q[i]), strict=True)):
            for node, p in zip(nodes.spheres, xyz, strict=True):
                frame[node].set_property("position", "vector3", p.tolist())
            for j, node in enumerate(nodes.segments):
                mid, quat, length = segment_pose(poly[j], poly[j + 1])
                seg = frame[node]
                seg.set_property("position", "vector3", mid.tolist())
                seg.set_property("quaternion", "quaternion", quat.tolist())
                seg.set_property("scale", "vector3", [1.0, length, 1.0])
            if levels is not None and i in color_at:
                rgb = [float(c) for c in level_color(levels[i, k])]
                for leaf in nodes.leaves:
                    frame[f"{leaf}/<object>"].set_property("material.color", "color", rgb)
    vis.set_animation(anim, play=play, repetitions=_REPEAT_FOREVER if loop else 1)
    return anim, Playback(slowdown=s, duration_s=duration, playback_s=playback,
                          n_frames=int(idx.size), fps=(idx.size - 1) / playback,
                          t0_s=float(t[0]), target_box=box, colored=levels is not None)
