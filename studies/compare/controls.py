"""The policy's extra rules on the comparison's runs: its other action mode and its two
state-blind controls (:mod:`reliability.controls`), built from its own close times over the DoE.
"""

from __future__ import annotations

from typing import Any

from studies.compare import inputs
from studies.compare.records import Plan, other_mode

__all__ = ["control_rules", "other_mode_rule"]


def other_mode_rule(plan: Plan, policy_path: Any) -> Any:
    """The policy loaded with its other action mode (:func:`~studies.compare.records.other_mode`),
    checked as the first one was."""
    rule = inputs._load_policy_rule(policy_path, other_mode(plan.settings.policy_actions))
    inputs._check_policy_rule(rule, plan.config, policy_path)
    return rule


def control_rules(policy_doe: Any) -> tuple[dict[str, Any], dict[str, Any]]:
    """The two state-blind controls of the policy from its DoE runs.

    :param policy_doe: the policy's :class:`reliability.SuccessEstimate` over the DoE (its
        records' ``close_time_s``; None: never closed).
    :return: ``({"random_close": EmpiricalCloseTimeRule, "median_close": float}, info)``; both
        empty of rules, with ``info["skipped"]`` saying why, when no DoE run closed.
    """
    from reliability.controls import state_blind_controls

    times = [r.get("close_time_s") for r in policy_doe.records]
    n_closed = sum(t is not None for t in times)
    info: dict[str, Any] = {
        "from_rule_id": policy_doe.rule_id,
        "n_close_times": len(times),
        "n_never_closed": len(times) - n_closed,
    }
    try:
        random_rule, median_s = state_blind_controls(times)
    except ValueError as err:
        info["skipped"] = f"no control: {err}"
        return {}, info
    info["random_close_rule_id"] = random_rule.rule_id
    info["median_close_time_s"] = median_s
    return {"random_close": random_rule, "median_close": median_s}, info
