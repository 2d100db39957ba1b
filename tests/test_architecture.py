"""The package's imports flow one way: no import cycle, and no subpackage imports one above it.

The graph is read from the source with ``ast`` (every ``import`` statement, function-level
ones included: a cycle held together by a late import is still a cycle), over every module
file under ``torchdh/``, so a new module is checked without listing it here.
"""

from __future__ import annotations

import ast
from pathlib import Path

import torchdh

PACKAGE = "torchdh"
ROOT = Path(torchdh.__file__).resolve().parent

#: The data flow of docs/ARCHITECTURE.md, lowest first: a subpackage may import only those
#: before it (and the leaf modules). The artifact stage, the evaluation and the apps sit above
#: the layers they use; reports above everything.
LAYERS = ("weather", "building", "district", "plant", "data", "surrogate", "envs", "baselines", "agents", "reports")
#: Top-level modules any layer may import: they import no layer themselves (checked below).
LEAVES = ("constants", "utils", "supply", "readings", "config", "metrics", "fastpaths")


def _modules() -> dict[str, Path]:
    """Every module of the package, found on disk (nothing imported): dotted name -> source file."""
    found = {}
    for path in sorted(ROOT.rglob("*.py")):
        parts = path.relative_to(ROOT.parent).with_suffix("").parts
        found[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return found


def _resolve(module: str, is_package: bool, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def import_graph() -> dict[str, set[str]]:
    """Module -> the package modules it imports (``from pkg import sub`` counts as ``pkg.sub``)."""
    modules = _modules()
    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, path in modules.items():
        is_package = path.name == "__init__.py"
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = _resolve(name, is_package, node)
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names]
            for target in targets:
                while target and target not in modules:  # `import torchdh.x.y` of a name inside y
                    target = target.rpartition(".")[0]
                if target.startswith(PACKAGE) and target != name:
                    graph[name].add(target)
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` as a list of nodes (first == last), or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt) :] + [nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        stack.pop()
        state[node] = 2
        return None

    for start in sorted(graph):
        if start not in state and (cycle := visit(start)):
            return cycle
    return None


def _subpackage(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in LAYERS else None


def test_the_graph_is_read_from_every_module():
    graph = import_graph()
    assert {"torchdh.envs.factory", "torchdh.baselines.fit", "torchdh.artifacts", "torchdh.evaluation"} <= set(graph)
    assert "torchdh.envs.transforms" in graph["torchdh.envs.factory"]


def test_find_cycle_finds_a_planted_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None


def test_no_import_cycle_in_the_package():
    cycle = find_cycle(import_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_subpackages_import_only_layers_below_them():
    wrong = []
    for module, targets in import_graph().items():
        layer = _subpackage(module)
        if layer is None:
            continue
        for target in targets:
            other = _subpackage(target)
            if other is not None and LAYERS.index(other) > LAYERS.index(layer):
                wrong.append(f"{module} imports {target} ({other} sits above {layer})")
            elif other is None and target.split(".")[1] not in LEAVES:
                wrong.append(f"{module} imports {target}, which is not a layer below it nor a leaf module")
    assert not wrong, "\n".join(wrong)


def test_leaf_modules_import_only_leaf_modules():
    graph = import_graph()
    for module, targets in graph.items():
        if module.split(".")[1:2] and module.split(".")[1] in LEAVES:
            other = [t for t in targets if t.split(".")[1] not in LEAVES]
            assert not other, f"{module} is a leaf module but imports {other}"


#: The deployment (torchdh.deploy) sits beside the reports, above the artifact stage: it may import
#: the layers up to the agents, the artifact stage and the leaves; nothing outside it imports it.
DEPLOY_MAY_IMPORT = (*LAYERS[:-1], "artifacts", *LEAVES, "deploy")


def test_deploy_imports_the_layers_below_it_and_nothing_imports_it():
    graph = import_graph()
    assert any(m.startswith("torchdh.deploy.") for m in graph), "torchdh.deploy was not found"
    wrong = []
    for module, targets in graph.items():
        inside = module.split(".")[1:2] == ["deploy"]
        for target in targets:
            part = target.split(".")[1]
            if inside and part not in DEPLOY_MAY_IMPORT:
                wrong.append(f"{module} imports {target}")
            if not inside and part == "deploy":
                wrong.append(f"{module} imports the deployment ({target})")
    assert not wrong, "\n".join(wrong)
