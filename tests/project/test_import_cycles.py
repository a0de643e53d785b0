"""No import circle among the packages' modules, not even between two files.

Every ``import`` counts: at module level, under ``if TYPE_CHECKING:`` and inside functions
(a deferred import still ties two modules together).  The graph is read from the source with
``ast`` (nothing is imported); ``from pkg import name`` is an import of ``pkg.name`` when that
is a module, else of ``pkg`` (its ``__init__``).  A circle is a strongly connected component of
more than one module.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("capture", "reliability", "surrogates", "policy", "studies")


def module_files(root: Path) -> dict[str, Path]:
    """Dotted module name -> source file, for every module of :data:`PACKAGES` under ``root``."""
    out: dict[str, Path] = {}
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


def imported_modules(module: str, path: Path, modules: set[str]) -> set[str]:
    """The package modules that ``module`` (source ``path``) imports anywhere in its code."""
    is_package = path.name == "__init__.py"
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: from . import x, from ..a import b
                parts = module.split(".")
                keep = len(parts) - node.level + (1 if is_package else 0)
                base = ".".join([*parts[:keep], *([base] if base else [])])
            for alias in node.names:
                full = f"{base}.{alias.name}"
                names.add(full if full in modules else base)
    out = set()
    for name in names:
        while name and name not in modules:  # "import a.b.c" of a module a.b: a.b
            name = name.rpartition(".")[0]
        if name and name != module:
            out.add(name)
    return out


def import_graph(root: Path) -> dict[str, set[str]]:
    """Module -> the package modules it imports."""
    files = module_files(root)
    modules = set(files)
    return {m: imported_modules(m, p, modules) for m, p in files.items()}


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(found)


def test_no_module_imports_one_that_imports_it_back() -> None:
    graph = import_graph(ROOT)
    assert len(graph) > 50  # the packages were found
    assert circles(graph) == []


def _write(root: Path, files: dict[str, str]) -> None:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")


@pytest.mark.parametrize(
    ("files", "expected"),
    [
        # a pair, one side only for type checking
        (
            {
                "studies/a.py": "from studies.b import f\n",
                "studies/b.py": "from typing import TYPE_CHECKING\n"
                "if TYPE_CHECKING:\n    from studies.a import g\n",
            },
            [["studies.a", "studies.b"]],
        ),
        # a longer circle through a deferred import and a package's __init__
        (
            {
                "capture/__init__.py": "from capture.x import X\n",
                "capture/x.py": "import reliability.y\n",
                "reliability/y.py": "def f():\n    from capture import X\n",
            },
            [["capture", "capture.x", "reliability.y"]],
        ),
        # a relative import
        (
            {
                "policy/__init__.py": "",
                "policy/p.py": "from . import q\n",
                "policy/q.py": "from .p import f\n",
            },
            [["policy.p", "policy.q"]],
        ),
        # one-way imports are fine
        (
            {"surrogates/a.py": "import surrogates.b\n", "surrogates/b.py": "import numpy\n"},
            [],
        ),
    ],
)
def test_the_check_finds_circles(
    tmp_path: Path, files: dict[str, str], expected: list[list[str]]
) -> None:
    _write(tmp_path, files)
    assert circles(import_graph(tmp_path)) == expected
