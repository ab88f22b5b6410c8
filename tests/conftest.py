"""Shared fixtures, and a run that writes nothing outside its temporary folders.

Before anything is imported, the caches the package and its dependencies write are
pointed at one temporary folder of this run, removed when the run ends:
``MUSCLEFINGER_CACHE_DIR`` (compiled functions, MyoSuite's flattened models),
``MPLCONFIGDIR`` (Matplotlib's font list) and ``XDG_CACHE_HOME`` (anything else that
keeps a cache the XDG way). So every run starts with an empty compile cache, as CI's does.
A ``MUSCLEFINGER_CACHE_DIR`` set by the user is kept (set but empty: no disk cache), e.g.
``MUSCLEFINGER_CACHE_DIR=~/.cache/musclefinger pytest`` to reuse compiled functions.

``finger`` and ``arm`` are :class:`musclefinger.Model` objects, ``finger_muscles`` and
``arm_muscles`` their bundled :class:`~musclefinger.muscles.MuscleSet`, each loaded once
per session. Tests must not mutate them (``monkeypatch`` restores what it changes).
"""

from __future__ import annotations

import functools
import os
import shutil
import tempfile
from pathlib import Path


def _isolate_caches() -> Path:
    """Point the cache variables at a new temporary folder (before the imports below)."""
    run = Path(tempfile.mkdtemp(prefix="musclefinger-tests-"))
    os.environ.setdefault("MUSCLEFINGER_CACHE_DIR", str(run / "musclefinger"))
    os.environ["MPLCONFIGDIR"] = str(run / "matplotlib")
    os.environ["XDG_CACHE_HOME"] = str(run / "xdg-cache")
    return run


RUN_DIR = _isolate_caches()

import pytest  # noqa: E402

import musclefinger  # noqa: E402
from musclefinger.muscles import load_muscles  # noqa: E402


def pytest_unconfigure(config):
    shutil.rmtree(RUN_DIR, ignore_errors=True)


@functools.cache
def bundled(name: str) -> tuple[musclefinger.Model, musclefinger.MuscleSet]:
    """A bundled model and its bundled muscle set (each loaded once)."""
    model = musclefinger.load_model(name)
    return model, load_muscles(model, name)


def _session_fixture(name: str, part: int, doc: str):
    def fixture():
        return bundled(name)[part]

    fixture.__doc__ = doc
    return pytest.fixture(scope="session", name=name + ("_muscles" if part else ""))(fixture)


finger = _session_fixture("finger", 0, "The bundled finger (spherical MCP, revolute PIP, DIP).")
finger_muscles = _session_fixture("finger", 1, "The finger's bundled muscles (FDP, FDS, MED).")
arm = _session_fixture("arm", 0, "The bundled arm (spherical shoulder).")
arm_muscles = _session_fixture("arm", 1, "The arm's bundled muscles.")
