"""The engine's modules import each other without a circle, and the app uses the engine's public
names only.

At module level there is no circle at all: any module imports alone, whatever was imported before
it. An import deferred into a function may point back only where `DEFERRED` lists it, each for its
reason; any other circle (the shapes, the shape library and the mesh module once called each
other) fails here with the modules that form it.
"""

from __future__ import annotations

import ast
from pathlib import Path

ENGINE = Path(__file__).resolve().parent.parent / "engine"  # the package sdbd
APP = ENGINE.parent / "app"  # sdbd.app
INTERNAL = ("sdbd.descent",)
"""The descent kernels' own package: the app takes its names where the engine shows them
(`sdbd.trace` re-exports the event and status codes)."""

DEFERRED = {
    ("sdbd.config", "sdbd.shapes"): "Config checks its shape; sdbd.config is imported before numpy",
    ("sdbd.config", "sdbd.shape_library"): "Config's default shape, spiky n = 3",
    ("sdbd.config", "sdbd.mixture"): "Config checks its size distribution and species",
    ("sdbd.config", "sdbd.reading"): "the input file is read by sdbd.reading, which takes its limits from here",
    ("sdbd.config", "sdbd.container"): "Config checks its container; the container takes the lengths limits from here",
    ("sdbd.config", "sdbd.floor"): "Config checks its floor; the floor takes the lengths limits from here",
    ("sdbd.config", "sdbd.drop_region"): "Config checks its source; the source takes the lengths limits from here",
    ("sdbd.config", "sdbd.surroundings"): "Config plans its walls and floor, whose memory is counted with the limits here",
    ("sdbd.shapes", "sdbd.shape_library"): "Shape.from_name: the library builds on sdbd.shapes",
}
"""Imports inside functions that close a circle with the module-level ones, and why each is one."""


def _module_name(path: Path) -> str:
    parts = ["sdbd", *path.relative_to(ENGINE).with_suffix("").parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(path): path for path in ENGINE.rglob("*.py")}


def _imports(module: str, source: str) -> set[tuple[str, bool]]:
    """The engine modules ``source`` (the text of ``module``) imports, each with whether the
    import is deferred into a function; ``if TYPE_CHECKING:`` blocks are left out."""
    package = module if MODULES.get(module, Path()).name == "__init__.py" else module.rpartition(".")[0]
    found: set[tuple[str, bool]] = set()

    def visit(nodes: list[ast.stmt], deferred: bool) -> None:
        for node in nodes:
            if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
                visit(node.orelse, deferred)
                continue
            if isinstance(node, ast.Import):
                found.update((alias.name, deferred) for alias in node.names if alias.name in MODULES)
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(parts + ([base] if base else []))
                for alias in node.names:
                    target = f"{base}.{alias.name}" if f"{base}.{alias.name}" in MODULES else base
                    if target in MODULES and target != module:
                        found.add((target, deferred))
            inner = deferred or isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            for field in ("body", "orelse", "finalbody", "handlers"):
                children = getattr(node, field, None)
                if isinstance(children, list):
                    visit([child for child in children if isinstance(child, (ast.stmt, ast.excepthandler))], inner)

    visit(ast.parse(source).body, False)
    return found


def _graph(with_deferred: bool) -> dict[str, set[str]]:
    return {
        module: {target for target, deferred in _imports(module, path.read_text(encoding="utf-8"))
                 if with_deferred or not deferred}
        for module, path in MODULES.items()
    }


def _circle(graph: dict[str, set[str]]) -> list[str]:
    """One circle of ``graph`` as the modules along it (first one repeated at the end), or []."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def walk(node: str) -> list[str]:
        state[node] = 1
        path.append(node)
        for target in sorted(graph.get(node, ())):
            if state.get(target) == 1:
                return path[path.index(target):] + [target]
            if target not in state:
                found = walk(target)
                if found:
                    return found
        state[node] = 2
        path.pop()
        return []

    for node in sorted(graph):
        if node not in state:
            found = walk(node)
            if found:
                return found
    return []


def test_no_module_imports_another_that_imports_it_back():
    assert _circle(_graph(with_deferred=False)) == []


def test_deferred_imports_close_only_the_listed_circles():
    graph = _graph(with_deferred=True)
    for importer, imported in DEFERRED:
        graph[importer].discard(imported)
    assert _circle(graph) == []


def test_the_listed_deferred_imports_exist_and_are_deferred():
    """Each listed import is still there, inside a function (a stale entry would excuse a future
    circle)."""
    for importer, imported in DEFERRED:
        assert (imported, True) in _imports(importer, MODULES[importer].read_text(encoding="utf-8")), (importer, imported)


def test_the_circle_check_sees_deferred_and_module_level_imports():
    text = (
        "from typing import TYPE_CHECKING\nfrom .config import Cell\nimport sdbd.errors\n"
        "if TYPE_CHECKING:\n    from .mesh import convert\n"
        "def f():\n    from .shape_library import rod\n"
        "class A:\n    def g(self):\n        try:\n            from . import voxels\n        except ImportError:\n            pass\n"
    )
    assert _imports("sdbd.shapes", text) == {
        ("sdbd.config", False), ("sdbd.errors", False), ("sdbd.shape_library", True), ("sdbd.voxels", True),
    }
    assert _circle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == ["a", "b", "c", "a"]
    assert _circle({"a": {"b"}, "b": {"c"}, "d": {"a", "c"}}) == []


def _app_imports(source: str) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
    return names


def _internal(names: set[str]) -> list[str]:
    return sorted(n for n in names if any(n == m or n.startswith(m + ".") for m in INTERNAL))


def test_the_app_imports_no_kernel_internals():
    offenders = {str(path.relative_to(APP)): _internal(_app_imports(path.read_text(encoding="utf-8")))
                 for path in APP.rglob("*.py")}
    assert {path: names for path, names in offenders.items() if names} == {}


def test_the_internals_check_sees_each_spelling():
    for text in ("from sdbd.descent.state import GROUND\n", "import sdbd.descent.state\n", "from sdbd import descent\n",
                 "def f():\n    from sdbd.descent import state\n"):
        assert _internal(_app_imports(text)), text
    assert _internal(_app_imports("from sdbd.trace import GROUND\nfrom sdbd import analysis\n")) == []
