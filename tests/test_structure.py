"""The layering a reader relies on: generic layers never reach a world, worlds never reach the
commands or the playground, `dog_core` never imports `playground`, and no module is long."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
GENERIC = ("dog_core/models", "dog_core/goals", "dog_core/planning", "dog_core/data", "dog_core/training")
MAX_LINES = 500


def imports_of(path: Path) -> set[str]:
    """Every module `path` imports, at the top or inside a function (TYPE_CHECKING blocks too)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
    return out


def py_files(*folders: str) -> list[Path]:
    return [p for f in folders for p in sorted((ROOT / f).rglob("*.py"))]


@pytest.mark.parametrize("path", py_files(*GENERIC) + [ROOT / "dog_core/recording.py"], ids=lambda p: p.name)
def test_generic_layers_never_import_a_world(path):
    bad = {m for m in imports_of(path) if m.startswith("dog_core.worlds") and m != "dog_core.worlds.base"}
    bad |= {m for m in imports_of(path) if m.startswith(("dog_core.commands", "dog_core.cli", "playground"))}
    assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}"


@pytest.mark.parametrize(
    "path", py_files("dog_core/worlds"), ids=lambda p: str(p.relative_to(ROOT / "dog_core/worlds"))
)
def test_worlds_never_import_the_commands_the_playground_or_each_other(path):
    family = path.relative_to(ROOT / "dog_core/worlds").parts[0]
    mods = imports_of(path)
    assert not {m for m in mods if m.startswith(("dog_core.commands", "dog_core.cli", "playground", "viser"))}
    others = {m.split(".")[2] for m in mods if m.startswith("dog_core.worlds.") and len(m.split(".")) > 3}
    assert others <= {family}, f"{path.relative_to(ROOT)} reaches into worlds {sorted(others - {family})}"


def test_dog_core_never_imports_the_playground():
    bad = [p for p in py_files("dog_core") if any(m.startswith(("playground", "viser")) for m in imports_of(p))]
    assert not bad, bad


def test_no_module_is_over_500_lines():
    long = {
        str(p.relative_to(ROOT)): n
        for p in py_files("dog_core", "playground")
        if (n := len(p.read_text().splitlines())) > MAX_LINES
    }
    assert not long, long
