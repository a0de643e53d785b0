"""The decisive comparison's report: ``summary.json``, ``report.md``, ``report.html`` and its
figures, from a :class:`~studies.decisive.analysis.DecisiveResult` (nothing simulated).

``summary.json`` holds the result under its own keys and the provenance (the protocol's
commit time, the stores' registration times, versions) under ``provenance``, so a
regeneration from the committed stores reproduces it but for ``provenance``.
"""

from __future__ import annotations

import subprocess
from collections.abc import Mapping, Sequence
from pathlib import Path

from reliability.compare import Comparison
from studies.decisive.analysis import DecisiveResult
from studies.decisive.primary import FAMILY_ALPHA, PrimaryTest
from studies.outputs import dumps, write_text
from studies.report.format import interval_cell, number, proportion_cell
from studies.report.page import Block, html_page, markdown_page

__all__ = ["TITLE", "plain_words", "protocol_commit_utc", "write_report"]

#: The report's title.
TITLE = "tethernet decisive comparison: state-aware closing rules vs the best fixed close time"
#: The protocol, relative to the repository root.
PROTOCOL = "docs/results/decisive/protocol.md"


#: The repository this package lives in.
_REPO = Path(__file__).resolve().parents[2]


def protocol_commit_utc(repo: Path = _REPO, path: str = PROTOCOL) -> str | None:
    """The commit time (ISO 8601) of the protocol's first commit, or None without git."""
    try:
        out = subprocess.run(
            ["git", "log", "--follow", "--format=%cI", "--", path],
            cwd=repo,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.split()
    except (OSError, subprocess.CalledProcessError):
        return None
    return out[-1] if out else None


def _utc(text: str) -> float:
    import datetime as dt

    return dt.datetime.fromisoformat(text).timestamp()


def _distinct_names(result: DecisiveResult) -> dict[str, str]:
    """Each rule drawn once: protocol name -> its label, a rule that is another under a second
    name (L* = L_bi) labelled with both and its second name left out."""
    labels: dict[str, str] = {}
    first_of: dict[str, str] = {}
    for name, s in result.rules.items():
        if s.rule_id in first_of:
            labels[first_of[s.rule_id]] += f" (= {name})"
        else:
            first_of[s.rule_id] = name
            labels[name] = name
    return labels


def _figures(result: DecisiveResult, fig_dir: Path) -> list[Block]:
    from studies.plots import save_figure, use_agg

    use_agg()
    import matplotlib.pyplot as plt

    fig_dir.mkdir(parents=True, exist_ok=True)
    labels = _distinct_names(result)
    # a rule is the primary family's under either of its names (L_bi is L*)
    primary_ids = {
        result.rules[n].rule_id
        for t in result.primary
        for n in t.name.split(" vs ")
        if n in result.rules
    }
    primary = {n for n, s in result.rules.items() if s.rule_id in primary_ids}
    # tab20's dark shades first: up to 20 rules each get their own colour.
    tab20 = plt.get_cmap("tab20")  # an integer indexes its 20 colours
    colours = [tab20(i) for i in (*range(0, 20, 2), *range(1, 20, 2))]
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    for i, (name, label) in enumerate(labels.items()):
        curve = result.curves.get(name)
        if curve is None:
            continue
        colour = colours[i % len(colours)]
        ax.plot(
            curve.thresholds,
            curve.p,
            label=label,
            color=colour,
            linewidth=2.0 if name in primary else 1.2,
            linestyle="-" if name in primary else "--",
        )
        if name in primary:  # pointwise intervals of the primary family's rules only
            ax.fill_between(curve.thresholds, curve.low, curve.high, color=colour, alpha=0.12)
    ax.axvline(2.0, color="0.4", linestyle=":", linewidth=1)
    ax.set_xlabel("success threshold c (success: target held and CQI < c)")
    ax.set_ylabel("P[success] on the held-out flights")
    ax.legend(fontsize=8, ncol=2)
    save_figure(fig, fig_dir / "threshold_curves.png")
    blocks = [
        Block(
            "figure",
            "Each rule's P[success] against the success threshold c; the primary family's "
            "rules (solid) with pointwise 95% Clopper–Pearson intervals, the others dashed; "
            "the protocol's threshold is c = 2 (dotted).",
            figure="threshold_curves.png",
        )
    ]
    banded = [(name, result.bands[name]) for name in labels if name in result.bands]
    if banded:
        n_cols = min(3, len(banded))
        n_rows = -(-len(banded) // n_cols)
        fig, axes = plt.subplots(
            n_rows,
            n_cols,
            figsize=(3.2 * n_cols, 2.4 * n_rows + 0.4),
            sharex=True,
            sharey=True,
            squeeze=False,
        )
        for ax, (name, band) in zip(axes.flat, banded, strict=False):
            ax.fill_between(band.thresholds, band.low, band.high, color="C0", alpha=0.25)
            ax.plot(band.thresholds, band.diff, color="C0", linewidth=1.5)
            ax.axhline(0.0, color="0.3", linewidth=1)
            ax.axvline(2.0, color="0.4", linestyle=":", linewidth=1)
            ax.set_title(f"{labels[name]} − F*", fontsize=9)
        for ax in axes.flat[len(banded) :]:
            ax.set_visible(False)
        for ax in axes[-1]:
            ax.set_xlabel("success threshold c")
        for ax in axes[:, 0]:
            ax.set_ylabel("paired ΔP")
        save_figure(fig, fig_dir / "difference_bands.png")
        level = banded[0][1].level
        blocks.append(
            Block(
                "figure",
                f"Paired difference of P[success at c] against F*, one panel a rule, with "
                f"simultaneous {100 * level:g}% bands (bootstrap over flights, max-|t|): a rule "
                "is ahead at every threshold only where its whole band lies above 0. Measured "
                "coverage of such bands on synthetic paired data: 93.5% at 400 flights, 91.5% "
                "at 150, for a nominal 95% (protocol, Additions 4).",
                figure="difference_bands.png",
            )
        )
    return blocks


def _test_row(name: str, c: Comparison) -> tuple[str, ...]:
    """Test, discordant counts, ΔP with its interval, exact McNemar p."""
    return (
        name,
        f"{c.n_a_only} / {c.n_b_only}",
        interval_cell(c.diff_success, c.diff_success_ci, sign=True),
        f"{c.mcnemar_pvalue:.4g}",
    )


def _family_rows(tests: Sequence[PrimaryTest]) -> tuple[tuple[str, ...], ...]:
    return tuple(
        (*_test_row(t.name, t.comparison), f"{t.holm_pvalue:.4g}", t.verdict) for t in tests
    )


_TEST_HEADER = (
    "test (a vs b)",
    "discordant a only / b only",
    "ΔP = P_a − P_b [95% Newcombe]",
    "exact McNemar p",
)
_FAMILY_HEADER = (*_TEST_HEADER, "Holm-adjusted p", "verdict")


def plain_words(result: DecisiveResult) -> list[str]:
    """What a reader can take from the result, one sentence a claim (the report's opening and
    the README's results): each primary test's verdict with its interval, whether it holds at
    every success threshold and under each contact model, and the hindsight bound."""
    out = []
    for t in result.primary:
        c = t.comparison
        lo, hi = c.diff_success_ci
        a, _, b = t.name.partition(" vs ")
        said = (
            f"{a} captures more often than {b}"
            if t.shown_better
            else f"{a} is not shown to capture more often than {b}"
        )
        text = (
            f"{said}: {c.p_a:.3f} against {c.p_b:.3f} on {c.n} held-out flights, ΔP "
            f"{c.diff_success:+.3f} (95% interval {lo:+.3f} to {hi:+.3f}; Holm-adjusted exact "
            f"McNemar p = {t.holm_pvalue:.3g})."
        )
        band = result.bands.get(a) if b == "F*" else None
        if band is not None:
            above = band.above_zero()
            text += (
                f" Its simultaneous band against F* lies above 0 at {sum(above)} of "
                f"{len(above)} success thresholds from {band.thresholds[0]:g} to "
                f"{band.thresholds[-1]:g}."
            )
        for preset, tests in result.contact.items():
            same = next((u for u in tests if u.name == t.name), None)
            if same is not None:
                u = same.comparison
                text += (
                    f" Under the {preset!r} contact model: ΔP {u.diff_success:+.3f} "
                    f"({u.diff_success_ci[0]:+.3f} to {u.diff_success_ci[1]:+.3f}), "
                    f"{'shown better' if same.shown_better else 'not shown'}."
                )
        out.append(text)
    if result.hindsight is not None:
        h = result.hindsight
        out.append(
            f"Some grid close time captures {h.successes} of the {h.n} flights (hindsight bound "
            f"{h.p:.3f}): no rule closing on the grid can do better on them."
        )
    return out


def _blocks(
    result: DecisiveResult, provenance: dict[str, object], figures: list[Block]
) -> list[Block]:
    b: list[Block] = [
        Block("h2", "What the held-out flights say"),
        *(Block("p", text) for text in plain_words(result)),
        Block(
            "p",
            f"Held-out flights: DoE runs 0–{result.n - 1} of study seed {result.seed}, every rule "
            f"on the same flights (counterfactual flights: each run flown once, each outcome "
            f"bit-identical to simulating the rule alone). The protocol ({PROTOCOL}) fixed the "
            "question, the rules, the tests and N before the first of these flights.",
        ),
        Block("h2", "Primary family (protocol §5)"),
        Block(
            "table",
            header=_FAMILY_HEADER,
            rows=_family_rows(result.primary),
        ),
        Block(
            "p",
            f"A rule is shown better only when its Holm-adjusted p is below {FAMILY_ALPHA} and "
            "its ΔP interval lies above 0; otherwise the interval bounds the lead the data allow.",
        ),
        Block("h2", "Each rule on the held-out flights"),
    ]
    rows = []
    for s in result.rules.values():
        same = [o.name for o in result.rules.values() if o.rule_id == s.rule_id and o is not s]
        rows.append(
            (
                f"{s.name} (= {', '.join(same)})" if s.name == "L*" and same else s.name,
                s.rule_id,
                proportion_cell(s.p, s.ci, s.successes, s.n),
                interval_cell(s.mean_cqi, s.cqi_ci),
                number(s.median_close_time_s, 1),
                str(s.n_diverged),
                str(s.n_never_closed),
                str(s.n_not_contained),
                number(s.gap_share, 2),
            )
        )
    b.append(
        Block(
            "table",
            header=(
                "rule",
                "id",
                "P[success] [95% Clopper–Pearson] (k/n)",
                "mean CQI [95% bootstrap]",
                "median close (s)",
                "diverged",
                "never closed",
                "target not held",
                "share of the F*–hindsight gap",
            ),
            rows=tuple(rows),
        )
    )
    b.append(
        Block(
            "p",
            "'target not held': flights the rule closed on that ended with the target outside "
            "the net's hull: failures at every success threshold.",
        )
    )
    if result.hindsight is not None:
        h = result.hindsight
        b.append(
            Block(
                "p",
                f"Hindsight bound: {h.successes} of {h.n} flights "
                f"({interval_cell(h.p, h.ci)}) are "
                "captured by some time of the dense grid; no rule that closes on that grid can "
                "capture more of them. The last column is each rule's lead over F* as a share of "
                "the gap between F* and this bound.",
            )
        )
    if result.secondary:
        b += [
            Block("h2", "Secondary tests (protocol §7: unadjusted)"),
            Block(
                "table",
                header=_TEST_HEADER,
                rows=tuple(_test_row(t.name, t.comparison) for t in result.secondary),
            ),
        ]
    b += [Block("h2", "Threshold-free comparison"), *figures]
    b += [Block("h2", "CQI terms per rule (means over the runs with a CQI)")]
    b.append(
        Block(
            "table",
            header=("rule", "mean CQI", "position term", "area term", "volume term"),
            rows=tuple(
                (
                    s.name,
                    number(s.mean_cqi),
                    number(s.terms.get("position")),
                    number(s.terms.get("area")),
                    number(s.terms.get("volume")),
                )
                for s in result.rules.values()
            ),
        )
    )
    if result.conventions:
        names = list(result.rules)
        conv_rows: list[tuple[str, ...]] = []
        for conv, by_rule in result.conventions.items():
            cells = []
            for name in names:
                score = by_rule.get(name)
                cells.append(
                    "n/a"
                    if score is None or score.skipped or score.p_hat is None
                    else f"{number(score.p_hat)} ({score.k}/{score.n})"
                )
            conv_rows.append((conv, *cells))
        b += [
            Block("h2", "Under other success conventions (re-scored, nothing simulated)"),
            Block("table", header=("convention", *names), rows=tuple(conv_rows)),
            Block(
                "p",
                "Each rule's runs re-scored from their stored final-window series under each "
                "named convention (docs/cqi.md); 'default' is the protocol's success. A "
                "ranking that holds in every row does not rest on one choice of the CQI.",
            ),
        ]
    for preset, tests in result.contact.items():
        b += [
            Block("h2", f"Contact robustness: the primary family under '{preset}'"),
            Block(
                "table",
                header=_FAMILY_HEADER,
                rows=_family_rows(tests),
            ),
        ]
    b += [Block("h2", "Provenance"), Block("pre", dumps(provenance, indent=2))]
    return b


def write_report(
    result: DecisiveResult,
    out: str | Path,
    *,
    provenance: Mapping[str, object] | None = None,
    figures: bool = True,
) -> Path:
    """Write ``summary.json``, ``report.md``, ``report.html`` and ``figures/`` into ``out``.

    :param provenance: what the summary records beside the result (commit times, versions);
        with a ``protocol_commit_utc``, the summary also says whether every held-out store's
        study was registered after it (``protocol_first``).
    :return: the summary's path.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    prov = dict(provenance or {})
    committed = prov.get("protocol_commit_utc")
    if isinstance(committed, str) and result.created_utc:
        prov["protocol_first"] = all(_utc(c) > _utc(committed) for c in result.created_utc)
    summary = {**result.to_json(), "provenance": prov}
    path = out / "summary.json"
    write_text(path, dumps(summary, indent=2) + "\n")
    blocks = _blocks(result, prov, _figures(result, out / "figures") if figures else [])
    write_text(out / "report.md", markdown_page(blocks, False, TITLE))
    write_text(out / "report.html", html_page(blocks, out / "figures", False, TITLE))
    return path
