"""BatchVecEnv (mujoco.batch) against DummyVecEnv of CaptureEnv: identical trajectories."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

from capture.config import CaptureConfig, ClosingConfig
from policy.decisions import DecisionSchedule
from policy.env import CaptureEnv
from policy.vec_env import BatchVecEnv, EpisodeRules


@pytest.mark.slow  # 40 steps of 3 physics environments, twice
@pytest.mark.parametrize(
    ("nthread", "objective", "decisions"),
    [
        (1, "seed", None),
        (2, "seed", None),
        # decisions every 0.3 s from 0.3 s; the last one (1.2 s) before the 1.5 s deadline closes
        (2, "reliability", DecisionSchedule(0.3, 0.3, 1.2)),
    ],
)
def test_batch_vec_env_matches_dummy(
    small_config: CaptureConfig,
    nthread: int,
    objective: str,
    decisions: DecisionSchedule | None,
) -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv

    cfg = dataclasses.replace(
        small_config, closing=ClosingConfig(capture_window_s=1.0, close_deadline_s=1.5)
    )
    n = 3
    kw = {"objective": objective, "decisions": decisions}
    dummy = DummyVecEnv([functools.partial(CaptureEnv, cfg, **kw) for _ in range(n)])
    batch = BatchVecEnv(n, cfg, nthread=nthread, rules=EpisodeRules(**kw))  # type: ignore[arg-type]
    rng = np.random.default_rng(0)
    # env 0 closes early, env 1 never closes (deadline), env 2 closes at random
    for venv in (dummy, batch):
        venv.seed(40)
    o_d, o_b = dummy.reset(), batch.reset()
    np.testing.assert_array_equal(o_d, o_b)
    n_done = 0
    for k in range(40):
        actions = np.array([int(k % 6 == 5), 0, int(rng.random() < 0.1)])
        o_d, r_d, d_d, i_d = dummy.step(actions)
        o_b, r_b, d_b, i_b = batch.step(actions)
        np.testing.assert_array_equal(o_d, o_b)
        np.testing.assert_array_equal(r_d, r_b)
        np.testing.assert_array_equal(d_d, d_b)
        for a, b in zip(i_d, i_b, strict=True):
            assert a.get("outcome") == b.get("outcome")
            assert a.get("r_end") == b.get("r_end")
            if "terminal_observation" in a:
                np.testing.assert_array_equal(a["terminal_observation"], b["terminal_observation"])
        n_done += int(d_d.sum())
    assert n_done >= 3
    assert batch.env_method("set_global_step", 300_000) == [2, 2, 2]
    assert dummy.env_method("set_global_step", 300_000) == [2, 2, 2]
    o_d, r_d, *_ = dummy.step(np.ones(n, dtype=int))
    o_b, r_b, *_ = batch.step(np.ones(n, dtype=int))
    np.testing.assert_array_equal(r_d, r_b)


def test_episode_rules_reach_every_copy(small_config: CaptureConfig) -> None:
    """The :class:`EpisodeRules` given are each copy's; anything else is refused."""
    rules = EpisodeRules(premature_overrules=False, objective="seed")
    env = BatchVecEnv(2, small_config, nthread=1, rules=rules)
    assert [e.premature_overrules for e in env.envs] == [False, False]
    with pytest.raises(TypeError, match="settings must be an instance of EpisodeRules, got dict"):
        BatchVecEnv(1, small_config, nthread=1, rules={"objective": "seed"})  # type: ignore[arg-type]
