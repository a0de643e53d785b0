"""The run context (reliability.MonteCarlo), the settings objects and the one run record:
the new path gives the same numbers as the deprecated keywords, bit for bit."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import capture.batch
from capture import CaptureConfig, DoESampler, RunSpec, Scenario, preset
from reliability import MonteCarlo, SensitivitySettings, estimate, sensitivity
from reliability.runners import SerialRunner, Task
from reliability.synthetic import BernoulliSimulator
from surrogates import (
    BOSettings,
    evaluate_point,
    fit_scenario_aware,
    grid_search,
    optimise_close_time,
)
from surrogates.synthetic import BumpSimulator, ScenarioBumpSimulator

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


def _legacy(fn: Any, *args: Any, **kwargs: Any) -> Any:
    """Call ``fn`` with deprecated keywords, checking that it says so."""
    with pytest.warns(DeprecationWarning, match="deprecated"):
        return fn(*args, **kwargs)


def test_estimate_summary_is_the_same_through_monte_carlo_and_legacy_keywords(
    tmp_path: Path,
) -> None:
    config = preset("small")
    args = (16.0, DoESampler(), 20, 3)
    old = _legacy(
        estimate,
        *args,
        config=config,
        runner=SerialRunner(),
        store=tmp_path / "old.sqlite",
        study="s",
        simulator=BERNOULLI,
        target_halfwidth=0.12,
        batch_size=10,
    )
    mc = MonteCarlo(
        config=config,
        runner=SerialRunner(),
        store=tmp_path / "new.sqlite",
        study="s",
        simulator=BERNOULLI,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        new = estimate(*args, mc=mc, target_halfwidth=0.12, batch_size=10)
    assert new.to_dict() == old.to_dict()
    assert new.n > 20  # the sequential path ran too
    # keywords given beside mc override its fields
    over = _legacy(estimate, *args, mc=mc, store=None, target_halfwidth=0.12, batch_size=10)
    assert over.to_dict() == old.to_dict()


def test_grid_point_and_optimiser_are_the_same_through_the_new_api(tmp_path: Path) -> None:
    times = (12.0, 16.0, 20.0)
    old_grid = _legacy(grid_search, Scenario(), times, 30, 1, simulator=BUMP)
    new_grid = grid_search(Scenario(), times, 30, 1, mc=MonteCarlo(simulator=BUMP))
    assert new_grid.to_dict() == old_grid.to_dict()

    old_pt = _legacy(evaluate_point, 15.0, Scenario(), 25, 2, simulator=BUMP, study="p")
    new_pt = evaluate_point(15.0, Scenario(), 25, 2, mc=MonteCarlo(simulator=BUMP, study="p"))
    assert new_pt == old_pt

    fields = {name: getattr(FAST, name) for name in FAST.__dataclass_fields__}
    old = _legacy(
        optimise_close_time, Scenario(), simulator=BUMP, store=tmp_path / "a.sqlite", **fields
    )
    mc = MonteCarlo(simulator=BUMP, store=tmp_path / "b.sqlite")
    new = optimise_close_time(Scenario(), FAST, mc=mc)
    assert new.to_dict() == old.to_dict()
    assert new.settings["acquisition"] == "qLogNoisyExpectedImprovement"
    assert new.confirmation is not None and new.settings["study"] == "bo"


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


@pytest.mark.slow  # Bayesian optimisation in 3 scenarios, twice
def test_scenario_aware_fit_is_the_same_through_the_new_api() -> None:
    sim = ScenarioBumpSimulator(peak_at_30m_s=16.0, slope_s_per_m=1.0, width_s=2.5)
    bo = BOSettings(
        bounds_s=(5.0, 30.0),
        budget_runs=40,
        runs_per_point=10,
        n_initial=4,
        seed=2,
        confirm_n=0,
    )
    old = _legacy(
        fit_scenario_aware,
        3,
        bounds_s=(5.0, 30.0),
        budget_runs_per_scenario=40,
        runs_per_point=10,
        n_initial=4,
        simulator=sim,
    )
    new = fit_scenario_aware(3, bo, mc=MonteCarlo(simulator=sim))
    assert new.settings == old.settings
    assert new.rule.to_dict() == old.rule.to_dict()
    assert [r.to_dict() for r in new.results] == [r.to_dict() for r in old.results]


def test_sensitivity_is_the_same_through_the_new_api() -> None:
    opts = SensitivitySettings(method="morris", n_base=4, seed=5, n_resamples=10)
    old = _legacy(
        sensitivity, 16.0, method="morris", n_base=4, seed=5, n_resamples=10, simulator=BERNOULLI
    )
    new = sensitivity(16.0, settings=opts, mc=MonteCarlo(simulator=BERNOULLI))
    assert np.array_equal(new.X, old.X)
    for output in ("cqi", "success"):
        assert np.array_equal(new.Y[output], old.Y[output])
        for key, values in old.indices[output].items():
            assert np.array_equal(new.indices[output][key], values, equal_nan=True)
    with pytest.raises(ValueError, match="does not store its runs"):
        sensitivity(16.0, settings=opts, mc=MonteCarlo(simulator=BERNOULLI, store="x.sqlite"))


def test_bad_context_and_settings_are_refused() -> None:
    with pytest.raises(TypeError, match="unexpected keyword argument 'runnr'"):
        estimate(16.0, Scenario(), 4, runnr=SerialRunner())
    with pytest.raises(TypeError, match="config must be a CaptureConfig"):
        MonteCarlo(config="small")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="runner must be a reliability Runner"):
        MonteCarlo(runner="serial")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="settings must be a BOSettings"):
        optimise_close_time(Scenario(), (10.0, 25.0))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"runs_per_point = 0: expected an integer in \[1, "):
        optimise_close_time(Scenario(), BOSettings(runs_per_point=0))


def test_one_run_record() -> None:
    assert Task is RunSpec and capture.batch.RunSpec is RunSpec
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
