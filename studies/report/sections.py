"""The report's sections, one builder each (a list of :class:`~studies.report.page.Block`);
:func:`build` puts them in order."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from studies.compare.records import (
    CONTROL_KINDS,
    POLICY,
    RULE_KEYS,
    SCENARIO_AWARE,
    SECOND_POLICY,
)
from studies.compare.result import SEED_REFERENCE, CompareResult, ControlsInfo
from studies.report.figures import (
    fig_close_times,
    fig_cqi,
    fig_dependence,
    fig_headline,
    fig_sensitivity,
    fig_success_maps,
    fig_training,
)
from studies.report.format import (
    SECTION_TITLES,
    ci_text,
    close_cell,
    cqi_cell,
    number,
    p_cell,
    signed,
)
from studies.report.page import Block

if TYPE_CHECKING:
    from capture.config import CaptureConfig
    from reliability.compare import Comparison

__all__ = ["SECTIONS", "ReportContext", "beats_sentence", "build"]


@dataclass(frozen=True)
class ReportContext:
    """What every section builder reads.

    :ivar result: the :class:`studies.compare.CompareResult`.
    :ivar labels: rule key -> display label.
    :ivar threshold: the CQI success threshold.
    :ivar fig_dir: where figures are written.
    :ivar training: rows of the policy's ``progress.csv`` (None: no log).
    """

    result: CompareResult
    labels: dict[str, str]
    threshold: float
    fig_dir: Path
    training: list[dict[str, float]] | None


def _figure(name: str, caption: str) -> Block:
    """The figure ``figures/<name>`` with its caption."""
    return Block("figure", caption, figure=name)


def _figure_if(drawn: bool, name: str, caption: str, missing: str) -> Block:
    """The figure ``figures/<name>`` with its caption if it was drawn, else the paragraph
    ``missing``."""
    return _figure(name, caption) if drawn else Block("p", missing)


def _introduction(ctx: ReportContext) -> list[Block]:
    result = ctx.result
    rules = result.rules
    reduced = bool(result.reduced)
    threshold = ctx.threshold
    b: list[Block] = []
    if reduced:
        b.append(
            Block(
                "banner",
                "REDUCED (--quick settings or the small 9x9 net): a reduced model and/or "
                "reduced budgets (runs per rule, policy training, baseline); see 'How this was "
                "produced' for which. Not comparable with the seed's full-model figures.",
            )
        )
    b.append(
        Block(
            "p",
            "Three closing rules on the same common-random-number runs (run i has the same "
            "scenario and noise draws for every rule): the learned PPO policy "
            f"({rules[POLICY].rule_id}), the single fixed close time optimised by "
            f"reliability-based BO for one scenario ({result.fixed_close_time_s:.3f} s)"
            + (
                f", and the scenario-aware close time ({rules[SCENARIO_AWARE].rule_id})"
                if SCENARIO_AWARE in rules
                else f". Scenario-aware close time: {result.scenario_aware_note or None}"
            )
            + f". Capture model: {result.capture_model}. Success = CQI < {threshold:g} at the "
            "end of the capture window with the target enclosed by the net.",
        )
    )
    alt = [r for r in rules.values() if r.kind == "policy" and r.key not in (POLICY, SECOND_POLICY)]
    b.append(
        Block(
            "p",
            "Also on the same runs: the policy "
            + (f"with {alt[0].parameters['actions']} actions, " if alt else "")
            + "so its deterministic and sampled evaluations stand side by side"
            + (
                ", and over the DoE its two state-blind controls, which close at the policy's "
                "own close times without reading the state (see 'State-blind controls')."
                if not result.controls.skipped
                else "; its state-blind controls were not evaluated (see 'State-blind controls')."
            ),
        )
    )
    extra = result.settings_rules
    if extra:
        b.append(
            Block(
                "p",
                "From the settings file's [[rules]], on the same runs of both sections and "
                "compared with the fixed close time and the policy: "
                + "; ".join(
                    f"{rules[k].label} (kind {rules[k].kind}, {rules[k].rule_id})" for k in extra
                )
                + ".",
            )
        )
    return b


def _headline(ctx: ReportContext) -> list[Block]:
    labels, fig_dir, result = ctx.labels, ctx.fig_dir, ctx.result
    b: list[Block] = [Block("h2", "Headline")]
    seed_cells = {
        key: f"{ref.p_success:.0%} / {ref.mean_cqi:.3f} ({ref.where})"
        for key, ref in SEED_REFERENCE.items()
    }
    scenario = result.scenario.to_dict()
    for section in ("scenario", "doe"):
        sec = result.sections[section]
        where = (
            f"scenario {scenario['distance_m']:g} m, orientation "
            f"{scenario['orientation_rad']}, ω {scenario['angular_velocity_rad_s']}"
            if section == "scenario"
            else "scenarios drawn uniformly over seed Table 4"
        )
        b.append(Block("h3", f"{SECTION_TITLES[section]} — {where}, {sec.n} runs per rule"))
        rows: list[tuple[str, ...]] = []
        for key, est in sec.estimates.items():
            stats = sec.close_times[key]
            rows.append(
                (
                    labels[key],
                    p_cell(est),
                    cqi_cell(est),
                    close_cell(stats),
                    number(stats.mean_n_locked, 2),
                    str(est.n_diverged),
                    seed_cells.get(key, "—"),
                )
            )
        b.append(
            Block(
                "table",
                header=(
                    "closing rule",
                    "P[success] [95% Clopper–Pearson] (k/n)",
                    "mean CQI [95% bootstrap]",
                    "mean close time",
                    "mean N_L (of 12)",
                    "diverged",
                    "seed: P / mean CQI",
                ),
                rows=tuple(rows),
            )
        )
    fig_headline(result, labels, fig_dir / "headline.png")
    b.append(
        _figure(
            "headline.png",
            "P[success] with 95% Clopper–Pearson intervals; dotted: the seed's figures.",
        )
    )
    return b


def _paired(ctx: ReportContext) -> list[Block]:
    labels = ctx.labels
    result = ctx.result
    n_family = result.n_comparisons
    b: list[Block] = []
    b.append(Block("h2", "Paired comparisons"))
    b.append(
        Block(
            "p",
            "Same runs for both rules (common random numbers). Exact McNemar test on the "
            "discordant pairs; ΔP = P_a − P_b with Newcombe's (1998) method-10 score interval for "
            "paired proportions (95%); mean ΔCQI = CQI_a − CQI_b with a paired-bootstrap 95% "
            "interval (negative: a captures better). McNemar p-values Holm-adjusted across the "
            f"{n_family} comparisons of this report.",
        )
    )
    rows = []
    disagree = []
    for section in ("scenario", "doe"):
        for test in result.sections[section].tests.values():
            c = test.comparison
            a, bb = test.pair.a.key, test.pair.b.key
            rows.append(
                (
                    section,
                    f"{labels[a]} vs {labels[bb]}",
                    str(c.n),
                    f"{c.n_a_only} / {c.n_b_only}",
                    f"{c.mcnemar_pvalue:.4g}",
                    f"{test.holm_pvalue:.4g}",
                    f"{c.diff_success:+.3f} {ci_text(c.diff_success_ci, signed=True)}",
                    f"{signed(c.diff_cqi_mean)} {ci_text(c.diff_cqi_ci, signed=True)}",
                )
            )
            if c.interval_disagrees_with_test():
                disagree.append(f"{section}: {labels[a]} vs {labels[bb]}")
    b.append(
        Block(
            "table",
            header=(
                "runs",
                "a vs b",
                "pairs",
                "only a / only b succeed",
                "McNemar p",
                "Holm-adjusted p",
                "ΔP [95% Newcombe]",
                "ΔCQI [95% paired bootstrap]",
            ),
            rows=tuple(rows),
        )
    )
    if disagree:
        b.append(
            Block(
                "p",
                "The ΔP interval and the exact McNemar test (unadjusted) disagree about 0 for "
                + "; ".join(disagree)
                + ": the score interval is not built from the exact test, so near the boundary "
                "they can differ; the exact p-value is the test, the interval the size of the "
                "effect.",
            )
        )
    return b


def beats_sentence(
    policy_label: str, control_label: str, c: Comparison, p_holm: float, alpha: float = 0.05
) -> str:
    """In words: does the policy beat a control on the same runs (Holm-adjusted exact McNemar
    p below ``alpha`` and ΔP > 0), with the numbers."""
    nums = (
        f"ΔP = {c.diff_success:+.3f} {ci_text(c.diff_success_ci, signed=True)} (Newcombe), "
        f"{c.n_a_only} / {c.n_b_only} discordant pairs, Holm-adjusted McNemar p = {p_holm:.3g}"
    )
    if p_holm < alpha and c.diff_success > 0:
        verdict = f"The {policy_label} beats the {control_label}"
    elif p_holm < alpha and c.diff_success < 0:
        verdict = f"The {policy_label} does worse than the {control_label}"
    else:
        verdict = (
            f"The {policy_label} does not beat the {control_label} (no significant difference "
            f"in P[success] at the {alpha:g} level after Holm adjustment)"
        )
    lo, hi = c.diff_cqi_ci
    cqi = ""
    if math.isfinite(lo) and math.isfinite(hi) and (hi < 0 or lo > 0):
        better = "lower (better)" if hi < 0 else "higher (worse)"
        cqi = (
            f"; its mean CQI is {better} by {abs(c.diff_cqi_mean):.3f} "
            f"{ci_text(c.diff_cqi_ci, signed=True)} (paired bootstrap, not adjusted)"
        )
    return f"{verdict}: {nums}{cqi}."


def _controls(ctx: ReportContext) -> list[Block]:
    second = ctx.result.second_policy
    b: list[Block] = [Block("h2", "State-blind controls")]
    b += _controls_of(ctx, POLICY, ctx.result.controls)
    if second is not None and second.controls is not None:
        b += _controls_of(ctx, SECOND_POLICY, second.controls)
    return b


def _controls_of(ctx: ReportContext, key: str, info: ControlsInfo) -> list[Block]:
    """The paragraphs on the state-blind controls of the policy ``key``."""
    labels = ctx.labels
    if info.skipped:
        whose = "" if key == "policy" else f"{labels[key]}: "
        return [Block("p", f"{whose}Not evaluated: {info.skipped}.")]
    b = [
        Block(
            "p",
            f"Does the {labels[key]} read the state, or does it only close at a good spread "
            f"of times? Two rules blind to the state, built from the policy's own "
            f"{info.n_close_times} close times over the DoE runs above "
            f"({info.n_never_closed} never closed), run on the same DoE runs: "
            "(1) close at a time drawn per run (seeded by the run, so on the same common random "
            "numbers) from those close times; (2) close at their median, "
            f"{number(info.median_close_time_s, 2)} s, in every run.",
        )
    ]
    doe = ctx.result.sections.get("doe")
    for test in () if doe is None else doe.tests.values():
        pair = test.pair
        if pair.a.key == key and pair.b.kind in CONTROL_KINDS:
            b.append(
                Block(
                    "p",
                    beats_sentence(
                        labels[key], labels[pair.b.key], test.comparison, test.holm_pvalue
                    ),
                )
            )
    return b


def _seeds(ctx: ReportContext) -> list[Block]:
    seeds = ctx.result.seeds
    b: list[Block] = [Block("h2", "Training seeds")]
    if seeds is None:
        b.append(
            Block(
                "p",
                "One training seed: no spread over seeds to show (give --policy a multi-seed "
                "run folder, `tethernet train --seeds K`, to see it).",
            )
        )
        return b
    rows = tuple(
        (
            str(o.seed),
            f"{number(o.p_success)} {ci_text(o.p_success_ci)} (n = {o.n})",
            number(o.mean_cqi),
            "yes" if o.seed == ctx.result.chosen_seed else "",
        )
        for o in seeds.seeds
    )
    b.append(
        Block(
            "p",
            f"{len(rows)} independent training seeds of one config, each selected as one run "
            "(best checkpoint, confirmed on fresh runs); the report evaluates the seed with the "
            "best confirmed P[success] (ties: lower mean CQI). Spread over the seeds: "
            f"P[success] {number(seeds.p_success_mean)} ± {number(seeds.p_success_sd)} "
            f"(range {number(seeds.p_success_range[0])}–{number(seeds.p_success_range[1])}"
            f"), mean CQI {number(seeds.mean_cqi_mean)} ± {number(seeds.mean_cqi_sd)} "
            "(mean ± SD).",
        )
    )
    b.append(
        Block(
            "table",
            header=(
                "seed",
                "confirmed P[success] [95% Clopper–Pearson]",
                "confirmed mean CQI",
                "evaluated here",
            ),
            rows=rows,
        )
    )
    return b


def _dependence(ctx: ReportContext) -> list[Block]:
    labels = ctx.labels
    deps = ctx.result.dependence
    b: list[Block] = [Block("h2", "What the policy learned: close time against the scenario")]
    b.append(
        Block(
            "p",
            "The DoE runs' close times regressed on the scenario (least squares with an "
            "intercept on target distance, tilt of the target's axis from the line of sight and "
            "|ω|; reliability.close_time_dependence): R² near 1, the rule sets its close time "
            "from the scenario; near 0, it ignores it (the random state-blind control is the "
            "reference; with few runs R² is inflated by chance). Runs that never closed are "
            "counted, not fitted; R² is n/a when every run closed at the same time.",
        )
    )
    rows = []
    for key, row in deps.items():
        r = row.result
        if r is None:
            rows.append((labels[key], "—", f"not fitted: {row.note}", "—", "—", "—", "—"))
            continue
        rows.append(
            (
                labels[key],
                f"{r.n} ({r.n_never_closed})",
                number(r.r2),
                signed(r.coef["distance_m"]),
                signed(r.coef["tilt_rad"]),
                signed(r.coef["spin_rad_s"]),
                number(r.close_time_sd_s, 2),
            )
        )
    b.append(
        Block(
            "table",
            header=(
                "closing rule",
                "runs fitted (never closed)",
                "R²",
                "slope on distance (s/m)",
                "slope on tilt (s/rad)",
                "slope on |ω| (s per rad/s)",
                "SD of close time (s)",
            ),
            rows=tuple(rows),
        )
    )
    fitted = {labels[k]: row.result for k, row in deps.items() if row.result is not None}
    if fitted and fig_dependence(fitted, bool(ctx.result.reduced), ctx.fig_dir / "dependence.png"):
        b.append(
            _figure(
                "dependence.png",
                "Partial dependence of the close time on target distance and on |ω|: binned "
                "means (± 1 SE) of the DoE runs and, dashed, the linear fit's partial dependence "
                "(the other features at their observed values, averaged).",
            )
        )
    return b


def _regions(ctx: ReportContext) -> list[Block]:
    labels, fig_dir, result = ctx.labels, ctx.fig_dir, ctx.result
    b: list[Block] = [Block("h2", "(c) Per region of the DoE")]
    b.append(
        Block(
            "p",
            "The DoE runs above, split by target distance and |angular velocity| (no new "
            "runs); each cell's intervals are reliability's SuccessEstimate of that cell's runs.",
        )
    )
    keys = [k for k in result.rules if k in RULE_KEYS]
    rows = []
    for cell in result.regions:
        d, w = cell.distance_m, cell.omega_rad_s
        cells = [
            f"{d[0]:.1f}–{d[1]:.1f}",
            f"{w[0]:.3f}–{w[1]:.3f}",
            str(cell.n),
        ]
        for key in keys:
            e = cell.estimates.get(key)
            cells.append("—" if e is None else p_cell(e))
        c = cell.comparisons.get("policy_vs_fixed")
        cells.append("—" if c is None else f"{c.mcnemar_pvalue:.3g}")
        rows.append(tuple(cells))
    b.append(
        Block(
            "table",
            header=(
                "distance (m)",
                "|ω| (rad/s)",
                "runs",
                *(f"{labels[k]} P[success]" for k in keys),
                "McNemar p policy vs fixed",
            ),
            rows=tuple(rows),
        )
    )
    notes = fig_success_maps(result, labels, fig_dir / "success_map.png")
    b.append(
        _figure(
            "success_map.png",
            "Success over the DoE by target distance and |angular velocity| (orientation and "
            "the direction of ω marginalised): raw runs (dot success, cross failure) over a "
            "smoothed P[success]. " + "; ".join(notes) + ".",
        )
    )
    return b


def _training(ctx: ReportContext) -> list[Block]:
    rows = ctx.training
    path = ctx.fig_dir / "training.png"
    drawn = bool(rows) and fig_training(rows or [], bool(ctx.result.reduced), path)
    caption = (
        "Episodic reward R_A (the seed's mean reward per episode) and its 10-episode running "
        f"mean per episode (as seed Fig. 4), from {ctx.result.training_log}."
    )
    missing = "No training log (progress.csv) was found for this policy."
    return [Block("h2", "Training curve"), _figure_if(drawn, "training.png", caption, missing)]


def _distributions(ctx: ReportContext) -> list[Block]:
    labels, threshold, fig_dir, result = ctx.labels, ctx.threshold, ctx.fig_dir, ctx.result
    b: list[Block] = [Block("h2", "CQI distributions")]
    fig_cqi(result, labels, threshold, fig_dir / "cqi.png")
    b.append(
        _figure(
            "cqi.png",
            f"CQI of every non-diverged run per rule; dashed: the success threshold CQI = "
            f"{threshold:g} (success also needs the target enclosed).",
        )
    )
    b.append(Block("h2", "Closing times"))
    fig_close_times(result, labels, fig_dir / "close_times.png")
    b.append(
        _figure(
            "close_times.png",
            "When each rule commanded closing: the policy's (and the scenario-aware rule's) "
            "distribution against the single fixed close time.",
        )
    )
    return b


def _sensitivity(ctx: ReportContext) -> list[Block]:
    sens = ctx.result.sensitivity
    b: list[Block] = [Block("h2", "Sensitivity")]
    if sens.skipped:
        b.append(Block("p", f"Sensitivity study {sens.skipped}."))
        return b
    path = ctx.fig_dir / "sensitivity.png"
    drawn = fig_sensitivity(sens, bool(ctx.result.reduced), path)
    caption = (
        f"{sens.method} indices (SALib) of the policy's CQI and success to the seed "
        f"Table 4 scenario variables and Table 5 noise margins ({sens.n_runs} runs, "
        f"{sens.n_base} base samples)."
    )
    b.append(_figure_if(drawn, "sensitivity.png", caption, "No sensitivity indices."))
    return b


def _render(ctx: ReportContext) -> list[Block]:
    ren, fig_dir = ctx.result.render, ctx.fig_dir
    b: list[Block] = [Block("h2", "One capture")]
    if ren.skipped or not (fig_dir / "frames.png").is_file():
        b.append(Block("p", f"Frame strip not produced: {ren.skipped or 'no frames'}."))
    else:
        verdict = (
            ""
            if ren.success is None
            else f"; outcome {'success' if ren.success else 'failure'}, CQI {number(ren.cqi)}"
        )
        b.append(
            _figure(
                "frames.png",
                f"The policy's run {ren.sample_index} (seed {ren.seed}) on the "
                f"baseline scenario, rendered with {ren.backend}{verdict}.",
            )
        )
    return b


def _provenance(ctx: ReportContext) -> list[Block]:
    result, reduced = ctx.result, bool(ctx.result.reduced)
    b: list[Block] = [Block("h2", "How this was produced")]
    prov = result.provenance
    pol, base = result.policy, result.baseline
    steps = None if pol.training is None else pol.training.global_step
    items: tuple[tuple[str, str], ...] = (
        ("reduced", "YES (REDUCED)" if reduced else "no (full settings)"),
        ("config file", str(prov.config_file)),
        ("command", str(prov.command)),
        ("capture model", result.capture_model),
        ("simulator", prov.simulator),
        ("seeds", json.dumps(prov.seeds.to_json())),
        ("runs per rule", json.dumps(dict(prov.runs_per_rule))),
        (
            "baseline",
            f"{'given' if base.given else 'produced'}: {base.dir}; BO/grid runs "
            f"{json.dumps(base.report.runs)}",
        ),
        (
            "policy",
            f"{'produced' if pol.produced else 'given'}: {pol.path}"
            + (f"; {steps} training steps" if steps else ""),
        ),
        (
            "wall time (s)",
            ", ".join(f"{k} {float(v):.1f}" for k, v in result.wall_time_s.items()),
        ),
        (
            "git commit",
            f"{prov.git.commit}" + (" (with local changes)" if prov.git.dirty else ""),
        ),
        ("python / platform", f"{prov.python} / {prov.platform}, {prov.cpu_count} CPUs"),
        ("created", prov.created),
    )
    b.append(Block("table", header=("item", "value"), rows=items))
    b.append(
        Block(
            "table",
            header=("package", "version"),
            rows=tuple((k, str(v)) for k, v in prov.packages.items()),
        )
    )
    b.append(Block("h3", "Settings"))
    b.append(Block("pre", json.dumps(prov.settings, indent=2)))
    if prov.config_text:
        b.append(Block("h3", "Config file"))
        b.append(Block("pre", prov.config_text))
    b.append(Block("h3", "Baseline settings"))
    b.append(Block("pre", json.dumps(prov.baseline_settings, indent=2)))
    if prov.policy_config:
        b.append(Block("h3", "Policy training config"))
        b.append(Block("pre", json.dumps(prov.policy_config, indent=2)))
    return b


def _conventions(ctx: ReportContext) -> list[Block]:
    table = ctx.result.conventions
    labels = ctx.labels
    b: list[Block] = [Block("h2", "Under other success conventions")]
    b.append(
        Block(
            "p",
            "The headline P[success] (successes/runs) of every rule re-scored under each named "
            "convention of capture.cqi.CONVENTIONS (characteristic length, net position, "
            "snapshot, threshold, containment guard) from the same runs' stored final-window "
            "series: nothing was simulated again. n/a: the runs have no series (synthetic runs, "
            "or runs stored before outcome schema 2).",
        )
    )
    for section in ("scenario", "doe"):
        rows_in = table.get(section) or {}
        if not rows_in:
            continue
        keys = list(next(iter(rows_in.values())))
        rows = tuple(
            (
                name,
                *(
                    "n/a"
                    if cells[k].skipped
                    else f"{number(cells[k].p_hat)} ({cells[k].k}/{cells[k].n})"
                    for k in keys
                ),
            )
            for name, cells in rows_in.items()
        )
        b.append(Block("h3", SECTION_TITLES[section]))
        b.append(Block("table", header=("convention", *(labels[k] for k in keys)), rows=rows))
    return b


#: The section builders, in report order.
SECTIONS = (
    _introduction,
    _headline,
    _paired,
    _controls,
    _seeds,
    _dependence,
    _conventions,
    _regions,
    _training,
    _distributions,
    _sensitivity,
    _render,
    _provenance,
)


def build(
    result: CompareResult,
    training: list[dict[str, float]] | None,
    config: CaptureConfig | None,
    fig_dir: Path,
) -> list[Block]:
    """Every section's blocks, in order (figures written to ``fig_dir`` on the way).

    :param config: the capture model of the runs, for its CQI threshold (None: the
        threshold the estimates were made with).
    """
    labels = {key: rule.label for key, rule in result.rules.items()}
    ctx = ReportContext(result, labels, cqi_threshold(result, config), fig_dir, training)
    return [blk for section in SECTIONS for blk in section(ctx)]


def cqi_threshold(result: CompareResult, config: CaptureConfig | None) -> float:
    """The CQI success threshold of the report: the capture model's, or (a result read from
    a ``summary.json``) the one its estimates were made with."""
    if config is not None:
        return float(config.cqi.threshold)
    first = next(iter(result.sections["doe"].estimates.values()))
    return float(first.cqi_threshold)
