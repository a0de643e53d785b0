"""reliability.dependence: R² of close time on the scenario, known answers on synthetic rules."""

from __future__ import annotations

import json

import numpy as np
import pytest

from capture.scenario import DoESampler, Scenario
from reliability import close_time_dependence, distance_tilt_spin


@pytest.fixture(scope="module")
def doe() -> list[Scenario]:
    return [DoESampler("uniform").scenario_for_run(5, i) for i in range(400)]


def test_scenario_features() -> None:
    s = Scenario(28.0, (0.3, 0.0, 0.0), (0.0, 0.03, -0.04))
    d, tilt, spin = distance_tilt_spin(s)
    assert (d, spin) == (28.0, pytest.approx(0.05)) and tilt == pytest.approx(0.3)
    assert distance_tilt_spin(s.to_dict()) == (d, tilt, spin)


def test_linear_rule_has_r2_one_and_its_slopes(doe: list[Scenario]) -> None:
    f = np.array([distance_tilt_spin(s) for s in doe])
    t = 10.0 + 0.5 * f[:, 0] + 3.0 * f[:, 1] + 20.0 * f[:, 2]
    res = close_time_dependence(t, doe)
    assert res.r2 == pytest.approx(1.0, abs=1e-12) and res.n == 400
    assert res.intercept_s == pytest.approx(10.0)
    assert res.coef == {
        "distance_m": pytest.approx(0.5),
        "tilt_rad": pytest.approx(3.0),
        "spin_rad_s": pytest.approx(20.0),
    }
    # the linear partial dependence on distance rises 0.5 s per m; the binned means too
    c = res.curves["distance_m"]
    assert np.diff(c.linear_pd_s) / np.diff(c.grid) == pytest.approx(0.5)
    assert np.all(np.diff(c.bin_mean_s) > 0) and sum(c.bin_count) == 400
    json.dumps(res.to_dict())


def test_random_and_fixed_rules_have_r2_near_zero(doe: list[Scenario]) -> None:
    rng = np.random.default_rng(np.random.SeedSequence(1))
    t = rng.uniform(10.0, 30.0, len(doe)).tolist()
    t[:10] = [None] * 10  # never closed: counted, not fitted
    res = close_time_dependence(t, doe)
    assert res.n == 390 and res.n_never_closed == 10
    # E[R²] under no dependence is about p / (n - 1) = 3 / 389
    assert 0.0 <= res.r2 < 0.04
    assert np.isnan(close_time_dependence([16.0] * 50, doe[:50]).r2)  # a fixed time: no spread
    # ... also one whose mean is not the time itself in floating point (the BO's 19.84 s over
    # 100 runs gave R² = -139 from rounding noise before the spread check)
    assert np.isnan(close_time_dependence([19.84] * 100, doe[:100]).r2)


def test_bad_input_and_plot(doe: list[Scenario]) -> None:
    with pytest.raises(ValueError, match="one each"):
        close_time_dependence([1.0, 2.0], doe[:3])
    with pytest.raises(ValueError, match=">= 2 runs that closed"):
        close_time_dependence([None, 3.0], doe[:2])
    import matplotlib

    matplotlib.use("Agg")
    from reliability.dependence import plot_close_time_dependence

    f = np.array([distance_tilt_spin(s) for s in doe])
    a = close_time_dependence(10 + f[:, 0], doe)
    b = close_time_dependence(np.full(len(doe), 20.0) + 0.1 * f[:, 2], doe)
    fig = plot_close_time_dependence({"linear": a, "flat": b})
    assert len(fig.axes) == 2 and "R²" in fig.axes[0].get_legend().get_texts()[0].get_text()
