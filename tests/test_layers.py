"""The library's layers import only downward (shared/__init__.py draws them), every import counted: at module
level, inside functions and under TYPE_CHECKING alike, since each is a dependency a reader has to follow."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# Lowest first. Units on one rank are siblings: neither may import the other. A module belongs to the unit with the
# longest prefix of its name.
RANKS: tuple[tuple[str, ...], ...] = (
    ("shared", "shared.core"),
    ("shared.models.hands",),
    ("shared.models.human",),
    ("shared.algorithms.mapping", "shared.algorithms.fitting"),
    ("shared.algorithms.simulation", "shared.algorithms.figures"),
    ("shared.wire.messages",),
    ("shared.wire.transport",),
    ("shared.wire.recording",),
    ("shared.nodes.figures",),
    ("shared.nodes",),
    ("shared.runtime",),
    ("shared.apps.compiled",),  # the kernels warmed by the launcher and the evaluation, before their processes
    (
        "shared.apps.viewer",
        "shared.apps.evaluation",
        "shared.apps.launch",
        "shared.apps.hand_contract",
        "shared.apps.verify",
        "shared.apps.session_figures",
    ),
    ("shared.apps.bench",),
    ("shared.apps.cli",),
    ("services",),
    (
        "services.mapper",
        "services.sim",
        "services.source",
        "services.metrics",
        "services.recorder",
        "services.router",
        "services.ros2",
    ),
)
# The folders that group units and hold no code of their own beyond a docstring.
GROUPS = ("shared.models", "shared.algorithms", "shared.wire", "shared.apps")
RANK = {unit: rank for rank, units in enumerate(RANKS) for unit in units}


def unit_of(module: str) -> str:
    parts = module.split(".")
    for n in range(len(parts), 1, -1):  # (the top packages themselves are units of their own only)
        prefix = ".".join(parts[:n])
        if prefix in RANK:
            return prefix
    if module in RANK:
        return module
    raise AssertionError(f"{module} is in no layer: add it to RANKS")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported(path: Path) -> list[tuple[int, str]]:
    """(line, module) for every import of handmap's own modules in the file; relative imports resolved."""
    module = module_name(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            # `from a import b` may name a submodule b: count it as a.b where that is a module
            names = [f"{base}.{alias.name}" if _is_module(f"{base}.{alias.name}") else base for alias in node.names]
        else:
            continue
        found += [(node.lineno, name) for name in names if name.split(".")[0] in ("shared", "services")]
    return found


def _is_module(name: str) -> bool:
    path = ROOT.joinpath(*name.split("."))
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


SOURCES = sorted(p for top in ("shared", "services") for p in (ROOT / top).rglob("*.py") if "_pb2" not in p.name)


def test_every_module_is_in_a_layer() -> None:
    for path in SOURCES:
        module = module_name(path)
        if module in GROUPS:
            continue
        unit_of(module)


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(ROOT)))
def test_imports_point_down(path: Path) -> None:
    module = module_name(path)
    if module in GROUPS:
        assert not imported(path), f"{module} groups layers and imports nothing"
        return
    here = unit_of(module)
    upward = []
    for line, target in imported(path):
        there = unit_of(target) if target not in GROUPS else target
        if there == here:
            continue
        if there in GROUPS or RANK[there] >= RANK[here]:
            upward.append(f"{path.relative_to(ROOT)}:{line} ({here}) imports {target} ({there})")
    assert not upward, "imports that do not point down a layer:\n" + "\n".join(upward)
