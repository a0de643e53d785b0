"""Counterfactual flights (capture.flights): every rule's outcome on a recorded flight is
bit-identical to the same rule simulated directly, and the flight captures each distinct close
instant once."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from capture import DoESampler, simulate
from capture.config import CaptureConfig
from capture.flights import FlightRecord, close_step, evaluate_rules
from capture.records import Observation

SEED, INDEX = 13, 2


def _near(threshold_m: float) -> Callable[[Observation], bool]:
    """Close when the observed target is within ``threshold_m`` of the corners' mean (along
    the launch axis): a state-aware rule that reads noisy observations."""

    def rule(obs: Observation) -> bool:
        gap = obs.target_position_m[2] - obs.corner_positions_m[:, 2].mean()
        return bool(gap < threshold_m)

    return rule


class _RandomClose:
    """An episodic rule with its own random draws keyed by the run (like a sampled policy):
    closes at each decision with probability p once past ``after_s``."""

    def __init__(self, p: float, after_s: float) -> None:
        self.p, self.after_s = p, after_s

    def new_episode(self, seed: int, sample_index: int) -> Callable[[Observation], bool]:
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(sample_index, 99)))

        def decide(obs: Observation) -> bool:
            # reads the observation's noisy spin, so a shifted noise stream would show
            return bool(obs.time_s >= self.after_s and rng.random() < self.p) and bool(
                np.isfinite(obs.target_angular_velocity_rad_s).all()
            )

        return decide


def _scenario_aware() -> object:
    """A scenario-aware rule (GP of close time on the launch-time scenario estimate) whose
    close time grows with the observed distance, 1.0-1.5 s over the DoE's 25-35 m: it reads
    the launch observation's noise and closes off the fixed times' instants."""
    from surrogates.features import DEFAULT_FEATURES
    from surrogates.scenario_aware import ScenarioAwareCloseTime

    rng = np.random.default_rng(5)
    x = rng.uniform(0.0, 0.1, size=(12, len(DEFAULT_FEATURES)))
    x[:, 0] = np.linspace(25.0, 35.0, 12)  # distance_m
    return ScenarioAwareCloseTime((0.5, 2.0), n_restarts_optimizer=0).fit(
        x, 1.0 + 0.05 * (x[:, 0] - 25.0)
    )


@pytest.fixture(scope="module")
def rules() -> list[object]:
    # fixed times on and off the decision grid (0.1 s), a state-aware rule, an episodic
    # random rule, a rule that never closes, None, and a scenario-aware rule
    return [
        1.0, 1.55, 0.0, _near(4.0), _RandomClose(0.3, 0.5), lambda obs: False, None,
        _scenario_aware(), 1.0,
    ]  # fmt: skip


@pytest.mark.slow  # each rule is also simulated directly, two of them to the 60 s deadline
def test_every_rule_on_a_flight_is_bit_identical_to_simulating_it(
    small_config: CaptureConfig, rules: list[object]
) -> None:
    scenario = DoESampler().scenario_for_run(SEED, INDEX)
    flight = FlightRecord(scenario, SEED, INDEX, config=small_config)
    outs = evaluate_rules(flight, rules)  # type: ignore[arg-type]
    for rule, out in zip(rules, outs, strict=True):
        direct = simulate(scenario, rule, SEED, INDEX, config=small_config)  # type: ignore[arg-type]
        assert out.physics_fields() == direct.physics_fields(), rule
    closed = [o.close_time_s for o in outs]
    assert closed[0] == closed[-1] == pytest.approx(1.0)
    assert closed[5] is None and closed[6] is None  # never closed: ended at the deadline
    assert outs[5].end_time_s == pytest.approx(small_config.closing.close_deadline_s)
    # the state-aware, random and scenario-aware rules closed somewhere else than the fixed times
    assert len({c for c in closed if c is not None}) >= 5
    assert closed[7] not in (closed[0], closed[1])


def test_the_observations_are_those_a_rule_sees_in_simulate(small_config: CaptureConfig) -> None:
    scenario = DoESampler().scenario_for_run(SEED, INDEX)
    seen: list[Observation] = []

    def spy(obs: Observation) -> bool:
        seen.append(obs)
        return obs.time_s >= 0.95

    simulate(scenario, spy, SEED, INDEX, config=small_config)
    flight = FlightRecord(scenario, SEED, INDEX, config=small_config)
    assert close_step(spy, flight) == round(1.0 / small_config.sim.timestep_s)
    assert len(seen) == 2 * 11  # once in simulate, once on the flight: instants 0 .. 1.0 s
    for k, direct in enumerate(seen[:11]):
        recorded = flight.observation(k)
        assert recorded is not None
        assert recorded.time_s == direct.time_s
        np.testing.assert_array_equal(recorded.corner_positions_m, direct.corner_positions_m)
        np.testing.assert_array_equal(
            recorded.target_orientation_rad, direct.target_orientation_rad
        )
    assert flight.observation(flight.n_decision_instants) is None  # past the deadline


def test_branches_in_any_order_and_bad_steps(small_config: CaptureConfig) -> None:
    scenario = DoESampler().scenario_for_run(SEED, INDEX)
    flight = FlightRecord(scenario, SEED, INDEX, config=small_config)
    late = flight.outcome_at_step(900)
    early = flight.outcome_at_step(300)  # earlier than the flight's head: from a snapshot
    again = flight.outcome_at_step(900)
    assert late.physics_fields() == again.physics_fields()
    assert (
        early.physics_fields()
        == simulate(scenario, 0.5, SEED, INDEX, config=small_config).physics_fields()
    )
    with pytest.raises(ValueError, match="outside"):
        flight.outcome_at_step(flight.deadline_step + 1)


@pytest.mark.slow  # builds a PPO policy (torch) and simulates each action mode directly
def test_a_policy_in_each_action_mode_on_a_flight(tmp_path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    import math

    import torch

    from policy.config import PolicyConfig
    from policy.rule import ACTION_MODES, PolicyClosingRule
    from policy.serialization import save_policy
    from policy.train import _model_meta, capture_config_of
    from tests.helpers import small_policy_config, zeroed_policy

    base = small_policy_config(tmp_path, {"n_steps": 64}, {"total_steps": 64, "n_envs": 1})
    window = {"decision_interval_s": 0.5, "close_window_s": [1.0, 4.0]}
    cfg = PolicyConfig.from_dict({"env": window}, base=base)
    model = zeroed_policy(cfg)
    with torch.no_grad():  # P[close] = 0.2 at every decision, whatever it observes
        model.policy.action_net.bias[1] = math.log(0.2 / 0.8)
    path = save_policy(model.policy, tmp_path / "p.safetensors", _model_meta(cfg, 0))
    config = capture_config_of(cfg)
    scenario = DoESampler().scenario_for_run(SEED, INDEX)
    rules = [PolicyClosingRule(path, mode) for mode in ACTION_MODES]
    flight = FlightRecord(scenario, SEED, INDEX, config=config)
    for rule, out in zip(rules, evaluate_rules(flight, rules), strict=True):  # type: ignore[arg-type]
        direct = simulate(scenario, rule, SEED, INDEX, config=config)  # type: ignore[arg-type]
        assert out.physics_fields() == direct.physics_fields(), rule.actions


def test_a_flight_that_diverges_gives_every_rule_the_diverged_run(
    small_config: CaptureConfig,
) -> None:
    """A deliberately unstable step: the flight diverges before any close, and every rule's
    outcome is the diverged run simulate() records (never dropped, never raised)."""
    import dataclasses

    unstable = dataclasses.replace(
        small_config, sim=dataclasses.replace(small_config.sim, timestep_s=0.01)
    )
    scenario = DoESampler().scenario_for_run(SEED, INDEX)
    flight = FlightRecord(scenario, SEED, INDEX, config=unstable)
    rules: list[object] = [5.0, _near(4.0), None]
    outs = evaluate_rules(flight, rules)  # type: ignore[arg-type]
    for rule, out in zip(rules, outs, strict=True):
        direct = simulate(scenario, rule, SEED, INDEX, config=unstable)  # type: ignore[arg-type]
        assert direct.diverged and out.diverged
        assert out.physics_fields() == direct.physics_fields(), rule
    assert flight.observation(flight.n_decision_instants - 1) is None
