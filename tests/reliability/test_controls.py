"""reliability.controls: the state-blind controls draw per run from the given close times,
reproducibly (common random numbers), and close at the drawn time in the capture code."""

from __future__ import annotations

import math

import numpy as np
import pytest

from capture.config import CaptureConfig
from capture.scenario import Scenario
from reliability import EmpiricalCloseTimeRule, estimate, median_close_time, state_blind_controls
from reliability.context import MonteCarlo


def test_draws_are_seeded_by_the_run_and_follow_the_distribution() -> None:
    times = [12.0, 20.0, 20.0, 31.5, None]
    rule, median = state_blind_controls(times)
    # the median as an observed close time: 4 closing runs, the smallest t with >= 2 by t
    assert median == 20.0 and median_close_time([12.0, 14.0, 30.0]) == 14.0
    again = EmpiricalCloseTimeRule(list(reversed(times)))  # order does not matter
    assert again.rule_id == rule.rule_id and rule.rule_id.startswith("state-blind:")
    draws = [rule.close_time_for(7, i) for i in range(4000)]
    assert draws == [again.close_time_for(7, i) for i in range(4000)]  # same bits per run
    assert draws != [rule.close_time_for(8, i) for i in range(4000)]  # another study seed
    # frequencies: 1/5 each for 12, 31.5 and never, 2/5 for 20 (4000 draws: sd <= 0.008)
    freq = {t: draws.count(t) / 4000 for t in (12.0, 20.0, 31.5, None)}
    assert freq[20.0] == pytest.approx(0.4, abs=0.03)
    for t in (12.0, 31.5, None):
        assert freq[t] == pytest.approx(0.2, abs=0.03)
    # the draw is independent of the scenario / noise streams: a fixed stream, not theirs
    ss = np.random.SeedSequence(7, spawn_key=(0, 4))
    k = np.random.default_rng(ss).integers(5)
    assert draws[0] == [12.0, 20.0, 20.0, 31.5, None][int(k)]


def test_bad_close_times() -> None:
    with pytest.raises(ValueError, match="empty"):
        EmpiricalCloseTimeRule([])
    with pytest.raises(ValueError, match="finite times >= 0"):
        EmpiricalCloseTimeRule([1.0, -2.0])
    with pytest.raises(ValueError, match="no run closed"):
        median_close_time([None, math.nan])


@pytest.mark.slow  # 3 physics runs on the small net
def test_control_closes_at_its_drawn_time_in_the_capture_code(small_config: CaptureConfig) -> None:
    rule, median = state_blind_controls([0.5, 1.0, 1.5])
    est = estimate(rule, Scenario(distance_m=30.0), 3, seed=11, mc=MonteCarlo(config=small_config))
    for r in est.records:
        assert r["close_time_s"] == pytest.approx(rule.close_time_for(11, r["sample_index"]))
    assert est.rule_id == rule.rule_id and median == 1.0
