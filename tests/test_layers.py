"""The floors of the house (DESIGN.md): each package imports only the ones below it."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).parent.parent / "poppy_coach"

# What each package may not import (the floors above it).
FORBIDDEN = {
    "skeleton": ("analysis", "link", "recordings", "robot", "session", "cli", "config"),
    "analysis": ("link", "recordings", "robot", "session", "cli", "config"),
    "recordings": ("analysis", "link", "robot", "session", "cli"),
    "link": ("analysis", "robot", "session", "cli"),
}


def _imported(path: Path) -> set[str]:
    """The project modules ``path`` imports, anywhere in it, as dotted names."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f"{node.module}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
    return {n for n in names if n.startswith("poppy_coach.")}


def test_the_configuration_and_its_checks_import_no_link():
    """link/ reads the configuration (LinkConfig): the configuration must not read link/,
    and its checks of the [link] values are a leaf."""
    assert not {n for n in _imported(PACKAGE / "config.py") if n.startswith("poppy_coach.link.")
                or n == "poppy_coach.link"}
    assert _imported(PACKAGE / "link_checks.py") == set()


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_a_package_imports_no_floor_above_it(package):
    offending = []
    for path in sorted((PACKAGE / package).rglob("*.py")):
        for name in _imported(path):
            top = name.split(".")[1]
            if top in FORBIDDEN[package]:
                offending.append(f"{path.relative_to(PACKAGE)} imports {name}")
    assert not offending, offending
