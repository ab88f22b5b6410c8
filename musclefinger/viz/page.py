"""The self-contained HTML page of a scene: no server, no network.

The page inlines meshcat's viewer script (from the installed meshcat wheel), this
package's ``page.js`` (package data: the command replay and the overlay's clock and
``#t=`` seeking) and the scene's commands (base64 msgpack, one per line, the animation
last; see :class:`~musclefinger.viz.meshcat_compat.SceneRecorder`).
"""

from __future__ import annotations

import base64
import html
import json
from collections.abc import Iterable, Mapping, Sequence
from functools import lru_cache
from importlib import resources
from typing import Any

from .meshcat_compat import meshcat_viewer_js

__all__ = ["page_script", "static_page"]

_STYLE = "body {margin: 0;} #meshcat-pane {width: 100vw; height: 100vh; overflow: hidden;}"
_OVERLAY_STYLE = ("position:absolute;left:8px;top:8px;z-index:10;padding:5px 9px;"
                  "background:rgba(255,255,255,0.85);color:#111;font:13px/1.4 sans-serif;"
                  "border-radius:4px;pointer-events:none")


@lru_cache(maxsize=1)
def page_script() -> str:
    """The page's own script (``musclefinger/viz/page.js``, shipped as package data)."""
    return resources.files(__package__).joinpath("page.js").read_text(encoding="utf-8")


def _inline(data: Any) -> str:
    """JSON for a ``<script>`` element (a ``</`` would end the element)."""
    return json.dumps(data).replace("</", "<\\/")


def static_page(commands: Iterable[bytes], *, title: str, lines: Sequence[str],
                timing: Mapping[str, Any]) -> str:
    """Return the page of a recorded scene.

    Parameters
    ----------
    commands:
        The scene as msgpack commands in replay order (``SceneRecorder.commands()``).
    title:
        The page title (plain text; escaped here).
    lines:
        Lines of the text overlay (HTML, already escaped by the caller).
    timing:
        The overlay's settings: ``animated`` and, for an animation, ``slowdown``, ``t0``,
        ``duration``, ``playback`` (seconds).
    """
    cmds = ",\n".join(f'"{base64.b64encode(c).decode("ascii")}"' for c in commands)
    overlay = "".join(f"<div>{line}</div>" for line in lines)
    return f"""<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{html.escape(title)}</title>
<style>{_STYLE}</style>
</head>
<body>
<div id="meshcat-pane"></div>
<script>
{meshcat_viewer_js()}
</script>
<script>
{page_script()}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
musclefingerPage.replay(viewer, [
{cmds}
]);
</script>
<div id="musclefinger-overlay" style="{_OVERLAY_STYLE}">{overlay}</div>
<script>
musclefingerPage.overlay(viewer, {_inline(dict(timing))});
</script>
</body>
</html>
"""
