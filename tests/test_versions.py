"""Dependency versions: the installed ones are in the tested range, older ones refused."""

from __future__ import annotations

import importlib.metadata
import re
import sys
from pathlib import Path

import pytest

from musclefinger.checks import TESTED_VERSIONS, check_dependency_versions
from musclefinger.errors import MissingDependencyError

REPO = Path(__file__).resolve().parents[1]


def test_installed_versions_are_the_tested_ones():
    assert check_dependency_versions() == []


@pytest.mark.parametrize("name, found", [("pin", "3.7.0"), ("pin", "4.0.9"),
                                         ("casadi", "3.6.7"), ("meshcat", "0.3.1")])
def test_too_old_is_refused(name, found):
    real = importlib.metadata.version
    with pytest.raises(MissingDependencyError) as exc:
        check_dependency_versions(lambda n: found if n == name else real(n))
    assert name in str(exc.value) and found in str(exc.value) and ">=" in str(exc.value)


def test_newer_is_a_warning():
    real = importlib.metadata.version
    notes = check_dependency_versions(lambda n: "4.2.0" if n == "pin" else real(n))
    assert len(notes) == 1 and "pin 4.2.0" in notes[0]


def test_pyproject_bounds_match_the_checked_range():
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib
    deps = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["dependencies"]
    for name, oldest, untested in TESTED_VERSIONS:
        spec = next(d for d in deps if re.match(rf"{name}\b", d))
        assert f">={'.'.join(map(str, oldest))}" in spec, spec
        assert f"<{'.'.join(map(str, untested))}" in spec, spec
