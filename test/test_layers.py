"""The import floors of docs/design.md: every import of a package module points down (or
sideways, within a floor), and file names are resolved in core/resources.py only."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "crawler_sm_adrc"
#: The floors, lowest first (docs/design.md); interfaces.py and cli.py import no package module;
#: standin (the robot of another structure) sits beside core, whose simulator runs it.
FLOORS = {"core": 0, "standin": 0, "interfaces": 0, "cli": 0, "canbus": 1, "trials": 1, "identify": 1,
          "tuning": 2, "nodes": 2, "sil": 3, "tools": 4}


def _part(module: str) -> str:
    return module.split(".")[1] if module.count(".") else ""


def _imports(path: Path) -> list[str]:
    """The package modules ``path`` imports, as dotted names."""
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    here = list(rel.parts[:-1]) if rel.name != "__init__" else list(rel.parts[:-1])
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names if a.name.startswith("crawler_sm_adrc.")]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[:len(here) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            if name == "crawler_sm_adrc":     # from crawler_sm_adrc import interfaces, cli
                out += [f"crawler_sm_adrc.{a.name}" for a in node.names]
            elif name.startswith("crawler_sm_adrc."):
                out.append(name)
    return out


MODULES = sorted(p for p in PACKAGE.rglob("*.py") if p.parent != PACKAGE or p.stem != "__init__")


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_every_import_points_down(path):
    part = path.relative_to(PACKAGE).parts[0].removesuffix(".py")
    if part not in FLOORS:
        pytest.skip(f"{part}: not on a floor")
    up = [m for m in _imports(path) if FLOORS.get(_part(m), -1) > FLOORS[part]
          or (part in ("interfaces", "cli") and _part(m) not in ("", part))]
    assert not up, f"{path.relative_to(PACKAGE)} imports up: {up}"


def test_file_names_are_resolved_in_one_place():
    """find_file, resolve_path_file, resolve_parameter_file and preset_path are defined once,
    in core/resources.py."""
    names = {"find_file", "resolve_path_file", "resolve_parameter_file", "preset_path", "share_dir"}
    homes = {}
    for path in MODULES:
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.FunctionDef) and node.name in names:
                homes.setdefault(node.name, []).append(str(path.relative_to(PACKAGE)))
    assert homes == {n: ["core/resources.py"] for n in names}
