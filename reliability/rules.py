"""Closing rules as data: :class:`Rule`, :class:`RulePair` and the one registry of rule kinds.

A :class:`Rule` is what a study knows about a closing rule: its key in the study (the name its
estimates and its ``summary.json`` entry are filed under, e.g. ``"policy"``), its kind (an entry
of the registry), its display label, the id its runs are stored under in a
:class:`~reliability.store.ResultStore` (``"fixed:24.15"``, ``"policy:<sha12>:stochastic"``,
``"state-blind:<sha12>"``, ``"scenario-aware:<sha12>"``), its parameters (JSON-ready) and the
runnable closing rule handed to the simulation (a close time in s, a callable, an
:class:`~capture.records.EpisodicClosingRule`).  A paired comparison is a :class:`RulePair` of
two rules; its :attr:`RulePair.name` (``"<key a>_vs_<key b>"``) only serialises it and is
never parsed back.

A kind is one :class:`RuleKind` subclass registered once with :func:`register_rule_kind`
(:class:`DistanceBelowKind`, the toy kind of ``docs/rules.md``, is the whole pattern: a frozen
dataclass that is its own closing rule)::

    @register_rule_kind
    @dataclass(frozen=True)
    class DistanceBelowKind(RuleKind):
        kind = "distance_below"
        label = "close when the observed net-target distance falls below a threshold"
        distance_m: float
        min_time_s: float = 0.0

        @classmethod
        def check(cls, parameters): ...            # one-line ValueError on bad parameters

        @classmethod
        def build(cls, parameters):
            return cls(parameters["distance_m"], parameters["min_time_s"])

        @property
        def rule_id(self): return f"distance-below:{self.distance_m!r}..."

        def __call__(self, obs): ...               # close now?

    rule = make_rule("distance_below", {"distance_m": 4.0}, key="near")

This module holds the kinds that need only :mod:`capture` and :mod:`reliability` (a fixed close
time, the two state-blind controls and the toy ``distance_below``); kinds whose closing rule
lives in :mod:`policy` or :mod:`surrogates` (a trained policy, the scenario-aware map, learned
rules) register from :mod:`studies.rules`, so :mod:`reliability` never imports them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, ClassVar, TypeVar

import numpy as np

from capture.records import ClosingRule, Observation
from reliability.controls import EmpiricalCloseTimeRule

__all__ = [
    "DistanceBelowKind",
    "FixedTimeKind",
    "MedianCloseKind",
    "RandomCloseKind",
    "Rule",
    "RuleKind",
    "RulePair",
    "fixed_close_time_of",
    "make_rule",
    "non_negative_time_s",
    "register_rule_kind",
    "rule_kind",
    "rule_kinds",
]


@dataclass(frozen=True)
class Rule:
    """A closing rule as data.

    :ivar key: the rule's name in its study (unique there): the key of its estimates and of
        its ``summary.json`` entry, e.g. ``"policy"``, ``"fixed"``, ``"median_close"``.
    :ivar kind: its registered kind (:func:`rule_kinds`), e.g. ``"fixed"``, ``"policy"``.
    :ivar label: display label in reports.
    :ivar rule_id: the id its runs are stored under (:class:`~reliability.store.ResultStore`),
        e.g. ``"fixed:24.15"``.
    :ivar parameters: the kind's parameters, JSON-ready (e.g. ``{"close_time_s": 24.15}``).
    :ivar closing: the runnable closing rule given to the simulation: a close time (s), a
        callable ``Observation -> bool`` or an episodic rule (not compared, not serialised).
    """

    key: str
    kind: str
    label: str
    rule_id: str
    parameters: Mapping[str, Any] = field(default_factory=dict)
    closing: ClosingRule = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("key", "kind", "label", "rule_id"):
            value = getattr(self, name)
            if not isinstance(value, str) or not value.strip():
                raise ValueError(f"Rule.{name} = {value!r} must be a non-empty string")
        object.__setattr__(self, "parameters", MappingProxyType(dict(self.parameters)))

    def with_key(self, key: str, label: str | None = None) -> Rule:
        """The same rule filed under another key (and label) in a study."""
        new_label = self.label if label is None else label
        return Rule(key, self.kind, new_label, self.rule_id, self.parameters, self.closing)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description: key, kind, label, rule_id, parameters."""
        return {
            "key": self.key,
            "kind": self.kind,
            "label": self.label,
            "rule_id": self.rule_id,
            "parameters": dict(self.parameters),
        }


@dataclass(frozen=True)
class RulePair:
    """A paired comparison of two rules on the same runs; differences are ``a - b``.

    :ivar a: the first rule.
    :ivar b: the rule it is compared with.
    """

    a: Rule
    b: Rule

    def __post_init__(self) -> None:
        if self.a.key == self.b.key:
            raise ValueError(f"RulePair compares rule {self.a.key!r} with itself")

    @property
    def name(self) -> str:
        """``"<key a>_vs_<key b>"``: the comparison's key in ``summary.json`` (written only;
        the pair itself says which rules it compares)."""
        return f"{self.a.key}_vs_{self.b.key}"


class RuleKind:
    """One kind of closing rule.  Subclass it, set :attr:`kind` and :attr:`label`, implement
    :meth:`build` (and :meth:`check` for its parameters), and register the class once with
    :func:`register_rule_kind`; :func:`make_rule` then makes its :class:`Rule` from parameters.

    :cvar kind: the registry name (also :attr:`Rule.kind`).
    :cvar label: the default display label of its rules.
    """

    kind: ClassVar[str] = ""
    label: ClassVar[str] = ""

    @classmethod
    def check(cls, parameters: Mapping[str, Any]) -> dict[str, Any]:
        """The parameters checked and normalised (JSON-ready); a one-line ``ValueError``
        naming the field, its value and the allowed range on bad input.  Default: as given."""
        return dict(parameters)

    @classmethod
    def only(cls, parameters: Mapping[str, Any], allowed: tuple[str, ...]) -> None:
        """Refuse, with a one-line ``ValueError``, parameters this kind does not take (a typo
        must not pass silently); for :meth:`check`."""
        extra = sorted(set(parameters) - set(allowed))
        if extra:
            raise ValueError(
                f"rule kind {cls.kind!r} takes {', '.join(allowed)}; unknown parameter(s) "
                f"{', '.join(extra)}"
            )

    @classmethod
    def build(cls, parameters: Mapping[str, Any]) -> ClosingRule:
        """The runnable closing rule of checked ``parameters``."""
        raise NotImplementedError(f"rule kind {cls.kind!r} cannot build its rule from parameters")

    @classmethod
    def check_model(cls, closing: ClosingRule, config: Any) -> None:
        """Refuse a rule that cannot run on the capture model ``config``
        (:class:`capture.config.CaptureConfig`) with a one-line ``ValueError``; called by a
        study before any run.  Default: every rule can."""
        return None

    @classmethod
    def stored_id(cls, closing: ClosingRule, parameters: Mapping[str, Any]) -> str:
        """The id its runs are stored under: the closing rule's own ``rule_id``, or
        ``"fixed:<t>"`` for a close time (as :func:`reliability.estimate.rule_id_for`).

        :raises ValueError: for a rule that has neither.
        """
        own = getattr(closing, "rule_id", None)
        if isinstance(own, str) and own.strip():
            return own
        if isinstance(closing, int | float) and not isinstance(closing, bool):
            return f"fixed:{float(closing)!r}"
        raise ValueError(
            f"rule kind {cls.kind!r}: its closing rule {closing!r} has no rule_id to key its "
            "stored runs by"
        )


_K = TypeVar("_K", bound=type[RuleKind])

#: kind name -> its class; read through :func:`rule_kinds` / :func:`rule_kind`.
_KINDS: dict[str, type[RuleKind]] = {}


def register_rule_kind(cls: _K) -> _K:
    """Register a :class:`RuleKind` subclass under its :attr:`~RuleKind.kind` (usable as a
    class decorator).  Registering the same class again is a no-op (a re-imported module).

    :raises ValueError: for a class that is not a :class:`RuleKind`, an empty kind name, or a
        name already registered by another class.
    """
    if not (isinstance(cls, type) and issubclass(cls, RuleKind)):
        raise ValueError(f"register_rule_kind needs a RuleKind subclass, got {cls!r}")
    name = cls.kind
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"{cls.__qualname__}.kind = {name!r} must be a non-empty string")
    have = _KINDS.get(name)
    if have is not None and have.__qualname__ != cls.__qualname__:
        raise ValueError(
            f"rule kind {name!r} is already registered by {have.__module__}.{have.__qualname__}"
        )
    _KINDS[name] = cls
    return cls


def rule_kinds() -> Mapping[str, type[RuleKind]]:
    """Every registered kind (read-only view), name -> class.  The kinds of :mod:`policy` and
    :mod:`surrogates` are there once :mod:`studies.rules` is imported."""
    return MappingProxyType(_KINDS)


def rule_kind(name: str) -> type[RuleKind]:
    """The class of kind ``name``.

    :raises ValueError: naming the known kinds, for an unknown one.
    """
    try:
        return _KINDS[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"rule kind = {name!r} is not registered; known kinds: {', '.join(sorted(_KINDS))}"
        ) from None


def make_rule(
    kind: str,
    parameters: Mapping[str, Any] | None = None,
    *,
    key: str | None = None,
    label: str | None = None,
    closing: ClosingRule = None,
) -> Rule:
    """A :class:`Rule` of a registered kind.

    :param kind: the kind's name (:func:`rule_kinds`).
    :param parameters: the kind's parameters (checked by its :meth:`RuleKind.check`).
    :param key: its key in the study (default: the kind's name).
    :param label: display label (default: the kind's :attr:`RuleKind.label`).
    :param closing: the runnable rule when it exists already (a policy loaded and checked
        elsewhere); None builds it from the parameters (:meth:`RuleKind.build`).
    :raises ValueError: for an unknown kind or bad parameters (one line).
    """
    cls = rule_kind(kind)
    params = cls.check(dict(parameters or {}))
    run = cls.build(params) if closing is None else closing
    return Rule(
        key=kind if key is None else key,
        kind=kind,
        label=cls.label if label is None else label,
        rule_id=cls.stored_id(run, params),
        parameters=params,
        closing=run,
    )


def non_negative_time_s(parameters: Mapping[str, Any], name: str) -> float:
    """``parameters[name]`` as a finite time >= 0 s; a one-line ``ValueError`` otherwise."""
    value = parameters.get(name)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{name} = {value!r} must be a number of seconds")
    if not (math.isfinite(value) and value >= 0.0):
        raise ValueError(f"{name} = {value!r} must be a finite time >= 0 s")
    return float(value)


@register_rule_kind
class FixedTimeKind(RuleKind):
    """Close at one time in every run: ``{"close_time_s": t}``; rule id ``fixed:<t>``."""

    kind = "fixed"
    label = "fixed close time (BO)"

    @classmethod
    def check(cls, parameters: Mapping[str, Any]) -> dict[str, Any]:
        cls.only(parameters, ("close_time_s",))
        return {"close_time_s": non_negative_time_s(parameters, "close_time_s")}

    @classmethod
    def build(cls, parameters: Mapping[str, Any]) -> ClosingRule:
        return float(parameters["close_time_s"])


def fixed_close_time_of(rule_id: str) -> float | None:
    """The close time (s) of a stored fixed-time rule id, the inverse of the id
    :class:`FixedTimeKind` writes (``"fixed:24.15"`` -> 24.15; also the older ``"fixed:16"``
    of some committed stores); None for any other id.  The one place that reads the format,
    for stores whose rules are known only by their ids."""
    prefix = "fixed:"
    if not isinstance(rule_id, str) or not rule_id.startswith(prefix):
        return None
    try:
        t = float(rule_id[len(prefix) :])
    except ValueError:
        return None
    return t if math.isfinite(t) else None


@register_rule_kind
class MedianCloseKind(FixedTimeKind):
    """The median state-blind control: a policy's median close time as a fixed close time,
    ``{"close_time_s": t, "from_rule_id": <the policy's id>}`` (:mod:`reliability.controls`)."""

    kind = "median_close"
    label = "median state-blind control (the policy's median close time)"

    @classmethod
    def check(cls, parameters: Mapping[str, Any]) -> dict[str, Any]:
        cls.only(parameters, ("close_time_s", "from_rule_id"))
        out: dict[str, Any] = {"close_time_s": non_negative_time_s(parameters, "close_time_s")}
        if parameters.get("from_rule_id") is not None:
            out["from_rule_id"] = str(parameters["from_rule_id"])
        return out


@register_rule_kind
class RandomCloseKind(RuleKind):
    """The random state-blind control: a close time drawn per run from a policy's close times,
    ``{"close_times_s": [...], "from_rule_id": ...}`` (None entries: never closed); rule id
    ``state-blind:<sha12>`` (:class:`~reliability.controls.EmpiricalCloseTimeRule`)."""

    kind = "random_close"
    label = "random state-blind control (the policy's close times, drawn per run)"

    @classmethod
    def check(cls, parameters: Mapping[str, Any]) -> dict[str, Any]:
        cls.only(parameters, ("close_times_s", "from_rule_id"))
        times = parameters.get("close_times_s")
        if not isinstance(times, list | tuple) or not times:
            raise ValueError(f"close_times_s = {times!r} must be a non-empty list of times (s)")
        sorted_times = EmpiricalCloseTimeRule(times).to_dict()["close_times_s"]
        out: dict[str, Any] = {"close_times_s": sorted_times}
        if parameters.get("from_rule_id") is not None:
            out["from_rule_id"] = str(parameters["from_rule_id"])
        return out

    @classmethod
    def build(cls, parameters: Mapping[str, Any]) -> ClosingRule:
        return EmpiricalCloseTimeRule(list(parameters["close_times_s"]))


@register_rule_kind
@dataclass(frozen=True)
class DistanceBelowKind(RuleKind):
    """The toy kind of the docs, and its own closing rule: close at the first decision at or
    after ``min_time_s`` where the observed distance from the net's mouth (the centroid of
    the four observed corner masses) to the observed target centre falls below
    ``distance_m``.  Parameters ``{"distance_m": d, "min_time_s": t}`` (``min_time_s``
    optional, default 0); rule id ``distance-below:<d>`` (``:after:<t>`` with a ``min_time_s``).

    :ivar distance_m: the threshold (m), > 0.
    :ivar min_time_s: no close before this time (s), >= 0.
    """

    kind = "distance_below"
    label = "close when the observed net-target distance falls below a threshold"

    distance_m: float
    min_time_s: float = 0.0

    @classmethod
    def check(cls, parameters: Mapping[str, Any]) -> dict[str, Any]:
        cls.only(parameters, ("distance_m", "min_time_s"))
        distance_m = parameters.get("distance_m")
        if (
            isinstance(distance_m, bool)
            or not isinstance(distance_m, int | float)
            or not (math.isfinite(distance_m) and distance_m > 0.0)
        ):
            raise ValueError(f"distance_m = {distance_m!r} must be a finite distance > 0 m")
        min_time_s = non_negative_time_s({"min_time_s": 0.0, **parameters}, "min_time_s")
        return {"distance_m": float(distance_m), "min_time_s": min_time_s}

    @classmethod
    def build(cls, parameters: Mapping[str, Any]) -> ClosingRule:
        return cls(float(parameters["distance_m"]), float(parameters.get("min_time_s", 0.0)))

    @property
    def rule_id(self) -> str:
        """``distance-below:<d>`` (``:after:<t>`` when ``min_time_s`` > 0)."""
        after = f":after:{self.min_time_s!r}" if self.min_time_s > 0.0 else ""
        return f"distance-below:{self.distance_m!r}{after}"

    def __call__(self, obs: Observation) -> bool:
        """Close now? (one observation of the run)."""
        if obs.time_s < self.min_time_s - 1e-9:
            return False
        mouth = np.asarray(obs.corner_positions_m, dtype=float).reshape(4, 3).mean(axis=0)
        gap = np.asarray(obs.target_position_m, dtype=float) - mouth
        return bool(np.linalg.norm(gap) < self.distance_m)
