"""Shared fixtures: the bundled models and their muscle sets, loaded once per session.

``finger`` and ``arm`` are :class:`musclefinger.Model` objects, ``finger_muscles`` and
``arm_muscles`` their bundled :class:`~musclefinger.muscles.MuscleSet`. Tests must not
mutate them (``monkeypatch`` restores what it changes).
"""

from __future__ import annotations

import pytest

import musclefinger
from musclefinger.muscles import load_muscles


@pytest.fixture(scope="session")
def finger() -> musclefinger.Model:
    """The bundled finger (spherical MCP, revolute PIP and DIP)."""
    return musclefinger.load_model("finger")


@pytest.fixture(scope="session")
def finger_muscles(finger) -> musclefinger.MuscleSet:
    """The finger's bundled muscles (FDP, FDS, MED)."""
    return load_muscles(finger, "finger")


@pytest.fixture(scope="session")
def arm() -> musclefinger.Model:
    """The bundled arm (spherical shoulder)."""
    return musclefinger.load_model("arm")


@pytest.fixture(scope="session")
def arm_muscles(arm) -> musclefinger.MuscleSet:
    """The arm's bundled muscles."""
    return load_muscles(arm, "arm")
