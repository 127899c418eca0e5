"""The package's layout holds: no import cycle, lower layers never import upper ones,
small modules. The import graph is read from the source (function-level imports
included), not from what happens to be imported at run time."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "parallel_dyn"

#: Layers from the bottom up; a module may import its own layer and those below.
LAYERS = (
    ("errors", "units", "tolerances", "fileio", "output_file", "version", "validation",
     "resources"),
    ("kernels",),  # the per-sample loops: model, kinematics and dynamics call them
    ("model",),
    ("trajectories",),
    ("kinematics",),
    ("importers",),
    ("dynamics",),
    ("simulation",),
    ("report",),
    ("studies", "identification"),  # identification: beside the studies, above report
    ("viewer",),
    ("cli", "__main__", "__init__"),
)
#: Longest module [lines]: one concept per module.
MAX_MODULE_LINES = 500


def module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def imports_of(path: Path) -> set[str]:
    """Every parallel_dyn module this file imports, at any depth of the code."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if not target.startswith("parallel_dyn"):
                continue
            for alias in node.names:  # "from pkg import module" names a module
                candidate = f"{target}.{alias.name}"
                found.add(candidate if candidate in MODULES else target)
        elif isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("parallel_dyn")}
    found.discard(name)
    return {m for m in found if m in MODULES}


MODULES = {module_name(p): p for p in PACKAGE.rglob("*.py")}
GRAPH = {m: imports_of(p) for m, p in MODULES.items()}


def layer_of(module: str) -> int:
    parts = module.split(".")
    top = parts[1] if len(parts) > 1 else "__init__"
    for k, names in enumerate(LAYERS):
        if top in names:
            return k
    raise AssertionError(f"{module} is in no layer of tests/test_layout.py: add it to LAYERS")


def find_cycle() -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for n in sorted(GRAPH[m]):
            if state.get(n) == 1:
                return stack[stack.index(n):] + [n]
            if n not in state:
                cycle = visit(n)
                if cycle:
                    return cycle
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(GRAPH):
        if m not in state:
            cycle = visit(m)
            if cycle:
                return cycle
    return None


def test_the_graph_sees_function_level_imports():
    """The reader is not blind: a known function-level import is in the graph."""
    assert "parallel_dyn.report.plots" in GRAPH["parallel_dyn.report.tables"]
    assert GRAPH["parallel_dyn.cli.paper"] >= {"parallel_dyn.studies.paper"}


def test_no_import_cycle():
    cycle = find_cycle()
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_lower_layers_never_import_upper_ones():
    bad = [f"{m} imports {n}" for m, deps in sorted(GRAPH.items()) for n in sorted(deps)
           if layer_of(n) > layer_of(m)]
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("module", sorted(MODULES))
def test_modules_stay_small(module):
    lines = len(MODULES[module].read_text(encoding="utf-8").splitlines())
    assert lines <= MAX_MODULE_LINES, f"{module} has {lines} lines (> {MAX_MODULE_LINES})"
