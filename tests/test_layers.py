"""The package's structure: imports run one way through the layers, no circles, small modules and functions."""

from __future__ import annotations

import ast
import functools
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "ecflow_opt"
# the layers of docs/architecture.md, bottom first; a module may import its own layer and the ones below
LAYERS = [
    ["errors"],
    ["optional", "validate", "provenance", "parallel"],
    ["camera", "display", "robot", "robot_builder", "mjcf", "robot_loading"],
    ["kinematics", "flow", "compiled", "ik"],
    ["points", "losses", "synthetic", "plots", "tabletop", "dynamics", "free_space"],
    ["solve_options", "solution", "prepared", "horizon_terms", "horizon_kernels", "horizon_start_kernels",
     "prepare_kernels", "horizon_start", "symbolic_problem", "horizon_problem", "eef_mode", "per_step_mode", "solve"],
    ["timing", "gripper", "grasp"],
    ["data"],
    ["learn", "sim"],
    ["eval", "demo", "cli", "__init__"],
]
RANK = {name: i for i, names in enumerate(LAYERS) for name in names}
MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 80


@functools.cache
def _modules() -> dict[str, ast.Module]:
    return {".".join(p.relative_to(PACKAGE).with_suffix("").parts): ast.parse(p.read_text())
            for p in sorted(PACKAGE.rglob("*.py"))}


def _imports(name: str, tree: ast.Module, known: set[str]) -> set[str]:
    """The package's modules that ``name`` imports, at module level or inside functions (names relative to
    ``ecflow_opt``: ``solve``, ``sim.scene``, ``sim.__init__``)."""
    package = name.split(".")[:-1]
    found = set()
    for node in ast.walk(tree):
        if not isinstance(node, ast.ImportFrom):
            continue
        if node.level == 0:
            if not (node.module or "").startswith("ecflow_opt"):
                continue
            base = node.module.split(".")[1:]
        else:
            base = package[: len(package) - node.level + 1] + (node.module.split(".") if node.module else [])
        for alias in node.names:
            for candidate in (".".join([*base, alias.name]), ".".join(base), ".".join([*base, "__init__"])):
                if candidate in known:
                    found.add(candidate)
                    break
    return found - {name}


def _layer(module: str) -> int:
    top = module.split(".")[0]
    return RANK[top] if top in RANK else RANK[module]


def test_every_module_has_a_layer():
    missing = [m for m in _modules() if m.split(".")[0] not in RANK]
    assert missing == []


def test_imports_run_downward_only():
    mods = _modules()
    known = set(mods)
    upward = [f"{m} -> {dep}" for m, tree in mods.items() for dep in _imports(m, tree, known)
              if _layer(dep) > _layer(m)]
    assert upward == []


def test_no_import_circles():
    mods = _modules()
    graph = {m: _imports(m, tree, set(mods)) - {m} for m, tree in mods.items()}
    state: dict[str, int] = {}

    def visit(m: str, path: list[str]) -> list[str] | None:
        state[m] = 1
        for dep in graph[m]:
            if state.get(dep) == 1:
                return [*path, m, dep]
            if dep not in state and (cycle := visit(dep, [*path, m])):
                return cycle
        state[m] = 2
        return None

    for m in graph:
        if m not in state:
            assert visit(m, []) is None


@pytest.mark.parametrize("module", sorted(_modules()))
def test_modules_and_functions_are_small(module):
    path = PACKAGE.joinpath(*module.split(".")).with_suffix(".py")
    assert len(path.read_text().splitlines()) <= MAX_MODULE_LINES
    long = [f"{node.name}: {node.end_lineno - node.lineno + 1} lines" for node in ast.walk(_modules()[module])
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
            and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES]
    assert long == []
