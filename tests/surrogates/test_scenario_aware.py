"""Scenario-aware baseline (surrogates.scenario_aware): a GP map from the launch-time scenario
estimate to the close time, as an episodic closing rule."""

from __future__ import annotations

import dataclasses
import json
import pickle
from pathlib import Path

import numpy as np
import pytest

from capture import DoESampler, Scenario
from capture.config import CaptureConfig
from capture.sim import Observation
from capture.uncertainty import UncertaintyModel
from reliability import compare, estimate
from reliability.context import MonteCarlo
from reliability.runners import BatchRunner
from surrogates import (
    ScenarioAwareCloseTime,
    ScenarioAwareFit,
    ScenarioBumpSimulator,
    fit_scenario_aware,
    scenario_features,
)
from surrogates.scenario_aware import SCENARIO_AWARE_BO

#: Optimum moves 1 s per metre: t*(d) = 16 + (d - 30) s, so t* spans [11, 21] s over the DoE.
SIM = ScenarioBumpSimulator(peak_at_30m_s=16.0, slope_s_per_m=1.0, width_s=2.5)
BOUNDS_S = (6.0, 26.0)
TOLERANCE_S = 0.8


@pytest.fixture(scope="module")
def synthetic_fit() -> ScenarioAwareFit:
    """8 Latin-hypercube scenarios, 240 synthetic runs each (about 5 s)."""
    bo = dataclasses.replace(
        SCENARIO_AWARE_BO, bounds_s=BOUNDS_S, budget_runs=240, runs_per_point=30, seed=2
    )
    return fit_scenario_aware(8, bo, mc=MonteCarlo(simulator=SIM))


def _obs(t_s: float, distance_m: float) -> Observation:
    z3 = np.zeros(3)
    return Observation(
        time_s=t_s,
        target_position_m=np.array([0.0, 0.0, distance_m]),
        target_orientation_rad=z3.copy(),
        target_angular_velocity_rad_s=z3.copy(),
        corner_positions_m=np.zeros((4, 3)),
        closure_flag=False,
        launch_velocity_m_s=z3.copy(),
    )


@pytest.mark.slow  # 8 Bayesian optimisations (synthetic_fit)
def test_rule_tracks_known_optimum_and_beats_fixed_time(synthetic_fit: ScenarioAwareFit) -> None:
    rule = synthetic_fit.rule
    assert len(synthetic_fit.results) == 8 and synthetic_fit.runs_used <= 8 * 240
    # Held-out scenarios (uniform draws of another seed): the map tracks t*(distance).
    held = [DoESampler().scenario_for_run(99, i) for i in range(40)]
    truth = SIM.optimal_close_time_s(np.array([s.distance_m for s in held]))
    pred = np.array([rule.close_time_for_scenario(s) for s in held])
    rmse = float(np.sqrt(np.mean((pred - truth) ** 2)))
    const = float(np.mean(synthetic_fit.best_close_times_s))
    const_rmse = float(np.sqrt(np.mean((const - truth) ** 2)))
    assert rmse < TOLERANCE_S < const_rmse, (rmse, const_rmse)
    # Leave-one-out error: below the predict-the-mean baseline, which fails the tolerance.
    loo = rule.cross_validated_error()
    assert loo.n == 8 and len(loo.predictions_s) == 8
    assert loo.rmse_s < 0.5 * loo.mean_predictor_rmse_s
    assert loo.mean_predictor_rmse_s > TOLERANCE_S
    assert 0.0 <= loo.mae_s <= loo.rmse_s
    # Over the DoE, flown with the noisy t = 0 estimate, the rule beats the single fixed time
    # on the same runs (paired exact McNemar).
    sa = estimate(rule, DoESampler(), n=200, seed=0, n_bootstrap=0, mc=MonteCarlo(simulator=SIM))
    fixed = estimate(
        const, DoESampler(), n=200, seed=0, n_bootstrap=0, mc=MonteCarlo(simulator=SIM)
    )
    comp = compare(sa, fixed, n_bootstrap=0)
    assert sa.rule_id == rule.rule_id and sa.rule_id.startswith("scenario-aware:")
    assert comp.p_a > comp.p_b + 0.1 and comp.mcnemar_pvalue < 0.01


@pytest.mark.slow  # 8 Bayesian optimisations (synthetic_fit)
def test_save_load_round_trip_is_bit_identical(
    synthetic_fit: ScenarioAwareFit, tmp_path: Path
) -> None:
    rule = synthetic_fit.rule
    path = rule.save(tmp_path / "scenario_aware.json")
    loaded = ScenarioAwareCloseTime.load(path)
    x = np.array([scenario_features(s) for s in DoESampler("uniform", seed=5).sample(50)])
    m0, s0 = rule.predict_close_time_s(x, return_std=True)
    m1, s1 = loaded.predict_close_time_s(x, return_std=True)
    assert np.array_equal(m0, m1) and np.array_equal(s0, s1)
    assert loaded.rule_id == rule.rule_id and loaded.to_dict() == rule.to_dict()
    unpickled = pickle.loads(pickle.dumps(rule))  # what the loky runner ships
    assert np.array_equal(unpickled.predict_close_time_s(x), m0)
    assert unpickled.rule_id == rule.rule_id
    # A different fit has a different id; an edited file is refused.
    assert rule.features_ is not None and rule.close_times_s_ is not None
    other = ScenarioAwareCloseTime(BOUNDS_S).fit(rule.features_, rule.close_times_s_ + 0.5)
    assert other.rule_id != rule.rule_id
    data = json.loads(path.read_text())
    data["close_times_s"][0] += 1.0
    (tmp_path / "edited.json").write_text(json.dumps(data))
    with pytest.raises(ValueError, match=r"stored rule_id .* does not match its data"):
        ScenarioAwareCloseTime.load(tmp_path / "edited.json")


@pytest.mark.slow  # physics runs
def test_closes_at_predicted_time_in_small_physics_batch(
    small_config: CaptureConfig, tmp_path: Path
) -> None:
    # A hand-made map t = 2 + 0.2 (d - 25) s (2-4 s over the DoE) keeps the runs short.
    train = DoESampler("lhs", seed=0).sample(5)
    x = np.array([scenario_features(s) for s in train])
    rule = ScenarioAwareCloseTime((1.0, 10.0)).fit(x, 2.0 + 0.2 * (x[:, 0] - 25.0))
    # Episodes are independent: interleaved runs keep their own close times.
    near, far = rule.new_episode(), rule.new_episode()
    assert not far(_obs(0.0, 35.0)) and not near(_obs(0.0, 25.0))
    t_near = rule.close_time_for(_obs(0.0, 25.0))
    t_far = rule.close_time_for(_obs(0.0, 35.0))
    assert t_far > t_near + 1.0
    probe = (t_near + t_far) / 2
    assert near(_obs(probe, 35.0)) and not far(_obs(probe, 25.0))  # later obs do not refix
    # Real physics, noise off, three runs stepped together in one mujoco.batch.
    est = estimate(
        rule,
        DoESampler(),
        n=3,
        seed=0,
        n_bootstrap=0,
        mc=MonteCarlo(
            config=small_config,
            uncertainty=UncertaintyModel.none(),
            runner=BatchRunner(nthread=1),
            store=tmp_path / "runs.sqlite",
        ),
    )
    assert est.rule_id == rule.rule_id
    dt = small_config.sim.control_interval_s
    predicted = [
        rule.close_time_for_scenario(Scenario.from_dict(r["scenario"])) for r in est.records
    ]
    closed = [r["close_time_s"] for r in est.records]
    for p, c in zip(predicted, closed, strict=True):
        assert c is not None and p - 1e-9 <= c < p + dt + 1e-9, (p, c)
    assert len({round(c / dt) for c in closed}) == 3, closed  # each run its own time


def test_bad_input_names_field_and_range() -> None:
    bo = dataclasses.replace(SCENARIO_AWARE_BO, budget_runs=40, runs_per_point=10)
    mc = MonteCarlo(simulator=SIM)
    with pytest.raises(ValueError, match=r"scenarios_n = 2 must be an int >= 3"):
        fit_scenario_aware(2, bo, mc=mc)
    with pytest.raises(ValueError, match=r"bounds_s = \(20, 10\) is empty or inverted"):
        fit_scenario_aware(4, dataclasses.replace(bo, bounds_s=(20.0, 10.0)), mc=mc)
    with pytest.raises(ValueError, match=r"must lie within \[0, 60\] s"):
        fit_scenario_aware(4, dataclasses.replace(bo, bounds_s=(5.0, 70.0)), mc=mc)
    with pytest.raises(ValueError, match=r"budget_runs_per_scenario = 30 is smaller"):
        fit_scenario_aware(4, dataclasses.replace(bo, budget_runs=30), mc=mc)
    with pytest.raises(ValueError, match=r"bounds_s = \(20, 10\) is empty or inverted"):
        ScenarioAwareCloseTime((20.0, 10.0))
    rule = ScenarioAwareCloseTime()
    with pytest.raises(RuntimeError, match="not fitted"):
        rule.predict_close_time_s([30.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="at least 3 training points"):
        rule.fit([[30.0, 0.0, 0.0, 0.0], [25.0, 0.0, 0.0, 0.0]], [16.0, 14.0])
    with pytest.raises(ValueError, match=r"features must have shape \(m, 4\)"):
        rule.fit([[30.0, 0.0]] * 3, [16.0] * 3)
    with pytest.raises(ValueError, match="feature_labels"):
        ScenarioAwareCloseTime(feature_labels=("distance_km",))
