"""Several closing rules estimated on the same runs, one counterfactual flight a run.

:func:`estimate_rules` is :func:`reliability.estimate` for a list of closing rules that share
their runs (common random numbers: run ``i`` of every rule is ``(seed, i)``).  Before the net
closes, a run's physics does not depend on the rule, so each run is flown once
(:class:`capture.flights.FlightRecord`) and branched at each distinct instant the rules close
(:func:`capture.flights.evaluate_rules`): every rule's outcome is bit-identical (but for
timings) to :func:`reliability.estimate` of that rule alone, so the runs are stored under the
same study and rule ids, and either function resumes the other's runs.  What it saves is the
shared flight: about 0.6 of the direct cost for the full reference's nine rules
(``benchmarks/bench_flights.py``), more for rules that close at the same instants (two
checkpoints of a policy often do).

A custom simulator (a synthetic model: :mod:`reliability.synthetic`) has no flight to share:
each rule is then estimated by :func:`reliability.estimate`, with the same results.

Example::

    from capture import DoESampler
    from reliability import MonteCarlo
    from reliability.rule_flights import estimate_rules

    a, b = estimate_rules([22.0, 24.15], DoESampler(), n=100, seed=7,
                          mc=MonteCarlo(store="runs.sqlite"))
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from capture.config import CaptureConfig
from capture.flights import FlightRecord, evaluate_rules
from capture.records import CaptureOutcome, ClosingRule
from capture.scenario import DoESampler, Scenario
from capture.sim import simulate as capture_simulate
from capture.uncertainty import UncertaintyModel
from capture.validation import MAX_RUNS, check_int
from reliability._progress import progress_bar
from reliability.context import MonteCarlo, monte_carlo_or_default
from reliability.estimate import (
    SuccessEstimate,
    _check_level,
    _check_rule,
    _normalise,
    estimate,
    rule_id_for,
    study_arguments,
)
from reliability.rules import Rule

__all__ = ["FlightTask", "estimate_rules", "fly_rules"]


@dataclass(frozen=True)
class FlightTask:
    """One run flown once for several closing rules (what a runner's worker receives)."""

    scenario: Scenario
    rules: tuple[ClosingRule, ...]
    seed: int
    sample_index: int
    config: CaptureConfig
    uncertainty: UncertaintyModel


def fly_rules(task: FlightTask) -> list[CaptureOutcome]:
    """Every rule's outcome on the task's run, in rule order, from one flight."""
    flight = FlightRecord(
        task.scenario,
        task.seed,
        task.sample_index,
        config=task.config,
        uncertainty=task.uncertainty,
    )
    return evaluate_rules(flight, task.rules)


def checked_rules(
    given: Sequence[ClosingRule | Rule],
    config: CaptureConfig,
    *,
    rule_ids: Sequence[str | None] | None = None,
    required: bool = True,
) -> tuple[list[ClosingRule], list[str]]:
    """The runnable rules and the ids their outcomes are stored under, each checked against
    ``config`` as :func:`reliability.estimate` checks a rule: a
    :class:`~reliability.rules.Rule` gives its closing rule and its id, anything else its own
    id (or the one given in ``rule_ids``).

    :param required: an id is needed (a store will key the outcomes by it).
    :raises ValueError: on a bad rule, ``rule_ids`` of another length, or ids that repeat.
    """
    ids = list(rule_ids) if rule_ids is not None else [None] * len(given)
    if len(ids) != len(given):
        raise ValueError(f"rule_ids has {len(ids)} entries for {len(given)} closing rules")
    ids = [
        r.rule_id if isinstance(r, Rule) and rid is None else rid
        for r, rid in zip(given, ids, strict=True)
    ]
    rules = [r.closing if isinstance(r, Rule) else r for r in given]
    for rule in rules:
        _check_rule(rule, config)
    rids = [rule_id_for(rule, rid, required=required) for rule, rid in zip(rules, ids, strict=True)]
    repeated = sorted({r for r in rids if rids.count(r) > 1})
    if repeated:
        raise ValueError(f"closing rules share the id {repeated[0]!r}: give each its own")
    return rules, [str(r) for r in rids]


def estimate_rules(
    closing_rules: Sequence[ClosingRule | Rule],
    scenarios: Scenario | DoESampler,
    n: int,
    seed: int = 0,
    *,
    mc: MonteCarlo | None = None,
    rule_ids: Sequence[str | None] | None = None,
    n_bootstrap: int = 2000,
    confidence_level: float = 0.95,
    progress: bool = False,
) -> list[SuccessEstimate]:
    """P[success] of each closing rule over runs ``0 .. n-1`` of ``seed``, the runs shared.

    The arguments are :func:`reliability.estimate`'s (a fixed budget only: no sequential
    stopping), for a list of rules.  With a store, each rule's stored runs are loaded and a
    run is flown only for the rules that lack it; a flight's outcomes are stored as soon as
    the runner returns it (one runner call per ``n_workers`` flights), so a killed estimate
    loses at most the flights in progress.

    :param closing_rules: close times (s), callables, episodic rules (a policy, a state-blind
        control), None or :class:`~reliability.rules.Rule` s, at least one; their ids must
        differ.
    :param rule_ids: each rule's id, or None for the rule's own (as :func:`estimate`).
    :return: one :class:`~reliability.estimate.SuccessEstimate` per rule, in rule order.
    :raises ValueError: on no rules, ids that repeat, or a rule :func:`estimate` refuses.
    """
    mc = monte_carlo_or_default(mc)
    given = list(closing_rules)
    if not given:
        raise ValueError("closing_rules is empty: give at least one closing rule")
    n = check_int("n", n, minimum=1, maximum=MAX_RUNS)
    seed = check_int("seed", seed, minimum=0)
    confidence_level = _check_level(confidence_level)
    rules, rids = checked_rules(
        given, mc.capture_config, rule_ids=rule_ids, required=mc.store is not None
    )
    if mc.sim is not capture_simulate:
        return [
            estimate(
                rule,
                scenarios,
                n,
                seed,
                mc=mc,
                rule_id=rid,
                n_bootstrap=n_bootstrap,
                confidence_level=confidence_level,
                progress=progress,
            )
            for rule, rid in zip(rules, rids, strict=True)
        ]
    results = _run_flights(rules, rids, scenarios, n, seed, mc, progress)
    return [
        SuccessEstimate.from_outcomes(
            [results[rid][i] for i in range(n)],
            rid,
            confidence_level=confidence_level,
            cqi_threshold=mc.capture_config.cqi.threshold,
            n_bootstrap=n_bootstrap,
            bootstrap_seed=seed,
            stop_reason="fixed budget",
        )
        for rid in rids
    ]


def _run_flights(
    rules: list[ClosingRule],
    rids: list[str],
    scenarios: Scenario | DoESampler,
    n: int,
    seed: int,
    mc: MonteCarlo,
    progress: bool,
) -> dict[str, dict[int, dict[str, Any]]]:
    """Each rule's outcome records by sample index: stored ones loaded, the rest flown."""
    config, uncertainty = mc.capture_config, mc.noise
    results: dict[str, dict[int, dict[str, Any]]] = {rid: {} for rid in rids}
    with mc.opened() as ctx:
        db = ctx.result_store
        study_id = ""
        if db is not None:
            study_id = db.open_study(**study_arguments(scenarios, seed, mc))
            for rid in rids:
                results[rid] = {int(r["sample_index"]): r for r in db.load(study_id, rid)}
        # Per run, the rules that lack it (flown together, each outcome kept for its rule).
        wanting = {i: [k for k, rid in enumerate(rids) if i not in results[rid]] for i in range(n)}
        todo = [i for i in range(n) if wanting[i]]
        if todo and db is not None:
            db.require_runnable(study_id, f"{len(todo)} runs are missing for some rule")

        def scenario_of(i: int) -> Scenario:
            if isinstance(scenarios, DoESampler):
                return scenarios.scenario_for_run(seed, i)
            return scenarios

        runner = mc.run_with
        save_every = max(1, runner.n_workers)
        with progress_bar(n, f"{len(rules)} rules on shared flights", progress) as bar:
            bar.advance(n - len(todo))
            for start in range(0, len(todo), save_every):
                chunk = todo[start : start + save_every]
                tasks = [
                    FlightTask(
                        scenario_of(i),
                        tuple(rules[k] for k in wanting[i]),
                        seed,
                        i,
                        config,
                        uncertainty,
                    )
                    for i in chunk
                ]
                flown = runner.map(fly_rules, tasks, on_done=bar.advance)
                for i, outcomes in zip(chunk, flown, strict=True):
                    for k, out in zip(wanting[i], outcomes, strict=True):
                        if db is not None:
                            db.add(study_id, rids[k], [out])
                        results[rids[k]][i] = _normalise(out)
    return results
