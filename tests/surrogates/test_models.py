"""GP surrogates (surrogates.models): binomial-noise handling and interval coverage."""

from __future__ import annotations

import numpy as np
import pytest

from surrogates.models import CQIGP, SuccessGP, smoothed_proportion


def _p_true(t: np.ndarray) -> np.ndarray:
    return 0.15 + 0.7 * np.exp(-0.5 * ((t - 16.0) / 3.0) ** 2)


def test_smoothed_proportion_never_zero_variance() -> None:
    p, var = smoothed_proportion([0, 10, 20], [20, 20, 20])
    assert p.tolist() == pytest.approx([0.5 / 21, 10.5 / 21, 20.5 / 21])
    assert np.all(var > 0)
    assert var[1] == pytest.approx(p[1] * (1 - p[1]) / 20)


def test_success_gp_intervals_cover_truth() -> None:
    """95% posterior intervals of a known smooth p(t) from n = 30 proportions cover the truth
    at roughly the nominal rate over a grid, repeated over seeds; and are not vacuous."""
    x = np.linspace(8.0, 24.0, 9)
    grid = np.linspace(8.0, 24.0, 41)
    truth = _p_true(grid)
    coverage, widths = [], []
    for s in range(8):
        rng = np.random.default_rng(s)
        n = np.full(x.size, 30)
        k = rng.binomial(n, _p_true(x))
        mean, lower, upper = SuccessGP((8.0, 24.0)).fit(x, k, n).predict(grid)
        assert mean.shape == lower.shape == upper.shape == grid.shape
        assert np.all((lower <= mean) & (mean <= upper))
        assert np.all((lower >= 0) & (upper <= 1))
        coverage.append(np.mean((lower <= truth) & (truth <= upper)))
        widths.append(np.mean(upper - lower))
    assert 0.85 <= float(np.mean(coverage)) <= 1.0, coverage
    # A binomial sd at n = 30 is <= 0.09 per point; pooled intervals must be much narrower
    # than [0, 1] (an interval-inflating bug would pass coverage alone).
    assert float(np.mean(widths)) < 0.35, widths


def test_success_gp_ignoring_noise_would_undercover() -> None:
    """The coverage test can fail: the same data with ~zero noise interpolates the noisy
    proportions and its intervals miss the truth far more often."""
    x = np.linspace(8.0, 24.0, 9)
    grid = np.linspace(8.0, 24.0, 41)
    misses = []
    for s in range(4):
        rng = np.random.default_rng(s)
        k = rng.binomial(30, _p_true(x))
        gp = CQIGP((8.0, 24.0)).fit(x, k / 30.0, np.full(x.size, 1e-5))
        _, lower, upper = gp.predict(grid)
        truth = _p_true(grid)
        misses.append(np.mean((truth < lower) | (truth > upper)))
    assert float(np.mean(misses)) > 0.3, misses


def test_cqi_gp_intervals_cover_truth() -> None:
    x = np.linspace(10.0, 22.0, 7)
    grid = np.linspace(10.0, 22.0, 31)

    def mean_cqi(t: np.ndarray) -> np.ndarray:
        return 1.0 + 0.04 * (t - 15.0) ** 2

    coverage = []
    for s in range(6):
        rng = np.random.default_rng(100 + s)
        samples = mean_cqi(x)[:, None] + rng.normal(0.0, 0.5, (x.size, 25))
        mv = [CQIGP.mean_and_variance(row) for row in samples]
        gp = CQIGP((10.0, 22.0)).fit(x, [m for m, _ in mv], [v for _, v in mv])
        _, lower, upper = gp.predict(grid)
        coverage.append(np.mean((lower <= mean_cqi(grid)) & (mean_cqi(grid) <= upper)))
    assert 0.8 <= float(np.mean(coverage)) <= 1.0, coverage


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"close_times_s": [1.0, 2.0], "k": [1], "n": [5, 5]}, "same length"),
        ({"close_times_s": [1.0, 2.0], "k": [6, 1], "n": [5, 5]}, "0 <= k <= n"),
        ({"close_times_s": [1.0, 99.0], "k": [1, 1], "n": [5, 5]}, "within bounds_s"),
        ({"close_times_s": [], "k": [], "n": []}, "non-empty"),
    ],
)
def test_success_gp_bad_input(kwargs: dict[str, list[float]], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        SuccessGP((0.0, 60.0)).fit(**kwargs)


def test_unfitted_and_bad_bounds() -> None:
    with pytest.raises(RuntimeError, match="not fitted"):
        SuccessGP().predict([1.0])
    with pytest.raises(ValueError, match="t_lo < t_hi"):
        SuccessGP((5.0, 5.0))
