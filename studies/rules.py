"""The rule kinds whose closing rules live in :mod:`policy` or :mod:`surrogates`, registered in
the one registry of :mod:`reliability.rules` (importing this module registers them).

- ``"policy"``: a trained PPO policy, ``{"path": <run dir or .safetensors>, "actions":
  "deterministic" | "stochastic" | "median"}``; rule id ``policy:<sha12>`` (``:stochastic``,
  ``:median``), :func:`policy.load_rule`.
- ``"scenario_aware"``: the scenario-aware close-time map of a baseline report,
  ``{"path": <scenario_aware.json>}``; rule id ``scenario-aware:<sha12>``,
  :class:`surrogates.scenario_aware.ScenarioAwareCloseTime`.
- ``"learned"``: a stopping rule learned from counterfactual flights, ``{"path": <rule>.json}``
  (its JSON + npz file); rule id ``learned:<sha12>``,
  :func:`surrogates.learned_rules.load_learned_rule`, checked against the study's capture model
  (:meth:`~reliability.rules.RuleKind.check_model`).

A new kind is one more class here (or in :mod:`reliability.rules` when it needs only
:mod:`capture`): a :class:`~reliability.rules.RuleKind` subclass with its ``kind``, ``label``,
``check`` and ``build`` (and ``check_model`` if it cannot run on every capture model),
decorated with :func:`~reliability.rules.register_rule_kind`.  A compare TOML then evaluates it
with ``[[rules]] key = "learned" kind = "learned" parameters = { path = "rule.json" }`` (a
relative ``path`` is resolved against the TOML's folder).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from capture.records import ClosingRule
from reliability.rules import RuleKind, register_rule_kind

__all__ = ["POLICY_ACTIONS", "LearnedKind", "PolicyKind", "ScenarioAwareKind", "existing_path"]

#: The policy action modes: :data:`policy.rule.ACTION_MODES`, repeated here so that checking a
#: settings file does not import the policy package (torch); a test keeps the two equal.
POLICY_ACTIONS: tuple[str, ...] = ("deterministic", "stochastic", "median")


def existing_path(kind: type[RuleKind], parameters: Mapping[str, Any], name: str) -> str:
    """``parameters[name]`` as the text of a path that exists; a one-line ``ValueError``
    naming the kind and the field otherwise."""
    value = parameters.get(name)
    if not isinstance(value, str | Path) or not str(value).strip():
        raise ValueError(f"rule kind {kind.kind!r}: {name} = {value!r} must be a path")
    if not Path(value).exists():
        raise ValueError(f"rule kind {kind.kind!r}: {name} = {str(value)!r} does not exist")
    return str(value)


def _only_keys(
    kind: type[RuleKind], parameters: Mapping[str, Any], allowed: tuple[str, ...]
) -> None:
    """Refuse parameters a kind does not take (a typo must not pass silently)."""
    extra = sorted(set(parameters) - set(allowed))
    if extra:
        raise ValueError(
            f"rule kind {kind.kind!r} takes {', '.join(allowed)}; unknown parameter(s) "
            f"{', '.join(extra)}"
        )


@register_rule_kind
class PolicyKind(RuleKind):
    """A trained PPO policy with its action mode."""

    kind = "policy"
    label = "PPO policy"

    @classmethod
    def check(cls, parameters: Mapping[str, Any]) -> dict[str, Any]:
        actions = parameters.get("actions", "deterministic")
        if actions not in POLICY_ACTIONS:
            raise ValueError(
                f"rule kind 'policy': actions = {actions!r} must be one of "
                f"{', '.join(POLICY_ACTIONS)}"
            )
        _only_keys(cls, parameters, ("path", "actions"))
        return {"path": existing_path(cls, parameters, "path"), "actions": actions}

    @classmethod
    def build(cls, parameters: Mapping[str, Any]) -> ClosingRule:
        from policy import load_rule

        rule: ClosingRule = load_rule(Path(parameters["path"]), parameters["actions"])
        return rule


@register_rule_kind
class ScenarioAwareKind(RuleKind):
    """The scenario-aware close-time map fitted by the baseline study."""

    kind = "scenario_aware"
    label = "scenario-aware close time"

    @classmethod
    def check(cls, parameters: Mapping[str, Any]) -> dict[str, Any]:
        _only_keys(cls, parameters, ("path",))
        return {"path": existing_path(cls, parameters, "path")}

    @classmethod
    def build(cls, parameters: Mapping[str, Any]) -> ClosingRule:
        from surrogates.scenario_aware import ScenarioAwareCloseTime

        rule: ClosingRule = ScenarioAwareCloseTime.load(parameters["path"])
        return rule


@register_rule_kind
class LearnedKind(RuleKind):
    """A stopping rule learned from counterfactual flights (:mod:`surrogates.learned_rules`),
    loaded from its JSON + npz file: ``{"path": <rule>.json}``; rule id ``learned:<sha12>``
    (its own).  Checked against the study's capture model (its grid times must be decision
    instants before the close deadline) before any run."""

    kind = "learned"
    label = "stopping rule learned from counterfactual flights"

    @classmethod
    def check(cls, parameters: Mapping[str, Any]) -> dict[str, Any]:
        _only_keys(cls, parameters, ("path",))
        return {"path": existing_path(cls, parameters, "path")}

    @classmethod
    def build(cls, parameters: Mapping[str, Any]) -> ClosingRule:
        from surrogates.learned_rules import load_learned_rule

        rule: ClosingRule = load_learned_rule(parameters["path"])
        return rule

    @classmethod
    def check_model(cls, closing: ClosingRule, config: Any) -> None:
        check = getattr(closing, "check", None)
        if callable(check):
            check(config)
