"""reliability.sensitivity: Ishigami indices recovered through the runner path, budget checks,
per-task noise models, a tiny physics screen."""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any

import numpy as np
import pytest

from capture.config import CaptureConfig, ClosingConfig
from capture.runspec import RunSpec
from capture.sim import CaptureOutcome
from capture.uncertainty import UncertaintyModel
from reliability import Factor, SensitivitySettings, SerialRunner, sensitivity
from reliability.context import MonteCarlo
from reliability.sensitivity import SensitivityResult, default_factors, scaled_uncertainty
from reliability.synthetic import RunSimulator, synthetic_outcome

pytest.importorskip("SALib")

TABLE5 = UncertaintyModel()
FACTORS = (
    Factor("distance_m", 25.0, 35.0),
    Factor("orientation_rad[0]", 0.0, math.pi / 2),
    Factor("noise.launch_velocity", 0.0, 2.0),
)


def _to_pi(x: float, lo: float, hi: float) -> float:
    return -math.pi + 2.0 * math.pi * (x - lo) / (hi - lo)


class IshigamiSimulator(RunSimulator):
    """'CQI' = Ishigami(x1, x2, x3) of the task's distance, orientation x and launch-velocity
    margin scale, each mapped onto [-pi, pi]; success = CQI < 2.  Records what it was given."""

    simulator_id = "tests.IshigamiSimulator"

    def __init__(self) -> None:
        self.seen: list[tuple[int, float]] = []

    def simulate_run(self, run: RunSpec) -> CaptureOutcome:
        scenario, uncertainty = run.scenario, run.uncertainty
        assert uncertainty is not None
        scale = uncertainty.launch_velocity_margin_m_s[0] / TABLE5.launch_velocity_margin_m_s[0]
        # The other groups keep their seed margins.
        assert uncertainty.target_position_margin_m == TABLE5.target_position_margin_m
        self.seen.append((run.sample_index, scale))
        x1 = _to_pi(scenario.distance_m, 25.0, 35.0)
        x2 = _to_pi(scenario.orientation_rad[0], 0.0, math.pi / 2)
        x3 = _to_pi(scale, 0.0, 2.0)
        y = math.sin(x1) + 7.0 * math.sin(x2) ** 2 + 0.1 * x3**4 * math.sin(x1)
        return synthetic_outcome(
            run.seed, run.sample_index, success=y < 2.0, cqi=y, scenario=scenario
        )


def test_sobol_recovers_ishigami_through_the_runner_path() -> None:
    sim = IshigamiSimulator()
    res = sensitivity(
        16.0,
        FACTORS,
        settings=SensitivitySettings(
            method="sobol", n_base=1024, max_runs=6000, seed=1, batch_size=1000
        ),
        mc=MonteCarlo(runner=SerialRunner(), simulator=sim),
    )
    assert res.n_runs == 1024 * (3 + 2) == len(sim.seen)
    # Rows of one Saltelli block share a sample index (common noise), blocks differ.
    assert [i for i, _ in sim.seen[:6]] == [0, 0, 0, 0, 0, 1]
    s1, st = res.indices["cqi"]["S1"], res.indices["cqi"]["ST"]
    np.testing.assert_allclose(s1, [0.314, 0.442, 0.0], atol=0.05)
    np.testing.assert_allclose(st, [0.558, 0.442, 0.244], atol=0.05)
    conf = res.indices["cqi"]["S1_conf"]
    assert np.all(conf > 0) and np.all(conf < 0.1)
    assert set(res.indices) == {"cqi", "success"}
    text = str(res)
    assert "noise.launch_velocity" in text and "S1" in text and "ST" in text
    d = json.loads(json.dumps(res.to_dict()))
    assert d["n_runs"] == 5120 and len(d["indices"]["cqi"]["ST"]) == 3


def test_morris_screen_finds_the_inert_factor() -> None:
    factors = (*FACTORS, Factor("angular_velocity_rad_s[1]", -0.1, 0.1))  # unused by Ishigami
    res = sensitivity(
        16.0,
        factors,
        settings=SensitivitySettings(method="morris", n_base=20, max_runs=200),
        mc=MonteCarlo(simulator=IshigamiSimulator()),
    )
    assert res.n_runs == 20 * 5
    mu_star = res.indices["cqi"]["mu_star"]
    assert mu_star[3] == pytest.approx(0.0, abs=1e-12)
    assert min(mu_star[:3]) > 0.1


def test_plot_helper() -> None:
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    res = sensitivity(
        16.0,
        FACTORS,
        settings=SensitivitySettings(n_base=16, max_runs=100, n_resamples=20),
        mc=MonteCarlo(simulator=IshigamiSimulator()),
    )
    ax = res.plot("cqi")
    assert len(ax.patches) == 6  # S1 and ST bars for 3 factors
    with pytest.raises(ValueError, match="output = 'volume'"):
        res.plot("volume")
    import matplotlib.pyplot as plt

    plt.close(ax.figure)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (
            {"n_base": 100},
            r"n_base = 100 must be a power of two for Sobol sampling \(e.g. 64 or 128",
        ),
        (
            {"n_base": 64, "max_runs": 500},
            r"sobol with n_base = 64 and D = 10 factors needs 64 x \(D\+2 = 12\) = 768 runs, "
            r"more than max_runs = 500; the largest power of two that fits is n_base = 32",
        ),
        (
            {"n_base": 64, "max_runs": 1000, "calc_second_order": True},
            r"64 x \(2D\+2 = 22\) = 1408 runs, more than max_runs = 1000",
        ),
        (
            {"method": "morris", "n_base": 10, "max_runs": 50},
            r"morris with n_base = 10 and D = 10 factors needs 10 x \(D\+1 = 11\) = 110 runs",
        ),
        ({"method": "fast"}, "method = 'fast' must be 'sobol' or 'morris'"),
        ({"n_base": 1}, r"n_base = 1: expected an integer in \[2, 1000000\]"),
        ({"factors": [Factor("distance_m", 20.0, 30.0)]}, "reaches outside seed Table 4"),
        ({"factors": [FACTORS[0], FACTORS[0]]}, "factor names must be unique"),
    ],
)
def test_budget_and_inputs_are_checked_before_any_run(kwargs: dict[str, Any], match: str) -> None:
    sim = IshigamiSimulator()
    factors = kwargs.pop("factors", None)
    with pytest.raises(ValueError, match=match):
        sensitivity(16.0, factors, SensitivitySettings(**kwargs), mc=MonteCarlo(simulator=sim))
    assert sim.seen == []


def test_factor_validation_and_defaults() -> None:
    with pytest.raises(ValueError, match="Factor name 'mass_kg' is unknown"):
        Factor("mass_kg", 0.0, 1.0)
    with pytest.raises(ValueError, match="unknown noise group"):
        Factor("noise.wind", 0.0, 1.0)
    with pytest.raises(ValueError, match="low < high"):
        Factor("distance_m", 30.0, 30.0)
    with pytest.raises(ValueError, match="margin scale must be >= 0"):
        Factor("noise.close_delay", -1.0, 1.0)
    names = [f.name for f in default_factors()]
    assert names[:4] == [
        "distance_m",
        "orientation_rad[0]",
        "angular_velocity_rad_s[1]",
        "angular_velocity_rad_s[2]",
    ]
    assert len(names) == 10 and names[-1] == "noise.close_delay"
    u = scaled_uncertainty(TABLE5, {"corner_position": 2.0, "close_delay": 0.5})
    assert u.corner_position_margin_m == (0.2, 0.2, 0.5) and u.close_delay_margin_s == 0.1
    assert u.launch_velocity_margin_m_s == TABLE5.launch_velocity_margin_m_s


def test_tiny_physics_screen(small_config: CaptureConfig) -> None:
    config = dataclasses.replace(small_config, closing=ClosingConfig(capture_window_s=0.5))
    res = sensitivity(
        0.3,
        (Factor("distance_m", 25.0, 35.0), Factor("noise.launch_velocity", 0.0, 2.0)),
        settings=SensitivitySettings(method="morris", n_base=2, max_runs=10, n_resamples=10),
        mc=MonteCarlo(config=config),
    )
    assert res.n_runs == 6 and res.n_diverged == 0
    assert np.all(np.isfinite(res.Y["cqi"]))
    assert np.all(np.isfinite(res.indices["cqi"]["mu_star"]))


class _DivergingSimulator:
    """CQI = 1 + (distance - 25) / 10: only the distance matters; runs with a tilt
    orientation_rad[0] above ``tilt_rad`` diverge (a numerical failure, not a capture)."""

    simulator_id = "tests._DivergingSimulator"

    def __init__(self, tilt_rad: float) -> None:
        self.tilt_rad = tilt_rad

    def __call__(self, scenario, closing_rule, seed=0, sample_index=0, *, config=None, **kw):  # type: ignore[no-untyped-def]
        from reliability.synthetic import synthetic_outcome

        diverged = scenario.orientation_rad[0] > self.tilt_rad
        cqi = float("nan") if diverged else 1.0 + (scenario.distance_m - 25.0) / 10.0
        return synthetic_outcome(
            seed, sample_index, success=cqi < 2.0, cqi=cqi, scenario=scenario, diverged=diverged
        )


def _diverging_above(tilt_rad: float, n_base: int, n_resamples: int) -> SensitivityResult:
    """Sensitivity of a 16 s close to distance and tilt when runs tilted above ``tilt_rad``
    diverge (:class:`_DivergingSimulator`)."""
    factors = (Factor("distance_m", 25.0, 35.0), Factor("orientation_rad[0]", 0.0, 1.5))
    return sensitivity(
        16.0,
        factors,
        settings=SensitivitySettings(n_base=n_base, n_resamples=n_resamples),
        mc=MonteCarlo(simulator=_DivergingSimulator(tilt_rad)),
    )


def test_diverged_runs_are_excluded_from_the_indices_and_counted() -> None:
    with pytest.warns(UserWarning, match="left out of the sensitivity indices"):
        res = _diverging_above(1.2, n_base=512, n_resamples=20)
    assert 0 < res.n_diverged <= res.n_excluded < res.n_runs
    st = res.indices["cqi"]["ST"]
    # the tilt has no effect on the CQI of the runs that did not diverge: scoring diverged
    # runs with a made-up CQI would have made it look influential
    assert st[0] == pytest.approx(1.0, abs=0.1)
    assert abs(st[1]) < 0.05
    assert res.to_dict()["n_excluded"] == res.n_excluded


def test_all_runs_diverged_gives_undefined_indices_not_a_best_score() -> None:
    with pytest.warns(UserWarning, match="diverged"):
        res = _diverging_above(-1.0, n_base=8, n_resamples=10)
    assert res.n_diverged == res.n_excluded == res.n_runs
    for output in ("cqi", "success"):
        assert all(np.all(np.isnan(v)) for v in res.indices[output].values())
