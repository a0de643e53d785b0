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
from typing import TYPE_CHECKING

from capture.records import ClosingRule
from reliability.rules import RuleKind, register_rule_kind

if TYPE_CHECKING:
    from capture.config import CaptureConfig
    from studies.outputs import JSONObject

__all__ = ["POLICY_ACTIONS", "LearnedKind", "PolicyKind", "ScenarioAwareKind", "existing_path"]

#: The policy action modes: :data:`policy.rule.ACTION_MODES`, repeated here so that checking a
#: settings file does not import the policy package (torch); a test keeps the two equal.
POLICY_ACTIONS: tuple[str, ...] = ("deterministic", "stochastic", "median")


def existing_path(kind: type[RuleKind], parameters: Mapping[str, object], name: str) -> str:
    """``parameters[name]`` as the text of a path that exists; a one-line ``ValueError``
    naming the kind and the field otherwise."""
    value = parameters.get(name)
    if not isinstance(value, str | Path) or not str(value).strip():
        raise ValueError(f"rule kind {kind.kind!r}: {name} = {value!r} must be a path")
    if not Path(value).exists():
        raise ValueError(f"rule kind {kind.kind!r}: {name} = {str(value)!r} does not exist")
    return str(value)


@register_rule_kind
class PolicyKind(RuleKind):
    """A trained PPO policy with its action mode."""

    kind = "policy"
    label = "PPO policy"

    @classmethod
    def check(cls, parameters: Mapping[str, object]) -> JSONObject:
        actions = parameters.get("actions", "deterministic")
        if not isinstance(actions, str) or actions not in POLICY_ACTIONS:
            raise ValueError(
                f"rule kind 'policy': actions = {actions!r} must be one of "
                f"{', '.join(POLICY_ACTIONS)}"
            )
        cls.only(parameters, ("path", "actions"))
        return {"path": existing_path(cls, parameters, "path"), "actions": actions}

    @classmethod
    def build(cls, parameters: Mapping[str, object]) -> ClosingRule:
        from policy import load_rule

        rule: ClosingRule = load_rule(Path(str(parameters["path"])), str(parameters["actions"]))
        return rule


class _SavedRuleKind(RuleKind):
    """A kind whose one parameter is the path of a saved rule (``{"path": ...}``), which its
    :meth:`load` reads."""

    @classmethod
    def check(cls, parameters: Mapping[str, object]) -> JSONObject:
        cls.only(parameters, ("path",))
        return {"path": existing_path(cls, parameters, "path")}

    @classmethod
    def build(cls, parameters: Mapping[str, object]) -> ClosingRule:
        return cls.load(str(parameters["path"]))

    @classmethod
    def load(cls, path: str) -> ClosingRule:
        """The rule saved at ``path``."""
        raise NotImplementedError


@register_rule_kind
class ScenarioAwareKind(_SavedRuleKind):
    """The scenario-aware close-time map fitted by the baseline study."""

    kind = "scenario_aware"
    label = "scenario-aware close time"

    @classmethod
    def load(cls, path: str) -> ClosingRule:
        """The map of a baseline's ``scenario_aware.json``."""
        from surrogates.scenario_aware import ScenarioAwareCloseTime

        rule: ClosingRule = ScenarioAwareCloseTime.load(path)
        return rule


@register_rule_kind
class LearnedKind(_SavedRuleKind):
    """A stopping rule learned from counterfactual flights (:mod:`surrogates.learned_rules`),
    loaded from its JSON + npz file: ``{"path": <rule>.json}``; rule id ``learned:<sha12>``
    (its own).  Checked against the study's capture model (its grid times must be decision
    instants before the close deadline) before any run."""

    kind = "learned"
    label = "stopping rule learned from counterfactual flights"

    @classmethod
    def load(cls, path: str) -> ClosingRule:
        """The rule of a learned rule's ``.json`` (beside its ``.npz``)."""
        from surrogates.learned_rules import load_learned_rule

        rule: ClosingRule = load_learned_rule(path)
        return rule

    @classmethod
    def check_model(cls, closing: ClosingRule, config: CaptureConfig) -> None:
        check = getattr(closing, "check", None)
        if callable(check):
            check(config)
