"""The package layout: packages by concern, and data flowing one way between them.

parameters (vehicle) -> design -> FMU build -> master -> experiments -> estimators ->
hil, sweep, robustness, fullcar, closedloop -> identify -> cli -> console.
A module may import from its own package and from the layers before its own, never after,
and never another module's underscore names.
"""

from __future__ import annotations

import ast
from importlib.resources import files
from pathlib import Path

import pytest

#: Layers in data-flow order; a package may import only from earlier layers (and itself).
LAYERS = (
    ("cosim.errors", "cosim.lazy", "cosim.forwarding"),
    ("cosim.data",),
    ("cosim.vehicle",),
    ("cosim.design",),
    ("cosim.fmu",),
    ("cosim.master",),
    ("cosim.experiments",),
    ("cosim.estimators",),
    ("cosim.hil", "cosim.sweep", "cosim.robustness", "cosim.fullcar", "cosim.closedloop"),
    ("cosim.identify",),
    ("cosim.cli",),
    ("cosim.console",),
)
PACKAGES = [name for layer in LAYERS for name in layer
            if name not in ("cosim.errors", "cosim.lazy", "cosim.forwarding", "cosim.console")]


def _modules() -> dict[str, Path]:
    root = Path(str(files("cosim")))
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = path.relative_to(root.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


def _unit(module: str) -> str | None:
    """The layer entry (package or top-level module) a module belongs to."""
    for layer in LAYERS:
        for unit in layer:
            if module == unit or module.startswith(unit + "."):
                return unit
    return None


def _rank(unit: str) -> int:
    return next(k for k, layer in enumerate(LAYERS) if unit in layer)


def _imports(path: Path) -> list[tuple[str, list[str]]]:
    """(imported cosim module, imported names) for every import anywhere in the file."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found += [(a.name, []) for a in node.names if a.name.startswith("cosim")]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module and (
                node.module == "cosim" or node.module.startswith("cosim.")):
            found.append((node.module, [a.name for a in node.names]))
    return found


def test_every_module_belongs_to_a_layer() -> None:
    mods = _modules()
    assert len(mods) > 30
    assert [m for m in mods if m != "cosim" and _unit(m) is None] == []


@pytest.mark.parametrize("package", PACKAGES)
def test_each_package_says_what_it_owns(package: str) -> None:
    init = _modules()[package]
    doc = ast.get_docstring(ast.parse(init.read_text(encoding="utf-8")))
    assert doc and len(doc.split()) >= 8, package


def test_data_flows_one_way() -> None:
    wrong = []
    for module, path in _modules().items():
        unit = _unit(module)
        if unit is None:  # cosim/__init__.py: lazy re-exports only, by name
            continue
        for target, names in _imports(path):
            if target == "cosim":
                wrong += [f"{module}: from cosim import {n}" for n in names
                          if n not in ("__version__", "DISTRIBUTION")]
                continue
            other = _unit(target)
            assert other is not None, f"{module} imports unknown {target}"
            if other != unit and _rank(other) >= _rank(unit):
                wrong.append(f"{module} imports {target}")
            wrong += [f"{module} imports {target}.{n}" for n in names
                      if n.startswith("_") and not n.startswith("__")]
    assert wrong == []


@pytest.mark.parametrize("package", PACKAGES)
def test_each_package_names_every_module_it_holds(package: str) -> None:
    """A package's docstring is its map: every module in it is named there."""
    import re

    init = _modules()[package]
    doc = ast.get_docstring(ast.parse(init.read_text(encoding="utf-8"))) or ""
    held = sorted(p.stem for p in init.parent.glob("*.py") if p.stem != "__init__")
    assert [m for m in held if not re.search(rf"(?<!\w){re.escape(m)}(?!\w)", doc)] == []


def test_only_the_command_line_parses_command_lines() -> None:
    """argparse lives in cosim.cli: a domain module takes values, not a Namespace."""
    users = []
    for module, path in _modules().items():
        if module == "cosim.cli" or module.startswith("cosim.cli."):
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            users += [module for n in names if n.split(".")[0] == "argparse"]
    assert users == []


def test_every_command_is_built_one_way() -> None:
    """Each command is a module of cosim.cli listed once in COMMANDS, with its help, its
    description, its arguments and its handler."""
    import importlib

    from cosim.cli import COMMANDS

    held = {p.stem for p in Path(str(files("cosim") / "cli")).glob("*.py")}
    assert held - set(COMMANDS.values()) == {"__init__", "__main__", "options"}
    for module in COMMANDS.values():
        command = importlib.import_module(f"cosim.cli.{module}")
        assert isinstance(command.HELP, str) and isinstance(command.DESCRIPTION, str)
        assert callable(command.arguments) and callable(command.run), module


def test_the_layout_page_names_every_module() -> None:
    """docs/layout.md is the map a newcomer reads: every module of every package is on it."""
    import re

    page = (Path(__file__).resolve().parents[1] / "docs" / "layout.md").read_text()
    missing = []
    for package in PACKAGES:
        folder = _modules()[package].parent
        for path in folder.glob("*.py"):
            if path.stem not in ("__init__", "__main__") and not re.search(
                    rf"`{re.escape(path.stem)}`", page):
                missing.append(f"{package}.{path.stem}")
    assert missing == []
