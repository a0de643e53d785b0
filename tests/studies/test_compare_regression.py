"""studies/ was split into small pieces (issue 10): the comparison study's numbers must not
change.  A small study on the synthetic simulator gives the summary.json it gave at 12cd215
(tests/data/compare_summary_12cd215.json; see tests/compare_regression.py) for every key pinned
there; sections added since (the policy's other action mode, the state-blind controls, Holm
p-values, close-time dependence) add keys and report lines, which are not compared.

Regenerated since 12cd215, on purpose: every ``diff_success_ci`` (now Newcombe's method-10
interval, d431d2f, not the paired percentile bootstrap) and the paired-comparison table's
caption, header and rows of the three original comparisons in ``report_md_head`` (the ΔP
interval's name and values, a Holm-adjusted p column)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from tests.compare_regression import RESULT_KEYS, make_summary

REFERENCE = Path(__file__).parents[1] / "data" / "compare_summary_12cd215.json"


def assert_pinned(got: Any, ref: Any, path: str = "") -> None:
    """Every key of ``ref`` (recursively, lists element by element) has the same value in
    ``got``; keys only in ``got`` are new and not compared."""
    if isinstance(ref, dict):
        assert isinstance(got, dict), path
        for key, value in ref.items():
            assert key in got, f"{path}/{key} is missing"
            assert_pinned(got[key], value, f"{path}/{key}")
    elif isinstance(ref, list):
        assert isinstance(got, list) and len(got) == len(ref), path
        for i, (g, r) in enumerate(zip(got, ref, strict=True)):
            assert_pinned(g, r, f"{path}[{i}]")
    else:
        assert got == ref, f"{path}: {got!r} != pinned {ref!r}"


def assert_lines_in_order(text: str, pinned: str) -> None:
    """Every line of ``pinned`` occurs in ``text``, in the same order (new lines may sit
    between them)."""
    lines = iter(text.split("\n"))
    for want in pinned.split("\n"):
        assert any(line == want for line in lines), f"pinned report line missing: {want!r}"


def test_assert_pinned_fails_on_a_changed_value_and_passes_new_keys() -> None:
    assert_pinned({"a": [{"x": 1, "new": 2}], "b": 3}, {"a": [{"x": 1}]})
    with pytest.raises(AssertionError, match=r"/a\[0\]/x"):
        assert_pinned({"a": [{"x": 2}]}, {"a": [{"x": 1}]})
    with pytest.raises(AssertionError, match="missing"):
        assert_lines_in_order("one\nthree\ntwo", "one\ntwo\nthree")


@pytest.mark.slow  # a whole comparison study with its sensitivity study
def test_comparison_summary_equals_the_one_before_the_split(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    pytest.importorskip("SALib")
    reference = json.loads(REFERENCE.read_text())
    got = json.loads(json.dumps(make_summary(tmp_path, monkeypatch), sort_keys=True))
    for key in RESULT_KEYS:
        assert_pinned(got[key], reference[key], key)
    # the report's tables and captions (everything but provenance) keep their text
    assert_lines_in_order(got["report_md_head"], reference["report_md_head"])
