"""Typed records of the comparison study: its rules (:class:`reliability.rules.Rule`, keyed and
labelled), their paired comparisons (:func:`family`), a DoE region's result (:class:`RegionCell`)
and a rule's close time against the scenario (:class:`DependenceRow`).  The study's result is
:class:`studies.compare.result.CompareResult`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from capture.records import ClosingRule
from capture.validation import InputError
from reliability.rules import Rule, RulePair, make_rule
from studies.outputs import JSONValue
from studies.rules import POLICY_ACTIONS as _POLICY_ACTIONS

if TYPE_CHECKING:
    from reliability.compare import Comparison
    from reliability.dependence import CloseTimeDependence
    from reliability.estimate import SuccessEstimate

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
    "CellEstimate",
    "DependenceRow",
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


def control_rules(policy: Rule, close_times_s: Sequence[float | None]) -> tuple[Rule, Rule]:
    """The two state-blind controls of ``policy`` from its DoE close times (None: never
    closed): the random one and the median one, keyed ``random_close`` / ``median_close`` for
    the first policy and ``<key>_random_close`` / ... for another.

    :raises ValueError: when no run closed (no median).
    """
    from reliability.controls import median_close_time

    first = policy.key == POLICY
    prefix = "" if first else f"{policy.key}_"
    median_s = median_close_time([math.nan if t is None else t for t in close_times_s])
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


@dataclass(frozen=True)
class CellEstimate:
    """A rule's result in one DoE region (the numbers ``summary.json`` keeps of it).

    :ivar n: runs in the cell; ``k`` successes, ``p_hat`` = k / n.
    :ivar ci_exact: 95% Clopper–Pearson interval of the success probability.
    :ivar mean_cqi: mean CQI of the cell's non-diverged runs (NaN: none).
    """

    n: int
    k: int
    p_hat: float
    ci_exact: tuple[float, float]
    mean_cqi: float

    @classmethod
    def of(cls, est: SuccessEstimate) -> CellEstimate:
        return cls(est.n, est.k, est.p_hat, est.ci_exact, est.cqi["mean"].value)

    def to_json(self) -> dict[str, JSONValue]:
        mean = self.mean_cqi if math.isfinite(self.mean_cqi) else None
        return {
            "n": self.n,
            "k": self.k,
            "p_hat": self.p_hat,
            "ci_exact": list(self.ci_exact),
            "mean_cqi": mean,
        }


@dataclass(frozen=True)
class RegionCell:
    """One DoE region (a distance bin x an ``|angular velocity|`` bin) and its rules' results.

    :ivar distance_m: the bin's (low, high) target distance (m).
    :ivar omega_rad_s: the bin's (low, high) ``|angular velocity|`` (rad/s).
    :ivar n: DoE runs in the cell.
    :ivar estimates: rule key -> :class:`CellEstimate` of the cell's runs (none when empty).
    :ivar comparisons: comparison name -> :class:`reliability.Comparison`.
    """

    distance_m: tuple[float, float]
    omega_rad_s: tuple[float, float]
    n: int
    estimates: Mapping[str, CellEstimate]
    comparisons: Mapping[str, Comparison]

    def to_json(self) -> dict[str, JSONValue]:
        """The cell as written in ``summary.json``."""
        return {
            "distance_m": list(self.distance_m),
            "omega_rad_s": list(self.omega_rad_s),
            "n": self.n,
            "estimates": {k: e.to_json() for k, e in self.estimates.items()},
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
    result: CloseTimeDependence | None
    note: str = ""

    def to_json(self) -> dict[str, JSONValue]:
        """As written in ``summary.json``."""
        if self.result is None:
            return {"skipped": self.note}
        return dict(self.result.to_dict())
