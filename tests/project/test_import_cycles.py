"""No import circle among the packages' modules, not even between two files.

Every ``import`` counts: at module level, under ``if TYPE_CHECKING:`` and inside functions
(a deferred import still ties two modules together).  The graph is read from the source with
``ast`` (nothing is imported); ``from pkg import name`` is an import of ``pkg.name`` when that
is a module, else of ``pkg`` (its ``__init__``).  A circle is a strongly connected component of
more than one module, reported as one closed import path through it.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from benchmarks.code_metrics import cycles, import_graphs

ROOT = Path(__file__).resolve().parents[2]


def import_graph(root: Path) -> dict[str, set[str]]:
    """Module -> the package modules it imports anywhere in its code (module level, under
    ``if TYPE_CHECKING:`` and in functions; ``benchmarks/code_metrics.py`` reads the graph)."""
    return import_graphs(root, type_checking=True)[1]


def test_no_module_imports_one_that_imports_it_back() -> None:
    graph = import_graph(ROOT)
    assert len(graph) > 50  # the packages were found
    assert cycles(graph) == []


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
            [["studies.a", "studies.b", "studies.a"]],
        ),
        # a longer circle through a deferred import and a package's __init__
        (
            {
                "capture/__init__.py": "from capture.x import X\n",
                "capture/x.py": "import reliability.y\n",
                "reliability/y.py": "def f():\n    from capture import X\n",
            },
            [["capture", "capture.x", "reliability.y", "capture"]],
        ),
        # a relative import
        (
            {
                "policy/__init__.py": "",
                "policy/p.py": "from . import q\n",
                "policy/q.py": "from .p import f\n",
            },
            [["policy.p", "policy.q", "policy.p"]],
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
    assert cycles(import_graph(tmp_path)) == expected
