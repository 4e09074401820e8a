"""The import graph of ``studio/``: no circles, no panel reaching the server, nothing from tests.

The graph is read from the source with :mod:`ast` (nothing is imported). A node is a module of
``studio/`` (a package is its ``__init__``); an edge is one ``import`` or ``from ... import``
statement that names another module of ``studio/``:

* relative imports are resolved against the importing module's package;
* ``from pkg import name`` is an edge to ``pkg.name`` when that is a module, else to ``pkg``;
* importing ``a.b.c`` is an edge to ``a.b.c`` only, not to the packages ``a`` and ``a.b`` that
  Python runs first: a package's ``__init__`` re-exports from its own modules, so counting
  those would make every such re-export a circle and hide the real ones.

Edges come in two kinds, counted and reported apart:

* **run time**: every import that executes, at module level *and* inside a function (a lazy
  import). A lazy import only postpones a circle to the first call: three of the four circles
  of issue 30 had a lazy side (``batch`` -> ``watch``, ``dataset`` -> ``label_cache``,
  ``generate`` -> ``parallel``), so lazy imports count in full;
* **type only**: imports inside ``if TYPE_CHECKING:``, which never run. A circle that needs one
  of them is reported as such; there must be none either (a module that needs a type of its
  caller gets it from a module below both, as the panels get :mod:`studio.app.host`).

No module of ``studio/app`` imports ``studio.app.server``, even for types, except those that
start it (the package's lazy export, :mod:`~studio.app.launch`, :mod:`~studio.app.bench`).
Also here: no module of ``studio/``, ``scripts/`` or ``tools/`` imports ``tests``; there is no
soak harness in ``studio/``; no module of ``studio/`` has more than 500 lines.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "studio"
MAX_LINES = 500
#: The modules of studio/app that may import the server: those that start it.
STARTERS = {"studio.app", "studio.app.launch", "studio.app.bench"}


@dataclass(frozen=True)
class Edge:
    """One import statement: ``source`` imports ``target`` at ``line``; ``typing`` if type-only."""

    source: str
    target: str
    line: int
    typing: bool


def module_name(path: Path, root: Path) -> str:
    """The dotted name of the module in ``path`` below ``root`` (a package: its ``__init__``)."""
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def package_modules(package: Path = PACKAGE) -> dict[str, Path]:
    """Every module below ``package``, by dotted name."""
    return {module_name(p, package.parent): p for p in sorted(package.rglob("*.py"))}


def _is_type_checking(test: ast.expr) -> bool:
    """Whether an ``if`` test is ``TYPE_CHECKING`` or ``typing.TYPE_CHECKING``."""
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST, typing: bool = False) -> list[tuple[ast.stmt, bool]]:
    """Every import statement in ``tree`` (lazy ones too), with whether it is type-only."""
    out: list[tuple[ast.stmt, bool]] = []
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            out.append((node, typing))
        elif isinstance(node, ast.If) and _is_type_checking(node.test):
            out += _imports(ast.Module(body=node.body, type_ignores=[]), True)
            out += _imports(ast.Module(body=node.orelse, type_ignores=[]), typing)
        else:
            out += _imports(node, typing)
    return out


def _base(name: str, is_package: bool, level: int) -> str:
    """The package that a relative import of ``level`` dots in module ``name`` starts from."""
    parts = name.split(".")
    if not is_package:
        parts.pop()
    return ".".join(parts[:len(parts) - (level - 1)])


def _targets(node: ast.stmt, name: str, is_package: bool) -> list[str]:
    """The dotted names one import statement in module ``name`` may refer to."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    assert isinstance(node, ast.ImportFrom)
    base = node.module or ""
    if node.level:
        base = ".".join(p for p in (_base(name, is_package, node.level), base) if p)
    return [f"{base}.{a.name}" for a in node.names] + [base]


def module_edges(name: str, path: Path, known: set[str]) -> list[Edge]:
    """The import edges from module ``name`` (source at ``path``) to modules in ``known``."""
    is_package = path.name == "__init__.py"
    edges: set[Edge] = set()
    for node, typing in _imports(ast.parse(path.read_text(), str(path))):
        targets = _targets(node, name, is_package)
        if isinstance(node, ast.ImportFrom):
            modules = [t for t in targets[:-1] if t in known]
            names_left = len(modules) < len(targets) - 1
            targets = modules + ([targets[-1]] if names_left else [])
        for target in targets:
            if target in known and target != name:
                edges.add(Edge(name, target, node.lineno, typing))
    return sorted(edges, key=lambda e: (e.target, e.line))


def import_graph(package: Path = PACKAGE) -> list[Edge]:
    """Every import edge between the modules of ``package``."""
    modules = package_modules(package)
    return [e for name, path in modules.items() for e in module_edges(name, path, set(modules))]


def cycles(edges: list[Edge]) -> list[list[str]]:
    """The circles of the graph ``edges``: one per strongly connected part, as a closed path."""
    graph: dict[str, set[str]] = {}
    for e in edges:
        graph.setdefault(e.source, set()).add(e.target)
    return [_closed_path(part, graph) for part in _strong_parts(graph) if len(part) > 1]


def _strong_parts(graph: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components of ``graph`` (iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    parts: list[list[str]] = []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph.get(root, ()))))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is None:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    part = []
                    while True:
                        top = stack.pop()
                        on_stack.discard(top)
                        part.append(top)
                        if top == node:
                            break
                    parts.append(sorted(part))
            elif child not in index:
                index[child] = low[child] = len(index)
                stack.append(child)
                on_stack.add(child)
                work.append((child, iter(sorted(graph.get(child, ())))))
            elif child in on_stack:
                low[node] = min(low[node], index[child])
    return parts


def _closed_path(part: list[str], graph: dict[str, set[str]]) -> list[str]:
    """A shortest closed path through the first module of ``part`` inside ``part``."""
    start, inside = part[0], set(part)
    previous: dict[str, str] = {}
    frontier = [start]
    while frontier:
        nxt = []
        for node in frontier:
            for child in sorted(graph.get(node, set()) & inside):
                if child == start:  # back at the start: walk the path back
                    path = [node]
                    while path[-1] != start:
                        path.append(previous[path[-1]])
                    return path[::-1] + [start]
                if child not in previous:
                    previous[child] = node
                    nxt.append(child)
        frontier = nxt
    return part


def _describe(circle: list[str]) -> str:
    """A circle as ``a -> b -> a``."""
    return " -> ".join(circle)


def test_no_import_circle_at_run_time() -> None:
    """Module-level and lazy imports of studio/ form no circle."""
    found = cycles([e for e in import_graph() if not e.typing])
    assert not found, "import circles at run time:\n" + "\n".join(map(_describe, found))


def test_no_import_circle_through_type_only_imports() -> None:
    """Adding the TYPE_CHECKING imports closes no circle either."""
    found = cycles(import_graph())
    assert not found, "import circles through TYPE_CHECKING imports:\n" + "\n".join(
        map(_describe, found))


def test_the_walker_resolves_every_kind_of_import(tmp_path: Path) -> None:
    """Relative, lazy, ``from pkg import module`` and TYPE_CHECKING imports become edges."""
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    files = {
        "__init__.py": "from .a import f\n",
        "a.py": "import os\nfrom . import b\n\ndef f():\n    from .sub.c import g\n",
        "b.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .a import f\n",
        "sub/__init__.py": "",
        "sub/c.py": "import pkg.b\nfrom .. import a\nfrom ..sub import c\n",
    }
    for name, text in files.items():
        (pkg / name).write_text(text)
    edges = {(e.source, e.target, e.typing) for e in import_graph(pkg)}
    assert edges == {("pkg", "pkg.a", False), ("pkg.a", "pkg.b", False),
                     ("pkg.a", "pkg.sub.c", False), ("pkg.b", "pkg.a", True),
                     ("pkg.sub.c", "pkg.b", False), ("pkg.sub.c", "pkg.a", False)}
    run = [e for e in import_graph(pkg) if not e.typing]
    assert cycles(run) == [["pkg.a", "pkg.sub.c", "pkg.a"]]
    assert cycles(import_graph(pkg)) == [["pkg.a", "pkg.b", "pkg.a"]]


def test_no_app_module_imports_the_server_even_for_types() -> None:
    """The panels of studio/app get a PanelHost from below, never the server."""
    bad = [e for e in import_graph() if e.target == "studio.app.server"
           and e.source.startswith("studio.app") and e.source not in STARTERS]
    assert not bad, "importing the server: " + ", ".join(f"{e.source}:{e.line}" for e in bad)


def _imports_tests(path: Path) -> list[int]:
    """The lines of ``path`` that import the ``tests`` package or one of its modules."""
    lines = []
    for node, _ in _imports(ast.parse(path.read_text(), str(path))):
        names = [a.name for a in node.names] if isinstance(node, ast.Import) else (
            [node.module or ""] if not node.level else [])
        if any(n == "tests" or n.startswith("tests.") for n in names):
            lines.append(node.lineno)
    return lines


def test_no_product_script_or_tool_imports_tests() -> None:
    """studio/, scripts/ and tools/ never import from tests/."""
    paths = [p for d in ("studio", "scripts", "tools") for p in sorted((REPO / d).rglob("*.py"))]
    bad = [f"{p.relative_to(REPO)}:{n}" for p in paths for n in _imports_tests(p)]
    assert not bad, "imports of tests: " + ", ".join(bad)


def test_modules_have_at_most_500_lines() -> None:
    """No module of studio/ has more than 500 lines."""
    long = {str(p.relative_to(REPO)): n for p in sorted(PACKAGE.rglob("*.py"))
            if (n := len(p.read_text().splitlines())) > MAX_LINES}
    assert not long, f"modules over {MAX_LINES} lines: {long}"


def test_no_soak_in_the_product() -> None:
    """The soak harness (a test tool, tools/soak.py) is not in studio/, not even by name."""
    hits = [str(p.relative_to(REPO)) for p in sorted(PACKAGE.rglob("*"))
            if p.is_file() and p.suffix in (".py", ".yaml", ".md", ".txt")
            and ("soak" in p.name.lower() or "soak" in p.read_text().lower())]
    assert not hits, f"soak in studio/: {hits}"
