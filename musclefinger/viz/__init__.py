"""Views of models, muscles and trajectories: Meshcat scenes and pages, and plots.

Laid out after Pinocchio's ``visualize`` package, one job per module:

* :mod:`.meshcat_compat`: meshcat 0.3.2 workarounds, the scene recorder (pages without a
  server) and the meshcat-server process;
* :mod:`.scene`: the objects (skeleton, muscle paths, fingertip trace, target box, camera);
* :mod:`.animation`: a trajectory played into the scene (slow-down, frames, colours);
* :mod:`.page`: the self-contained HTML page (its script is the package file ``page.js``);
* :mod:`.viewer`: :class:`MuscleViewer`, which ties them together, and
  :func:`write_animation_html`;
* :mod:`.plots`: matplotlib figures of trajectories;
* :mod:`.results`: result folders read back (:func:`load_result`, :class:`ResultScene`).
"""

from .animation import MAX_FRAMES, choose_slowdown
from .results import ResultScene, load_result
from .scene import BACKGROUND_COLOR, HIGH_COLOR, LOW_COLOR, level_color
from .viewer import MuscleViewer, write_animation_html

__all__ = [
    "MuscleViewer",
    "write_animation_html",
    "load_result",
    "ResultScene",
    "choose_slowdown",
    "level_color",
    "LOW_COLOR",
    "HIGH_COLOR",
    "BACKGROUND_COLOR",
    "MAX_FRAMES",
]
