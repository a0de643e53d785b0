"""Tests for capture.scenario (seed Table 4 initial states and the DoE sampler)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from capture.scenario import (
    DOE_BOUNDS,
    SCENARIO_VECTOR_LABELS,
    DoEBounds,
    DoESampler,
    Scenario,
)

PI2 = math.pi / 2
PI18 = math.pi / 18


# ----------------------------------------------------------------------------- bounds
def test_doe_bounds_match_seed_table4() -> None:
    assert DOE_BOUNDS.distance_m == (25.0, 35.0)
    assert DOE_BOUNDS.orientation_rad == ((0.0, 0.0, 0.0), (PI2, 0.0, 0.0))
    assert DOE_BOUNDS.angular_velocity_rad_s == ((0.0, -PI18, -PI18), (0.0, PI18, PI18))
    mask = DOE_BOUNDS.free_mask()
    assert mask.tolist() == [True, True, False, False, False, True, True]
    assert DOE_BOUNDS.free_labels() == (
        "distance_m",
        "orientation_rad[0]",
        "angular_velocity_rad_s[1]",
        "angular_velocity_rad_s[2]",
    )


def test_doe_bounds_rejects_inverted_range() -> None:
    with pytest.raises(ValueError, match="distance_m"):
        DoEBounds(distance_m=(35.0, 25.0))


# ----------------------------------------------------------------------------- Scenario
def test_nominal_is_valid() -> None:
    s = Scenario.nominal()
    assert s == Scenario()
    assert s.distance_m == 30.0
    assert s.orientation_rad == (0.0, 0.0, 0.0)
    assert s.angular_velocity_rad_s == (0.0, 0.0, 0.0)
    np.testing.assert_array_equal(s.target_position_m(), [0.0, 0.0, 30.0])
    np.testing.assert_allclose(s.target_quaternion_wxyz(), [1.0, 0.0, 0.0, 0.0])


@pytest.mark.parametrize(
    "kwargs",
    [
        {"distance_m": 25.0},
        {"distance_m": 35.0},
        {"orientation_rad": (PI2, 0.0, 0.0)},
        {"orientation_rad": (0.0, 0.0, 0.0)},
        {"angular_velocity_rad_s": (0.0, PI18, PI18)},
        {"angular_velocity_rad_s": (0.0, -PI18, -PI18)},
        {"angular_velocity_rad_s": (0.0, -PI18, PI18)},
        # Float round trip within the 1e-12 tolerance.
        {"orientation_rad": (PI2 + 1e-14, 0.0, 0.0)},
        {"angular_velocity_rad_s": (0.0, 10 * math.pi / 180, -(10 * math.pi / 180))},
    ],
)
def test_bound_edges_valid(kwargs: dict[str, object]) -> None:
    Scenario(**kwargs)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("kwargs", "field", "range_text"),
    [
        ({"distance_m": 24.99}, "Scenario.distance_m", "[25.0, 35.0] m"),
        ({"distance_m": 35.01}, "Scenario.distance_m", "[25.0, 35.0] m"),
        (
            {"orientation_rad": (PI2 + 1e-6, 0.0, 0.0)},
            "Scenario.orientation_rad[0]",
            f"[0.0, {PI2!r}] rad",
        ),
        (
            {"orientation_rad": (-1e-6, 0.0, 0.0)},
            "Scenario.orientation_rad[0]",
            f"[0.0, {PI2!r}] rad",
        ),
        ({"orientation_rad": (0.0, 1e-6, 0.0)}, "Scenario.orientation_rad[1]", "[0.0, 0.0] rad"),
        ({"orientation_rad": (0.0, 0.0, -0.1)}, "Scenario.orientation_rad[2]", "[0.0, 0.0] rad"),
        (
            {"angular_velocity_rad_s": (1e-6, 0.0, 0.0)},
            "Scenario.angular_velocity_rad_s[0]",
            "[0.0, 0.0] rad/s",
        ),
        (
            {"angular_velocity_rad_s": (0.0, PI18 + 1e-6, 0.0)},
            "Scenario.angular_velocity_rad_s[1]",
            f"[{-PI18!r}, {PI18!r}] rad/s",
        ),
        (
            {"angular_velocity_rad_s": (0.0, 0.0, -PI18 - 1e-6)},
            "Scenario.angular_velocity_rad_s[2]",
            f"[{-PI18!r}, {PI18!r}] rad/s",
        ),
    ],
)
def test_just_outside_bounds_raises(kwargs: dict[str, object], field: str, range_text: str) -> None:
    with pytest.raises(ValueError) as info:
        Scenario(**kwargs)  # type: ignore[arg-type]
    msg = str(info.value)
    assert field in msg
    assert range_text in msg
    assert "allow_extrapolation=True" in msg
    assert "\n" not in msg


def test_distance_message_exact() -> None:
    with pytest.raises(ValueError) as info:
        Scenario(distance_m=40.0)
    assert str(info.value) == (
        "Scenario.distance_m = 40.0 is outside seed Table 4's range [25.0, 35.0] m "
        "(pass allow_extrapolation=True to run it anyway)"
    )


@pytest.mark.parametrize(
    "kwargs",
    [
        {"distance_m": float("nan")},
        {"distance_m": float("inf")},
        {"orientation_rad": (float("nan"), 0.0, 0.0)},
        {"angular_velocity_rad_s": (0.0, float("inf"), 0.0)},
        {"distance_m": float("nan"), "allow_extrapolation": True},
        {"orientation_rad": (float("nan"), 0.0, 0.0), "allow_extrapolation": True},
    ],
)
def test_non_finite_raises(kwargs: dict[str, object]) -> None:
    with pytest.raises(ValueError, match="finite"):
        Scenario(**kwargs)  # type: ignore[arg-type]


@pytest.mark.parametrize("bad", [(0.0, 0.0), (0.0, 0.0, 0.0, 0.0), 1.0])
def test_wrong_length_raises(bad: object) -> None:
    with pytest.raises(ValueError, match="orientation_rad"):
        Scenario(orientation_rad=bad)  # type: ignore[arg-type]


def test_allow_extrapolation() -> None:
    s = Scenario(distance_m=40.0, orientation_rad=(0.0, 0.3, 0.0), allow_extrapolation=True)
    assert s.distance_m == 40.0
    np.testing.assert_array_equal(s.target_position_m(), [0.0, 0.0, 40.0])
    for d in (-1.0, 0.0):
        with pytest.raises(ValueError, match="distance_m"):
            Scenario(distance_m=d, allow_extrapolation=True)


def test_sequences_converted_to_float_tuples() -> None:
    s = Scenario(distance_m=30, orientation_rad=[1, 0, 0], angular_velocity_rad_s=np.zeros(3))  # type: ignore[arg-type]
    assert isinstance(s.distance_m, float)
    assert s.orientation_rad == (1.0, 0.0, 0.0)
    assert all(type(x) is float for x in s.orientation_rad + s.angular_velocity_rad_s)
    assert isinstance(s.angular_velocity_rad_s, tuple)
    hash(s)  # frozen + tuples -> hashable


def test_from_dict_unknown_key() -> None:
    with pytest.raises(ValueError) as info:
        Scenario.from_dict({"distance_m": 30.0, "spin": 1.0})
    msg = str(info.value)
    assert "spin" in msg
    assert "distance_m" in msg and "angular_velocity_rad_s" in msg


def test_from_dict_partial_uses_defaults() -> None:
    assert Scenario.from_dict({"distance_m": 27.0}) == Scenario(distance_m=27.0)


def test_round_trips() -> None:
    s = Scenario(31.5, (0.7, 0.0, 0.0), (0.0, -0.1, 0.15))
    d = s.to_dict()
    assert d == {
        "distance_m": 31.5,
        "orientation_rad": [0.7, 0.0, 0.0],
        "angular_velocity_rad_s": [0.0, -0.1, 0.15],
        "allow_extrapolation": False,
    }
    assert all(type(x) is float for x in d["orientation_rad"])
    assert Scenario.from_dict(d) == s
    v = s.as_vector()
    assert v.shape == (7,) and v.dtype == np.float64
    np.testing.assert_array_equal(v, [31.5, 0.7, 0.0, 0.0, 0.0, -0.1, 0.15])
    assert Scenario.from_vector(v) == s
    assert len(SCENARIO_VECTOR_LABELS) == 7
    with pytest.raises(ValueError, match="shape"):
        Scenario.from_vector(np.zeros(6))


def test_quaternion_wxyz() -> None:
    q = Scenario(orientation_rad=(PI2, 0.0, 0.0)).target_quaternion_wxyz()
    np.testing.assert_allclose(
        q, [math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0], atol=1e-15
    )
    # Rotating body y by +90 deg about x gives world z.
    r = Scenario(orientation_rad=(PI2, 0.0, 0.0)).rotation()
    np.testing.assert_allclose(r.apply([0.0, 1.0, 0.0]), [0.0, 0.0, 1.0], atol=1e-15)


def test_angular_velocity_body_frame() -> None:
    s = Scenario(orientation_rad=(PI2, 0.0, 0.0), angular_velocity_rad_s=(0.0, 0.0, 0.1))
    # World z is body y after a +90 deg rotation about x.
    np.testing.assert_allclose(s.target_angular_velocity_body(), [0.0, 0.1, 0.0], atol=1e-15)


# ----------------------------------------------------------------------------- sampler
@pytest.mark.parametrize("method", ["uniform", "lhs"])
def test_samples_inside_bounds_and_fixed_dims(method: str) -> None:
    sampler = DoESampler(method=method, seed=3)  # type: ignore[arg-type]
    assert sampler.dimension == 4
    scenarios = sampler.sample(200)
    assert len(scenarios) == 200
    lo, hi = DOE_BOUNDS.lower_vector(), DOE_BOUNDS.upper_vector()
    vecs = np.array([s.as_vector() for s in scenarios])
    assert np.all(vecs >= lo) and np.all(vecs <= hi)
    fixed = ~DOE_BOUNDS.free_mask()
    np.testing.assert_array_equal(vecs[:, fixed], np.tile(lo[fixed], (200, 1)))
    # Free dims actually vary across (most of) their range.
    free = DOE_BOUNDS.free_mask()
    spread = (vecs[:, free].max(0) - vecs[:, free].min(0)) / (hi[free] - lo[free])
    assert np.all(spread > 0.9)
    assert all(not s.allow_extrapolation for s in scenarios)


@pytest.mark.parametrize("n", [1, 7, 50])
def test_lhs_stratification(n: int) -> None:
    vecs = np.array([s.as_vector() for s in DoESampler("lhs", seed=11).sample(n)])
    lo, hi = DOE_BOUNDS.lower_vector(), DOE_BOUNDS.upper_vector()
    for j in np.flatnonzero(DOE_BOUNDS.free_mask()):
        strata = np.floor((vecs[:, j] - lo[j]) / (hi[j] - lo[j]) * n).astype(int)
        strata = np.minimum(strata, n - 1)
        assert sorted(strata.tolist()) == list(range(n)), f"dim {j}"


def test_uniform_is_not_stratified() -> None:
    # With 50 i.i.d. uniform draws, a perfect 50-stratum Latin design is
    # essentially impossible; guards against "uniform" silently using LHS.
    n = 50
    vecs = np.array([s.as_vector() for s in DoESampler("uniform", seed=11).sample(n)])
    lo, hi = DOE_BOUNDS.lower_vector(), DOE_BOUNDS.upper_vector()
    j = 0
    strata = np.floor((vecs[:, j] - lo[j]) / (hi[j] - lo[j]) * n).astype(int)
    assert len(set(strata.tolist())) < n


@pytest.mark.parametrize("method", ["uniform", "lhs"])
def test_determinism(method: str) -> None:
    a = DoESampler(method, seed=5).sample(20)  # type: ignore[arg-type]
    b = DoESampler(method, seed=5).sample(20)  # type: ignore[arg-type]
    c = DoESampler(method, seed=6).sample(20)  # type: ignore[arg-type]
    assert a == b
    assert a != c
    sampler = DoESampler(method, seed=5)  # type: ignore[arg-type]
    assert sampler.sample(20) == sampler.sample(20)  # repeated calls identical
    assert sampler.scenario_at(13, 20) == a[13]


def test_uniform_and_lhs_differ() -> None:
    assert DoESampler("uniform", seed=0).sample(10) != DoESampler("lhs", seed=0).sample(10)


def test_uniform_uses_documented_generator() -> None:
    vecs = np.array([s.as_vector() for s in DoESampler("uniform", seed=9).sample(5)])
    lo, hi = DOE_BOUNDS.lower_vector(), DOE_BOUNDS.upper_vector()
    mask = DOE_BOUNDS.free_mask()
    rng = np.random.default_rng(np.random.SeedSequence(9))
    expected = rng.uniform(lo[mask], hi[mask], size=(5, 4))
    np.testing.assert_allclose(vecs[:, mask], expected, rtol=0, atol=1e-12)


def test_custom_bounds_extrapolate() -> None:
    bounds = DoEBounds(distance_m=(40.0, 50.0))
    scenarios = DoESampler("lhs", seed=0, bounds=bounds).sample(5)
    assert all(40.0 <= s.distance_m <= 50.0 and s.allow_extrapolation for s in scenarios)
    fixed = DoEBounds(distance_m=(30.0, 30.0))
    assert DoESampler("lhs", seed=0, bounds=fixed).dimension == 3


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"method": "sobol"}, "method"),
        ({"seed": -1}, "seed"),
        ({"seed": 1.5}, "seed"),
        ({"seed": True}, "seed"),
    ],
)
def test_sampler_validation(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        DoESampler(**kwargs)  # type: ignore[arg-type]


def test_sampler_n_and_index_validation() -> None:
    sampler = DoESampler()
    for n in (0, -3, 2.0):
        with pytest.raises(ValueError, match="n must be"):
            sampler.sample(n)  # type: ignore[arg-type]
    for idx in (-1, 10):
        with pytest.raises(ValueError, match="index"):
            sampler.scenario_at(idx, 10)


def test_repr() -> None:
    r = repr(DoESampler("uniform", seed=4))
    assert r.startswith("DoESampler(")
    assert "'uniform'" in r and "seed=4" in r and "distance_m" in r
