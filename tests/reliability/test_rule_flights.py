"""reliability.rule_flights: several closing rules estimated on shared flights give each rule
the estimate reliability.estimate gives it alone, stored so that either resumes the other."""

from __future__ import annotations

import numpy as np
import pytest

import capture.sim
import reliability.rule_flights as rule_flights
from capture import DoESampler
from capture.config import CaptureConfig
from capture.records import Observation
from reliability import MonteCarlo, estimate
from reliability.controls import EmpiricalCloseTimeRule
from reliability.rule_flights import estimate_rules
from reliability.runners import LokyRunner
from reliability.store import ResultStore
from reliability.synthetic import BernoulliSimulator

SEED, N = 17, 3


def _spinning(obs: Observation) -> bool:
    """A state-aware rule: close once 0.35 s have passed and the observed spin is not tiny."""
    return bool(obs.time_s >= 0.35 and np.linalg.norm(obs.target_angular_velocity_rad_s) > 1e-3)


def _rules() -> tuple[list[object], list[str | None]]:
    control = EmpiricalCloseTimeRule([0.2, 0.3, 0.45])
    return [0.3, _spinning, control, 0.45], [None, "spinning", "random-test", None]


def test_each_rule_gets_its_own_estimate_and_the_runs_are_shared_in_the_store(
    tmp_path, tiny_config: CaptureConfig, monkeypatch: pytest.MonkeyPatch
) -> None:  # type: ignore[no-untyped-def]
    rules, ids = _rules()
    store = tmp_path / "runs.sqlite"
    mc = MonteCarlo(config=tiny_config, store=store)
    shared = estimate_rules(rules, DoESampler(), N, SEED, mc=mc, rule_ids=ids, n_bootstrap=0)  # type: ignore[arg-type]
    assert [e.rule_id for e in shared] == ["fixed:0.3", "spinning", "random-test", "fixed:0.45"]
    # each equals the rule estimated alone, without a store (nothing read back)
    for rule, rid, est in zip(rules, ids, shared, strict=True):
        alone = estimate(
            rule,
            DoESampler(),
            N,
            SEED,
            mc=MonteCarlo(config=tiny_config),
            rule_id=rid,
            n_bootstrap=0,
        )  # type: ignore[arg-type]
        fields = ("cqi", "success", "close_time_s", "diverged", "end_time_s")
        assert [tuple(r[f] for f in fields) for r in est.records] == [
            tuple(r[f] for f in fields) for r in alone.records
        ], rid
    # the rules closed at different instants (the test would not see a mixed-up branch)
    assert len({r["close_time_s"] for e in shared for r in e.records}) >= 3

    # stored under the ids estimate() reads: it resumes them and simulates nothing
    def no_run(*args: object, **kwargs: object) -> None:
        raise AssertionError("a stored run was simulated again")

    monkeypatch.setattr(capture.sim, "simulate_recorded", no_run)
    again = estimate(0.45, DoESampler(), N, SEED, mc=mc, n_bootstrap=0)
    assert again.p_hat == shared[3].p_hat
    # and a rule added later flies only for itself
    monkeypatch.setattr(rule_flights, "fly_rules", _only_rules_of_size(1))
    more = estimate_rules([0.3, 0.35], DoESampler(), N, SEED, mc=mc, n_bootstrap=0)
    assert more[0].records == shared[0].records
    with ResultStore(store) as db:
        assert set(db.rules(db.studies()[0]["study_id"])) >= {"fixed:0.35", "spinning"}


def _only_rules_of_size(size: int):  # type: ignore[no-untyped-def]
    real = rule_flights.fly_rules

    def fly(task: rule_flights.FlightTask) -> list[object]:
        assert len(task.rules) == size, task.rules
        return real(task)  # type: ignore[return-value]

    return fly


def test_bad_rule_lists_are_refused(tiny_config: CaptureConfig) -> None:
    mc = MonteCarlo(config=tiny_config)
    with pytest.raises(ValueError, match="empty"):
        estimate_rules([], DoESampler(), 1, mc=mc)
    with pytest.raises(ValueError, match=r"share the id .fixed:0\.3."):
        estimate_rules([0.3, 0.3], DoESampler(), 1, mc=mc)
    with pytest.raises(ValueError, match="outside the allowed range"):
        estimate_rules([0.3, 999.0], DoESampler(), 1, mc=mc)
    with pytest.raises(ValueError, match="rule_ids has 1 entries for 2"):
        estimate_rules([0.3, 0.4], DoESampler(), 1, mc=mc, rule_ids=["a"])


def test_a_synthetic_simulator_estimates_each_rule_alone() -> None:
    mc = MonteCarlo(simulator=BernoulliSimulator(0.5, ((16.0, 0.2), (24.0, 0.8))))
    shared = estimate_rules([16.0, 24.0], DoESampler(), 20, 3, mc=mc, n_bootstrap=0)
    alone = [estimate(t, DoESampler(), 20, 3, mc=mc, n_bootstrap=0) for t in (16.0, 24.0)]
    assert [e.p_hat for e in shared] == [e.p_hat for e in alone]


@pytest.mark.slow  # two loky worker processes
def test_the_same_estimates_on_two_workers(tiny_config: CaptureConfig) -> None:
    rules, ids = _rules()
    serial = estimate_rules(
        rules, DoESampler(), N, SEED, mc=MonteCarlo(config=tiny_config), rule_ids=ids, n_bootstrap=0
    )  # type: ignore[arg-type]
    with LokyRunner(2) as runner:
        mc = MonteCarlo(config=tiny_config, runner=runner)
        parallel = estimate_rules(rules, DoESampler(), N, SEED, mc=mc, rule_ids=ids, n_bootstrap=0)  # type: ignore[arg-type]
    for a, b in zip(serial, parallel, strict=True):
        assert [r["cqi"] for r in a.records] == [r["cqi"] for r in b.records]
