"""The comparison study end to end: :func:`run`."""

from __future__ import annotations

import functools
import os
import platform
import sys
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from reliability.rules import Rule, RulePair, make_rule, rule_kind
from studies.compare import controls, inputs, phases
from studies.compare.analysis import (
    conventions,
    estimate_dict,
    holm_family,
    region_edges,
    regions,
    state_dependence,
)
from studies.compare.provenance import describe_config, git_state, package_versions, read_text
from studies.compare.records import (
    FIXED,
    POLICY,
    RULE_KEYS,
    SCENARIO_AWARE,
    SECOND_POLICY,
    STUDY_DOE,
    STUDY_SCENARIO,
    CompareResult,
    DependenceRow,
    Plan,
    RegionCell,
    ReportInputError,
    family,
    fixed_rule,
    other_policy_key,
    policy_rule,
    scenario_aware_rule,
)
from studies.compare.settings import CompareSettings, apply_quick, load_settings
from studies.outputs import dumps, json_ready, progress_printer, write_text
from studies.seed_reference import (
    SEED_FIXED_MEAN_CQI,
    SEED_FIXED_P_SUCCESS,
    SEED_POLICY_MEAN_CQI,
    SEED_POLICY_P_SUCCESS,
)

if TYPE_CHECKING:
    from reliability.compare import Comparison
    from reliability.estimate import SuccessEstimate

__all__ = ["run"]


def run(
    settings: CompareSettings | str | Path | None = None,
    *,
    quick: bool = False,
    policy_dir: str | Path | None = None,
    baseline_dir: str | Path | None = None,
    out_dir: str | Path | None = None,
    progress: bool = True,
    simulator: Any = None,
    force: bool = False,
    second_policy_dir: str | Path | None = None,
) -> CompareResult:
    """Run the comparison study end to end and write the report.

    :param settings: :class:`CompareSettings`, or a compare TOML path (None: the default
        ``studies/compare.toml``).
    :param quick: apply the ``[quick]`` section (REDUCED; labelled so in every output).
    :param policy_dir: a trained policy (run directory or model ``.safetensors``); None
        trains one in ``OUT/policy`` (reused there on a rerun once selected).
    :param baseline_dir: a ``tethernet baseline`` report directory; None runs the baseline
        study into ``OUT/baseline`` (reused there on a rerun).
    :param out_dir: report directory (default ``./report``, or ``./report-quick`` when
        REDUCED); holds ``runs.sqlite``, ``summary.json``, ``report.html``, ``report.md`` and
        ``figures/``.
    :param progress: progress messages and bars.
    :param simulator: stand-in simulator for every run (tests: a synthetic model); default the
        MuJoCo physics.  Its runs are stored under its own simulator id.
    :param force: write into ``out_dir`` even when it is a non-empty folder that is not a
        previous ``tethernet report`` output.
    :param second_policy_dir: a second trained policy (e.g. the other objective's), run on the
        same runs as every rule, with state-blind controls of its own, and compared with the
        fixed and scenario-aware rules, its controls and the first policy.
    :return: :class:`CompareResult`.
    :raises ReportInputError: on bad input, before any long work starts.
    """
    from reliability import ResultStore
    from reliability.estimate import scenario_source
    from studies import report as compare_report

    t_start = time.perf_counter()
    settings = _resolved_settings(settings, quick)
    out = (
        Path(out_dir)
        if out_dir is not None
        else Path("report-quick" if settings.reduced else "report")
    )
    label = "REDUCED " if settings.reduced else ""
    say = progress_printer(progress, prefix=f"{label}report: ", stderr=True)

    plan = inputs.prepare(
        settings,
        None if policy_dir is None else Path(policy_dir),
        None if baseline_dir is None else Path(baseline_dir),
        out,
        force=force,
        second_policy_dir=None if second_policy_dir is None else Path(second_policy_dir),
    )
    # the settings file's [[rules]], built now: a bad one is refused before any long work
    extra = {entry["key"]: settings_rule(entry) for entry in settings.rules}
    for rule in extra.values():
        if rule.kind == "policy":  # trained on the capture model every rule is judged on
            inputs._check_policy_rule(rule.closing, plan.config, Path(rule.parameters["path"]))
        try:
            rule_kind(rule.kind).check_model(rule.closing, plan.config)
        except ValueError as err:
            raise ReportInputError(f"[[rules]] {rule.key}: {err}") from None
    wall: dict[str, float] = {}
    with settings.runner.make_runner() as runner:
        # every input and the runner are good: only now may --force remove anything
        inputs.claim_output(plan)
        store = ResultStore(out / "runs.sqlite")
        try:
            inputs.open_studies(store, plan, simulator, scenario_source)
            t0 = time.perf_counter()
            summary_b = plan.baseline_summary
            if summary_b is None:
                summary_b = phases.produce_baseline(plan, store, simulator, progress, say)
            wall["baseline_s"] = time.perf_counter() - t0
            t0 = time.perf_counter()
            policy, policy_info = _policy(plan, runner, store, progress, say)
            wall["policy_s"] = time.perf_counter() - t0

            fixed = float(summary_b["best_close_time_s"])
            rules, sa_note = _rules(plan, policy, fixed, say)
            rules.update(extra)
            t0 = time.perf_counter()
            evaluate = functools.partial(
                _evaluate,
                plan,
                runner=runner,
                store=store,
                simulator=simulator,
                progress=progress,
                say=say,
            )
            estimates = evaluate(rules)
            alt_key = other_policy_key(settings.policy_actions)
            extra, control_info, second_info = _evaluate_policy_extras(
                plan, rules, estimates, evaluate, say
            )
            rules = {**rules, **extra}
            wall["evaluation_s"] = time.perf_counter() - t0
            t0 = time.perf_counter()
            sens = phases.sensitivity(plan, policy.closing, runner, simulator, progress)
            wall["sensitivity_s"] = time.perf_counter() - t0
        finally:
            store.close()

    pairs, comparisons, holm, cells, dependence = _analysed(plan, rules, estimates, alt_key)
    t0 = time.perf_counter()
    render_info = _rendered(plan, policy.closing, simulator, out / "figures")
    wall["render_s"] = time.perf_counter() - t0
    progress_csv = phases.find_progress_csv(plan.policy_path)
    training = phases.read_progress(progress_csv) if progress_csv is not None else None
    wall["total_s"] = time.perf_counter() - t_start

    summary = _summary(
        settings=settings,
        plan=plan,
        rules=rules,
        fixed=fixed,
        sa_note=sa_note,
        estimates=estimates,
        comparisons=comparisons,
        holm=holm,
        control_info=control_info,
        dependence=dependence,
        cells=cells,
        summary_b=summary_b,
        policy_info=policy_info,
        second_info=second_info,
        progress_csv=progress_csv,
        sens=sens,
        render_info=render_info,
        simulator=simulator,
        wall=wall,
    )
    summary = json_ready(summary)
    write_text(out / "summary.json", dumps(summary, indent=2) + "\n")
    result = CompareResult(
        out_dir=out,
        summary=summary,
        estimates=estimates,
        comparisons=comparisons,
        regions=cells,
        rules=rules,
        pairs={p.name: p for p in pairs},
        reduced=settings.reduced,
        wall_time_s=wall,
        holm=holm,
        dependence=dependence,
        seeds=plan.seeds,
    )
    compare_report.write_report(result, training=training, config=plan.config)
    say(f"report written to {out / 'report.html'} ({wall['total_s']:.0f} s)")
    return result


def _policy(
    plan: Plan, runner: Any, store: Any, progress: bool, say: Callable[[str], None]
) -> tuple[Rule, dict[str, Any]]:
    """The policy given, or trained and selected now, and its summary entry."""
    if plan.policy_rule is None:
        rule, info = phases.produce_policy(plan, runner, store, progress, say)
    else:
        rule, info = plan.policy_rule, {"produced": False}
    info.update(phases.policy_info(plan.policy_path))
    return policy_rule(rule, plan.policy_path, plan.settings.policy_actions), info


def _analysed(
    plan: Plan, rules: Mapping[str, Rule], estimates: dict[str, dict[str, Any]], alt_key: str
) -> tuple[tuple[RulePair, ...], dict[str, dict[str, Any]], Any, Any, Any]:
    """The report's pairs of rules, their paired comparisons in every section (where both
    rules ran), their Holm adjustment, the DoE regions of the main rules and the close-time
    dependence on the scenario."""
    from reliability import compare

    settings = plan.settings
    pairs = family(rules, settings.policy_actions, [r["key"] for r in settings.rules])
    comparisons: dict[str, dict[str, Any]] = {}
    for section, ests in estimates.items():
        comparisons[section] = {
            p.name: compare(
                ests[p.a.key], ests[p.b.key], n_bootstrap=settings.n_bootstrap, seed=settings.seed
            )
            for p in pairs
            if p.a.key in ests and p.b.key in ests
        }
    main = {k: r for k, r in rules.items() if k in RULE_KEYS}
    main_doe = {k: e for k, e in estimates["doe"].items() if k in main}
    cells = regions(
        main_doe, settings, plan.config.cqi.threshold, family(main, settings.policy_actions)
    )
    dependence = state_dependence(
        estimates["doe"], (POLICY, alt_key, SECOND_POLICY, SCENARIO_AWARE, "random_close")
    )
    return pairs, comparisons, holm_family(comparisons), cells, dependence


def _rendered(plan: Plan, policy_rule: Any, simulator: Any, fig_dir: Path) -> dict[str, Any]:
    """The frame strip of one capture; a failed rendering must not lose the study's results."""
    fig_dir.mkdir(exist_ok=True)
    try:
        return phases.render(plan, policy_rule, simulator, fig_dir)
    except Exception as err:
        return {"skipped": f"rendering failed: {type(err).__name__}: {err}"}


def _resolved_settings(
    settings: CompareSettings | str | Path | None, quick: bool
) -> CompareSettings:
    """``settings`` as :class:`CompareSettings`, with ``[quick]`` applied when asked."""
    if settings is None or isinstance(settings, str | Path):
        return load_settings(settings, quick=quick)
    if not isinstance(settings, CompareSettings):
        raise TypeError(f"settings must be CompareSettings or a path, got {type(settings)}")
    if quick and not settings.reduced:
        return apply_quick(settings)
    return settings


def _evaluate_policy_extras(
    plan: Plan,
    rules: Mapping[str, Rule],
    estimates: dict[str, dict[str, Any]],
    evaluate: Callable[..., dict[str, dict[str, Any]]],
    say: Callable[[str], None],
) -> tuple[dict[str, Rule], dict[str, Any], dict[str, Any] | None]:
    """The policy's other action mode on the same runs of both sections, then its two
    state-blind controls (from its DoE close times) on the same DoE runs, and a second
    policy's controls; their estimates are merged into ``estimates``.  Returns the extra
    rules, the controls' description and the second policy's summary entry (None without
    one)."""
    alt = controls.other_mode_rule(plan, plan.policy_path)
    more = {alt.key: alt}
    _merge(estimates, evaluate(more))
    control, control_info = _evaluate_controls(rules[POLICY], estimates, evaluate, say)
    second: dict[str, Rule] = {}
    second_info = None
    if plan.second_policy_path is not None:
        second, info = _evaluate_controls(rules[SECOND_POLICY], estimates, evaluate, say)
        second_info = {**phases.policy_info(plan.second_policy_path), "controls": info}
    return {**more, **control, **second}, control_info, second_info


def _evaluate_controls(
    policy: Rule,
    estimates: dict[str, dict[str, Any]],
    evaluate: Callable[..., dict[str, dict[str, Any]]],
    say: Callable[[str], None],
) -> tuple[dict[str, Rule], dict[str, Any]]:
    """The two state-blind controls of ``policy`` (from its DoE close times) on the same DoE
    runs, merged into ``estimates``.  Returns the rules and their description."""
    control, info = controls.control_rules(policy, estimates["doe"][policy.key])
    if "skipped" in info:
        say(f"state-blind controls of {policy.label}: {info['skipped']}")
    _merge(estimates, evaluate(control, sections=("doe",)))
    return control, info


def _summary(
    *,
    settings: CompareSettings,
    plan: Plan,
    rules: Mapping[str, Rule],
    fixed: float,
    sa_note: str,
    estimates: Mapping[str, Mapping[str, SuccessEstimate]],
    comparisons: Mapping[str, Mapping[str, Comparison]],
    holm: Mapping[str, Mapping[str, float]],
    control_info: dict[str, Any],
    dependence: Mapping[str, DependenceRow],
    cells: list[RegionCell],
    summary_b: dict[str, Any],
    policy_info: dict[str, Any],
    second_info: dict[str, Any] | None,
    progress_csv: Path | None,
    sens: dict[str, Any],
    render_info: dict[str, Any],
    simulator: Any,
    wall: dict[str, float],
) -> dict[str, Any]:
    """The content of ``summary.json`` (before :func:`json_ready`)."""
    return {
        "reduced": settings.reduced,
        "note": (
            "REDUCED settings (--quick or a small net): few runs and a short training; "
            "not comparable with the seed's figures"
            if settings.reduced
            else "full settings"
        ),
        "rules": {
            key: _rule_entry(rule, key in {r["key"] for r in settings.rules})
            for key, rule in rules.items()
        },
        "scenario_aware_note": sa_note or None,
        "scenario": plan.scenario.to_dict(),
        "capture_config": describe_config(plan.config),
        "sections": {
            section: {
                "n": settings.scenario_n if section == "scenario" else settings.doe_n,
                "seed": settings.seed,
                "estimates": {k: estimate_dict(e) for k, e in ests.items()},
                "comparisons": {
                    k: {**c.to_dict(), "mcnemar_pvalue_holm": holm[section][k]}
                    for k, c in comparisons[section].items()
                },
            }
            for section, ests in estimates.items()
        },
        "holm": {
            "n_comparisons": sum(len(v) for v in holm.values()),
            "method": "Holm (1979) step-down adjustment of the exact McNemar p-values across "
            "every paired comparison of sections (a) and (b)",
        },
        "controls": control_info,
        "state_dependence": {k: row.to_dict() for k, row in dependence.items()},
        "conventions": conventions(estimates),
        "regions": {
            "distance_edges_m": region_edges(settings.distance_bins, settings.omega_bins)[0],
            "omega_edges_rad_s": region_edges(settings.distance_bins, settings.omega_bins)[1],
            "cells": [c.to_dict() for c in cells],
        },
        "seed_reference": {
            "policy": {
                "p_success": SEED_POLICY_P_SUCCESS,
                "mean_cqi": SEED_POLICY_MEAN_CQI,
                "where": "over the DoE, N = 100",
            },
            "fixed": {
                "p_success": SEED_FIXED_P_SUCCESS,
                "mean_cqi": SEED_FIXED_MEAN_CQI,
                "where": "on its own scenario, N = 100",
            },
        },
        "baseline": {
            "dir": str(plan.baseline_dir),
            "given": plan.baseline_given,
            "best_close_time_s": fixed,
            "reduced": bool(summary_b.get("reduced")),
            "runs": summary_b.get("runs"),
            "settings": summary_b.get("settings"),
        },
        "policy": policy_info,
        "second_policy": second_info,
        "seeds": None
        if plan.seeds is None
        else {**plan.seeds.to_dict(), "chosen_seed": plan.chosen_seed},
        "training_log": None if progress_csv is None else str(progress_csv),
        "sensitivity": sens,
        "render": render_info,
        "provenance": {
            "settings": settings.to_dict(),
            "config_file": settings.source,
            "config_text": read_text(settings.source),
            "baseline_settings": json_ready(plan.baseline_settings.to_dict()),
            "policy_config": None if plan.policy_config is None else plan.policy_config.to_dict(),
            "seeds": {
                "comparison": settings.seed,
                "baseline_search": plan.baseline_settings.seed,
                "policy_selection": settings.select_seed,
                "sensitivity": settings.sensitivity_seed,
            },
            "runs_per_rule": {"scenario": settings.scenario_n, "doe": settings.doe_n},
            "simulator": "capture.sim.simulate (MuJoCo)"
            if simulator is None
            else str(getattr(simulator, "simulator_id", repr(simulator))),
            "packages": package_versions(),
            "python": sys.version.split()[0],
            "platform": platform.platform(),
            "cpu_count": os.cpu_count(),
            "git": git_state(),
            "command": " ".join(sys.argv) if sys.argv else None,
            "created": time.strftime("%Y-%m-%d %H:%M:%S %z"),
        },
        "wall_time_s": wall,
    }


def _rules(
    plan: Plan, policy: Rule, fixed: float, say: Callable[[str], None]
) -> tuple[dict[str, Rule], str]:
    """The closing rules to compare, by key (the scenario-aware one when the baseline has
    it), and a note when the scenario-aware rule is missing."""
    rules: dict[str, Rule] = {POLICY: policy, FIXED: fixed_rule(fixed)}
    if plan.second_policy_rule is not None:
        assert plan.second_policy_path is not None
        rules[SECOND_POLICY] = policy_rule(
            plan.second_policy_rule,
            plan.second_policy_path,
            plan.settings.policy_actions,
            key=SECOND_POLICY,
        )
    sa_path = plan.baseline_dir / "scenario_aware.json"
    sa_note = ""
    if sa_path.is_file():
        rules[SCENARIO_AWARE] = scenario_aware_rule(inputs._load_scenario_aware(sa_path), sa_path)
    else:
        sa_note = f"not evaluated: baseline report {plan.baseline_dir} has no scenario_aware.json"
        say(f"scenario-aware close time {sa_note}")
    return rules, sa_note


def settings_rule(entry: Mapping[str, Any]) -> Rule:
    """The :class:`~reliability.rules.Rule` of one checked ``[[rules]]`` entry of the settings
    (:attr:`CompareSettings.rules`), built by its registered kind.

    :raises ReportInputError: when its kind cannot build it (e.g. a file it names is bad).
    """
    try:
        return make_rule(
            entry["kind"], entry["parameters"], key=entry["key"], label=entry.get("label")
        )
    except (OSError, ValueError) as err:
        raise ReportInputError(f"[[rules]] {entry['key']}: {err}") from None


def _rule_entry(rule: Rule, from_settings: bool) -> dict[str, Any]:
    """A rule's entry in ``summary.json``: label, stored-run id and, for the fixed time and the
    first policy's median control, the close time (the second policy's median control has
    none: the published summaries keep their keys); a rule of the settings' ``[[rules]]``
    also has its kind and parameters."""
    entry: dict[str, Any] = {"label": rule.label, "rule_id": rule.rule_id}
    if rule.key in (FIXED, "median_close"):
        entry["close_time_s"] = rule.parameters["close_time_s"]
    if from_settings:
        entry.update(kind=rule.kind, parameters=dict(rule.parameters))
    return entry


def _merge(into: dict[str, dict[str, Any]], more: Mapping[str, Mapping[str, Any]]) -> None:
    for section, ests in more.items():
        into.setdefault(section, {}).update(ests)


def _evaluate(
    plan: Plan,
    rules: Mapping[str, Rule],
    runner: Any,
    store: Any,
    simulator: Any,
    progress: bool,
    say: Callable[[str], None],
    sections: tuple[str, ...] = ("scenario", "doe"),
) -> dict[str, dict[str, Any]]:
    """section -> rule key -> SuccessEstimate: every rule on the same runs of each section
    (the sections are run sets of :func:`reliability.evaluation.evaluate`)."""
    from capture.scenario import DoESampler
    from reliability import MonteCarlo
    from reliability.evaluation import RunSet, evaluate

    settings = plan.settings
    run_sets = [
        rs
        for rs in (
            RunSet("scenario", STUDY_SCENARIO, plan.scenario, settings.scenario_n, settings.seed),
            RunSet("doe", STUDY_DOE, DoESampler(), settings.doe_n, settings.seed),
        )
        if rs.name in sections
    ]
    if not rules:
        return {}
    mc = MonteCarlo(config=plan.config, runner=runner, store=store, simulator=simulator)
    done = evaluate(
        list(rules.values()),
        run_sets,
        mc=mc,
        n_bootstrap=settings.n_bootstrap,
        progress=progress,
        say=say,
    )
    return {name: dict(ests) for name, ests in done.estimates.items()}
