"""The modules' layering: no import cycle among ddpg's modules (imports inside functions
counted, so none can hide one), and the tasks know nothing of the agents."""
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("ddpg", "tasks")


def _imports(path: Path) -> set[str]:
    """Every ddpg or tasks module a file imports, at any depth of its code."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            # `from ddpg import store` imports the module ddpg.store.
            names = [f"{node.module}.{a.name}" for a in node.names] + [node.module]
        else:
            continue
        for name in names:
            if name.split(".")[0] in PACKAGES and (ROOT / (name.replace(".", "/") + ".py")).exists():
                found.add(name)
    return found


def _graph() -> dict[str, set[str]]:
    return {f"{pkg}.{p.stem}": _imports(p) for pkg in PACKAGES
            for p in sorted((ROOT / pkg).glob("*.py")) if p.stem != "__init__"}


def test_no_import_cycle_among_the_modules():
    graph = _graph()
    state: dict[str, str] = {}

    def visit(node, path):
        state[node] = "open"
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == "open":
                cycle = path[path.index(nxt):] + [nxt]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if nxt not in state:
                visit(nxt, path + [nxt])
        state[node] = "done"

    for node in graph:
        if node not in state:
            visit(node, [node])


def test_tasks_import_nothing_from_ddpg():
    for node, imported in _graph().items():
        if node.startswith("tasks."):
            assert not [m for m in imported if m.startswith("ddpg.")], (node, imported)


def test_the_walk_sees_imports_inside_functions(tmp_path):
    source = tmp_path / "m.py"
    source.write_text("def f():\n    from ddpg import store\n    import tasks.config\n")
    assert _imports(source) == {"ddpg.store", "tasks.config"}
