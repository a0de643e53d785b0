"""The comparison study end to end: :func:`run`."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING

from reliability.estimate import SuccessEstimate
from reliability.rules import Rule, rule_kind
from studies.compare import controls, inputs, phases
from studies.compare.analysis import (
    conventions,
    holm_family,
    region_edges,
    regions,
    state_dependence,
)
from studies.compare.jsontypes import as_str
from studies.compare.plan import Plan, StudyRun
from studies.compare.provenance import collect, describe_config
from studies.compare.records import (
    FIXED,
    POLICY,
    RULE_KEYS,
    SCENARIO_AWARE,
    SECOND_POLICY,
    STUDY_DOE,
    STUDY_SCENARIO,
    DependenceRow,
    RegionCell,
    ReportInputError,
    family,
    fixed_rule,
    other_policy_key,
    policy_rule,
    scenario_aware_rule,
)
from studies.compare.result import (
    BaselineInfo,
    CloseTimeStats,
    CompareResult,
    ControlsInfo,
    PairedTest,
    PolicyInfo,
    RenderInfo,
    SectionResult,
)
from studies.compare.settings import CompareSettings, apply_quick, load_settings, settings_rule
from studies.outputs import dumps, progress_printer, write_text

if TYPE_CHECKING:
    from reliability.runners import Simulator

__all__ = ["run", "settings_rule"]

#: section -> rule key -> estimate, as the evaluation fills it in
Estimates = dict[str, dict[str, SuccessEstimate]]


def run(
    settings: CompareSettings | str | Path | None = None,
    *,
    quick: bool = False,
    policy_dir: str | Path | None = None,
    baseline_dir: str | Path | None = None,
    out_dir: str | Path | None = None,
    progress: bool = True,
    simulator: Simulator | None = None,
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
    :return: :class:`~studies.compare.result.CompareResult`; ``OUT/summary.json`` is its
        :meth:`~studies.compare.result.CompareResult.to_json`.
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
    extra = _settings_rules(plan)
    wall: dict[str, float] = {}
    with settings.runner.make_runner() as runner:
        # every input and the runner are good: only now may --force remove anything
        inputs.claim_output(plan)
        store = ResultStore(out / "runs.sqlite")
        try:
            inputs.open_studies(store, plan, simulator, scenario_source)
            study = StudyRun(plan, runner, store, simulator, progress, say)
            t0 = time.perf_counter()
            baseline = plan.baseline_summary or phases.produce_baseline(study)
            wall["baseline_s"] = time.perf_counter() - t0
            t0 = time.perf_counter()
            policy, policy_info, plan = _policy(study)
            study = dataclasses.replace(study, plan=plan)
            wall["policy_s"] = time.perf_counter() - t0

            rules, sa_note = _rules(plan, policy, baseline.best_close_time_s, say)
            rules.update(extra)
            t0 = time.perf_counter()
            estimates = _evaluate(study, rules)
            more, control_info, second_info = _evaluate_policy_extras(study, rules, estimates)
            rules = {**rules, **more}
            wall["evaluation_s"] = time.perf_counter() - t0
            t0 = time.perf_counter()
            sens = phases.sensitivity(study, policy.closing)
            wall["sensitivity_s"] = time.perf_counter() - t0
        finally:
            store.close()

    sections, cells, dependence = _analysed(plan, rules, estimates)
    d_edges, w_edges = region_edges(settings.distance_bins, settings.omega_bins)
    t0 = time.perf_counter()
    render_info = _rendered(plan, policy, simulator, out / "figures")
    wall["render_s"] = time.perf_counter() - t0
    progress_csv = phases.find_progress_csv(plan.policy_path)
    training = phases.read_progress(progress_csv) if progress_csv is not None else None
    wall["total_s"] = time.perf_counter() - t_start

    result = CompareResult(
        out_dir=out,
        reduced=settings.reduced,
        rules=rules,
        settings_rules=tuple(extra),
        scenario_aware_note=sa_note,
        scenario=plan.scenario,
        capture_model=describe_config(plan.config),
        sections=sections,
        controls=control_info,
        dependence=dependence,
        conventions=conventions(estimates),
        region_edges=(tuple(d_edges), tuple(w_edges)),
        regions=tuple(cells),
        baseline=BaselineInfo(str(plan.baseline_dir), plan.baseline_given, baseline),
        policy=policy_info,
        second_policy=second_info,
        seeds=plan.seeds,
        chosen_seed=plan.chosen_seed,
        training_log=None if progress_csv is None else str(progress_csv),
        sensitivity=sens,
        render=render_info,
        provenance=collect(plan, simulator),
        wall_time_s=wall,
    )
    write_text(out / "summary.json", dumps(result.to_json(), indent=2) + "\n")
    compare_report.write_report(result, training=training, config=plan.config)
    say(f"report written to {out / 'report.html'} ({wall['total_s']:.0f} s)")
    return result


def _settings_rules(plan: Plan) -> dict[str, Rule]:
    """The rules of the settings file's ``[[rules]]``, built and checked against the capture
    model every rule is judged on (a policy's: trained on it)."""
    extra = {as_str(e["key"], "[[rules]] key"): settings_rule(e) for e in plan.settings.rules}
    for rule in extra.values():
        if rule.kind == "policy":  # trained on the capture model every rule is judged on
            path = Path(str(rule.parameters["path"]))
            inputs._check_policy_rule(rule.closing, plan.config, path)
        try:
            rule_kind(rule.kind).check_model(rule.closing, plan.config)
        except ValueError as err:
            raise ReportInputError(f"[[rules]] {rule.key}: {err}") from None
    return extra


def _policy(study: StudyRun) -> tuple[Rule, PolicyInfo, Plan]:
    """The policy given, or trained and selected now (the plan then says where), and what
    the report says of it."""
    plan = study.plan
    if plan.policy_rule is None:
        produced = phases.produce_policy(study)
        plan, closing = produced.plan, produced.rule
        info = phases.policy_info(plan.policy_path, produced)
    else:
        closing = plan.policy_rule
        info = phases.policy_info(plan.policy_path)
    return policy_rule(closing, plan.policy_path, plan.settings.policy_actions), info, plan


def _analysed(
    plan: Plan, rules: Mapping[str, Rule], estimates: Estimates
) -> tuple[dict[str, SectionResult], list[RegionCell], dict[str, DependenceRow]]:
    """Each section with the paired comparisons of the report's pairs of rules (where both
    rules ran) and their Holm adjustment, the DoE regions of the main rules and the
    close-time dependence on the scenario."""
    from reliability import compare

    settings = plan.settings
    extra = [as_str(r["key"], "[[rules]] key") for r in settings.rules]
    pairs = {p.name: p for p in family(rules, settings.policy_actions, extra)}
    comparisons = {
        section: {
            name: compare(
                ests[p.a.key], ests[p.b.key], n_bootstrap=settings.n_bootstrap, seed=settings.seed
            )
            for name, p in pairs.items()
            if p.a.key in ests and p.b.key in ests
        }
        for section, ests in estimates.items()
    }
    holm = holm_family(comparisons)
    sections = {
        section: SectionResult(
            name=section,
            n=settings.scenario_n if section == "scenario" else settings.doe_n,
            seed=settings.seed,
            estimates=ests,
            close_times={k: CloseTimeStats.of(e) for k, e in ests.items()},
            tests={
                name: PairedTest(pairs[name], c, holm[section][name])
                for name, c in comparisons[section].items()
            },
        )
        for section, ests in estimates.items()
    }
    main = {k: r for k, r in rules.items() if k in RULE_KEYS}
    main_doe = {k: e for k, e in estimates["doe"].items() if k in main}
    cells = regions(
        main_doe, settings, plan.config.cqi.threshold, family(main, settings.policy_actions)
    )
    alt_key = other_policy_key(settings.policy_actions)
    dependence = state_dependence(
        estimates["doe"], (POLICY, alt_key, SECOND_POLICY, SCENARIO_AWARE, "random_close")
    )
    return sections, cells, dependence


def _rendered(plan: Plan, policy: Rule, simulator: Simulator | None, fig_dir: Path) -> RenderInfo:
    """The frame strip of one capture; a failed rendering must not lose the study's results."""
    fig_dir.mkdir(exist_ok=True)
    try:
        return phases.render(plan, policy.closing, simulator, fig_dir)
    except Exception as err:
        return RenderInfo(skipped=f"rendering failed: {type(err).__name__}: {err}")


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
    study: StudyRun, rules: Mapping[str, Rule], estimates: Estimates
) -> tuple[dict[str, Rule], ControlsInfo, PolicyInfo | None]:
    """The policy's other action mode on the same runs of both sections, then its two
    state-blind controls (from its DoE close times) on the same DoE runs, and a second
    policy's controls; their estimates are merged into ``estimates``.  Returns the extra
    rules, the controls' description and the second policy's (None without one)."""
    plan = study.plan
    alt = controls.other_mode_rule(plan, plan.policy_path)
    more = {alt.key: alt}
    _merge(estimates, _evaluate(study, more))
    control, control_info = _evaluate_controls(study, rules[POLICY], estimates)
    second: dict[str, Rule] = {}
    second_info = None
    if plan.second_policy_path is not None:
        second, info = _evaluate_controls(study, rules[SECOND_POLICY], estimates)
        given = phases.policy_info(plan.second_policy_path)
        second_info = dataclasses.replace(given, produced=None, controls=info)
    return {**more, **control, **second}, control_info, second_info


def _evaluate_controls(
    study: StudyRun, policy: Rule, estimates: Estimates
) -> tuple[dict[str, Rule], ControlsInfo]:
    """The two state-blind controls of ``policy`` (from its DoE close times) on the same DoE
    runs, merged into ``estimates``.  Returns the rules and their description."""
    control, info = controls.control_rules(policy, estimates["doe"][policy.key])
    if info.skipped:
        study.say(f"state-blind controls of {policy.label}: {info.skipped}")
    _merge(estimates, _evaluate(study, control, sections=("doe",)))
    return control, info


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


def _merge(into: Estimates, more: Mapping[str, Mapping[str, SuccessEstimate]]) -> None:
    for section, ests in more.items():
        into.setdefault(section, {}).update(ests)


def _evaluate(
    study: StudyRun, rules: Mapping[str, Rule], sections: tuple[str, ...] = ("scenario", "doe")
) -> Estimates:
    """section -> rule key -> SuccessEstimate: every rule on the same runs of each section
    (the sections are run sets of :func:`reliability.evaluation.evaluate`)."""
    from capture.scenario import DoESampler
    from reliability import MonteCarlo
    from reliability.evaluation import RunSet, evaluate

    plan = study.plan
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
    mc = MonteCarlo(
        config=plan.config, runner=study.runner, store=study.store, simulator=study.simulator
    )
    done = evaluate(
        list(rules.values()),
        run_sets,
        mc=mc,
        n_bootstrap=settings.n_bootstrap,
        progress=study.progress,
        say=study.say,
    )
    return {name: dict(ests) for name, ests in done.estimates.items()}
