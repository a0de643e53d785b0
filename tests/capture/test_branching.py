"""Reuse of shared flight (capture.branching): bit-identical to running from scratch."""

from __future__ import annotations

import json

import pytest

from capture import Scenario, simulate
from capture.branching import SharedFlight, simulate_close_times
from capture.config import CaptureConfig


def _fields(outcome: object) -> str:
    return json.dumps(outcome.physics_fields())  # type: ignore[attr-defined]


@pytest.mark.slow  # five physics runs, each against capture.simulate
def test_branches_bit_identical_to_simulate(small_config: CaptureConfig) -> None:
    scenario = Scenario(distance_m=30.0, angular_velocity_rad_s=(0.0, 0.05, -0.03))
    # Unsorted, with a repeat and t = 0, to check ordering and the step-0 close.
    times = [12.0, 0.0, 6.25, 12.0, 9.5]
    branched = simulate_close_times(scenario, times, 4, 2, config=small_config)
    assert [o.close_time_s for o in branched] == times
    for t, out in zip(times, branched, strict=True):
        ref = simulate(scenario, t, 4, 2, config=small_config)
        assert _fields(out) == _fields(ref), f"close time {t} s differs from capture.simulate"
    # The branches differ from one another (the test can fail on a state leak).
    assert len({_fields(o) for o in branched}) == 4


def test_shared_flight_order_and_range(small_config: CaptureConfig) -> None:
    flight = SharedFlight(Scenario(), seed=0, config=small_config)
    flight.branch(1.0)
    assert flight.time_s == pytest.approx(1.0)
    with pytest.raises(ValueError, match=r"close_time_s = 0\.5 is before the current flight"):
        flight.branch(0.5)
    with pytest.raises(ValueError, match=r"close_time_s = 61\.0 .*\[0, 60\]"):
        flight.branch(61.0)


@pytest.mark.parametrize("bad", [-1.0, 60.5, float("nan")])
def test_simulate_close_times_rejects_out_of_range(small_config: CaptureConfig, bad: float) -> None:
    with pytest.raises(ValueError, match=r"close_times_s entry .* outside the allowed range"):
        simulate_close_times(Scenario(), [10.0, bad], 0, config=small_config)


def test_empty_close_times(small_config: CaptureConfig) -> None:
    assert simulate_close_times(Scenario(), [], 0, config=small_config) == []
