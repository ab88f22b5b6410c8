"""The figures moved to :mod:`musclefinger.viz.plots`; this name stays importable."""

from .viz.plots import plot_balance, plot_fingertip, plot_muscles

__all__ = ["plot_muscles", "plot_fingertip", "plot_balance"]
