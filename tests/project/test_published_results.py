"""The README's published result is the committed full-model report's (issue 14).

Until stage 3 of ``docs/results/full/`` has committed its ``report/summary.json``, the README's
*Results* must say the study is in progress.  Once it has, every rule the report evaluated over
the 100 common DoE runs must have a row in a *Results* table, labelled as in the report, whose
cells carry the report's P[success] with its 95% interval and its mean CQI with its interval, and
the seed's figures must stand beside them: a number retyped by hand, or left over from an older
report, fails here.

The decisive comparison (issue 34) opens the *Results* and is checked the same way against
``docs/results/decisive/summary.json``: until that is committed, it must say there is no
result yet.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
SUMMARY = ROOT / "docs" / "results" / "full" / "report" / "summary.json"


def results_section(text: str) -> str:
    """The text of the ``## Results`` section of a Markdown document."""
    m = re.search(r"^## Results\s*$(.*?)(?=^## )", text, flags=re.M | re.S)
    assert m is not None, "README has no '## Results' section"
    return m.group(1)


def table_rows(text: str, escaped: bool = False) -> dict[str, list[str]]:
    """Rows of every Markdown table in ``text``, keyed by their first cell without emphasis
    (``escaped``: without Markdown's escapes instead, so ``F\\*`` is keyed ``F*``)."""
    rows: dict[str, list[str]] = {}
    for line in text.splitlines():
        line = line.strip()
        if not line.startswith("|") or set(line) <= set("|-: "):
            continue
        cells = [c.strip() for c in line.strip("|").split("|")]
        label = cells[0].replace("\\", "").strip("_ ") if escaped else cells[0].strip("*_ ")
        rows[label] = cells[1:]
    return rows


def p_text(est: dict[str, Any]) -> str:
    """P[success] and its 95% Clopper–Pearson interval as the README writes them."""
    lo, hi = est["ci_exact"]
    return f"{est['p_hat']:.2f} [{lo:.2f}, {hi:.2f}]"


def cqi_text(est: dict[str, Any]) -> str:
    """Mean CQI and its 95% bootstrap interval as the README writes them."""
    mean = est["cqi"]["mean"]
    return f"{mean['value']:.3f} [{mean['low']:.3f}, {mean['high']:.3f}]"


def test_table_helpers_read_a_markdown_table() -> None:
    text = "## Results\n\n| rule | P |\n|---|---|\n| **a** | 0.50 [0.10, 0.90] |\n\n## Next\n"
    assert table_rows(results_section(text)) == {"rule": ["P"], "a": ["0.50 [0.10, 0.90]"]}
    est = {
        "p_hat": 0.79,
        "ci_exact": [0.6967, 0.8654],
        "cqi": {"mean": {"value": 1.7791, "low": 1.7189, "high": 1.8412}},
    }
    assert (p_text(est), cqi_text(est)) == ("0.79 [0.70, 0.87]", "1.779 [1.719, 1.841]")


def test_readme_results_are_the_committed_full_model_report() -> None:
    section = results_section(README.read_text(encoding="utf-8"))
    if not SUMMARY.is_file():
        first = section.strip().split("\n\n")[0]
        assert "in progress" in first, (
            "docs/results/full/report/summary.json is not committed, so the README's Results "
            "must open by saying the full-model study is in progress"
        )
        return
    summary = json.loads(SUMMARY.read_text(encoding="utf-8"))
    assert not summary["reduced"], "the published report must come from the full model"
    rows = table_rows(section)
    estimates = summary["sections"]["doe"]["estimates"]
    assert estimates, "the committed report has no DoE estimates"
    for key, est in estimates.items():
        label = summary["rules"][key]["label"]
        assert label in rows, f"README Results has no table row labelled {label!r}"
        cells = " | ".join(rows[label])
        assert p_text(est) in cells, f"{label}: README {cells!r} lacks P {p_text(est)}"
        assert cqi_text(est) in cells, f"{label}: README {cells!r} lacks CQI {cqi_text(est)}"
    seed = summary["seed_reference"]
    for ref in (seed["fixed"], seed["policy"]):
        assert f"{ref['p_success']:.2f}" in section and f"{ref['mean_cqi']:.3f}" in section


DECISIVE = ROOT / "docs" / "results" / "decisive" / "summary.json"


def decisive_section(results: str) -> str:
    """The ``### The decisive comparison`` subsection of the README's *Results*."""
    m = re.search(r"^### The decisive comparison.*?(?=^### |\Z)", results, flags=re.M | re.S)
    assert m is not None, "README Results has no '### The decisive comparison' subsection"
    return m.group(0)


def test_decisive_section_helpers_find_rule_rows_by_name() -> None:
    text = (
        "### The decisive comparison\n\n| L\\* (= L_bi) | 0.5 |\n| L\\* vs F\\* | x |\n### Next\n"
    )
    rows = table_rows(decisive_section(text), escaped=True)
    assert rule_row(rows, "L*") == ["0.5"] and rows["L* vs F*"] == ["x"]


def rule_row(rows: dict[str, list[str]], name: str) -> list[str] | None:
    """The row labelled ``name`` or ``name (…)``: a rule's, not a test's (``L* vs F*``)."""
    return next((v for k, v in rows.items() if k == name or k.startswith(name + " (")), None)


def test_readme_results_open_with_the_committed_decisive_report() -> None:
    """The decisive comparison (issue 34) opens the README's *Results*: until its
    ``summary.json`` is committed it says there is no result yet; once it is, each rule's
    P[success] and mean CQI with their intervals and each primary test's ΔP interval and
    Holm-adjusted p are the report's, not numbers retyped or left over from a partial run."""
    results = results_section(README.read_text(encoding="utf-8"))
    assert results.strip().startswith("### The decisive comparison"), (
        "README Results must open with the decisive comparison"
    )
    section = decisive_section(results)
    if not DECISIVE.is_file():
        assert "no result yet" in section, (
            "docs/results/decisive/summary.json is not committed, so the README's decisive "
            "comparison must say there is no result yet"
        )
        return
    summary = json.loads(DECISIVE.read_text(encoding="utf-8"))
    assert_section_is_the_report(section, summary)


def assert_section_is_the_report(section: str, summary: dict[str, Any]) -> None:
    """Every rule's and primary test's numbers of the decisive ``summary`` in ``section``."""
    from studies.report.format import interval_cell, proportion_cell

    assert "no result yet" not in section
    rows = table_rows(section, escaped=True)
    for name, est in summary["rules"].items():
        row = rule_row(rows, name)
        assert row is not None, f"README's decisive comparison has no row for rule {name!r}"
        cells = " | ".join(row)
        p = proportion_cell(est["p"], est["ci"], est["successes"], est["n"])
        cqi = interval_cell(est["mean_cqi"], est["cqi_ci"])
        assert p in cells and cqi in cells, f"{name}: README {cells!r} lacks {p} or {cqi}"
    for test in summary["primary"]:
        assert test["name"] in rows, f"README has no row for the primary test {test['name']!r}"
        cells = " | ".join(rows[test["name"]])
        diff = interval_cell(test["diff_success"], test["diff_success_ci"], sign=True)
        holm = f"{test['holm_pvalue']:.4g}"
        assert diff in cells and holm in cells, f"{test['name']}: README {cells!r}"


def test_a_decisive_section_with_a_retyped_number_is_refused() -> None:
    summary: dict[str, Any] = {
        "rules": {
            "F*": {
                "p": 0.8,
                "ci": [0.7, 0.9],
                "successes": 320,
                "n": 400,
                "mean_cqi": 1.7,
                "cqi_ci": [1.65, 1.75],
            },
        },
        "primary": [
            {
                "name": "L* vs F*",
                "diff_success": 0.02,
                "diff_success_ci": [-0.01, 0.05],
                "holm_pvalue": 0.31,
            },
        ],
    }
    good = (
        "### The decisive comparison\n\n"
        "| F\\* (best fixed time, 21 s) | 0.800 [0.700, 0.900] (320/400) | 1.700 [1.650, 1.750] |\n"
        "| L\\* vs F\\* | +0.020 [-0.010, +0.050] | 0.31 |\n"
    )
    assert_section_is_the_report(good, summary)
    for bad in (good.replace("320/400", "321/400"), good.replace("0.31", "0.13")):
        with pytest.raises(AssertionError):
            assert_section_is_the_report(bad, summary)
