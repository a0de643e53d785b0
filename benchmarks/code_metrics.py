"""Structure metrics of the tethernet packages, from their source (``ast``; nothing is imported).

Prints:

- import cycles among the packages' modules, three times: with module-level imports only
  (what executes at import time; ``if TYPE_CHECKING:`` blocks excluded), with function-level
  (deferred) imports added, and with ``if TYPE_CHECKING:`` imports added too (every import:
  what ``tests/project/test_import_cycles.py`` requires to have none); each cycle is a
  strongly connected component of the import graph with one closed path through it.
  ``from pkg import name`` counts as an import of ``pkg.name`` when that is a module, else of
  ``pkg`` (its ``__init__``);
- files over 800 lines;
- functions (and methods) over 150 lines (``def`` line to last line, docstring included);
- the 10 longest parameter lists of public functions and methods (name without a leading
  underscore, in a public module and class; ``__init__`` of a public class counts), counting
  every named parameter but ``self``/``cls`` and not ``*args``/``**kwargs``;
- the ``Any`` names of each package (``ast.Name`` / ``ast.Attribute`` nodes named ``Any``:
  the architecture issue's measure of untyped code), with the files that hold them.

Usage::

    python benchmarks/code_metrics.py [--root DIR]

``--root`` is a checkout (default: this one), so an older commit can be measured from a
``git worktree``.
"""

from __future__ import annotations

import argparse
import ast
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

PACKAGES = ("capture", "reliability", "surrogates", "policy", "studies")
MAX_FILE_LINES = 800
MAX_FUNCTION_LINES = 150


@dataclass(frozen=True)
class Function:
    """One ``def``: where it is, how long it is, how many named parameters it takes."""

    qualname: str
    path: str
    line: int
    n_lines: int
    n_params: int
    public: bool


def module_files(root: Path) -> dict[str, Path]:
    """Dotted module name -> source file, for every module of :data:`PACKAGES`."""
    out: dict[str, Path] = {}
    for pkg in PACKAGES:
        for path in sorted((root / pkg).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imports(
    tree: ast.Module, type_checking: bool = False
) -> Iterator[tuple[ast.Import | ast.ImportFrom, bool]]:
    """Every import of a module with whether it is module-level (not inside a function);
    those under a module-level ``if TYPE_CHECKING:`` only with ``type_checking``."""

    def walk(
        node: ast.AST, in_function: bool
    ) -> Iterator[tuple[ast.Import | ast.ImportFrom, bool]]:
        for child in ast.iter_child_nodes(node):
            skip = not (type_checking or in_function)
            if skip and isinstance(child, ast.If) and _is_type_checking(child):
                continue
            if isinstance(child, ast.Import | ast.ImportFrom):
                yield child, not in_function
            inner = in_function or isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef)
            yield from walk(child, inner)

    yield from walk(tree, False)


def _targets(
    node: ast.Import | ast.ImportFrom, module: str, is_package: bool, modules: set[str]
) -> set[str]:
    """The package modules an import statement loads."""
    names: set[str] = set()
    if isinstance(node, ast.Import):
        for alias in node.names:
            names.add(alias.name)
    else:
        base = node.module or ""
        if node.level:
            parts = module.split(".")
            keep = len(parts) - node.level + (1 if is_package else 0)
            base = ".".join([*parts[:keep], *([base] if base else [])])
        for alias in node.names:
            names.add(f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base)
    out = set()
    for name in names:
        # "import a.b.c" loads a, a.b and a.b.c; the graph keeps the deepest package module
        while name and name not in modules:
            name = name.rpartition(".")[0]
        if name and name != module:
            out.add(name)
    return out


def import_graphs(
    root: Path, *, type_checking: bool = False
) -> tuple[dict[str, set[str]], dict[str, set[str]]]:
    """(module-level graph, module- plus function-level graph): module -> imported modules;
    with ``type_checking``, the imports under ``if TYPE_CHECKING:`` count in both."""
    files = module_files(root)
    modules = set(files)
    top: dict[str, set[str]] = {m: set() for m in modules}
    every: dict[str, set[str]] = {m: set() for m in modules}
    for module, path in files.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        is_package = path.name == "__init__.py"
        for node, module_level in _imports(tree, type_checking):
            targets = _targets(node, module, is_package, modules)
            every[module] |= targets
            if module_level:
                top[module] |= targets
    return top, every


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each as one
    closed import path through all of its modules where there is one, sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    comps: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                comps.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(_closed_path(graph, c) for c in comps)


def _closed_path(graph: dict[str, set[str]], comp: list[str]) -> list[str]:
    """A shortest cycle through the component's first module (breadth-first)."""
    start, members = comp[0], set(comp)
    parents: dict[str, str] = {}
    frontier = [start]
    while frontier:
        nxt = []
        for v in frontier:
            for w in sorted(graph[v] & members):
                if w == start:
                    path = [v]
                    while path[-1] != start:
                        path.append(parents[path[-1]])
                    return [*reversed(path), start]
                if w not in parents:
                    parents[w] = v
                    nxt.append(w)
        frontier = nxt
    return comp  # pragma: no cover - a component always has a cycle


def functions(root: Path) -> list[Function]:
    """Every ``def`` of the packages (methods too)."""
    out: list[Function] = []
    for module, path in module_files(root).items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        module_public = not any(p.startswith("_") and p != "__init__" for p in module.split("."))
        out += _defs(tree, module, str(path.relative_to(root)), module_public)
    return out


def _defs(tree: ast.Module, module: str, rel: str, module_public: bool) -> list[Function]:
    out: list[Function] = []

    def visit(node: ast.AST, prefix: str, public: bool, in_class: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.ClassDef):
                visit(child, f"{prefix}{child.name}.", public and _public(child.name), True)
            elif isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                a = child.args
                params = [*a.posonlyargs, *a.args, *a.kwonlyargs]
                if in_class and params and params[0].arg in ("self", "cls"):
                    params = params[1:]
                name_public = _public(child.name) or child.name == "__init__"
                out.append(
                    Function(
                        qualname=f"{module}.{prefix}{child.name}",
                        path=rel,
                        line=child.lineno,
                        n_lines=(child.end_lineno or child.lineno) - child.lineno + 1,
                        n_params=len(params),
                        public=public and name_public,
                    )
                )
                # nested functions are private helpers of their function
                visit(child, f"{prefix}{child.name}.<locals>.", False, False)

    visit(tree, "", module_public, False)
    return out


def any_names(root: Path) -> dict[str, int]:
    """``Any`` names (``ast.Name`` / ``ast.Attribute`` nodes) per module file under ``root``
    (paths relative to it), files without one left out."""
    counts: dict[str, int] = {}
    for path in module_files(root).values():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        n = sum(
            (isinstance(node, ast.Name) and node.id == "Any")
            or (isinstance(node, ast.Attribute) and node.attr == "Any")
            for node in ast.walk(tree)
        )
        if n:
            counts[str(path.relative_to(root))] = n
    return counts


def _public(name: str) -> bool:
    return not name.startswith("_")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", type=Path, default=Path(__file__).resolve().parents[1])
    args = parser.parse_args()
    root: Path = args.root

    top, every = import_graphs(root)
    _, typed = import_graphs(root, type_checking=True)
    graphs = (
        ("module-level imports", top),
        ("module- and function-level", every),
        ("every import, type-checking ones too", typed),
    )
    for label, graph in graphs:
        found = cycles(graph)
        print(f"import cycles ({label}): {len(found)}")
        for c in found:
            print("  " + " -> ".join(c))

    files = module_files(root)
    sizes = {
        str(p.relative_to(root)): len(p.read_text(encoding="utf-8").splitlines())
        for p in files.values()
    }
    big = sorted(((n, f) for f, n in sizes.items() if n > MAX_FILE_LINES), reverse=True)
    total = sum(sizes.values())
    print(f"files over {MAX_FILE_LINES} lines: {len(big)} (of {len(sizes)}; total {total} lines)")
    for n, f in big:
        print(f"  {n:5d}  {f}")

    funcs = functions(root)
    long = sorted((f for f in funcs if f.n_lines > MAX_FUNCTION_LINES), key=lambda f: -f.n_lines)
    print(f"functions over {MAX_FUNCTION_LINES} lines: {len(long)} (of {len(funcs)})")
    for f in long:
        print(f"  {f.n_lines:5d}  {f.qualname}  ({f.path}:{f.line})")

    public = sorted((f for f in funcs if f.public), key=lambda f: (-f.n_params, f.qualname))
    print("longest public parameter lists (top 10; *args/**kwargs not counted):")
    for f in public[:10]:
        print(f"  {f.n_params:3d}  {f.qualname}  ({f.path}:{f.line})")

    names = any_names(root)
    for package in PACKAGES:
        held = {file: n for file, n in names.items() if Path(file).parts[0] == package}
        most = sorted(held.items(), key=lambda item: -item[1])[:5]
        where = ", ".join(f"{file} {n}" for file, n in most)
        print(f"Any names in {package}/: {sum(held.values())}" + (f" ({where})" if where else ""))


if __name__ == "__main__":
    main()
