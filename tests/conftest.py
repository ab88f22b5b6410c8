"""Shared fixtures: the bundled models and their muscle sets, loaded once per session.

``finger`` and ``arm`` are :class:`musclefinger.Model` objects, ``finger_muscles`` and
``arm_muscles`` their bundled :class:`~musclefinger.muscles.MuscleSet`. Tests must not
mutate them (``monkeypatch`` restores what it changes).
"""

from __future__ import annotations

import functools

import pytest

import musclefinger
from musclefinger.muscles import load_muscles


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
