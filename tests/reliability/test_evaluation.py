"""reliability.evaluation: a study as data, rules x run sets evaluated into estimates and one
typed outcome table, each (run set, rule) the estimate reliability.estimate gives alone."""

from __future__ import annotations

from pathlib import Path

import pytest

from capture.config import CaptureConfig
from capture.scenario import DoESampler, Scenario
from reliability import MonteCarlo, ResultStore, estimate
from reliability.evaluation import RunSet, evaluate
from reliability.rules import make_rule
from surrogates.synthetic import ScenarioBumpSimulator


def test_rules_by_run_sets(tiny_config: CaptureConfig, tmp_path: Path) -> None:
    sim = ScenarioBumpSimulator()
    rules = [
        make_rule("fixed", {"close_time_s": 15.0}),
        make_rule("distance_below", {"distance_m": 30.0, "min_time_s": 14.0}, key="near"),
    ]
    sets = [
        RunSet("nominal", "t:nominal", Scenario(distance_m=30.0), 3, 7),
        RunSet("doe", "t:doe", DoESampler(), 6, 8),
    ]
    store = tmp_path / "runs.sqlite"
    said: list[str] = []
    mc = MonteCarlo(config=tiny_config, simulator=sim, store=store)
    ev = evaluate(rules, sets, mc=mc, n_bootstrap=0, say=said.append)
    assert list(ev.estimates) == ["nominal", "doe"] and list(ev.estimates["doe"]) == [
        "fixed",
        "near",
    ]
    assert said[0] == "nominal: fixed close time (BO) (fixed:15.0), 3 runs"
    for rs in sets:
        for rule in rules:
            got = ev.estimates[rs.name][rule.key]
            bare = MonteCarlo(config=tiny_config, simulator=sim)
            alone = estimate(rule.closing, rs.scenarios, rs.n, rs.seed, rule_id="x", mc=bare)
            assert [r["success"] for r in got.records] == [r["success"] for r in alone.records]
            assert got.rule_id == rule.rule_id
    with ResultStore(store) as db:
        assert sorted(s["name"] for s in db.studies()) == ["t:doe", "t:nominal"]
    table = ev.table()
    assert len(table) == 2 * (3 + 6)
    assert set(zip(table["study"], table["rule_key"], table["rule_kind"], strict=True)) == {
        (s, k, kind)
        for s in ("t:nominal", "t:doe")
        for k, kind in (("fixed", "fixed"), ("near", "distance_below"))
    }
    with pytest.raises(ValueError, match="must each be unique"):
        evaluate([rules[0], rules[0]], sets, mc=mc)


def test_bad_run_sets_are_one_line() -> None:
    with pytest.raises(ValueError, match=r"RunSet\.n = 0 must be an integer >= 1"):
        RunSet("a", "s", DoESampler(), 0, 1)
    with pytest.raises(ValueError, match=r"RunSet\.seed = -1 must be an integer >= 0"):
        RunSet("a", "s", DoESampler(), 3, -1)
    with pytest.raises(ValueError, match=r"RunSet\.study = '' must be a non-empty string"):
        RunSet("a", "", DoESampler(), 3, 1)
    with pytest.raises(ValueError, match="must be a Scenario or a DoESampler, got float"):
        RunSet("a", "s", 30.0, 3, 1)  # type: ignore[arg-type]


def test_capture_rules_share_flights_and_equal_their_own_estimates(
    tiny_config: CaptureConfig,
) -> None:
    rules = [
        make_rule("fixed", {"close_time_s": 0.3}, key="early"),
        make_rule("fixed", {"close_time_s": 0.3}, key="early_again"),  # one stored id, run once
        make_rule("fixed", {"close_time_s": 0.45}, key="late"),
    ]
    sets = (RunSet("doe", "ev:doe", DoESampler(), n=2, seed=5),)
    ev = evaluate(rules, sets, mc=MonteCarlo(config=tiny_config), n_bootstrap=0)
    got = ev.estimates["doe"]
    assert got["early"] is got["early_again"]
    for key, t in (("early", 0.3), ("late", 0.45)):
        alone = estimate(t, DoESampler(), 2, 5, mc=MonteCarlo(config=tiny_config), n_bootstrap=0)
        assert [r["cqi"] for r in got[key].records] == [r["cqi"] for r in alone.records]
    assert len(ev.table().to_pandas()) == 6  # one row a run and rule key


def test_a_run_set_with_its_own_config_is_that_configs_estimate(
    tiny_config: CaptureConfig, tmp_path: Path
) -> None:
    import dataclasses

    stiff = dataclasses.replace(
        tiny_config, net=dataclasses.replace(tiny_config.net, thread_stiffness_n_per_m=2.0e5)
    )
    rules = [make_rule("fixed", {"close_time_s": t}, key=f"at_{t:g}") for t in (0.3, 0.45)]
    nominal = Scenario.nominal()
    sets = [
        RunSet("stiff", "ev:stiff", nominal, 2, 3, config=stiff),
        RunSet("default", "ev:default", nominal, 2, 3),  # None: the evaluation's config
    ]
    shared, alone = tmp_path / "shared.sqlite", tmp_path / "alone.sqlite"
    ev = evaluate(rules, sets, mc=MonteCarlo(config=tiny_config, store=shared), n_bootstrap=0)
    assert ev.run_sets["stiff"].config is stiff and ev.run_sets["default"].config is None

    def outcome(record: dict[str, object]) -> dict[str, object]:  # all but the timings
        return {k: v for k, v in record.items() if "wall" not in k and "cpu" not in k}

    for rs, config in ((sets[0], stiff), (sets[1], tiny_config)):
        for rule in rules:
            mc = MonteCarlo(config=config, store=alone, study=rs.study)
            own = estimate(rule, rs.scenarios, rs.n, rs.seed, mc=mc, n_bootstrap=0)
            got = ev.estimates[rs.name][rule.key]
            assert got.rule_id == own.rule_id == rule.rule_id
            assert [outcome(r) for r in got.records] == [outcome(r) for r in own.records]
    stiff_cqi = [r["cqi"] for r in ev.estimates["stiff"]["at_0.45"].records]
    assert stiff_cqi != [r["cqi"] for r in ev.estimates["default"]["at_0.45"].records]
    # the same studies (ids hash the config) and rule ids in both stores
    stored = []
    for path in (shared, alone):
        with ResultStore(path) as db:
            stored.append(
                sorted(
                    (s["name"], s["study_id"], tuple(db.rules(s["study_id"]))) for s in db.studies()
                )
            )
    assert stored[0] == stored[1] and len(stored[0]) == 2
    with pytest.raises(ValueError, match=r"RunSet\.config must be a CaptureConfig or None, got"):
        RunSet("a", "s", DoESampler(), 3, 1, config=30.0)  # type: ignore[arg-type]
