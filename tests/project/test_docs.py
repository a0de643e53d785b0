"""The documentation runs and cannot go stale.

- ``docs/getting_started.md``, ``docs/cqi.md`` and ``docs/cluster.md``: every ```python block
  not marked ``<!-- not-tested -->`` on the line before it is executed, in order, in one
  namespace per file, in a temporary directory; the blocks' own asserts check the results.
- The API reference (Sphinx, ``docs/conf.py``): every name a package exports (``__all__``) is
  on one of its pages.
- The top-level API a user meets first exists, and the lazy wrappers in :mod:`policy` have
  their implementations' signatures and document every parameter.
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import re
import sys
import time
from pathlib import Path
from typing import Any

import pytest

DOCS = Path(__file__).resolve().parents[2] / "docs"
NOT_TESTED = "<!-- not-tested -->"
_FENCE = re.compile(r"^```(\w*)\s*$")

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def python_blocks(path: Path) -> list[tuple[int, str]]:
    """``(line number, code)`` of each ```python block of a Markdown file that is not marked
    ``<!-- not-tested -->`` on the last non-blank line before its opening fence."""
    lines = path.read_text(encoding="utf-8").splitlines()
    blocks: list[tuple[int, str]] = []
    i = 0
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if m is None:
            i += 1
            continue
        lang, start = m.group(1), i
        j = i + 1
        while j < len(lines) and not lines[j].startswith("```"):
            j += 1
        if j == len(lines):
            raise AssertionError(f"{path.name}:{start + 1}: code block never closed")
        previous = next((s.strip() for s in reversed(lines[:start]) if s.strip()), "")
        if lang == "python" and previous != NOT_TESTED:
            blocks.append((start + 1, "\n".join(lines[start + 1 : j]) + "\n"))
        i = j + 1
    return blocks


def run_markdown(path: Path, workdir: Path, monkeypatch: pytest.MonkeyPatch) -> dict[str, Any]:
    """Execute the tested blocks of ``path`` in order in one namespace, in ``workdir``."""
    blocks = python_blocks(path)
    assert blocks, f"{path.name} has no tested python block"
    monkeypatch.chdir(workdir)
    namespace: dict[str, Any] = {"__name__": "__main__"}
    for line, code in blocks:
        compiled = compile(code, f"{path.name}:{line}", "exec")
        exec(compiled, namespace)
    return namespace


def test_block_extraction_skips_marked_blocks(tmp_path: Path) -> None:
    doc = tmp_path / "doc.md"
    doc.write_text(
        "text\n```python\nx = 1\n```\n\n<!-- not-tested -->\n\n```python\nraise SystemExit\n```\n"
        "```bash\nexit 1\n```\n```python\nassert x == 1\n```\n",
        encoding="utf-8",
    )
    assert python_blocks(doc) == [(2, "x = 1\n"), (14, "assert x == 1\n")]


@pytest.mark.slow
def test_getting_started_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    t0 = time.perf_counter()
    ns = run_markdown(DOCS / "getting_started.md", tmp_path, monkeypatch)
    elapsed = time.perf_counter() - t0
    print(f"getting_started.md: {elapsed:.1f} s")
    # the tutorial got to its end, and left what it says it leaves
    assert ns["by_policy"].n == 2
    assert (tmp_path / "tutorial.sqlite").is_file()
    assert (tmp_path / "runs" / "tiny-policy" / "config.toml").is_file()


def test_getting_started_skips_only_the_long_blocks() -> None:
    text = (DOCS / "getting_started.md").read_text(encoding="utf-8")
    tested = "\n".join(code for _, code in python_blocks(DOCS / "getting_started.md"))
    for call in (
        "simulate(",
        "estimate(",
        "compare(",
        "optimise_close_time(",
        "train(",
        "load_rule(",
    ):
        assert call in tested, f"getting_started.md runs no {call}...) in a tested block"
    assert "studies.compare.run(" in text and "tethernet report" in text
    # every marker skips exactly one python block (none is stray or skips a bash block)
    markers = sum(line.strip() == NOT_TESTED for line in text.splitlines())
    skipped = len(re.findall(r"^```python", text, flags=re.MULTILINE)) - len(
        python_blocks(DOCS / "getting_started.md")
    )
    assert markers == skipped


def test_cqi_doc_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    ns = run_markdown(DOCS / "cqi.md", tmp_path, monkeypatch)
    assert ns["bundle"].cqi_only_success and not ns["bundle"].success


@pytest.mark.slow
def test_cluster_doc_runs_on_a_local_dask_cluster(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    pytest.importorskip("distributed")
    ns = run_markdown(DOCS / "cluster.md", tmp_path, monkeypatch)
    assert ns["on_dask"].records  # the example ran its estimate on the cluster


# ---------------------------------------------------------------------------- API reference
PACKAGES = ("capture", "reliability", "surrogates", "policy", "studies")


def reference_modules() -> list[str]:
    """The modules the Sphinx reference has a page for (``docs/conf.py``'s ``module_names``)."""
    spec = importlib.util.spec_from_file_location("tethernet_docs_conf", DOCS / "conf.py")
    assert spec is not None and spec.loader is not None
    conf = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(conf)
    names: list[str] = conf.module_names()
    return names


def test_api_reference_documents_every_exported_name() -> None:
    """Every name a package exports (``__all__``) is rendered by the reference: a module has a
    page; a class or function has a docstring and its defining module a page; a constant has a
    ``#:`` comment (what autodoc renders) in a module with a page."""
    analyzer = pytest.importorskip("sphinx.pycode").ModuleAnalyzer
    pages = reference_modules()
    assert len(pages) > 80 and "reliability.estimate" in pages and "studies.cli" in pages
    problems = []
    for pkg in PACKAGES:
        package = importlib.import_module(pkg)
        for name in package.__all__:
            obj = getattr(package, name)
            if inspect.ismodule(obj):
                ok = obj.__name__ in pages
            elif inspect.isclass(obj) or inspect.isfunction(obj):
                ok = obj.__module__ in pages and bool((obj.__doc__ or "").strip())
            else:
                ok = any(
                    ("", name) in analyzer.for_module(m).find_attr_docs()
                    and getattr(importlib.import_module(m), name, None) is obj
                    for m in pages
                )
            if not ok:
                problems.append(f"{pkg}.{name}")
    assert not problems, f"not in the API reference (no page or no docstring): {problems}"


def resolve(dotted: str) -> Any:
    """The object ``dotted`` names, as a user would reach it: attribute access from the
    top-level package, else ``from <longest module prefix> import <rest>``."""
    parts = dotted.split(".")
    try:
        obj: Any = importlib.import_module(parts[0])
        for part in parts[1:]:
            obj = getattr(obj, part)
        return obj
    except AttributeError:
        pass
    for k in range(len(parts) - 1, 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:k]))
        except ImportError:
            continue
        for part in parts[k:]:
            obj = getattr(obj, part)
        return obj
    raise ImportError(dotted)


# ------------------------------------------------------------------------------- entry points
@pytest.mark.parametrize(
    "dotted",
    [
        "capture.simulate",
        "reliability.estimate",
        "reliability.compare",
        "surrogates.optimise_close_time",
        "policy.train.train",
        "policy.load_rule",
        "studies.compare.run",
    ],
)
def test_entry_points_are_typed_documented_functions(dotted: str) -> None:
    fn = resolve(dotted)
    assert inspect.isfunction(fn), f"{dotted} is {fn!r}, not a function"
    doc = inspect.getdoc(fn) or ""
    sig = inspect.signature(fn)
    assert sig.return_annotation is not inspect.Signature.empty, f"{dotted}: no return type"
    for p in sig.parameters.values():
        assert p.annotation is not inspect.Parameter.empty, f"{dotted}({p.name}): no type"
        assert f":param {p.name}:" in doc, f"{dotted}: parameter {p.name} not documented"


@pytest.mark.slow  # a Python process importing the packages
def test_importing_studies_and_policy_does_not_import_torch() -> None:
    import subprocess

    code = (
        "import sys, policy, studies; studies.compare.run; "
        "print('torch' in sys.modules, 'stable_baselines3' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    assert out.stdout.split() == ["False", "False"], out.stdout + out.stderr


@pytest.mark.parametrize(
    ("name", "module"),
    [
        ("load_rule", "policy.rule"),
        ("select_checkpoint", "policy.select"),
    ],
)
def test_policy_exports_its_functions_lazily_as_they_are(name: str, module: str) -> None:
    """``policy.<name>`` is the implementation itself (no wrapper to keep in step), loaded on
    first use, and documents every parameter."""
    import policy

    assert name in policy.__all__
    impl = getattr(importlib.import_module(module), name)
    assert getattr(policy, name) is impl
    for param in inspect.signature(impl).parameters:
        assert f":param {param}:" in (impl.__doc__ or ""), f"{module}.{name}: {param} undocumented"


def test_policy_train_is_one_module_with_one_train_function() -> None:
    """``policy.train`` is the module (no package attribute shadows it) and its ``train`` is
    the one training function."""
    import types

    import policy
    import policy.train

    assert type(policy) is types.ModuleType  # a plain package, no module-class hack
    assert isinstance(policy.train, types.ModuleType)
    assert inspect.isfunction(policy.train.train)
    assert policy.TrainResult is policy.train.TrainResult
