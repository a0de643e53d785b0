"""The ``actions="median"`` closing rule of a policy (policy.rule): it closes at the median of
the sampled policy's own close time, checked against the geometric law of a constant hazard
and against the sampled rule's empirical close times; no physics is simulated."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from capture.scenario import Scenario
from capture.sim import CaptureSim
from policy.config import PolicyConfig, PolicyConfigError
from policy.rule import ACTION_MODES, PolicyClosingRule, load_rule
from policy.serialization import save_policy
from policy.train import capture_config_of
from tests.helpers import small_policy_config, zeroed_policy

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

#: decisions every 0.5 s, closing allowed from 1 s to 10 s (then forced)
WINDOW = {"decision_interval_s": 0.5, "close_window_s": [1.0, 10.0]}


def _config(tmp_path: Path) -> PolicyConfig:
    base = small_policy_config(tmp_path, {"n_steps": 64}, {"total_steps": 64, "n_envs": 1})
    return PolicyConfig.from_dict({"env": WINDOW}, base=base)


def _constant_hazard_policy(cfg: PolicyConfig, path: Path, logit_close: float) -> Path:
    """A policy whose P[close] is sigmoid(logit_close) whatever it observes."""
    from policy.train import _model_meta

    model = zeroed_policy(cfg)
    with torch.no_grad():
        model.policy.action_net.bias[1] = logit_close  # logit(close) - logit(wait)
    return save_policy(model.policy, path, _model_meta(cfg, 0))


def _observations(cfg: PolicyConfig) -> list[Any]:
    """One run's observations at every 0.1 s control instant up to 12 s (the first one's
    sensor values, the time advanced: the constant-hazard policy reads nothing else)."""
    obs = CaptureSim(capture_config_of(cfg)).reset(Scenario(), seed=0, sample_index=0)
    return [dataclasses.replace(obs, time_s=round(0.1 * k, 10)) for k in range(121)]


def _close_time_s(decide: Any, observations: list[Any]) -> float | None:
    for obs in observations:
        if decide(obs):
            return float(obs.time_s)
    return None


@pytest.mark.parametrize("p_close", [0.05, 0.1192, 0.3])
def test_median_rule_closes_at_the_median_of_the_geometric_close_decision(
    tmp_path: Path, p_close: float
) -> None:
    cfg = _config(tmp_path)
    path = _constant_hazard_policy(
        cfg, tmp_path / "p.safetensors", math.log(p_close / (1 - p_close))
    )
    rule = load_rule(path, "median")
    assert rule.rule_id.endswith(":median") and rule.close_probability(_observations(cfg)[0]) == (
        pytest.approx(p_close, rel=1e-5)
    )
    # P[closed by decision k] = 1 - (1 - p)^k reaches 1/2 at k = ceil(ln 2 / -ln(1 - p))
    k = math.ceil(math.log(0.5) / math.log(1.0 - p_close))
    expected_s = min(1.0 + 0.5 * (k - 1), 10.0)  # decisions at 1.0, 1.5, ...; forced at 10 s
    obs = _observations(cfg)
    assert _close_time_s(rule.new_episode(0, 0), obs) == pytest.approx(expected_s)
    # each run starts afresh (no survival carried over from the previous run)
    assert _close_time_s(rule.new_episode(0, 1), obs) == pytest.approx(expected_s)


def test_median_rule_is_the_median_of_the_sampled_rules_close_times(tmp_path: Path) -> None:
    cfg = _config(tmp_path)
    path = _constant_hazard_policy(cfg, tmp_path / "p.safetensors", math.log(0.25 / 0.75))
    median_rule = load_rule(path, "median")
    sampled = PolicyClosingRule(median_rule.model_path, "stochastic")
    obs = _observations(cfg)
    times = np.asarray([_close_time_s(sampled.new_episode(5, i), obs) for i in range(1000)])
    # the sampled rule's empirical close-time distribution has its median at the median rule's
    # close: p = 0.25 gives P[closed by decision 2] = 0.4375, P[by 3] = 0.578 (decisions at
    # 1.0, 1.5, 2.0 s); 1,000 runs put each 4 standard errors or more from 1/2, so this fails
    # if the rule were one decision early or late
    assert np.mean(times <= 1.5 + 1e-9) < 0.5 <= np.mean(times <= 2.0 + 1e-9)
    assert _close_time_s(median_rule.new_episode(5, 0), obs) == pytest.approx(2.0)


def test_median_rule_of_a_policy_that_never_closes_is_forced_at_the_window_end(
    tmp_path: Path,
) -> None:
    cfg = _config(tmp_path)
    path = _constant_hazard_policy(cfg, tmp_path / "p.safetensors", -12.0)  # p = 6e-6
    rule = load_rule(path, "median")
    assert _close_time_s(rule.new_episode(0, 0), _observations(cfg)) == pytest.approx(10.0)
    tally = rule.decisions.tally([10.0], rule.capture_config.closing.close_deadline_s)
    assert tally.forced == 1 and tally.own == 0


def test_median_rule_of_a_policy_above_one_half_closes_at_the_first_decision_like_argmax(
    tmp_path: Path,
) -> None:
    cfg = _config(tmp_path)
    path = _constant_hazard_policy(cfg, tmp_path / "p.safetensors", 1.0)  # p = 0.73
    obs = _observations(cfg)
    det, med = load_rule(path), load_rule(path, "median")
    assert _close_time_s(med.new_episode(0, 0), obs) == _close_time_s(det.new_episode(0, 0), obs)
    assert _close_time_s(med.new_episode(0, 0), obs) == pytest.approx(1.0)


def test_action_modes_are_checked_and_named(tmp_path: Path) -> None:
    cfg = _config(tmp_path)
    path = _constant_hazard_policy(cfg, tmp_path / "p.safetensors", 0.0)
    ids = {m: PolicyClosingRule(path, m).rule_id for m in ACTION_MODES}
    assert ids["stochastic"] == ids["deterministic"] + ":stochastic"
    assert ids["median"] == ids["deterministic"] + ":median"
    with pytest.raises(PolicyConfigError, match="actions = 'mode' must be one of"):
        PolicyClosingRule(path, "mode")


def test_report_settings_take_the_median_mode_and_name_the_allowed_ones() -> None:
    from studies.compare.records import other_mode
    from studies.compare.settings import CompareSettings, ReportInputError

    assert CompareSettings(policy_actions="median").policy_actions == "median"
    with pytest.raises(
        ReportInputError,
        match=r"policy\.actions = 'mode' must be 'deterministic', 'stochastic' or 'median'",
    ):
        CompareSettings(policy_actions="mode")
    # the report's and tethernet evaluate's lists of modes are the rule's (kept apart so that
    # neither imports the policy package to read its options)
    import argparse

    from studies.cli import evaluate
    from studies.compare.records import POLICY_ACTIONS

    parser = argparse.ArgumentParser()
    evaluate.add_arguments(parser)
    choices = next(a.choices for a in parser._actions if a.dest == "actions")
    assert tuple(choices) == POLICY_ACTIONS == ACTION_MODES
    # the report shows the sampled policy beside the median rule (what it is the median of)
    assert [other_mode(m) for m in ACTION_MODES] == ["stochastic", "deterministic", "stochastic"]
