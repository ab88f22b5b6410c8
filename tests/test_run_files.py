"""The result folder of a solved problem (musclefinger.ocp.run.write_solution).

With the page written, the figures are drawn by a forked child process (on Linux, in a
process with one thread). What is checked, on a small grasp solved once:

* the folder holds the same files, listed in the same order in ``summary.json``, whether
  the figures come from the child or from this process (without the page), and the PNGs
  are the same images (pixel for pixel: the same code draws them);
* a figure that fails raises its error from ``write_solution`` as it does without the
  child (the child reports the failure, this process draws and raises), and the child
  is gone afterwards.
"""

from __future__ import annotations

import io
import json
import multiprocessing as mp
import os
import sys
import threading

import numpy as np
import pytest

from musclefinger.ocp import DMOCC, GraspProblem, write_solution
from musclefinger.viz import plots

PIL = pytest.importorskip("PIL.Image")


@pytest.fixture(scope="module")
def solved(finger, finger_muscles):
    tip = DMOCC(finger, finger_muscles, GraspProblem(
        nodes=6, dt_s=2e-4, guess_activation=(0.3, 0.3, 0.05), compile=False,
        print_level=0)).initial_guess()[0].fingertip_m[-1]
    box = (tip[0] - 2e-3, tip[0] + 2e-3, tip[2] - 2e-3, tip[2] + 2e-3)
    oc = DMOCC(finger, finger_muscles, GraspProblem(
        nodes=6, dt_s=2e-4, guess_activation=(0.3, 0.3, 0.05), target_box_m=box,
        compile=False, print_level=0))
    return oc.solve()


def _pixels(path) -> np.ndarray:
    return np.asarray(PIL.open(io.BytesIO(path.read_bytes())).convert("RGBA"))


def test_figures_from_the_child_equal_those_drawn_here(solved, finger, finger_muscles,
                                                       tmp_path, monkeypatch):
    drawn_by = tmp_path / "pids.txt"
    original = plots.plot_fingertip

    def spy(*args, **kwargs):  # which process draws the figure
        with drawn_by.open("a") as f:
            f.write(f"{os.getpid()}\n")
        return original(*args, **kwargs)

    monkeypatch.setattr(plots, "plot_fingertip", spy)
    with_page = write_solution(solved, finger, finger_muscles, tmp_path / "a")
    without = write_solution(solved, finger, finger_muscles, tmp_path / "b", html=False)
    pids = [int(x) for x in drawn_by.read_text().split()]
    assert pids[1] == os.getpid()  # without the page: drawn here
    if sys.platform.startswith("linux") and threading.active_count() == 1:
        assert pids[0] != os.getpid()  # with it: by the child
    assert with_page["files"] == [
        "solution.npz", "trajectory.npz", "guess.npz", "problem.toml", "fingertip.png",
        "muscles.png", "animation.html", "summary.json"]
    assert without["files"] == [f for f in with_page["files"] if f != "animation.html"]
    assert json.loads((tmp_path / "a" / "summary.json").read_text())["files"] == \
        with_page["files"]
    for name in ("fingertip.png", "muscles.png"):
        a, b = _pixels(tmp_path / "a" / name), _pixels(tmp_path / "b" / name)
        assert a.shape == b.shape and a.shape[0] > 100
        assert np.array_equal(a, b), name
    assert not mp.active_children()


def test_a_failing_figure_raises_as_without_the_child(solved, finger, finger_muscles,
                                                      tmp_path, monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("figure failed")

    monkeypatch.setattr(plots, "plot_muscles", broken)
    for html in (True, False):
        with pytest.raises(RuntimeError, match="figure failed"):
            write_solution(solved, finger, finger_muscles, tmp_path / f"out{html}",
                           html=html)
        assert not (tmp_path / f"out{html}" / "summary.json").exists()
    assert not mp.active_children()
