"""The import graph of grmg and workbench, read from the source with ``ast`` (every import, at the top
of a module or inside a function, and the lazy ``_EXPORTS`` tables): no cycle, and every arrow points
down the layers below. A function-level import is an arrow like any other: it only delays the
import, it does not remove the dependency.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).parents[1]

# Top to bottom: a module may import its own layer and the layers below it, never one above.
LAYERS: list[tuple[str, frozenset[str]]] = [
    ("commands", frozenset({"grmg.cli", "grmg.commands"})),
    ("evaluation and agents", frozenset({"grmg.evaluation", "grmg.agents"})),
    ("models", frozenset({"grmg.policy", "grmg.goalgen", "grmg.pretrained"})),
    ("training loop", frozenset({"grmg.train"})),
    (
        "formats and data",
        frozenset({"grmg.checkpoint", "grmg.datasets", "grmg.generation", "grmg.interop", "grmg.viz"}),
    ),
    ("episodes", frozenset({"grmg.episodes"})),
    ("sim", frozenset({"grmg.sim"})),
    (
        "utilities",
        frozenset({"grmg.text", "grmg.images", "grmg.progress", "grmg.jsonconfig", "grmg.lazy", "grmg.signals"}),
    ),
]


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for top in ("grmg", "workbench") for p in sorted((ROOT / top).rglob("*.py"))}


def _imported(name: str, path: Path) -> Iterator[str]:
    """Every module of ours that ``name`` imports, wherever in the file the import statement is."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join([*anchor, *([node.module] if node.module else [])])
            subs = [f"{base}.{alias.name}" for alias in node.names if f"{base}.{alias.name}" in MODULES]
            yield from subs or [base]
        elif isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "_EXPORTS" for t in node.targets):
            assert isinstance(node.value, ast.Dict), f"{path}: _EXPORTS is not a dict literal"
            yield from (v.value for v in node.value.values if isinstance(v, ast.Constant))


def _graph() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for name, path in MODULES.items():
        targets = {t for t in _imported(name, path) if t.split(".")[0] in ("grmg", "workbench")}
        for target in targets:
            assert target in MODULES, f"{path}: imports {target}, which is not a module of this repository"
        graph[name] = targets - {name}
    return graph


GRAPH = _graph()


def _package(module: str) -> str:
    return ".".join(module.split(".")[:2])


def _layer(module: str) -> int:
    for index, (_, members) in enumerate(LAYERS):
        if _package(module) in members:
            return index
    raise AssertionError(f"{module}: its package {_package(module)} is in no layer of tests/test_layers.py")


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle as a path that ends where it starts, or None."""
    state: dict[str, str] = {}  # "open" while on the DFS path, "done" after
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = "open"
        path.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == "open":
                return [*path[path.index(nxt) :], nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        path.pop()
        state[node] = "done"
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node)):
            return found
    return None


def test_the_parser_sees_function_level_and_lazy_imports() -> None:
    assert "grmg.policy" in GRAPH["grmg.agents.factory"]  # inside GRMGAgentFactory.models
    assert "grmg.generation" in GRAPH["grmg.commands.data_generate"]  # inside _cmd_generate
    assert "grmg.train.trainer" in GRAPH["grmg.train"]  # the lazy export table
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]


def test_no_import_cycle() -> None:
    cycle = _cycle(GRAPH)
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_the_training_loop_imports_no_model() -> None:
    bad = [(a, b) for a, bs in GRAPH.items() if _package(a) == "grmg.train" for b in bs]
    bad = [(a, b) for a, b in bad if _package(b) in ("grmg.policy", "grmg.goalgen")]
    assert not bad, f"grmg.train imports a model: {bad}"


def test_every_arrow_points_down_the_layers() -> None:
    up = [
        f"{a} ({LAYERS[_layer(a)][0]}) -> {b} ({LAYERS[_layer(b)][0]})"
        for a, bs in sorted(GRAPH.items())
        if a.startswith("grmg")
        for b in sorted(bs)
        if b.startswith("grmg") and _layer(b) < _layer(a)
    ]
    assert not up, "imports against the layer order:\n" + "\n".join(up)


def test_grmg_never_imports_the_workbench() -> None:
    """The workbench plugs in through the ``grmg.commands`` entry point (pyproject.toml)."""
    bad = [(a, b) for a, bs in GRAPH.items() if a.startswith("grmg") for b in bs if b.startswith("workbench")]
    assert not bad, f"grmg imports workbench: {bad}"
    assert 'workbench = "workbench.command:register"' in (ROOT / "pyproject.toml").read_text()
