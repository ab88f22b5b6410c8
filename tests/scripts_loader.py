"""Import a script of ``scripts/`` by name, for the tests that run scripts small."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCRIPTS = REPO / "scripts"


def script_path(name: str) -> Path:
    """The one file ``scripts/<kind>/<name>.py`` (scripts are sorted into folders by kind)."""
    found = sorted(SCRIPTS.rglob(f"{name}.py"))
    if len(found) != 1:
        raise LookupError(f"expected one script named {name}.py under {SCRIPTS}, found {found}")
    return found[0]


def load_script(name: str):
    """The module of the script ``name`` (registered in ``sys.modules`` under ``name``)."""
    path = script_path(name)
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod
