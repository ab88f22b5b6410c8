"""The viewer moved to the package :mod:`musclefinger.viz`; these names stay importable.

New code imports :class:`~musclefinger.viz.MuscleViewer` and
:func:`~musclefinger.viz.write_animation_html` from :mod:`musclefinger.viz`, and
:func:`~musclefinger.results.load_result` from :mod:`musclefinger.results`.
"""

from typing import Any

from . import viz
from .results import ResultScene, load_result

__all__ = ["ResultScene", "load_result", *viz.__all__]


def __getattr__(name: str) -> Any:
    """The public names of :mod:`musclefinger.viz` (``from musclefinger.viewer import ...``)."""
    if name in viz.__all__:
        return getattr(viz, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
