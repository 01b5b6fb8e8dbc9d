"""The package's rooms and the one way their imports run (imports inside functions
counted, so none can hide an edge): agents <- training <- experiments <- cli, the book
above them all and imported by none of them, the tasks below everything, knowing nothing
of ddpg; no import cycle among the modules; and rooms small enough to read."""
import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("ddpg", "tasks")
# Each room of ddpg, and the rooms of ddpg it may import (the top-level leaf modules
# ddpg.jax_setup and ddpg.hashing are open to all; `tasks` is open to all but agents).
ROOMS = {
    "agents": set(),
    "training": {"agents"},
    "experiments": {"agents", "training"},
    "cli": {"agents", "training", "experiments"},
    "book": {"agents", "training", "experiments", "cli"},
}
LEAVES = {"ddpg", "ddpg.jax_setup", "ddpg.hashing", "ddpg.__main__"}
MAX_MODULES_PER_FOLDER = 15
MAX_LINES_PER_MODULE = 500


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _exists(name: str) -> bool:
    base = ROOT / name.replace(".", "/")
    return base.with_suffix(".py").exists() or (base / "__init__.py").exists()


def _imports(path: Path) -> set[str]:
    """Every ddpg or tasks module a file imports, at any depth of its code."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            # `from ddpg.experiments import store` imports the module ddpg.experiments.store.
            names = [f"{node.module}.{a.name}" for a in node.names] + [node.module]
        else:
            continue
        for name in names:
            if name.split(".")[0] in PACKAGES and _exists(name):
                found.add(name)
    return found


def _graph() -> dict[str, set[str]]:
    return {_module_name(p): _imports(p) for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def _room(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if parts[0] == "ddpg" and len(parts) > 1 and parts[1] in ROOMS else None


def test_every_module_of_ddpg_is_in_a_room_or_a_leaf():
    stray = [m for m in _graph() if m.startswith("ddpg") and _room(m) is None and m not in LEAVES]
    assert not stray, stray


def test_each_room_imports_only_the_rooms_below_it():
    wrong = []
    for module, imported in _graph().items():
        room = _room(module)
        if room is None:
            continue
        for other in imported:
            target = _room(other)
            if target is not None and target != room and target not in ROOMS[room]:
                wrong.append(f"{module} imports {other}")
            if room == "agents" and other.startswith("tasks"):
                wrong.append(f"{module} imports {other}: the agents know nothing of the task")
    assert not wrong, "\n".join(wrong)


def test_nothing_outside_the_book_imports_it():
    wrong = [f"{m} imports {o}" for m, imported in _graph().items() if _room(m) != "book"
             for o in imported if _room(o) == "book"]
    assert not wrong, "\n".join(wrong)


def test_tasks_import_nothing_from_ddpg():
    for node, imported in _graph().items():
        if node.startswith("tasks"):
            assert not [m for m in imported if m.startswith("ddpg")], (node, imported)


def test_no_import_cycle_among_the_modules():
    # A module's own packages are left out of its edges: Python has run their __init__
    # before the module, so importing them again closes no cycle.
    graph = {m: {o for o in imported if o != m and not m.startswith(o + ".")}
             for m, imported in _graph().items()}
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


@pytest.mark.parametrize("folder", sorted({p.parent for p in (ROOT / "ddpg").rglob("*.py")}),
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_rooms_stay_small(folder):
    modules = sorted(folder.glob("*.py"))
    assert len(modules) <= MAX_MODULES_PER_FOLDER, [m.name for m in modules]
    long = {m.name: n for m in modules if (n := len(m.read_text().splitlines())) > MAX_LINES_PER_MODULE}
    assert not long, long


def test_every_room_says_what_it_holds_and_may_import():
    for room in ROOMS:
        doc = ast.get_docstring(ast.parse((ROOT / "ddpg" / room / "__init__.py").read_text()))
        assert doc and "import" in doc, room


def test_the_walk_sees_imports_inside_functions(tmp_path):
    source = tmp_path / "m.py"
    source.write_text("def f():\n    from ddpg.experiments import store\n    import tasks.config\n")
    assert _imports(source) == {"ddpg.experiments", "ddpg.experiments.store", "tasks.config"}


def test_the_rules_catch_a_library_module_that_imports_the_book(tmp_path, monkeypatch):
    """The check itself can fail: a library module that reaches into the book is named."""
    fake = tmp_path / "ddpg" / "experiments"
    fake.mkdir(parents=True)
    (tmp_path / "ddpg" / "book").mkdir()
    (tmp_path / "ddpg" / "book" / "__init__.py").write_text("")
    (tmp_path / "ddpg" / "book" / "claims.py").write_text("")
    (fake / "plan.py").write_text("from ddpg.book import claims\n")
    (tmp_path / "tasks").mkdir()
    monkeypatch.setattr(__import__(__name__), "ROOT", tmp_path)
    with pytest.raises(AssertionError, match="ddpg.experiments.plan imports ddpg.book.claims"):
        test_nothing_outside_the_book_imports_it()
