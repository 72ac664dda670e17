"""The layout keeps its layers: the object library knows no robot and no simulation, and its modules
import each other without a circle."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _imports(path: Path) -> set[str]:
    """Every binpick module a file imports, at the top or inside a function (TYPE_CHECKING ones aside)."""
    tree = ast.parse(path.read_text())
    typing_only = {
        id(node)
        for block in ast.walk(tree)
        if isinstance(block, ast.If) and "TYPE_CHECKING" in ast.unparse(block.test)
        for node in ast.walk(block)
    }
    found = set()
    for node in ast.walk(tree):
        if id(node) in typing_only or not isinstance(node, ast.ImportFrom) or not node.module:
            continue
        if node.module.startswith("binpick"):
            found |= {node.module} | {f"{node.module}.{alias.name}" for alias in node.names}
    return found


def test_the_object_library_imports_no_robot_and_no_simulation():
    for path in sorted((ROOT / "objects").glob("*.py")):
        for module in _imports(path):
            assert not module.startswith(("binpick.sim", "binpick.tasks", "binpick.perception")), (
                f"objects/{path.name} imports {module}"
            )


def test_the_object_library_has_no_import_circle():
    names = {p.stem for p in (ROOT / "objects").glob("*.py")} - {"__init__"}
    graph = {
        name: {m.split(".")[2] for m in _imports(ROOT / "objects" / f"{name}.py") if m.count(".") >= 2}
        & names - {name}
        for name in names
    }
    visiting, done = set(), set()

    def visit(name: str, path: tuple[str, ...]) -> None:
        assert name not in visiting, f"import circle: {' -> '.join((*path, name))}"
        if name in done:
            return
        visiting.add(name)
        for other in sorted(graph[name]):
            visit(other, (*path, name))
        visiting.discard(name)
        done.add(name)

    for name in sorted(names):
        visit(name, ())
