"""reliability.rules: a closing rule is data (:class:`Rule`) of a kind in one registry; the
stored-run ids are the ones the committed stores use; a new kind is one class and one entry."""

from __future__ import annotations

import ast
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pytest

from capture.config import CaptureConfig
from capture.records import ClosingRule, Observation
from capture.scenario import Scenario
from reliability import rules as rules_mod
from reliability.context import MonteCarlo
from reliability.controls import EmpiricalCloseTimeRule, state_blind_controls
from reliability.estimate import estimate, rule_id_for
from reliability.rules import (
    Rule,
    RuleKind,
    RulePair,
    make_rule,
    register_rule_kind,
    rule_kind,
    rule_kinds,
)
from reliability.store import ResultStore
from surrogates.synthetic import ScenarioBumpSimulator

ROOT = Path(__file__).resolve().parents[2]


def test_stored_ids_are_those_of_the_committed_stores() -> None:
    # the ids of docs/results/full/report/summary.json, from the same parameters
    assert make_rule("fixed", {"close_time_s": 24.15}).rule_id == "fixed:24.15"
    median = make_rule("median_close", {"close_time_s": 25.200000000000003})
    assert (
        median.rule_id
        == "fixed:25.200000000000003"
        == rule_id_for(median.closing, None, required=True)
    )
    times = [22.0, None, 18.5, 22.0, 30.1]
    random_rule, median_s = state_blind_controls(times)
    assert median_s == 22.0
    control = make_rule("random_close", {"close_times_s": times, "from_rule_id": "policy:x"})
    assert control.rule_id == random_rule.rule_id == EmpiricalCloseTimeRule(times).rule_id
    assert isinstance(control.closing, EmpiricalCloseTimeRule)
    draws = [control.closing.close_time_for(7, i) for i in range(50)]
    assert draws == [random_rule.close_time_for(7, i) for i in range(50)]

    class Loaded:  # a loaded policy / scenario-aware map: its own id is kept
        rule_id = "policy:bec898d1e4f2:stochastic"

        def __call__(self, obs: Observation) -> bool:
            return True

    wrapped = make_rule("fixed", {"close_time_s": 1.0}, key="policy", closing=Loaded())
    assert wrapped.rule_id == "policy:bec898d1e4f2:stochastic"


def test_bad_input_is_one_line_naming_field_value_and_range() -> None:
    with pytest.raises(ValueError, match=r"^close_time_s = -1\.0 must be a finite time >= 0 s$"):
        make_rule("fixed", {"close_time_s": -1.0})
    with pytest.raises(ValueError, match=r"close_time_s = '24' must be a number of seconds"):
        make_rule("fixed", {"close_time_s": "24"})
    with pytest.raises(ValueError, match=r"unknown parameter\(s\) close_time"):
        make_rule("fixed", {"close_time_s": 1.0, "close_time": 2.0})
    with pytest.raises(ValueError, match=r"rule kind = 'nope' is not registered; known kinds: "):
        rule_kind("nope")
    with pytest.raises(ValueError, match=r"Rule\.key = '' must be a non-empty string"):
        Rule("", "fixed", "x", "fixed:1.0")
    a = make_rule("fixed", {"close_time_s": 1.0})
    with pytest.raises(ValueError, match="compares rule 'fixed' with itself"):
        RulePair(a, a)


def test_pair_name_is_written_from_the_keys() -> None:
    a = make_rule("fixed", {"close_time_s": 14.0}, key="policy_stochastic")
    b = make_rule("fixed", {"close_time_s": 20.0})
    pair = RulePair(a, b)
    assert pair.name == "policy_stochastic_vs_fixed" and (pair.a.key, pair.b.key) == (a.key, b.key)
    assert a.to_dict() == {
        "key": "policy_stochastic",
        "kind": "fixed",
        "label": "fixed close time (BO)",
        "rule_id": "fixed:14.0",
        "parameters": {"close_time_s": 14.0},
    }
    with pytest.raises(TypeError):
        a.parameters["close_time_s"] = 3.0  # type: ignore[index]  # read-only


class _CloseBelow:
    """Close once the observed target is nearer than ``distance_m`` to the chaser."""

    def __init__(self, distance_m: float) -> None:
        self.distance_m = distance_m
        self.rule_id = f"test-below:{distance_m!r}"

    def __call__(self, obs: Observation) -> bool:
        return bool(obs.time_s >= 10.0 and float(obs.target_position_m[2]) < self.distance_m)


def test_a_new_kind_is_one_class_and_one_entry(
    monkeypatch: pytest.MonkeyPatch, tiny_config: CaptureConfig, tmp_path: Path
) -> None:
    monkeypatch.setattr(rules_mod, "_KINDS", dict(rules_mod._KINDS))

    @register_rule_kind
    class Below(RuleKind):
        kind = "test_below"
        label = "close below a distance"

        @classmethod
        def check(cls, parameters: Mapping[str, Any]) -> dict[str, Any]:
            return {"distance_m": float(parameters["distance_m"])}

        @classmethod
        def build(cls, parameters: Mapping[str, Any]) -> ClosingRule:
            return _CloseBelow(parameters["distance_m"])

    assert rule_kinds()["test_below"] is Below and register_rule_kind(Below) is Below

    class Other(RuleKind):
        kind = "test_below"

    with pytest.raises(ValueError, match="already registered by"):
        register_rule_kind(Other)
    rule = make_rule("test_below", {"distance_m": 40})
    assert (rule.kind, rule.key, rule.rule_id, rule.label) == (
        "test_below",
        "test_below",
        "test-below:40.0",
        "close below a distance",
    )
    # a Rule runs and is stored under its id, exactly as its closing rule given alone
    sim = ScenarioBumpSimulator()
    store = tmp_path / "runs.sqlite"
    mc = MonteCarlo(config=tiny_config, simulator=sim, store=store)
    got = estimate(rule, Scenario(distance_m=30.0), 6, seed=3, mc=mc)
    alone = estimate(rule.closing, Scenario(distance_m=30.0), 6, seed=3, rule_id="alone",
                     mc=MonteCarlo(config=tiny_config, simulator=sim))  # fmt: skip
    assert got.rule_id == "test-below:40.0"
    assert [r["close_time_s"] for r in got.records] == [10.0] * 6
    assert [r["success"] for r in got.records] == [r["success"] for r in alone.records]
    with ResultStore(store) as db:
        (sid,) = [s["study_id"] for s in db.studies()]
        assert db.rules(sid) == ["test-below:40.0"]


def test_no_rule_key_is_parsed_from_a_string() -> None:
    """The report, the comparison and the CLI read a comparison's rules from its RulePair."""
    for folder in ("studies", "reliability", "policy", "surrogates"):
        for path in (ROOT / folder).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if (
                    isinstance(node, ast.Call)
                    and isinstance(node.func, ast.Attribute)
                    and node.func.attr in ("split", "rsplit", "partition")
                    and any(isinstance(a, ast.Constant) and a.value == "_vs_" for a in node.args)
                ):
                    raise AssertionError(f"{path.relative_to(ROOT)}:{node.lineno} parses '_vs_'")


def test_compare_family_is_typed_pairs_in_report_order() -> None:
    from studies.compare.records import family, fixed_rule

    def rule(key: str) -> Rule:
        return make_rule("fixed", {"close_time_s": 1.0}, key=key)

    keys = ("policy", "fixed", "scenario_aware", "policy_deterministic", "random_close",
            "median_close", "second_policy", "second_policy_random_close",
            "second_policy_median_close")  # fmt: skip
    rules = {k: rule(k) for k in keys} | {"fixed": fixed_rule(24.15)}
    pairs = family(rules, "stochastic")
    assert all(isinstance(p, RulePair) for p in pairs)
    assert [p.name for p in pairs] == [
        "policy_vs_fixed",
        "policy_vs_scenario_aware",
        "scenario_aware_vs_fixed",
        "policy_vs_random_close",
        "policy_vs_median_close",
        "policy_deterministic_vs_fixed",
        "policy_deterministic_vs_scenario_aware",
        "policy_deterministic_vs_policy",
        "second_policy_vs_fixed",
        "second_policy_vs_scenario_aware",
        "second_policy_vs_second_policy_random_close",
        "second_policy_vs_second_policy_median_close",
        "policy_vs_second_policy",
    ]
    assert pairs[0].b.rule_id == "fixed:24.15"
    without = {k: r for k, r in rules.items() if k != "scenario_aware"}
    assert "scenario_aware" not in {p.b.key for p in family(without, "stochastic")}


def test_shared_flights_take_rules_as_data(tiny_config: CaptureConfig, tmp_path: Path) -> None:
    from reliability.rule_flights import estimate_rules

    fixed = make_rule("fixed", {"close_time_s": 15.0})
    control = make_rule("random_close", {"close_times_s": [14.0, 16.0, None]}, key="ctl")
    sim = ScenarioBumpSimulator()
    mc = MonteCarlo(config=tiny_config, simulator=sim, store=tmp_path / "runs.sqlite")
    got = estimate_rules([fixed, control], Scenario(distance_m=30.0), 8, 5, mc=mc, n_bootstrap=0)
    assert [e.rule_id for e in got] == ["fixed:15.0", control.rule_id]
    for rule, est in zip((fixed, control), got, strict=True):
        bare = MonteCarlo(config=tiny_config, simulator=sim)
        alone = estimate(rule.closing, Scenario(30.0), 8, 5, rule_id="x", mc=bare, n_bootstrap=0)
        assert [r["success"] for r in est.records] == [r["success"] for r in alone.records]
        assert [r["close_time_s"] for r in est.records] == [
            r["close_time_s"] for r in alone.records
        ]


def test_fixed_close_time_of_inverts_the_fixed_id() -> None:
    from reliability.rules import fixed_close_time_of

    for t in (24.15, 25.200000000000003, 0.0, 16.0):
        assert fixed_close_time_of(make_rule("fixed", {"close_time_s": t}).rule_id) == t
    assert fixed_close_time_of("fixed:16") == 16.0  # the older ids of docs/results/fidelity
    for rid in ("policy:abc", "fixed:x", "fixed:nan", "state-blind:1", "distance-below:3.0"):
        assert fixed_close_time_of(rid) is None
