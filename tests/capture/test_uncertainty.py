"""Tests for capture.uncertainty (seed Table 5 noise and its random streams)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from capture.uncertainty import (
    N_CORNERS,
    OneShotNoise,
    RunNoise,
    StepNoise,
    UncertaintyModel,
    run_seed_sequence,
)

PI36 = math.pi / 36
N_DRAWS = 20_000


# ----------------------------------------------------------------------------- model
def test_defaults_match_seed_table5() -> None:
    m = UncertaintyModel.seed_table5()
    assert m == UncertaintyModel()
    assert m.target_orientation_margin_rad == (PI36, PI36, PI36)
    assert m.target_angular_velocity_margin_rad_s == (PI36, PI36, PI36)
    assert m.corner_position_margin_m == (0.1, 0.1, 0.25)
    assert m.target_position_margin_m == (0.1, 0.1, 0.25)
    assert m.launch_velocity_margin_m_s == (0.05, 0.05, 0.1)
    assert m.close_delay_margin_s == 0.2
    assert not m.is_exact
    assert UncertaintyModel.none().is_exact


@pytest.mark.parametrize(
    "field",
    [
        "target_orientation_margin_rad",
        "target_angular_velocity_margin_rad_s",
        "corner_position_margin_m",
        "target_position_margin_m",
        "launch_velocity_margin_m_s",
    ],
)
def test_vector_margin_validation(field: str) -> None:
    with pytest.raises(ValueError, match=field):
        UncertaintyModel(**{field: (0.1, -0.01, 0.1)})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=field):
        UncertaintyModel(**{field: (0.1, float("nan"), 0.1)})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=field):
        UncertaintyModel(**{field: (0.1, 0.1)})  # type: ignore[arg-type]


@pytest.mark.parametrize("bad", [-0.1, float("inf"), float("nan")])
def test_close_delay_validation(bad: float) -> None:
    with pytest.raises(ValueError, match="close_delay_margin_s"):
        UncertaintyModel(close_delay_margin_s=bad)


def test_dict_round_trip_and_unknown_key() -> None:
    m = UncertaintyModel(corner_position_margin_m=(0.2, 0.2, 0.3), close_delay_margin_s=0.5)
    d = m.to_dict()
    assert d["corner_position_margin_m"] == [0.2, 0.2, 0.3]
    assert d["close_delay_margin_s"] == 0.5
    assert UncertaintyModel.from_dict(d) == m
    assert UncertaintyModel.from_dict({}) == UncertaintyModel()
    with pytest.raises(ValueError) as info:
        UncertaintyModel.from_dict({"wind_margin": [1, 2, 3]})
    assert "wind_margin" in str(info.value)
    assert "close_delay_margin_s" in str(info.value)


def test_lists_converted_to_tuples() -> None:
    m = UncertaintyModel(target_position_margin_m=[1, 2, 3])  # type: ignore[arg-type]
    assert m.target_position_margin_m == (1.0, 2.0, 3.0)
    hash(m)


def test_scaled() -> None:
    m = UncertaintyModel.seed_table5()
    m2 = m.scaled(2)
    assert m2.target_orientation_margin_rad == (2 * PI36,) * 3
    assert m2.corner_position_margin_m == (0.2, 0.2, 0.5)
    assert m2.target_position_margin_m == (0.2, 0.2, 0.5)
    assert m2.launch_velocity_margin_m_s == (0.1, 0.1, 0.2)
    assert m2.target_angular_velocity_margin_rad_s == (2 * PI36,) * 3
    assert m2.close_delay_margin_s == 0.4
    assert m.scaled(0.0) == UncertaintyModel.none()
    with pytest.raises(ValueError, match="factor"):
        m.scaled(-1.0)


# ----------------------------------------------------------------------------- seeds
@pytest.mark.parametrize(("seed", "index", "n"), [(0, 0, 1), (7, 3, 10), (12345, 99, 100)])
def test_run_seed_sequence_equals_spawn(seed: int, index: int, n: int) -> None:
    a = np.random.default_rng(run_seed_sequence(seed, index)).random(8)
    b = np.random.default_rng(np.random.SeedSequence(seed).spawn(n)[index]).random(8)
    np.testing.assert_array_equal(a, b)
    other = np.random.default_rng(np.random.SeedSequence(seed)).random(8)
    assert not np.array_equal(a, other)


def test_run_seed_sequence_validation() -> None:
    with pytest.raises(ValueError, match="seed"):
        run_seed_sequence(-1, 0)
    with pytest.raises(ValueError, match="sample_index"):
        run_seed_sequence(0, -1)
    with pytest.raises(ValueError, match="sample_index"):
        UncertaintyModel().draw(0, 1.0)  # type: ignore[arg-type]


def test_one_shot_uses_child_zero_in_fixed_order() -> None:
    m = UncertaintyModel()
    noise = m.draw(4, 2)
    child0 = run_seed_sequence(4, 2).spawn(2)[0]
    z = np.random.default_rng(child0).standard_normal(7)
    np.testing.assert_allclose(
        noise.one_shot.target_position_offset_m, z[:3] * np.array([0.05, 0.05, 0.125])
    )
    np.testing.assert_allclose(
        noise.one_shot.launch_velocity_error_m_s, z[3:6] * np.array([0.025, 0.025, 0.05])
    )
    assert noise.one_shot.close_delay_s == pytest.approx(abs(z[6]) * 0.1)


def test_step_noise_uses_child_one() -> None:
    noise = UncertaintyModel().draw(4, 2)
    child1 = run_seed_sequence(4, 2).spawn(2)[1]
    z = np.random.default_rng(child1).standard_normal(18)
    step = noise.observation_noise()
    np.testing.assert_allclose(step.orientation_rad, z[:3] * PI36 / 2)
    np.testing.assert_allclose(step.angular_velocity_rad_s, z[3:6] * PI36 / 2)
    np.testing.assert_allclose(
        step.corner_positions_m, z[6:].reshape(4, 3) * np.array([0.05, 0.05, 0.125])
    )


def _steps(noise: RunNoise, k: int) -> list[StepNoise]:
    return [noise.observation_noise() for _ in range(k)]


def _step_array(steps: list[StepNoise]) -> np.ndarray:
    return np.array(
        [
            np.concatenate(
                [s.orientation_rad, s.angular_velocity_rad_s, s.corner_positions_m.ravel()]
            )
            for s in steps
        ]
    )


def test_same_run_reproducible_and_different_index_differs() -> None:
    m = UncertaintyModel()
    a, b, c, d = m.draw(1, 5), m.draw(1, 5), m.draw(1, 6), m.draw(2, 5)
    assert a.seed == 1 and a.sample_index == 5
    assert a.one_shot == b.one_shot
    np.testing.assert_array_equal(_step_array(_steps(a, 10)), _step_array(_steps(b, 10)))
    assert a.n_observations == 10
    assert a.one_shot != c.one_shot
    assert a.one_shot != d.one_shot
    a2 = m.draw(1, 5)
    assert not np.array_equal(_step_array(_steps(a2, 3)), _step_array(_steps(c, 3)))


def test_common_random_numbers() -> None:
    m = UncertaintyModel()
    fresh = m.draw(3, 8)
    used = m.draw(3, 8)
    _steps(used, 57)
    late = m.draw(3, 8)
    _steps(late, 3)
    assert fresh.one_shot == used.one_shot == late.one_shot
    # Step streams are independent of the one-shot stream: first step equal
    # across runs that differ only in how many steps came later.
    assert np.array_equal(
        _step_array(_steps(m.draw(3, 8), 1)), _step_array(_steps(m.draw(3, 8), 5)[:1])
    )


def test_shapes_and_types() -> None:
    noise = UncertaintyModel().draw(0, 0)
    step = noise.observation_noise()
    assert step.orientation_rad.shape == (3,)
    assert step.angular_velocity_rad_s.shape == (3,)
    assert step.corner_positions_m.shape == (N_CORNERS, 3)
    assert step.corner_positions_m.dtype == np.float64
    # Each corner is its own draw.
    assert len({tuple(r) for r in step.corner_positions_m.tolist()}) == N_CORNERS
    one = noise.one_shot
    assert isinstance(one, OneShotNoise)
    assert all(type(x) is float for x in one.target_position_offset_m)
    d = one.to_dict()
    assert set(d) == {"target_position_offset_m", "launch_velocity_error_m_s", "close_delay_s"}
    assert isinstance(d["close_delay_s"], float)
    assert len(step.to_dict()["corner_positions_m"]) == N_CORNERS


def test_none_gives_exact_zeros() -> None:
    z = UncertaintyModel.none()
    noise = z.draw(9, 1)
    assert noise.one_shot == OneShotNoise((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0)
    for _ in range(3):
        s = noise.observation_noise()
        for arr in (s.orientation_rad, s.angular_velocity_rad_s, s.corner_positions_m):
            assert np.all(arr == 0.0)
            assert not np.any(np.signbit(arr))
    assert noise.n_observations == 3
    assert not math.copysign(1.0, noise.one_shot.close_delay_s) < 0


def test_zero_margins_still_advance_stream() -> None:
    # Orientation noise off: the angular-velocity and corner draws must still
    # be the same numbers as with orientation noise on (stream consumed).
    ref = UncertaintyModel().draw(9, 1)
    part = UncertaintyModel(target_orientation_margin_rad=(0.0, 0.0, 0.0)).draw(9, 1)
    for a, b in zip(_steps(ref, 4), _steps(part, 4), strict=True):
        assert np.all(b.orientation_rad == 0.0)
        np.testing.assert_array_equal(a.angular_velocity_rad_s, b.angular_velocity_rad_s)
        np.testing.assert_array_equal(a.corner_positions_m, b.corner_positions_m)
    # Same for the one-shot stream: position noise off leaves the rest alone.
    ref1 = UncertaintyModel().draw(9, 1).one_shot
    part1 = UncertaintyModel(target_position_margin_m=(0.0, 0.0, 0.0)).draw(9, 1).one_shot
    assert part1.target_position_offset_m == (0.0, 0.0, 0.0)
    assert part1.launch_velocity_error_m_s == ref1.launch_velocity_error_m_s
    assert part1.close_delay_s == ref1.close_delay_s


# ----------------------------------------------------------------------------- statistics
@pytest.fixture(scope="module")
def one_shot_samples() -> dict[str, np.ndarray]:
    m = UncertaintyModel()
    pos = np.empty((N_DRAWS, 3))
    vel = np.empty((N_DRAWS, 3))
    delay = np.empty(N_DRAWS)
    for i in range(N_DRAWS):
        o = m.draw(2024, i).one_shot
        pos[i] = o.target_position_offset_m
        vel[i] = o.launch_velocity_error_m_s
        delay[i] = o.close_delay_s
    return {"pos": pos, "vel": vel, "delay": delay}


@pytest.fixture(scope="module")
def step_samples() -> dict[str, np.ndarray]:
    noise = UncertaintyModel().draw(2024, 0)
    steps = [noise.observation_noise() for _ in range(N_DRAWS)]
    return {
        "orient": np.array([s.orientation_rad for s in steps]),
        "omega": np.array([s.angular_velocity_rad_s for s in steps]),
        "corners": np.array([s.corner_positions_m for s in steps]),
    }


def _check_gaussian(x: np.ndarray, margin: np.ndarray) -> None:
    sigma = np.asarray(margin) / 2.0
    std = x.std(axis=0, ddof=1)
    np.testing.assert_allclose(std, np.broadcast_to(sigma, std.shape), rtol=0.03)
    # |mean| within 5 standard errors of 0.
    assert np.all(np.abs(x.mean(axis=0)) < 5 * sigma / math.sqrt(x.shape[0]))


@pytest.mark.slow  # 20 000 noise draws (one_shot_samples)
def test_one_shot_statistics(one_shot_samples: dict[str, np.ndarray]) -> None:
    m = UncertaintyModel()
    _check_gaussian(one_shot_samples["pos"], np.array(m.target_position_margin_m))
    _check_gaussian(one_shot_samples["vel"], np.array(m.launch_velocity_margin_m_s))
    delay = one_shot_samples["delay"]
    sigma = m.close_delay_margin_s / 2
    assert np.all(delay >= 0.0)
    assert delay.mean() == pytest.approx(sigma * math.sqrt(2 / math.pi), rel=0.03)
    # Half-normal: E[d^2] = sigma^2.
    assert math.sqrt(np.mean(delay**2)) == pytest.approx(sigma, rel=0.03)


@pytest.mark.slow  # 20 000 noise draws (one_shot_samples)
def test_one_shot_components_independent(one_shot_samples: dict[str, np.ndarray]) -> None:
    both = np.hstack([one_shot_samples["pos"], one_shot_samples["vel"]])
    corr = np.corrcoef(both, rowvar=False)
    off = corr[~np.eye(6, dtype=bool)]
    assert np.all(np.abs(off) < 0.05)


def test_step_statistics(step_samples: dict[str, np.ndarray]) -> None:
    m = UncertaintyModel()
    _check_gaussian(step_samples["orient"], np.array(m.target_orientation_margin_rad))
    _check_gaussian(step_samples["omega"], np.array(m.target_angular_velocity_margin_rad_s))
    corners = step_samples["corners"]
    for k in range(N_CORNERS):
        _check_gaussian(corners[:, k, :], np.array(m.corner_position_margin_m))
    # Corners are independent draws of each other.
    c = np.corrcoef(corners[:, 0, 0], corners[:, 1, 0])[0, 1]
    assert abs(c) < 0.05
