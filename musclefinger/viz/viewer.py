"""The Meshcat viewer of a model, its muscles, a fingertip trace and a target box.

:class:`MuscleViewer` ties the parts of :mod:`musclefinger.viz` together: a
:class:`~musclefinger.viz.meshcat_compat.SceneRecorder` (and, on request, a live meshcat
server), the :class:`~musclefinger.viz.scene.MuscleScene`, the animation
(:func:`~musclefinger.viz.animation.animate_scene`) and the self-contained page
(:func:`~musclefinger.viz.page.static_page`). It ends the server it started itself
(idempotent; also on garbage collection and at exit), because meshcat 0.3.2's
``Visualizer.close()`` fails and leaves that to an ``atexit`` hook.

Jupyter: ``MuscleViewer(...).jupyter_cell()`` (an inline page, or an iframe of the live
server when there is one); meshcat's own ``viewer.vis.jupyter_cell()`` works with a server.
"""

from __future__ import annotations

import html
import math
import os
import subprocess
import threading
import warnings
import weakref
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import ViewerError
from ..fileio import atomic_write_text
from ..model import model_identity
from .animation import COLOR_BY, DEFAULT_FPS, animate_scene, colored_by
from .meshcat_compat import SceneRecorder, ViewerWindow, connect, shutdown, start_server
from .page import static_page
from .scene import HIGH_COLOR, LOW_COLOR, MuscleScene, css_color

with warnings.catch_warnings():  # pyzmq deprecates an ioloop meshcat still imports
    warnings.simplefilter("ignore", DeprecationWarning)
    import meshcat
    from meshcat.animation import Animation

if TYPE_CHECKING:
    from ..dynamics.trajectory import Trajectory
    from ..model import Model
    from ..muscles.path import MuscleSet

__all__ = ["MuscleViewer", "write_animation_html"]


class MuscleViewer:
    """Meshcat view of a model (Pinocchio's visualiser) with its muscles, trace and target.

    Parameters
    ----------
    model, muscles:
        A :class:`musclefinger.Model` and a :class:`~musclefinger.muscles.MuscleSet` for
        it, or None for the skeleton only.
    zmq_url:
        Connect to a running meshcat server instead of starting one.
    open:
        Open the server's page in a web browser (needs a server).
    server:
        Start a meshcat-server subprocess (on 127.0.0.1) for a live view. Without a server
        (the default) the scene is only recorded, for :meth:`static_html`.
    color_by:
        ``"activation"`` (A in [0, 1]), ``"excitation"`` (e in [0, 1], where the
        trajectory has excitations; else the activation) or ``"force"`` (F_MTC / F_im,
        clipped to [0, 1]).
    bone_opacity:
        Opacity of the skeleton when muscles are drawn (the muscles run partly inside the
        bones); 1 keeps it opaque. A skeleton without muscles is always opaque.

    Attributes
    ----------
    vis:
        The ``meshcat.Visualizer``.
    viz:
        The ``pinocchio.visualize.MeshcatVisualizer`` drawing the skeleton.
    scene:
        The :class:`~musclefinger.viz.scene.MuscleScene`.
    info:
        What is shown: ``model`` (with ``model_file`` and ``model_sha256``, see
        :func:`musclefinger.model.model_identity`), ``visual_geometry`` and
        ``frames_drawn`` (a model without visuals is drawn as frames), ``n_muscles``,
        ``url``, ``camera`` (``target``, ``position``, ``up``, ``fov_deg``; model
        coordinates), and after :meth:`animate` ``slowdown``, ``duration_s``,
        ``playback_s``, ``n_frames``, ``fps``, ``label``.

    Examples
    --------
    >>> with MuscleViewer(model, muscles) as v:          # doctest: +SKIP
    ...     v.animate(trajectory)
    ...     v.save_html("animation.html")
    """

    def __init__(
        self,
        model: Model,
        muscles: MuscleSet | None = None,
        *,
        zmq_url: str | None = None,
        open: bool = False,  # the name meshcat and Pinocchio use
        server: bool = False,
        color_by: str = "activation",
        bone_opacity: float = 0.5,
    ) -> None:
        if color_by not in COLOR_BY:
            raise ViewerError("unknown colouring", field="color_by", value=color_by,
                              valid=", ".join(repr(c) for c in COLOR_BY))
        if not (math.isfinite(float(bone_opacity)) and 0.0 < float(bone_opacity) <= 1.0):
            raise ViewerError("bone_opacity must be in (0, 1]", field="bone_opacity",
                              value=bone_opacity, valid="(0, 1]")
        if muscles is not None:
            muscles.check_model(model, error=ViewerError)
        self.model = model
        self.muscles = muscles
        self.color_by = color_by
        self.bone_opacity = float(bone_opacity)
        self._closed = False
        self._proc: subprocess.Popen | None = None
        window: ViewerWindow | None = None
        threads: list[threading.Thread] = []
        if zmq_url is not None:
            window = connect(zmq_url)
        elif server:
            window, self._proc, threads = start_server()
        self._finalizer = weakref.finalize(self, shutdown, window, self._proc, threads)
        self._recorder = SceneRecorder(window)
        self.vis = meshcat.Visualizer(window=self._recorder)
        ident = model_identity(model)
        self.info: dict[str, Any] = {
            "model": model.name,
            "model_file": ident["file"],
            "model_sha256": ident["sha256"],
            "server": window is not None,
            "url": self._recorder.web_url,
            "n_muscles": 0 if muscles is None else len(muscles),
            "color_by": color_by,
        }
        self._title = f"musclefinger: {model.name}"
        self._lines: list[str] = [f"<b>{html.escape(model.name)}</b>"]
        self._timing: dict[str, Any] = {"animated": False}
        try:
            self.scene = MuscleScene(self.vis, model, muscles, bone_opacity=self.bone_opacity,
                                     warn_stacklevel=2)
            self.viz = self.scene.viz
            self.info.update(self.scene.info)
            if self.scene.info["frames_drawn"]:
                self._lines.append("no visual geometry: body frames drawn")
            if open:
                self.open()
        except BaseException:
            self.close()
            raise

    # -- life cycle ---------------------------------------------------------------------
    def close(self) -> None:
        """Stop the meshcat server this viewer started and close its socket (idempotent)."""
        self._closed = True
        self._finalizer()

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` was called."""
        return self._closed

    def __enter__(self) -> MuscleViewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def url(self) -> str | None:
        """The page of the live server (None without a server)."""
        return self._recorder.web_url

    @property
    def server_pid(self) -> int | None:
        """Process id of the meshcat server this viewer started (None if it started none)."""
        return None if self._proc is None else self._proc.pid

    def server_running(self) -> bool:
        """Whether the server process this viewer started is still running."""
        return self._proc is not None and self._proc.poll() is None

    def open(self) -> None:
        """Open the live page in a web browser."""
        self._check_open()
        self._recorder.open()

    def _check_open(self) -> None:
        if self._closed:
            raise ViewerError("the viewer is closed")

    # -- showing ------------------------------------------------------------------------
    def show(self, q: Any, levels: Sequence[float] | None = None) -> None:
        """Show the posture q, the muscles coloured by ``levels``.

        Parameters
        ----------
        q:
            A configuration (nq).
        levels:
            Per muscle, the colour level in [0, 1] (activation, excitation, or force /
            F_im); NaN for no data. Default: all at 0 (blue).
        """
        self._check_open()
        self.scene.show(q, levels)

    def animate(
        self,
        traj: Trajectory,
        *,
        slowdown: float | None = None,
        target_box: Sequence[float] | None = None,
        play: bool = True,
        loop: bool = True,
        fps: float = DEFAULT_FPS,
    ) -> Animation:
        """Play a trajectory at its real time scale, slowed down by a factor.

        Parameters
        ----------
        traj:
            A :class:`~musclefinger.dynamics.trajectory.Trajectory` of this model.
        slowdown:
            Playback slow-down factor (> 0); default
            :func:`~musclefinger.viz.animation.choose_slowdown` (a 0.05 s motion gets 60
            and plays in 3 s). It is shown in the page title, the overlay and
            ``info["label"]``.
        target_box:
            ``(xmin, xmax, zmin, zmax)`` [m]: an axis-aligned box in the x-z plane, drawn
            semi-transparent with some thickness in y.
        play, loop:
            Start playing at once; repeat.
        fps:
            Frames per second of playback, at most
            :data:`~musclefinger.viz.animation.MAX_FPS`; at most
            :data:`~musclefinger.viz.animation.MAX_FRAMES` frames in all. The frames are
            the trajectory nodes nearest to evenly spaced times (no interpolation of
            configurations).

        Returns
        -------
        meshcat.animation.Animation
            The animation set on the viewer.
        """
        self._check_open()
        anim, pb = animate_scene(self.scene, traj, color_by=self.color_by, slowdown=slowdown,
                                 target_box=target_box, play=play, loop=loop, fps=fps)
        self.info.update(
            slowdown=pb.slowdown, duration_s=pb.duration_s, playback_s=pb.playback_s,
            n_frames=pb.n_frames, fps=pb.fps, t0_s=pb.t0_s, label=pb.label,
            target_box=pb.target_box,
            muscle_colors=colored_by(traj, self.color_by) if pb.colored else None,
            camera=self.scene.info["camera"],
        )
        name = self.model.name
        self._title = (f"musclefinger: {name} \N{EM DASH} {pb.label} "
                       f"({pb.duration_s:.3g} s plays in {pb.playback_s:.3g} s)")
        self._lines = [
            f"<b>{html.escape(name)}</b> \N{MIDDLE DOT} "
            f"{html.escape(traj.integrator or 'trajectory')}, {pb.duration_s:.4g} s",
            f'<span id="mf-speed">{html.escape(pb.label)} \N{MIDDLE DOT} plays in '
            f"{pb.playback_s:.3g} s</span>",
            '<span id="mf-clock">t = 0 s</span>',
        ]
        if pb.colored:
            what = colored_by(traj, self.color_by).replace("force", "force / F<sub>im</sub>")
            self._lines.append(
                f"{what} 0 <span style=\"display:inline-block;width:70px;height:9px;"
                f"background:linear-gradient(90deg,{css_color(LOW_COLOR)},"
                f"{css_color(HIGH_COLOR)})\"></span> 1")
        if self.info.get("frames_drawn"):
            self._lines.append("no visual geometry: body frames drawn")
        self._timing = {"animated": True, "slowdown": pb.slowdown, "t0": pb.t0_s,
                        "duration": pb.duration_s, "playback": pb.playback_s}
        return anim

    # -- pages --------------------------------------------------------------------------
    def static_html(self) -> str:
        """Return a self-contained page of the scene (and animation): no network needed.

        The page title and a small overlay say the model, the slow-down factor and the
        current time. A fragment ``#t=2.5`` (or query ``?t=2.5``) pauses the animation at
        2.5 s of *playback* time (real time ``t0 + 2.5 / slowdown``).
        """
        return static_page(self._recorder.commands(), title=self._title, lines=self._lines,
                           timing=self._timing)

    def save_html(self, path: str | os.PathLike) -> Path:
        """Write :meth:`static_html` to ``path`` atomically; returns the path."""
        return atomic_write_text(Path(path), self.static_html())

    def jupyter_cell(self, height: int = 400) -> Any:
        """Show the viewer in a Jupyter cell (the live page with a server, else inline)."""
        from IPython.display import HTML

        if self.url is not None:
            return self.vis.jupyter_cell(height=height)
        doc = self.static_html().replace("&", "&amp;").replace('"', "&quot;")
        return HTML(f'<div style="height:{int(height)}px;width:100%;resize:both;'
                    f'overflow:hidden"><iframe srcdoc="{doc}" style="width:100%;height:100%;'
                    'border:none"></iframe></div>')


def write_animation_html(
    model: Model,
    muscles: MuscleSet | None,
    traj: Trajectory,
    path: str | os.PathLike,
    *,
    target_box: Sequence[float] | None = None,
    slowdown: float | None = None,
    color_by: str = "activation",
) -> Path:
    """Write a self-contained ``animation.html`` of a trajectory (no server, no network).

    Parameters
    ----------
    model, muscles:
        The model and its muscle set (None: skeleton only).
    traj:
        The trajectory to play.
    path:
        The page to write (atomically).
    target_box, slowdown, color_by:
        As for :meth:`MuscleViewer.animate` and :class:`MuscleViewer`.

    Returns
    -------
    Path
        ``path``.
    """
    with MuscleViewer(model, muscles, color_by=color_by) as viewer:
        viewer.animate(traj, slowdown=slowdown, target_box=target_box)
        return viewer.save_html(path)
