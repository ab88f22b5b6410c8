"""Meshcat 0.3.2 compatibility: a scene recorder (no server needed) and server management.

The narrow workarounds
----------------------
1. Meshcat builds a static page only in its server process (``Visualizer.static_html`` asks
   the meshcat-server subprocess over ZMQ). :class:`SceneRecorder` is a meshcat *window*
   (what ``meshcat.Visualizer(window=...)`` sends its commands to) that keeps the same scene
   tree as the server, with meshcat's own ``SceneTree``/``walk``, so pages are written
   without starting a process (:mod:`musclefinger.viz.page`). With a live server it
   forwards every command as well. (The page stores numbers in single precision and
   animation keys as Float32Arrays, three.js's own track format: a third of the size.)
2. The server (and its page) replays the animation stored at the scene root *before* the
   objects. A track bound to an object that does not exist yet (here the colour of a muscle
   material) is then silently dead in the browser. The recorder replays the animation last;
   towards a live server the animation is stored under a node created after the scene
   (:data:`ANIMATION_NODE`; the browser ignores that path), so late-connecting browsers get
   it last.
3. ``Visualizer.close()`` calls ``ViewerWindow.close()``, which 0.3.2 does not have, and the
   server process is only killed by an ``atexit`` hook. :func:`shutdown` ends the server's
   process group itself.
4. ``ViewerWindow`` blocks forever when nothing answers at a ``zmq_url``; :func:`connect`
   probes the URL with a timeout first, and a timeout is set on the socket.
"""

from __future__ import annotations

import contextlib
import io
import itertools
import os
import signal
import subprocess
import threading
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ViewerError

with warnings.catch_warnings():  # pyzmq deprecates an ioloop meshcat still imports
    warnings.simplefilter("ignore", DeprecationWarning)
    import meshcat  # noqa: F401 - imported here once, under the warning filter
    import umsgpack
    import zmq
    from meshcat.servers.tree import SceneTree, find_node, walk
    from meshcat.servers.zmqserver import VIEWER_ROOT
    from meshcat.visualizer import ViewerWindow

__all__ = ["SceneRecorder", "start_server", "connect", "shutdown", "meshcat_viewer_js",
           "ANIMATION_NODE", "SERVER_TIMEOUT_S", "PROBE_TIMEOUT_S"]

#: Seconds a live server may take to answer a command.
SERVER_TIMEOUT_S = 15.0
#: Seconds :func:`connect` waits for a server at a ``zmq_url``.
PROBE_TIMEOUT_S = 5.0
#: Node under which the animation is sent to a live server (see the module docstring, 2).
ANIMATION_NODE = "/musclefinger_animation"


def meshcat_viewer_js() -> str:
    """The viewer script of the installed meshcat wheel (three.js and MeshCat.Viewer)."""
    return (Path(VIEWER_ROOT) / "main.min.js").read_text(encoding="utf-8")


# --------------------------------------------------------------------------------------
# the recording window
# --------------------------------------------------------------------------------------
def _float32(values: Any) -> umsgpack.Ext:
    """Pack numbers as a Float32Array for meshcat's msgpack decoder (extension 0x17)."""
    return umsgpack.Ext(0x17, np.asarray(values, dtype=np.float32).tobytes())


def _is_number_type(t: type) -> bool:
    return issubclass(t, (int, float)) and not issubclass(t, bool)


def _all_numbers(values: list) -> bool:
    """Whether every value is a number, or a list or tuple of numbers (bools are not).

    Decided on the set of types present, not value by value (tracks hold thousands)."""
    kinds = set(map(type, values))
    if all(_is_number_type(t) for t in kinds):
        return True
    if not all(issubclass(t, (list, tuple)) for t in kinds):
        return False
    return all(_is_number_type(t) for t in set(map(type, itertools.chain.from_iterable(values))))


def _compact_animation(data: dict) -> dict:
    """Rewrite a lowered ``set_animation`` with each track's keys as two Float32Arrays.

    Meshcat lowers a track as a list of ``{"time", "value"}`` maps; three.js also reads
    ``{"times", "values"}`` arrays (``KeyframeTrack`` JSON), which are 4 bytes a number
    instead of about 10. Tracks of non-numbers (e.g. ``visible``) are kept as they are.
    """
    animations = []
    for anim in data["animations"]:
        clip = dict(anim["clip"])
        tracks = []
        for track in clip["tracks"]:
            keys = track.get("keys") or []
            values = [k["value"] for k in keys]
            numeric = _all_numbers(values)
            if not keys or not numeric:
                tracks.append(track)
                continue
            tracks.append({
                "name": track["name"], "type": track["type"],
                "times": _float32([k["time"] for k in keys]),
                "values": _float32(np.concatenate([np.ravel(v) for v in values])),
            })
        clip["tracks"] = tracks
        animations.append(dict(anim, clip=clip))
    return dict(data, animations=animations)


class _Lowered:
    """A command that is already lowered (what ``ViewerWindow.send`` needs: ``lower()``)."""

    def __init__(self, data: dict) -> None:
        self.data = data

    def lower(self) -> dict:
        return self.data



class SceneRecorder:
    """A meshcat window that keeps the scene tree, as meshcat-server does, and writes pages.

    ``meshcat.Visualizer(window=SceneRecorder())`` builds a scene with no server; with an
    ``upstream`` :class:`meshcat.visualizer.ViewerWindow` every command is forwarded to
    that server too. :meth:`commands` returns the scene as the server would send it to a
    browser, except that the animation comes last (see the module docstring, item 2) and
    that numbers are stored in single precision (ample for display; it halves the page).
    """

    def __init__(self, upstream: ViewerWindow | None = None) -> None:
        self.upstream = upstream
        self.tree = SceneTree()
        self.animation: bytes | None = None

    @property
    def web_url(self) -> str | None:
        """URL of the live server, if any."""
        return None if self.upstream is None else self.upstream.web_url

    @property
    def zmq_url(self) -> str | None:
        """ZMQ URL of the live server, if any."""
        return None if self.upstream is None else self.upstream.zmq_url

    def send(self, command: Any) -> None:
        """Record a command (meshcat's ``SetObject``, ``SetTransform``, ...) and forward it."""
        data = command.lower()
        self._record(data)
        if self.upstream is None:
            return
        if data["type"] == "set_animation":
            command = _Lowered(dict(data, path=ANIMATION_NODE))
        try:
            self.upstream.send(command)
        except zmq.Again as exc:
            raise ViewerError(
                f"the meshcat server did not answer within {SERVER_TIMEOUT_S:g} s",
                value=self.upstream.zmq_url, hint="is the server still running?",
            ) from exc
        except zmq.ZMQError as exc:  # e.g. the socket after a time-out, or closed
            raise ViewerError(f"cannot talk to the meshcat server: {exc}",
                              value=self.upstream.zmq_url) from exc

    def _record(self, data: dict) -> None:
        kind = data["type"]
        path = [p for p in str(data.get("path", "")).split("/") if p]
        if kind == "set_animation":
            self.animation = umsgpack.packb(_compact_animation(data))
            return
        blob = umsgpack.packb(data, force_float_precision="single")  # halves the page
        if kind == "delete":
            if not path:
                self.tree = SceneTree()
                self.animation = None
            else:
                find_node(self.tree, path[:-1]).pop(path[-1], None)
        else:
            node = find_node(self.tree, path)
            if kind == "set_object":
                node.object = blob
                node.properties = []
            elif kind == "set_transform":
                node.transform = blob
            elif kind == "set_property":
                node.properties.append(blob)

    def commands(self) -> list[bytes]:
        """Return the scene as msgpack commands, in replay order (animation last)."""
        out: list[bytes] = []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
        if self.animation is not None:
            out.append(self.animation)
        return out

    # what meshcat.Visualizer may ask of its window -------------------------------------
    def open(self) -> None:
        """Open the live server's page in a web browser."""
        if self.upstream is None:
            raise ViewerError("there is no server to open", hint="use server=True")
        self.upstream.open()

    def wait(self) -> str:
        """Block until a browser is connected to the live server."""
        if self.upstream is None:
            raise ViewerError("there is no server to wait for", hint="use server=True")
        return self.upstream.wait()

    def get_image(self) -> Any:
        """Return an image of the live scene (needs a connected browser)."""
        if self.upstream is None:
            raise ViewerError("images need a server and a connected browser",
                              hint="use server=True and open the URL")
        return self.upstream.get_image()


# --------------------------------------------------------------------------------------
# the server
# --------------------------------------------------------------------------------------
def _drain(stream: Any) -> None:
    """Read a pipe of the server to its end (a full pipe would block the server)."""
    with contextlib.suppress(OSError, ValueError):
        for _ in iter(stream.readline, b""):
            pass


def start_server() -> tuple[ViewerWindow, subprocess.Popen, list[threading.Thread]]:
    """Start a meshcat-server subprocess (on 127.0.0.1) and connect to it."""
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            window = ViewerWindow(zmq_url=None, start_server=True, server_args=[])
    except (RuntimeError, OSError, zmq.ZMQError) as exc:
        raise ViewerError(f"could not start the meshcat server: {exc}",
                          hint="is the meshcat package complete (meshcat-server)?") from exc
    proc = window.server_proc
    threads = [threading.Thread(target=_drain, args=(s,), daemon=True)
               for s in (proc.stdout, proc.stderr) if s is not None]
    for t in threads:
        t.start()
    window.zmq_socket.setsockopt(zmq.RCVTIMEO, int(SERVER_TIMEOUT_S * 1000))
    window.zmq_socket.setsockopt(zmq.LINGER, 0)
    return window, proc, threads


def connect(zmq_url: str) -> ViewerWindow:
    """Connect to a running meshcat server, failing within a few seconds if none answers."""
    valid = "the zmq_url a running meshcat-server prints, e.g. tcp://127.0.0.1:6000"
    sock = zmq.Context.instance().socket(zmq.REQ)
    sock.setsockopt(zmq.LINGER, 0)
    sock.setsockopt(zmq.RCVTIMEO, int(PROBE_TIMEOUT_S * 1000))
    try:
        sock.connect(zmq_url)
        sock.send(b"url")
        sock.recv()
    except zmq.Again as exc:
        raise ViewerError(f"no meshcat server answers within {PROBE_TIMEOUT_S:g} s",
                          field="zmq_url", value=zmq_url, valid=valid) from exc
    except zmq.ZMQError as exc:
        raise ViewerError(f"cannot connect to the meshcat server: {exc}", field="zmq_url",
                          value=zmq_url, valid=valid) from exc
    finally:
        sock.close(linger=0)
    with contextlib.redirect_stdout(io.StringIO()):
        window = ViewerWindow(zmq_url=zmq_url, start_server=False, server_args=[])
    window.zmq_socket.setsockopt(zmq.RCVTIMEO, int(SERVER_TIMEOUT_S * 1000))
    window.zmq_socket.setsockopt(zmq.LINGER, 0)
    return window


def shutdown(window: ViewerWindow | None, proc: subprocess.Popen | None,
              threads: list[threading.Thread]) -> None:
    """Close the ZMQ socket and end the server process we started (its whole group)."""
    sock = getattr(window, "zmq_socket", None)
    if sock is not None and not sock.closed:
        sock.close(linger=0)
    if proc is None:
        return
    if proc.poll() is None:
        for sig in (signal.SIGTERM, getattr(signal, "SIGKILL", signal.SIGTERM)):
            try:
                if hasattr(os, "killpg"):
                    os.killpg(proc.pid, sig)  # the server runs in its own session
                else:  # pragma: no cover - Windows
                    proc.terminate()
            except (ProcessLookupError, PermissionError):
                pass
            try:
                proc.wait(timeout=5.0)
                break
            except subprocess.TimeoutExpired:
                continue
    for t in threads:
        t.join(timeout=1.0)
    for s in (proc.stdout, proc.stderr):
        if s is not None:
            with contextlib.suppress(OSError):
                s.close()

