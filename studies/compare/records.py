"""Typed records of the comparison study: its rules (:class:`reliability.rules.Rule`, keyed and
labelled), their paired comparisons (:func:`family`), the checked inputs (:class:`Plan`),
a DoE region's result (:class:`RegionCell`) and the study's result (:class:`CompareResult`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from capture.records import ClosingRule
from capture.validation import InputError
from reliability.rules import Rule, RulePair, make_rule
from studies.rules import POLICY_ACTIONS as _POLICY_ACTIONS

if TYPE_CHECKING:
    from reliability.outcomes import OutcomeTable

__all__ = [
    "CONTROL_KEYS",
    "CONTROL_KINDS",
    "FIXED",
    "POLICY",
    "POLICY_ACTIONS",
    "RULE_KEYS",
    "SCENARIO_AWARE",
    "SECOND_CONTROL_KEYS",
    "SECOND_POLICY",
    "STUDY_DOE",
    "STUDY_SCENARIO",
    "CompareResult",
    "DependenceRow",
    "Plan",
    "RegionCell",
    "ReportInputError",
    "control_rules",
    "family",
    "fixed_rule",
    "other_mode",
    "other_policy_key",
    "policy_rule",
    "scenario_aware_rule",
]

#: Keys of the report's main closing rules (:attr:`reliability.rules.Rule.key`), in table
#: order: the policy, the fixed close time, the scenario-aware close time.
POLICY = "policy"
FIXED = "fixed"
SCENARIO_AWARE = "scenario_aware"
RULE_KEYS: tuple[str, ...] = (POLICY, FIXED, SCENARIO_AWARE)

#: The kinds of the state-blind controls of a policy (DoE runs only;
#: :mod:`reliability.controls`), built from the policy's own close times over the DoE: a close
#: time drawn per run from them, and their median as a fixed close time.  A policy's controls
#: are keyed by these kinds (the first policy's) or ``<policy key>_<kind>``.
CONTROL_KINDS: tuple[str, ...] = ("random_close", "median_close")
#: Keys of the first policy's controls (the kinds' names).
CONTROL_KEYS: tuple[str, ...] = CONTROL_KINDS

#: A second trained policy (``tethernet report --second-policy``, e.g. the other objective's),
#: evaluated on the same runs and with state-blind controls of its own (these keys).
SECOND_POLICY = "second_policy"
SECOND_CONTROL_KEYS: tuple[str, ...] = tuple(f"{SECOND_POLICY}_{k}" for k in CONTROL_KINDS)

#: The policy action modes a report accepts (:data:`studies.rules.POLICY_ACTIONS`).
POLICY_ACTIONS: tuple[str, ...] = _POLICY_ACTIONS


def other_mode(actions: str) -> str:
    """The policy's other action mode, shown beside it: ``"deterministic"`` <->
    ``"stochastic"``, and ``"median"`` -> ``"stochastic"`` (the sampled policy whose close
    time it is the median of)."""
    return "deterministic" if actions == "stochastic" else "stochastic"


def other_policy_key(actions: str) -> str:
    """Key of the policy evaluated in its other action mode, e.g. ``policy_stochastic``."""
    return f"{POLICY}_{other_mode(actions)}"


def policy_rule(closing: ClosingRule, path: Path, actions: str, *, key: str = POLICY) -> Rule:
    """The report's policy rule (``key`` ``"policy"``, its other mode
    :func:`other_policy_key`, or :data:`SECOND_POLICY`) around a loaded and checked policy.

    :param closing: the loaded policy (a :class:`policy.rule.PolicyClosingRule`).
    :param path: where it was loaded from.
    :param actions: its action mode (one of :data:`POLICY_ACTIONS`).
    """
    if key == SECOND_POLICY:
        objective = (getattr(closing, "meta", None) or {}).get("env", {}).get("objective", "seed")
        label = f"second PPO policy ({objective} objective, {actions} actions)"
    else:
        label = f"PPO policy ({actions} actions)"
    params = {"path": str(path), "actions": actions}
    return make_rule("policy", params, key=key, label=label, closing=closing)


def fixed_rule(close_time_s: float) -> Rule:
    """The fixed close time (s) the baseline's BO chose (key :data:`FIXED`)."""
    return make_rule("fixed", {"close_time_s": close_time_s}, key=FIXED)


def scenario_aware_rule(closing: ClosingRule, path: Path) -> Rule:
    """The baseline's scenario-aware close time (key :data:`SCENARIO_AWARE`), loaded from
    ``path``."""
    return make_rule("scenario_aware", {"path": str(path)}, key=SCENARIO_AWARE, closing=closing)


def control_rules(policy: Rule, close_times_s: Sequence[Any]) -> tuple[Rule, Rule]:
    """The two state-blind controls of ``policy`` from its DoE close times (None: never
    closed): the random one and the median one, keyed ``random_close`` / ``median_close`` for
    the first policy and ``<key>_random_close`` / ... for another.

    :raises ValueError: when no run closed (no median).
    """
    from reliability.controls import median_close_time

    first = policy.key == POLICY
    prefix = "" if first else f"{policy.key}_"
    median_s = median_close_time(close_times_s)
    random_label = (
        "random state-blind control (the policy's close times, drawn per run)"
        if first
        else "random state-blind control of the second policy"
    )
    median_label = (
        f"median state-blind control (the policy's median close time, {median_s:.2f} s)"
        if first
        else f"median state-blind control of the second policy ({median_s:.2f} s)"
    )
    source = {"from_rule_id": policy.rule_id}
    random_rule = make_rule(
        "random_close",
        {"close_times_s": list(close_times_s), **source},
        key=f"{prefix}random_close",
        label=random_label,
    )
    median_rule = make_rule(
        "median_close",
        {"close_time_s": median_s, **source},
        key=f"{prefix}median_close",
        label=median_label,
    )
    return random_rule, median_rule


def family(
    rules: Mapping[str, Rule], actions: str, extra: Sequence[str] = ()
) -> tuple[RulePair, ...]:
    """Every paired comparison among ``rules`` (key -> :class:`~reliability.rules.Rule`) that
    the report makes, in report order: the policy against the fixed and scenario-aware rules,
    the scenario-aware rule against the fixed one, the policy against each state-blind
    control, the policy's other action mode against the fixed and scenario-aware rules and
    against the policy, a second policy (when given) against the fixed and scenario-aware
    rules and its own controls, and the policy against the second policy; then each rule
    of ``extra`` (the keys of the settings file's ``[[rules]]``) against the fixed close time
    and against the policy.  A pair whose rule is missing from ``rules`` is left out."""
    alt = other_policy_key(actions)
    order = (
        (POLICY, FIXED),
        (POLICY, SCENARIO_AWARE),
        (SCENARIO_AWARE, FIXED),
        *((POLICY, k) for k in CONTROL_KEYS),
        (alt, FIXED),
        (alt, SCENARIO_AWARE),
        (alt, POLICY),
        *((SECOND_POLICY, b) for b in (FIXED, SCENARIO_AWARE, *SECOND_CONTROL_KEYS)),
        (POLICY, SECOND_POLICY),
        *((key, other) for key in extra for other in (FIXED, POLICY)),
    )
    return tuple(RulePair(rules[a], rules[b]) for a, b in order if a in rules and b in rules)


#: Study names of the comparison runs in the result store.
STUDY_SCENARIO = "compare:scenario"
STUDY_DOE = "compare:doe"


class ReportInputError(InputError):
    """Bad input to the report (paths, settings, mismatched policy/baseline); one line."""


@dataclass
class Plan:
    """What the validation found: every input the study needs, checked."""

    settings: Any
    config: Any
    out_dir: Path
    scenario: Any
    baseline_settings: Any
    baseline_dir: Path
    baseline_given: bool
    baseline_summary: dict[str, Any] | None
    policy_path: Path
    policy_given: bool
    policy_rule: Any
    policy_config: Any
    seeds: Any = None
    chosen_seed: int | None = None
    second_policy_path: Path | None = None
    second_policy_rule: Any = None
    #: the checked output folder (:class:`capture.outputs.OutputDir`), claimed (``--force``'s
    #: removals) only once the runner is up too
    output: Any = None


@dataclass
class RegionCell:
    """One DoE region (a distance bin x an ``|angular velocity|`` bin) and its rules' results.

    :ivar distance_m: the bin's (low, high) target distance (m).
    :ivar omega_rad_s: the bin's (low, high) ``|angular velocity|`` (rad/s).
    :ivar n: DoE runs in the cell.
    :ivar estimates: rule key -> :class:`reliability.SuccessEstimate` of the cell's runs.
    :ivar comparisons: comparison name -> :class:`reliability.Comparison`.
    """

    distance_m: list[float]
    omega_rad_s: list[float]
    n: int
    estimates: dict[str, Any] = field(default_factory=dict)
    comparisons: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The cell as written in ``summary.json``."""
        return {
            "distance_m": self.distance_m,
            "omega_rad_s": self.omega_rad_s,
            "n": self.n,
            "estimates": {
                k: {
                    "n": e.n,
                    "k": e.k,
                    "p_hat": e.p_hat,
                    "ci_exact": list(e.ci_exact),
                    "mean_cqi": e.cqi["mean"].value,
                }
                for k, e in self.estimates.items()
            },
            "comparisons": {k: v.to_dict() for k, v in self.comparisons.items()},
        }


@dataclass(frozen=True)
class DependenceRow:
    """One rule's close time against the scenario over the DoE runs.

    :ivar rule: rule key.
    :ivar result: :class:`reliability.dependence.CloseTimeDependence` (None: not computed).
    :ivar note: why not (empty when computed).
    """

    rule: str
    result: Any
    note: str = ""

    def to_dict(self) -> dict[str, Any]:
        """As written in ``summary.json``."""
        if self.result is None:
            return {"skipped": self.note}
        return dict(self.result.to_dict())


@dataclass
class CompareResult:
    """What :func:`run` produced.

    :ivar out_dir: the report directory.
    :ivar summary: the content of ``summary.json``.
    :ivar estimates: section (``"scenario"``, ``"doe"``) -> rule key (``rules``) ->
        :class:`reliability.SuccessEstimate` (the scenario-aware rule only when available).
    :ivar comparisons: section -> comparison name -> :class:`reliability.Comparison`.
    :ivar regions: per DoE region, a :class:`RegionCell`.
    :ivar rules: rule key -> :class:`reliability.rules.Rule` (kind, label, stored-run id,
        parameters), in table order.
    :ivar pairs: comparison name (:attr:`~reliability.rules.RulePair.name`, the key of
        ``comparisons``) -> the :class:`~reliability.rules.RulePair` it compares.
    :ivar reduced: REDUCED settings (``--quick`` or a small preset).
    :ivar wall_time_s: wall time per phase (s).
    :ivar holm: section -> comparison name -> Holm-adjusted McNemar p-value, adjusted across
        every comparison of both sections (the report's family).
    :ivar dependence: rule key -> :class:`DependenceRow` (close time against the scenario).
    :ivar seeds: :class:`policy.seeds.SeedSummary` of a multi-seed policy (None: one seed).
    """

    out_dir: Path
    summary: dict[str, Any]
    estimates: dict[str, dict[str, Any]]
    comparisons: dict[str, dict[str, Any]]
    regions: list[RegionCell]
    rules: dict[str, Rule]
    pairs: dict[str, RulePair]
    reduced: bool
    wall_time_s: dict[str, float]
    holm: dict[str, dict[str, float]] = field(default_factory=dict)
    dependence: dict[str, DependenceRow] = field(default_factory=dict)
    seeds: Any = None

    @property
    def rule_ids(self) -> dict[str, str]:
        """Rule key -> the id its runs are stored under."""
        return {key: rule.rule_id for key, rule in self.rules.items()}

    def outcomes(self) -> OutcomeTable:
        """Every run of the study, one row each (:class:`reliability.outcomes.OutcomeTable`):
        the section's study name (:data:`STUDY_SCENARIO`, :data:`STUDY_DOE`), the rule's key,
        kind and stored id, the run's identity, scenario and outcome."""
        from reliability.outcomes import OutcomeTable

        study = {"scenario": STUDY_SCENARIO, "doe": STUDY_DOE}
        return OutcomeTable.concat(
            OutcomeTable.from_records(
                est.records,
                rule_id=est.rule_id,
                study=study.get(section, section),
                rule_key=key,
                rule_kind=self.rules[key].kind,
            )
            for section, ests in self.estimates.items()
            for key, est in ests.items()
        )

    @property
    def report_html(self) -> Path:
        return self.out_dir / "report.html"

    @property
    def report_md(self) -> Path:
        return self.out_dir / "report.md"

    @property
    def summary_json(self) -> Path:
        return self.out_dir / "summary.json"
