"""The policy's extra rules on the comparison's runs: its other action mode and its two
state-blind controls (:mod:`reliability.controls`), built from its own close times over the DoE.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from reliability.estimate import SuccessEstimate
from reliability.rules import Rule
from studies.compare import inputs
from studies.compare.plan import Plan
from studies.compare.records import control_rules as make_control_rules
from studies.compare.records import other_mode, other_policy_key, policy_rule
from studies.compare.result import ControlsInfo

__all__ = ["control_rules", "other_mode_rule"]


def other_mode_rule(plan: Plan, policy_path: Path) -> Rule:
    """The policy loaded with its other action mode (:func:`~studies.compare.records.other_mode`),
    checked as the first one was, keyed :func:`~studies.compare.records.other_policy_key`."""
    actions = other_mode(plan.settings.policy_actions)
    rule = inputs._load_policy_rule(policy_path, actions)
    inputs._check_policy_rule(rule, plan.config, policy_path)
    key = other_policy_key(plan.settings.policy_actions)
    return policy_rule(rule, policy_path, actions, key=key)


def control_rules(
    policy: Rule, policy_doe: SuccessEstimate
) -> tuple[dict[str, Rule], ControlsInfo]:
    """The two state-blind controls of the policy from its DoE runs.

    :param policy: the policy's :class:`~reliability.rules.Rule` (its key names the controls).
    :param policy_doe: the policy's :class:`reliability.SuccessEstimate` over the DoE (its
        records' ``close_time_s``; None: never closed).
    :return: ``({key: Rule}, info)`` with the random control first, then the median one;
        empty of rules, with ``info.skipped`` saying why, when no DoE run closed.
    """
    times: list[float | None] = [r.get("close_time_s") for r in policy_doe.records]
    n_closed = sum(t is not None for t in times)
    seen = ControlsInfo(policy_doe.rule_id, len(times), len(times) - n_closed)
    try:
        random_rule, median_rule = make_control_rules(policy, times)
    except ValueError as err:
        return {}, replace(seen, skipped=f"no control: {err}")
    info = replace(
        seen,
        random_close_rule_id=random_rule.rule_id,
        median_close_time_s=median_rule.parameters["close_time_s"],
    )
    return {random_rule.key: random_rule, median_rule.key: median_rule}, info
