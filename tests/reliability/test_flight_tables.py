"""reliability.flight_tables against tables whose answers are known by construction."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import binomtest

from reliability.flight_tables import CloseTimeTable

TIMES = np.arange(12.0, 37.0, 1.0)  # 12 .. 36 s


def _window_table(first: np.ndarray, last: np.ndarray, scenarios: np.ndarray | None = None):  # type: ignore[no-untyped-def]
    """Flight i captures exactly when closed in [first_i, last_i] (empty if first > last);
    CQI 1.5 inside the window, 2.5 outside."""
    success = (TIMES[None, :] >= first[:, None]) & (TIMES[None, :] <= last[:, None])
    cqi = np.where(success, 1.5, 2.5)
    return CloseTimeTable(TIMES, success, cqi, np.arange(first.size), scenarios)


def test_curve_bound_and_windows_of_known_windows() -> None:
    first = np.array([18.0, 20.0, 22.0, 30.0, 40.0])  # the last flight: no window
    last = np.array([24.0, 26.0, 23.0, 31.0, 41.0])
    table = _window_table(first, last)
    curve = {p.close_time_s: p for p in table.success_curve()}
    assert curve[22.0].successes == 3 and curve[23.0].successes == 3 and curve[30.0].successes == 1
    assert curve[12.0].successes == 0
    exact = binomtest(3, 5).proportion_ci(method="exact")
    assert curve[22.0].ci == pytest.approx((exact.low, exact.high))
    bound = table.hindsight_bound()
    assert (bound.successes, bound.n) == (4, 5)
    widths = [w.width_s for w in table.success_windows()]
    assert widths == [7.0, 7.0, 2.0, 2.0, 0.0]
    assert table.mean_window_width_s() == pytest.approx(18.0 / 5)
    assert all(w.contiguous for w in table.success_windows()[:4])
    # 22 and 23 s tie at 3/5 and equal mean CQI: the earlier one
    best = table.best_fixed_time(n_bootstrap=200)
    assert (best.close_time_s, best.successes) == (22.0, 3)
    lo, hi = best.time_interval_s
    assert 18.0 <= lo <= 22.0 <= hi <= 31.0


def test_ties_go_to_the_lower_mean_cqi() -> None:
    success = np.zeros((4, TIMES.size), dtype=bool)
    success[:2, 3] = success[:2, 10] = True
    cqi = np.full(success.shape, 2.5)
    cqi[:2, 3], cqi[:2, 10] = 1.9, 1.2
    table = CloseTimeTable(TIMES, success, cqi, np.arange(4))
    assert table.best_fixed_time(n_bootstrap=0).close_time_s == TIMES[10]


def test_window_centre_r2_is_one_for_a_linear_window_and_small_for_noise() -> None:
    rng = np.random.default_rng(np.random.SeedSequence(5))
    distance = rng.uniform(25.0, 35.0, 60)
    centre = np.round(2.0 + 0.7 * distance)  # on the grid: 20 .. 27 s
    linear = _window_table(centre - 2.0, centre + 2.0, distance[:, None])
    assert linear.window_centre_r2() > 0.97
    unrelated = _window_table(centre - 2.0, centre + 2.0, rng.normal(size=(60, 1)))
    assert unrelated.window_centre_r2() < 0.1
    with pytest.raises(ValueError, match="no scenarios"):
        _window_table(centre - 2.0, centre + 2.0).window_centre_r2()


def test_a_rule_on_the_grid_and_bad_tables() -> None:
    table = _window_table(np.array([18.0, 20.0]), np.array([24.0, 21.0]))
    assert table.successes_at([18.0, 22.0]).tolist() == [True, False]
    with pytest.raises(ValueError, match="not on the table's grid"):
        table.successes_at([18.5, 22.0])
    with pytest.raises(ValueError, match="shape"):
        CloseTimeTable(TIMES, np.zeros((2, 3), bool), np.zeros((2, 3)), np.arange(2))
    with pytest.raises(ValueError, match="evenly spaced"):
        CloseTimeTable(np.array([1.0, 2.0, 4.0]), np.zeros((1, 3), bool), np.zeros((1, 3)), [0])
    with pytest.raises(ValueError, match="distinct"):
        CloseTimeTable(TIMES, np.zeros((2, TIMES.size), bool), np.zeros((2, TIMES.size)), [1, 1])


def test_the_bound_covers_every_rule_on_the_grid() -> None:
    """No rule closing on the grid beats the hindsight bound on the same flights."""
    rng = np.random.default_rng(np.random.SeedSequence(9))
    success = rng.random((40, TIMES.size)) < 0.3
    table = CloseTimeTable(TIMES, success, np.where(success, 1.5, 2.5), np.arange(40))
    bound = table.hindsight_bound().successes
    for _ in range(50):
        rule = rng.choice(TIMES, size=40)
        assert table.successes_at(rule).sum() <= bound
    best = table.best_fixed_time(n_bootstrap=0)
    assert best.successes <= bound
