"""A study as data: closing rules (:class:`~reliability.rules.Rule`) x run sets
(:class:`RunSet`), evaluated into per-rule estimates and one typed outcome table
(:func:`evaluate`, :class:`Evaluation`).

A run set is runs ``0 .. n-1`` of a study seed over a scenario source (one
:class:`~capture.scenario.Scenario`, or a :class:`~capture.scenario.DoESampler`) on a capture
model (its own :class:`~capture.config.CaptureConfig`, or the evaluation's), kept under a
study name in the result store; every rule runs on the same runs of each set (common random
numbers), so any two rules of a set can be compared pairwise.  The comparison study's two
sections are two run sets, a fidelity study's nets one run set each (one scenario, each net's
config); later run sets (counterfactual flights) and rules (learned kinds) are more data, not
more code::

    sets = (RunSet("doe", "compare:doe", DoESampler(), n=100, seed=100),)
    ev = evaluate([make_rule("fixed", {"close_time_s": 24.15})], sets, mc=MonteCarlo(...))
    ev.estimates["doe"]["fixed"].p_hat, ev.table().to_pandas()
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

from capture.config import CaptureConfig
from capture.scenario import DoESampler, Scenario
from reliability.context import MonteCarlo
from reliability.estimate import SuccessEstimate
from reliability.outcomes import OutcomeTable
from reliability.rule_flights import estimate_rules
from reliability.rules import Rule

__all__ = ["Evaluation", "RunSet", "evaluate"]


@dataclass(frozen=True)
class RunSet:
    """Runs ``0 .. n-1`` of ``seed`` over ``scenarios`` on the capture model ``config``, stored
    under the study ``study``.

    :ivar name: its name in the evaluation (e.g. ``"doe"``), unique there.
    :ivar study: the study name of its runs in the result store (e.g. ``"compare:doe"``).
    :ivar scenarios: one scenario for every run, or a DoE sampler (run ``i`` draws its own).
    :ivar n: runs per rule (>= 1).
    :ivar seed: the study seed (>= 0): run ``i`` has the same scenario and noise for every rule.
    :ivar config: the capture model of its runs (None: the evaluation's ``mc.config``); its
        noise is ``config.uncertainty`` unless the evaluation's ``mc.uncertainty`` is given.
        Run sets of different models (a fidelity study's nets) are one evaluation.
    """

    name: str
    study: str
    scenarios: Scenario | DoESampler
    n: int
    seed: int
    config: CaptureConfig | None = None

    def __post_init__(self) -> None:
        for field_name in ("name", "study"):
            value = getattr(self, field_name)
            if not isinstance(value, str) or not value.strip():
                raise ValueError(f"RunSet.{field_name} = {value!r} must be a non-empty string")
        if not isinstance(self.scenarios, Scenario | DoESampler):
            raise ValueError(
                f"RunSet.scenarios must be a Scenario or a DoESampler, got "
                f"{type(self.scenarios).__name__}"
            )
        if self.config is not None and not isinstance(self.config, CaptureConfig):
            raise ValueError(
                f"RunSet.config must be a CaptureConfig or None, got {type(self.config).__name__}"
            )
        for field_name, lo in (("n", 1), ("seed", 0)):
            value = getattr(self, field_name)
            if isinstance(value, bool) or not isinstance(value, int) or value < lo:
                raise ValueError(f"RunSet.{field_name} = {value!r} must be an integer >= {lo}")


@dataclass(frozen=True)
class Evaluation:
    """What :func:`evaluate` produced.

    :ivar rules: rule key -> :class:`~reliability.rules.Rule`, in evaluation order.
    :ivar run_sets: run-set name -> :class:`RunSet`.
    :ivar estimates: run-set name -> rule key -> :class:`~reliability.SuccessEstimate`.
    """

    rules: Mapping[str, Rule]
    run_sets: Mapping[str, RunSet]
    estimates: Mapping[str, Mapping[str, SuccessEstimate]]

    def table(self) -> OutcomeTable:
        """Every run, one row each, with its run set's study name and its rule's key and kind."""
        return OutcomeTable.concat(
            OutcomeTable.from_records(
                est.records,
                rule_id=est.rule_id,
                study=self.run_sets[name].study,
                rule_key=key,
                rule_kind=self.rules[key].kind,
            )
            for name, ests in self.estimates.items()
            for key, est in ests.items()
        )


def evaluate(
    rules: Sequence[Rule],
    run_sets: Sequence[RunSet],
    *,
    mc: MonteCarlo,
    n_bootstrap: int = 2000,
    progress: bool = False,
    say: Callable[[str], None] | None = None,
) -> Evaluation:
    """Every rule on the same runs of every run set, run set by run set: each run is flown once
    for all the rules that lack it (:func:`reliability.rule_flights.estimate_rules`, each
    rule's estimate bit-identical to :func:`reliability.estimate` of it alone), its runs stored
    under the set's study and the rule's id, so a rerun loads them.

    :param rules: the rules, keys unique.
    :param run_sets: the run sets, names unique.
    :param mc: the capture model, runner, store and simulator of every run (its ``study`` is
        replaced by each run set's, its ``config`` by a run set's own where it has one).
    :param n_bootstrap: bootstrap resamples of the CQI intervals.
    :param progress: progress bars.
    :param say: called with one line before each (run set, rule) starts (None: quiet).
    :raises ValueError: on repeated rule keys or run-set names.
    """
    keyed = {r.key: r for r in rules}
    named = {s.name: s for s in run_sets}
    if len(keyed) != len(rules) or len(named) != len(run_sets):
        raise ValueError(
            f"rule keys {[r.key for r in rules]} and run-set names {[s.name for s in run_sets]} "
            "must each be unique"
        )
    estimates: dict[str, dict[str, SuccessEstimate]] = {}
    # Rules that share a stored id (two keys for one close time) are one rule to run.
    distinct: dict[str, Rule] = {}
    for rule in rules:
        distinct.setdefault(rule.rule_id, rule)
    for run_set in run_sets:
        set_mc = mc.replace(study=run_set.study)
        if run_set.config is not None:
            set_mc = set_mc.replace(config=run_set.config)
        if say is not None:
            for rule in distinct.values():
                say(f"{run_set.name}: {rule.label} ({rule.rule_id}), {run_set.n} runs")
        shared = estimate_rules(
            list(distinct.values()),
            run_set.scenarios,
            n=run_set.n,
            seed=run_set.seed,
            mc=set_mc,
            n_bootstrap=n_bootstrap,
            progress=progress,
        )
        by_id = dict(zip(distinct, shared, strict=True))
        estimates[run_set.name] = {rule.key: by_id[rule.rule_id] for rule in rules}
    return Evaluation(keyed, named, estimates)
