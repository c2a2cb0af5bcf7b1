"""The house rules on imports: no cycles (imports inside functions count), and the web
process never loads OpenCV.

Oracle for the cycle check: the import graph read from the source with `ast`, every
`import`/`from ... import` statement anywhere in a module, resolved to camsensor modules."""

from __future__ import annotations

import ast
from pathlib import Path

import camsensor

PACKAGE_DIR = Path(camsensor.__file__).parent


def _module_name(path: Path) -> str:
    parts = ("camsensor",) + path.relative_to(PACKAGE_DIR).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict[str, set[str]]:
    modules = {_module_name(p): p for p in PACKAGE_DIR.rglob("*.py")}
    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                    base = ".".join(anchor + ([base] if base else []))
                # `from pkg import mod` depends on pkg.mod when it is a module, else on pkg itself
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names]
            else:
                continue
            graph[name].update(t for t in targets if t in modules and t != name)
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}   # 1 = on the current path, 2 = done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        path.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (cycle := visit(node)):
            return cycle
    return None


def test_the_cycle_finder_finds_a_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_the_graph_sees_imports_inside_functions():
    graph = import_graph()
    # api.serve imports the app inside serve(), so uvicorn loads only when serving
    assert "camsensor.api.app" in graph["camsensor.api.serve"]


def test_no_import_cycles():
    cycle = find_cycle(import_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


# --- packages point one way: cli -> api -> service -> store -> core ------------------------------
# A package may import any package below it, never one above it or beside it. The top-level
# modules take their place in the same order: report.py sits beside service (the API and the CLI
# use it; it uses the core), worker_limits (a worker's decode caps) between service and store,
# handmade_images (image bytes for tests and benches; imports only numpy) beside them, settings,
# vendor and _version below everything but the core's purity
# rules (core/ imports only _version: tests/core/test_purity.py), the package root (load_model) just
# above the core, and `python -m camsensor` (__main__) on top.
LAYERS = {"__main__": 7, "cli": 6, "api": 5, "service": 4, "report": 4, "worker_limits": 3.5, "store": 3,
          "camsensor": 2.5, "core": 2, "handmade_images": 1, "settings": 1, "vendor": 1, "_version": 0}


def layer_of(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "camsensor"


def direction_violations(graph: dict[str, set[str]]) -> list[str]:
    bad = []
    for module, targets in graph.items():
        for target in targets:
            a, b = layer_of(module), layer_of(target)
            if a != b and LAYERS[b] >= LAYERS[a]:
                bad.append(f"{module} ({a}) imports {target} ({b})")
    return sorted(bad)


def test_every_module_has_a_layer():
    assert {layer_of(m) for m in import_graph()} <= set(LAYERS)


def test_the_direction_check_sees_an_upward_import():
    assert direction_violations({"camsensor.service.x": {"camsensor.api.y"},
                                 "camsensor.api.y": {"camsensor.service.x"}}) == [
        "camsensor.service.x (service) imports camsensor.api.y (api)"]
    assert direction_violations({"camsensor.service.x": {"camsensor.report"}}) != []   # beside it, not below


def test_packages_point_one_way():
    bad = direction_violations(import_graph())
    assert not bad, "imports against the direction cli -> api -> service -> store -> core:\n" + "\n".join(bad)


# --- one writer: what runs in a worker never touches the store ------------------------------------
WORKER_SIDE = ("camsensor.service.jobs.analysis_task", "camsensor.service.jobs.simulation_task",
               "camsensor.service.jobs.preview_task", "camsensor.service.jobs.compare_task",
               "camsensor.service.jobs.check_task",
               "camsensor.service.jobs.demo_task", "camsensor.service.jobs.channel", "camsensor.service.jobs.pool",
               "camsensor.service.jobs.outcome", "camsensor.service.jobs.executors.dask_tasks")


def reachable(graph: dict[str, set[str]], start: str) -> set[str]:
    seen, todo = set(), [start]
    while todo:
        module = todo.pop()
        if module not in seen:
            seen.add(module)
            todo.extend(graph[module])
    return seen


def test_the_worker_side_never_imports_the_store():
    """Workers return results and report progress as events; only the web process writes SQLite
    (service/jobs/runner.py). Oracle: everything a worker task's module can import, transitively."""
    graph = import_graph()
    for module in WORKER_SIDE:
        store = sorted(m for m in reachable(graph, module) if m.startswith("camsensor.store"))
        assert not store, f"{module} reaches {store}"
    assert "camsensor.store.repo" in reachable(graph, "camsensor.service.jobs.runner")   # control: the writer does
