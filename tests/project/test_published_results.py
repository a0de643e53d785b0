"""The README's published result is the committed full-model report's (issue 14).

Until stage 3 of ``docs/results/full/`` has committed its ``report/summary.json``, the README's
*Results* must say the study is in progress.  Once it has, every rule the report evaluated over
the 100 common DoE runs must have a row in a *Results* table, labelled as in the report, whose
cells carry the report's P[success] with its 95% interval and its mean CQI with its interval, and
the seed's figures must stand beside them: a number retyped by hand, or left over from an older
report, fails here.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
SUMMARY = ROOT / "docs" / "results" / "full" / "report" / "summary.json"


def results_section(text: str) -> str:
    """The text of the ``## Results`` section of a Markdown document."""
    m = re.search(r"^## Results\s*$(.*?)(?=^## )", text, flags=re.M | re.S)
    assert m is not None, "README has no '## Results' section"
    return m.group(1)


def table_rows(text: str) -> dict[str, list[str]]:
    """Rows of every Markdown table in ``text``, keyed by their first cell without emphasis."""
    rows: dict[str, list[str]] = {}
    for line in text.splitlines():
        line = line.strip()
        if not line.startswith("|") or set(line) <= set("|-: "):
            continue
        cells = [c.strip() for c in line.strip("|").split("|")]
        rows[cells[0].strip("*_ ")] = cells[1:]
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
