"""Seed Eq. (1), Eq. (2) and Table 3 against hand-computed values (policy.reward)."""

from __future__ import annotations

import math

import pytest

from policy.reward import (
    OBJECTIVES,
    SEED_STAGES,
    STAGE_BOUNDARIES,
    Objective,
    StepCoefficients,
    end_reward,
    episode_mean_reward,
    position_mismatch,
    premature,
    premature_penalty,
    relative_mismatch,
    reliability_reward,
    stage_for_step,
    step_reward,
    time_shaping,
)

C = StepCoefficients()


def test_table3_values() -> None:
    assert (C.w1, C.w2, C.w3, C.w4, C.c1, C.c2, C.c3, C.c4, C.c5, C.t1_s, C.t2_s) == (
        0.025, 0.025, 0.2, 0.125, 3, 3, 5, 2, 2, 15, 20
    )  # fmt: skip
    rows = [
        (e.w1, e.w2, e.w3, e.w4, e.c1, e.c2, e.c3, e.c4, e.c5, e.c6)
        for e in (s.end for s in SEED_STAGES)
    ]
    assert rows == [
        (0.05, 0.05, 0.4, 0.125, 3, 4, 6, 0, 50, 0),
        (0.1, 0.1, 0.8, 0.25, 3, 3, 6, 0, 50, 0),
        (1, 1, 8, 2.5, 3, 3, 6, 0, 50, -50),
        (2, 2, 16, 5, 3, 3, 3, 2, 100, -50),
    ]
    assert all(s.step == C for s in SEED_STAGES)
    assert STAGE_BOUNDARIES == (66_000, 300_000, 800_000)


@pytest.mark.parametrize(
    ("steps", "stage"),
    [
        (0, 0),
        (65_999, 0),
        (66_000, 1),
        (299_999, 1),
        (300_000, 2),
        (799_999, 2),
        (800_000, 3),
        (1_499_999, 3),
        (5_000_000, 3),
    ],
)
def test_stage_for_step(steps: int, stage: int) -> None:
    assert stage_for_step(steps) == stage


@pytest.mark.parametrize("bad", [-1, 1.5, True, "10"])
def test_stage_for_step_rejects_bad_counts(bad: object) -> None:
    with pytest.raises(ValueError, match="global_step"):
        stage_for_step(bad)  # type: ignore[arg-type]


def test_terms() -> None:
    assert relative_mismatch(50.0, 100.0) == pytest.approx(0.5)
    assert relative_mismatch(150.0, 100.0) == pytest.approx(0.5)
    assert position_mismatch([0, 0, 20], [0, 0, 30], 10.4) == pytest.approx(10 / 10.4)
    assert position_mismatch([3, 4, 30], [0, 0, 30], 10.0) == pytest.approx(0.5)
    assert position_mismatch([0, 0, 20], [0, 0, 30], 10.4, "magnitude_ratio") == pytest.approx(
        2 / 3
    )
    with pytest.raises(ValueError, match="target area"):
        relative_mismatch(1.0, 0.0, "area")
    with pytest.raises(ValueError, match="position mode"):
        position_mismatch([0, 0, 1], [0, 0, 2], 1.0, "ratio")  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("t", "expected"),
    [(0.0, 0.16), (10.0, 4.16), (15.0, 6.16), (20.0, 6.16), (30.0, 4.72), (60.0, -16.88)],
)
def test_time_shaping(t: float, expected: float) -> None:
    # 0.4 (min(t, 15) - 4.6) - (0.12 (max(t, 20) - 20))^2 + 2
    assert time_shaping(t) == pytest.approx(expected)


def test_step_reward_by_hand() -> None:
    # 0.025 (3 - 0.5) + 0.025 (3 - 0.25) + 0.2 (5 - 1) + 0.125 (0 - 2) + 4.16
    r = step_reward(10.0, 0.5, 0.25, 1.0, 0)
    assert r == pytest.approx(0.0625 + 0.06875 + 0.8 - 0.25 + 4.16)
    # locked pairs count: 0.125 (12 - 2) instead of -0.25
    assert step_reward(10.0, 0.5, 0.25, 1.0, 12) - r == pytest.approx(1.5)


def test_premature_closing_penalty() -> None:
    assert premature_penalty(5.0) == pytest.approx(-100.0)
    assert step_reward(5.0, 0.5, 0.5, 2.0, 0, premature_close=True) == pytest.approx(-100.0)
    assert step_reward(9.0, 0.5, 0.5, 2.0, 0, premature_close=True, close_time_s=2.0) == (
        pytest.approx(-169.0)
    )
    # Eq. (2): t_close < 15 s and (net 12 m or corner mean 10 m off)
    assert premature(True, 5.0, 13.0, 0.0)
    assert premature(True, 5.0, 11.0, 10.5)
    assert not premature(True, 5.0, 11.0, 9.0)
    assert not premature(True, 15.0, 30.0, 30.0)
    assert not premature(False, 5.0, 30.0, 30.0)


def test_end_reward_closed() -> None:
    # stage 3: 2 (3 - 0.2) + 2 (3 - 0.1) + 16 (3 - 0.05) + 5 (12 - 2) + 100
    assert end_reward(True, SEED_STAGES[3].end, 0.2, 0.1, 0.05, 12) == pytest.approx(208.6)
    # stage 0: 0.05 (3 - 1) + 0.05 (4 - 1) + 0.4 (6 - 2) + 0.125 (6 - 0) + 50
    assert end_reward(True, SEED_STAGES[0].end, 1.0, 1.0, 2.0, 6) == pytest.approx(52.6)
    with pytest.raises(ValueError, match="position_term"):
        end_reward(True, SEED_STAGES[0].end, 1.0, 1.0, None, 6)


def test_end_reward_never_closed_is_c6() -> None:
    assert [end_reward(False, s.end) for s in SEED_STAGES] == [0.0, 0.0, -50.0, -50.0]


def test_episode_mean_reward() -> None:
    assert episode_mean_reward([1.0, 2.0, 3.0], 4.0) == pytest.approx(10 / 3)
    with pytest.raises(ValueError, match="n_steps"):
        episode_mean_reward([], 1.0)
    with pytest.raises(ValueError, match="r_end"):
        episode_mean_reward([1.0], math.nan)


def test_reliability_reward_by_hand() -> None:
    # 1[success] - 0.01 * min(CQI, 5)
    assert reliability_reward(True, 1.2) == pytest.approx(1.0 - 0.012)
    assert reliability_reward(True, 6.0) == pytest.approx(0.95)  # clipped at 5
    assert reliability_reward(False, 2.0) == pytest.approx(-0.02)
    assert reliability_reward(False, None) == pytest.approx(-0.05)  # diverged: CQI = c
    assert reliability_reward(False, math.nan) == pytest.approx(-0.05)
    assert reliability_reward(True, 2.0, cqi_weight=0.1, cqi_clip=3.0) == pytest.approx(0.8)
    # any success outranks any failure
    assert reliability_reward(True, 1e9) > reliability_reward(False, 0.0)


def test_objective_settings() -> None:
    assert Objective().gamma == 0.999 == OBJECTIVES["seed"]
    rel = Objective("reliability")
    assert rel.gamma == 1.0 and rel.terminal_reward(True, 1.0) == pytest.approx(0.99)
    with pytest.raises(ValueError, match="objective = 'cqi'"):
        Objective("cqi")
    with pytest.raises(ValueError, match=r"cqi_weight = 0.2 must be in \[0, 1/cqi_clip\)"):
        Objective("reliability", cqi_weight=0.2)


def _discounted(rewards: list[float], gamma: float) -> float:
    return sum(gamma**k * r for k, r in enumerate(rewards))


def test_returns_by_hand_for_both_objectives() -> None:
    # An episode of three decisions at 0, 0.1, 0.2 s, closing at the third, its terms known.
    c, end = SEED_STAGES[3].step, SEED_STAGES[3].end
    states = [(0.0, 0.9, 0.8, 2.9, 0), (0.1, 0.85, 0.75, 2.8, 0), (0.2, 0.8, 0.7, 2.7, 0)]
    r = [step_reward(t, v, a, p, n, c) for t, v, a, p, n in states]
    # r(0) by hand: 0.025(3 - .9) + 0.025(3 - .8) + 0.2(5 - 2.9) + 0.125(0 - 2) + 0.4(0 - 4.6) + 2
    assert r[0] == pytest.approx(0.0525 + 0.055 + 0.42 - 0.25 - 1.84 + 2.0)
    r_end = end_reward(True, end, 0.1, 0.2, 0.05, 12)
    assert r_end == pytest.approx(2 * 2.9 + 2 * 2.8 + 16 * 2.95 + 5 * 10 + 100)
    seed_rewards = [r[0], r[1], r[2] + r_end]
    g = Objective("seed").gamma
    expected = r[0] + 0.999 * r[1] + 0.999**2 * (r[2] + r_end)
    assert _discounted(seed_rewards, g) == pytest.approx(expected)
    # reliability: zeros, then the terminal reward; gamma = 1, so every step's return is R
    rel = Objective("reliability")
    rel_rewards = [0.0, 0.0, rel.terminal_reward(True, 0.8)]
    for k in range(3):
        assert _discounted(rel_rewards[k:], rel.gamma) == pytest.approx(1.0 - 0.008)
