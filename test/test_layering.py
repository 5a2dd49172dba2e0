"""The package's layers, read from every module's imports (``ast``, imports inside functions too).

``core`` is pure: it imports nothing of the package outside itself. ``bag``
stores what ``core`` computes, so it sits on ``core`` and the ROS-free
:mod:`muppet3d_ros.messages`. The rclpy nodes are a top layer: only the process
graph, the tools and the benchmarks that start nodes reach into them. And no
two modules need each other to load (module-level imports form no cycle).
"""

from __future__ import annotations

import ast
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "muppet3d_ros"
PACKAGE_DIR = ROOT / PACKAGE
#: The interfaces generated from msg/: of the package, but not in its source tree.
INTERFACES = f"{PACKAGE}.msg"
#: Top-level modules of ROS itself; the ROS-free layers import none of them.
ROS_MODULES = frozenset({"rclpy", "builtin_interfaces", "rcl_interfaces", "rosidl_runtime_py"})

#: Who may import ``nodes``, and why.
NODE_IMPORTERS = {
    "live": "the process graph: starts the nodes and subscribes with their QoS",
    "tools": "the CLI's tools drive the graph (soak feeds it the nodes' detection messages)",
}
#: Benchmarks that start nodes (``live.graph.LocalGraph``) and publish the nodes' rclpy
#: messages to them, so they build those messages with the nodes' own converters.
BENCH_STARTING_NODES = {
    f"{PACKAGE}.bench.graph": "latency of the graph over DDS: publishes rclpy detections",
    f"{PACKAGE}.bench.live": "the live graph from images: publishes images, times the hand-over",
}


@dataclass(frozen=True)
class Import:
    source: str  # the importing module
    target: str  # the imported module of the package (or a ROS module's top level)
    line: int
    module_level: bool  # runs when the importing module loads


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PACKAGE_DIR.rglob("*.py"))}


MODULES = _modules()
KNOWN = set(MODULES) | {INTERFACES}


def _resolve(name: str) -> str | None:
    """The package module ``name`` names (the longest known prefix), None outside the package."""
    parts = name.split(".")
    if parts[0] != PACKAGE:
        return None
    for n in range(len(parts), 0, -1):
        candidate = ".".join(parts[:n])
        if candidate in KNOWN:
            return candidate
    return None


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imports(module: str, path: Path) -> list[Import]:
    """Every import of ``module``: of the package's modules, and of ROS's top-level modules."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: list[Import] = []

    def add(name: str, line: int, module_level: bool) -> None:
        target = _resolve(name)
        top = name.split(".")[0]
        if target is not None:
            found.append(Import(module, target, line, module_level))
        elif top in ROS_MODULES or top.endswith("_msgs"):
            found.append(Import(module, top, line, module_level))

    def visit(node: ast.AST, module_level: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.Import):
                for alias in child.names:
                    add(alias.name, child.lineno, module_level)
            elif isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package.split(".")
                    base = base[: len(base) - (child.level - 1)]
                    origin = ".".join(base + ([child.module] if child.module else []))
                else:
                    origin = child.module or ""
                for alias in child.names:
                    # ``from pkg import sub`` imports the submodule ``pkg.sub`` where one exists.
                    sub = f"{origin}.{alias.name}"
                    add(sub if sub in KNOWN else origin, child.lineno, module_level)
            elif isinstance(child, ast.If) and _is_type_checking(child):
                continue  # never runs: annotations only
            elif isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
                visit(child, False)
            else:
                visit(child, module_level)

    visit(ast.parse(path.read_text(encoding="utf-8"), str(path)), True)
    return found


IMPORTS = [imp for module, path in MODULES.items() for imp in _imports(module, path)]


def _layer(module: str) -> str:
    """``core`` for ``muppet3d_ros.core.x``, ``messages`` for ``muppet3d_ros.messages``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def _where(imp: Import) -> str:
    return f"{MODULES[imp.source].relative_to(ROOT)}:{imp.line} imports {imp.target}"


def _breaking(allowed: Callable[[Import], bool], layers: set[str]) -> list[str]:
    return [
        _where(i)
        for i in IMPORTS
        if _layer(i.source) in layers and i.target.startswith(PACKAGE) and not allowed(i)
    ]


def test_the_imports_are_read() -> None:
    # Known edges, one of each kind, so a parser that finds nothing cannot pass.
    edges = {(i.source, i.target, i.module_level) for i in IMPORTS}
    assert (f"{PACKAGE}.nodes.tracker_node", f"{PACKAGE}.messages", True) in edges
    assert (f"{PACKAGE}.offline.pipeline", f"{PACKAGE}.bag.reader", False) in edges
    assert (f"{PACKAGE}.nodes.topics", f"{PACKAGE}.messages", True) in edges  # from .. import x
    assert (f"{PACKAGE}.nodes.lifecycle", "rclpy", True) in edges


def test_core_imports_only_core() -> None:
    bad = _breaking(lambda i: _layer(i.target) == "core", {"core"})
    assert not bad, "core must stay free of the rest of the package:\n" + "\n".join(bad)


def test_bag_imports_only_core_bag_and_messages() -> None:
    bad = _breaking(lambda i: _layer(i.target) in {"core", "bag", "messages"}, {"bag"})
    assert not bad, "bag may use only core, bag and messages:\n" + "\n".join(bad)


@pytest.mark.parametrize("layer", ["core", "messages", "offline"])
def test_ros_free_layers_import_no_ros(layer: str) -> None:
    bad = [
        _where(i)
        for i in IMPORTS
        if _layer(i.source) == layer
        and (not i.target.startswith(PACKAGE) or i.target == INTERFACES)
    ]
    assert not bad, f"{layer} must run without ROS:\n" + "\n".join(bad)


def test_only_the_graph_tools_and_node_benchmarks_import_nodes() -> None:
    bad = [
        _where(i)
        for i in IMPORTS
        if _layer(i.target) == "nodes"
        and _layer(i.source) not in {"nodes", *NODE_IMPORTERS}
        and i.source not in BENCH_STARTING_NODES
    ]
    assert not bad, (
        "only nodes, live, tools and the benchmarks that start nodes may import nodes; "
        "move what is needed into a ROS-free module (muppet3d_ros.messages):\n" + "\n".join(bad)
    )


def test_the_node_benchmarks_still_start_nodes() -> None:
    # An exception stays justified only while the benchmark starts the graph.
    for module in BENCH_STARTING_NODES:
        targets = {i.target for i in IMPORTS if i.source == module}
        assert f"{PACKAGE}.live.graph" in targets, f"{module} no longer starts nodes"


def test_the_model_interface_imports_no_backend() -> None:
    # Not even inside a function: base is what the backends build on, the factory picks them.
    base = f"{PACKAGE}.models.base"
    backends = {i.source for i in IMPORTS if i.target == base}
    assert f"{PACKAGE}.models.fast_pose" in backends
    bad = [_where(i) for i in IMPORTS if i.source == base and i.target in backends]
    message = "models.base imports its backends; build them in models.factory:\n"
    assert not bad, message + "\n".join(bad)


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` (its modules in order, the first repeated), None if acyclic."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return [*path[path.index(nxt) :], nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        path.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node)):
            return found
    return None


def test_cycle_finder() -> None:
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]


def test_no_import_cycle_at_module_level() -> None:
    graph: dict[str, set[str]] = {m: set() for m in MODULES}
    for i in IMPORTS:
        if i.module_level and i.target in MODULES and i.target != i.source:
            graph[i.source].add(i.target)
    cycle = _cycle(graph)
    assert cycle is None, "modules that need each other to load: " + " -> ".join(cycle or [])


#: Longest function the thin node adapters may hold (lines, decorators excluded).
NODE_FUNCTION_LINES = 80


def test_node_functions_stay_short() -> None:
    long = []
    for path in sorted((PACKAGE_DIR / "nodes").glob("*.py")):
        for fn in ast.walk(ast.parse(path.read_text())):
            if isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
                lines = fn.end_lineno - fn.lineno + 1
                if lines > NODE_FUNCTION_LINES:
                    long.append(f"{path.name}:{fn.lineno} {fn.name} ({lines} lines)")
    assert not long, f"functions over {NODE_FUNCTION_LINES} lines in nodes/: {long}"
