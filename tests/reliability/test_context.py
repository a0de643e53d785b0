"""The run context (reliability.MonteCarlo), the settings objects and the one run record."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

import capture.batch
from capture import CaptureConfig, RunSpec, Scenario, preset
from reliability import MonteCarlo, SensitivitySettings, estimate, sensitivity
from reliability.runners import SerialRunner
from reliability.synthetic import BernoulliSimulator
from surrogates import (
    BOSettings,
    optimise_close_time,
)
from surrogates.synthetic import BumpSimulator

BERNOULLI = BernoulliSimulator(p=0.6)
BUMP = BumpSimulator(peak_s=16.0, width_s=2.5, p_max=0.95, p_min=0.05)
FAST = BOSettings(
    bounds_s=(5.0, 30.0),
    budget_runs=120,
    runs_per_point=20,
    n_initial=4,
    confirm_n=10,
    seed=4,
    rng_seed=4,
    num_restarts=2,
    raw_samples=32,
    mc_samples=64,
)


def test_optimiser_defaults_through_monte_carlo(tmp_path: Path) -> None:
    mc = MonteCarlo(simulator=BUMP, store=tmp_path / "b.sqlite")
    res = optimise_close_time(Scenario(), FAST, mc=mc)
    assert res.settings["acquisition"] == "qLogNoisyExpectedImprovement"
    assert res.confirmation is not None and res.settings["study"] == "bo"


def test_acquisition_is_a_parameter_of_the_optimiser() -> None:
    from botorch.acquisition.logei import qLogNoisyExpectedImprovement

    calls: list[str] = []

    def acq(model: Any, X_baseline: Any, sampler: Any) -> Any:
        calls.append("called")
        return qLogNoisyExpectedImprovement(
            model, X_baseline=X_baseline, sampler=sampler, prune_baseline=True
        )

    mc = MonteCarlo(simulator=BUMP)
    custom = optimise_close_time(Scenario(), FAST, mc=mc, acquisition=acq)
    default = optimise_close_time(Scenario(), FAST, mc=mc)
    assert calls and custom.settings["acquisition"] == "acq"
    # the same acquisition through a factory gives the same search
    assert [p.close_time_s for p in custom.points] == [p.close_time_s for p in default.points]


def test_sensitivity_refuses_a_store() -> None:
    opts = SensitivitySettings(method="morris", n_base=4, seed=5, n_resamples=10)
    with pytest.raises(ValueError, match="does not store its runs"):
        sensitivity(16.0, settings=opts, mc=MonteCarlo(simulator=BERNOULLI, store="x.sqlite"))


def test_bad_context_and_settings_are_refused() -> None:
    with pytest.raises(TypeError, match="unexpected keyword argument 'runnr'"):
        estimate(16.0, Scenario(), 4, runnr=SerialRunner())
    with pytest.raises(TypeError, match="mc must be a MonteCarlo, got dict"):
        estimate(16.0, Scenario(), 4, mc={"runner": SerialRunner()})  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="config must be a CaptureConfig"):
        MonteCarlo(config="small")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="runner must be a reliability Runner"):
        MonteCarlo(runner="serial")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="settings must be an instance of BOSettings"):
        optimise_close_time(Scenario(), (10.0, 25.0))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"runs_per_point = 0: expected an integer in \[1, "):
        optimise_close_time(Scenario(), BOSettings(runs_per_point=0))


def test_one_run_record() -> None:
    run = RunSpec(Scenario(), 16.0, np.int64(3), 2)
    assert run.seed == 3 and type(run.seed) is int
    assert run.resolved() == (CaptureConfig(), CaptureConfig().uncertainty)
    with pytest.raises(ValueError, match=r"RunSpec\.seed = -1 must be a non-negative int"):
        RunSpec(Scenario(), 16.0, -1, 0)
    with pytest.raises(TypeError, match=r"RunSpec\.config must be a CaptureConfig"):
        RunSpec(Scenario(), 16.0, 0, 0, CaptureConfig().uncertainty)  # type: ignore[arg-type]
    mixed = [RunSpec(Scenario(), 1.0, 0, 0, preset("small")), RunSpec(Scenario(), 1.0, 0, 1)]
    mixed.append(RunSpec(Scenario(), 1.0, 0, 2, preset("full")))
    with pytest.raises(ValueError, match="must share one CaptureConfig"):
        capture.batch.simulate_batch(mixed, nthread=1)
