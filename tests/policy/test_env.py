"""CaptureEnv: env checkers, observations vs true state + noise, exact reset seeds, reward
stages in every worker, bad input (small net, short episodes)."""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from capture.config import CaptureConfig, ClosingConfig
from capture.scenario import DoESampler, Scenario
from capture.uncertainty import UncertaintyModel
from policy import ENV_ID, CaptureEnv, ScaledObservation
from policy.config import DEFAULT_TOML, PolicyConfig, PolicyConfigError
from policy.env import OBS_HIGH, OBS_LOW


@pytest.fixture(scope="module")
def short_config(small_config: CaptureConfig) -> CaptureConfig:
    """Small net, closing deadline 2 s (20 decisions), 1 s capture window."""
    return dataclasses.replace(
        small_config, closing=ClosingConfig(capture_window_s=1.0, close_deadline_s=2.0)
    )


def true_vector(env: CaptureEnv) -> np.ndarray:
    """The noise-free observation vector from the simulator's true state."""
    st = env.sim.true_state()
    euler = Rotation.from_quat(st.target_quaternion_wxyz[[1, 2, 3, 0]]).as_euler("xyz")
    return np.concatenate(
        [
            [st.time_s],
            st.target_position_m,
            euler,
            st.target_angular_velocity_rad_s,
            st.corner_positions_m.ravel(),
            [float(st.closure_flag)],
            env.config.net.launch_velocity_m_s,
        ]
    )


def test_env_checkers(short_config: CaptureConfig) -> None:
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    check_env(CaptureEnv(short_config), skip_render_check=True)
    sb3_check_env(CaptureEnv(short_config), warn=False)
    sb3_check_env(ScaledObservation(CaptureEnv(short_config)), warn=False)


def test_registered_and_spaces(short_config: CaptureConfig) -> None:
    env = gym.make(ENV_ID, config=short_config)
    assert env.action_space == gym.spaces.Discrete(2)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (26,) and obs.dtype == np.float32
    assert env.observation_space.contains(obs)
    np.testing.assert_array_equal(env.observation_space.low, OBS_LOW.astype(np.float32))
    scaled = ScaledObservation(CaptureEnv(short_config))
    sobs, _ = scaled.reset(seed=0)
    raw, _ = CaptureEnv(short_config).reset(seed=0)
    np.testing.assert_allclose(sobs, 2 * (raw - OBS_LOW) / (OBS_HIGH - OBS_LOW) - 1, atol=1e-6)
    assert np.all(np.abs(sobs) <= 1)


def test_noise_off_observation_is_true_state(short_config: CaptureConfig) -> None:
    env = CaptureEnv(short_config, uncertainty=UncertaintyModel.none())
    obs, _ = env.reset(seed=5)
    for _ in range(6):
        np.testing.assert_allclose(obs, true_vector(env), rtol=1e-6, atol=1e-6)
        obs, *_ = env.step(0)
    np.testing.assert_allclose(obs, true_vector(env), rtol=1e-6, atol=1e-6)


def test_noise_is_the_configured_noise(short_config: CaptureConfig) -> None:
    env = CaptureEnv(short_config)
    obs, info = env.reset(seed=11)
    model = short_config.uncertainty
    noise = model.draw(11, 0)  # the same run's noise, drawn independently
    offset = np.asarray(noise.one_shot.target_position_offset_m)
    np.testing.assert_allclose(info["noise"]["target_position_offset_m"], offset)
    corner_errors = []
    for k in range(8):
        err = obs.astype(np.float64) - true_vector(env)
        step = noise.observation_noise()
        np.testing.assert_allclose(err[1:4], offset, atol=2e-5)  # one-shot: constant
        np.testing.assert_allclose(err[4:7], step.orientation_rad, atol=2e-5)
        np.testing.assert_allclose(err[7:10], step.angular_velocity_rad_s, atol=2e-6)
        np.testing.assert_allclose(err[10:22], step.corner_positions_m.ravel(), atol=2e-5)
        assert abs(err[0]) < 1e-6 and err[22] == 0
        np.testing.assert_allclose(err[23:], 0.0, atol=1e-6)  # commanded launch velocity
        corner_errors.append(err[10:22])
        if k < 7:
            obs, *_ = env.step(0)
    diffs = np.diff(np.asarray(corner_errors), axis=0)
    assert np.all(np.abs(diffs).max(axis=1) > 0)  # step-wise: changes every step
    assert np.abs(offset).max() > 0


def _episode(env: CaptureEnv, seed: int | None, actions: list[int]) -> list[Any]:
    obs, info = env.reset(seed=seed)
    out: list[Any] = [obs, info["scenario"], info["sample_index"]]
    for a in actions:
        obs, r, term, _trunc, info = env.step(a)
        out += [obs, r, term, info.get("outcome")]
        if term:
            break
    return out


def _same(a: list[Any], b: list[Any]) -> bool:
    return len(a) == len(b) and all(
        np.array_equal(x, y) if isinstance(x, np.ndarray) else x == y
        for x, y in zip(a, b, strict=True)
    )


def test_same_reset_seed_same_episode(short_config: CaptureConfig) -> None:
    actions = [0, 0, 0, 0, 1]
    first = _episode(CaptureEnv(short_config), 21, actions)
    env = CaptureEnv(short_config)
    _episode(env, 3, [0, 1])  # a different episode in between must not matter
    again = _episode(env, 21, actions)
    assert _same(first, again)
    other = _episode(CaptureEnv(short_config), 22, actions)
    assert not _same(first, other)
    # later resets without a seed are runs (21, 1), (21, 2) of the DoE
    env.reset(seed=21)
    _, info = env.reset()
    assert info["sample_index"] == 1
    assert Scenario.from_dict(info["scenario"]) == DoESampler("uniform").scenario_for_run(21, 1)


def test_premature_close_and_stage(short_config: CaptureConfig) -> None:
    env = CaptureEnv(short_config, scenario=Scenario(30.0))
    env.reset(seed=0)
    _, r, term, _, info = env.step(1)  # close at t = 0: net 30 m short of the target
    assert term and info["premature"] and env.sim.run.premature
    # the penalty overrules the reward: no r_end, and the capture window is not simulated
    assert info["r_t"] == pytest.approx(-(15.0**2)) and r == pytest.approx(-225.0)
    assert info["r_end"] == 0.0 and env.sim.run.step == 0
    assert info["outcome"]["close_time_s"] == 0.0 and not info["outcome"]["simulated"]
    assert info["episode_mean_reward"] == pytest.approx(r)
    # the other reading: the penalty replaces r(t_close) only, r_end is paid after the window
    env = CaptureEnv(short_config, scenario=Scenario(30.0), premature_overrules=False)
    env.reset(seed=0)
    _, r, term, _, info = env.step(1)
    assert term and info["premature"] and info["r_end"] != 0.0
    assert r == pytest.approx(-225.0 + info["r_end"])
    assert info["outcome"]["close_time_s"] == 0.0 and env.sim.run.done
    assert info["episode_mean_reward"] == pytest.approx(r)


def test_never_closing_gets_c6(short_config: CaptureConfig) -> None:
    env = CaptureEnv(short_config, reward_stage=2)
    env.reset(seed=1)
    rewards, info, term, n = [], {}, False, 0
    while not term:
        _, r, term, trunc, info = env.step(0)
        rewards.append(r)
        n += 1
        assert not trunc
    assert n == 20  # decisions at 0, 0.1, ..., 1.9 s; deadline 2 s
    assert info["r_end"] == -50.0 and info["r_t"] + info["r_end"] == pytest.approx(rewards[-1])
    assert info["outcome"]["close_time_s"] is None and not info["outcome"]["success"]
    assert info["episode_mean_reward"] == pytest.approx(sum(rewards) / 20)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)


def test_bad_input(short_config: CaptureConfig) -> None:
    env = CaptureEnv(short_config)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(2)
    with pytest.raises(ValueError, match="global_step"):
        env.set_global_step(-5)
    with pytest.raises(ValueError, match=r"reward stage = 4 is outside .*\[0, 3\]"):
        env.set_reward_stage(4)
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"distance": 30})
    with pytest.raises(ValueError, match="position mode"):
        CaptureEnv(short_config, position_mode="bogus")  # type: ignore[arg-type]
    assert env.set_global_step(300_000) == 2 and env.reward_stage == 2


def test_policy_config(tmp_path: Path) -> None:
    cfg = PolicyConfig.from_toml(DEFAULT_TOML)
    assert cfg == PolicyConfig()
    assert cfg.ppo.batch_size(cfg.train.n_envs) == 64 and cfg.ppo.net_arch == (64, 64)
    with pytest.raises(PolicyConfigError, match=r"unknown key 'lerning_rate' in \[ppo\]"):
        PolicyConfig.from_dict({"ppo": {"lerning_rate": 1e-3}})
    with pytest.raises(PolicyConfigError, match=r"unknown key 'model' in the policy config"):
        PolicyConfig.from_dict({"model": {}})
    with pytest.raises(PolicyConfigError, match=r"train\.total_steps = -5 is outside"):
        PolicyConfig.from_dict({"train": {"total_steps": -5}})
    with pytest.raises(PolicyConfigError, match=r"ppo\.n_steps = 0 is outside"):
        PolicyConfig.from_dict({"ppo": {"n_steps": 0}})
    bad = tmp_path / "bad.toml"
    bad.write_text("[train]\nvec_env = 'threads'\n")
    with pytest.raises(PolicyConfigError, match=r"train\.vec_env"):
        PolicyConfig.from_toml(bad)
    assert PolicyConfig.from_dict(cfg.to_dict()) == cfg


@pytest.mark.slow  # PPO updates; subproc: 2 worker processes
@pytest.mark.parametrize("kind", ["dummy", "subproc"])
def test_stage_callback_switches_every_worker(short_config: CaptureConfig, kind: str) -> None:
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    from policy.callbacks import RewardStageCallback

    fns = [functools.partial(CaptureEnv, short_config) for _ in range(2)]
    venv = DummyVecEnv(fns) if kind == "dummy" else SubprocVecEnv(fns)
    try:
        venv.seed(0)
        model = PPO("MlpPolicy", venv, n_steps=4, batch_size=8, n_epochs=1, seed=0, device="cpu")
        cb = RewardStageCallback()
        seen = []
        for start in (65_996, 299_996, 799_996):
            model.num_timesteps = start
            model.learn(total_timesteps=8, callback=cb, reset_num_timesteps=False)
            seen.append(venv.env_method("get_reward_stage"))
        assert seen == [[1, 1], [2, 2], [3, 3]]
        switched = {stage: step for step, stage in cb.switches}
        assert switched[1] == 66_000 and switched[2] == 300_000 and switched[3] == 800_000
        assert (65_996, 0) in cb.switches  # stage 0 up to and including step 66,000
    finally:
        venv.close()


# ------------------------------------------------------------------ objectives and decisions
def test_decision_schedule_rules(short_config: CaptureConfig) -> None:
    from policy.decisions import DecisionSchedule, DecisionScheduleError

    s = DecisionSchedule(0.5, 5.2, 40.0)
    # first decision ceil(5.2 / 0.5) * 0.5 = 5.5 s, last floor(40 / 0.5) * 0.5 = 40 s
    assert (s.first_time_s, s.last_time_s) == (5.5, 40.0) and s.forces_close(60.0)
    assert [s.action_at(t, 60.0) for t in (0.0, 5.0, 5.3, 5.5, 39.5, 40.0)] == [
        "skip", "skip", "skip", "ask", "ask", "close"
    ]  # fmt: skip
    assert not DecisionSchedule(0.5, 0.0, 60.0).forces_close(60.0)
    # rounding: 0.3 + 1e-12 s is the multiple 0.3 of the 0.1 s control interval
    assert DecisionSchedule(0.3 + 1e-12).check(short_config).interval_s == pytest.approx(0.3)
    # a window past the model's deadline (2 s) ends there, with no forced close
    cut = DecisionSchedule(0.5, 0.0, 60.0).check(short_config)
    assert cut.window_end_s == 2.0 and not cut.forces_close(2.0)
    for bad, match in (
        (lambda: DecisionSchedule(0.0), r"interval_s = 0.0 is outside"),
        (lambda: DecisionSchedule(0.5, 30.0, 20.0), r"0 <= start < end <= 60"),
        (lambda: DecisionSchedule(0.5, 0.0, 61.0), r"0 <= start < end <= 60"),
        (lambda: DecisionSchedule(10.0, 1.0, 9.0), "holds no decision time"),
        (lambda: DecisionSchedule(0.25).check(short_config), "whole multiple"),
        (lambda: DecisionSchedule(0.5, 3.0, 9.0).check(short_config), "not before"),
    ):
        with pytest.raises(DecisionScheduleError, match=match):
            bad()


def test_decision_tally_counts_own_and_forced_closes() -> None:
    from policy.decisions import DecisionSchedule

    s = DecisionSchedule(0.5, 5.0, 40.0)
    tally = s.tally([12.5, 39.5, 40.0, 40.0 + 1e-9, None, 5.0], 60.0)
    # own: 12.5, 39.5, 5.0; forced: both 40 s closes; never: None
    assert (tally.n, tally.own, tally.forced, tally.never) == (6, 3, 2, 1)
    assert tally.forced_time_s == 40.0 and tally.own_fraction == 0.5
    assert "3/6 runs" in str(tally) and "forced decision at 40 s" in str(tally)
    # a window to the deadline forces nothing: every close is the policy's own
    free = DecisionSchedule(0.1, 0.0, 60.0).tally([40.0, 59.9, None], 60.0)
    assert (free.own, free.forced, free.never, free.forced_time_s) == (2, 0, 1, None)


def test_decision_window_in_the_env(short_config: CaptureConfig) -> None:
    from policy.decisions import DecisionSchedule

    # deadline 2 s; decisions every 0.5 s, closing allowed from 0.5 s to 1.5 s
    env = CaptureEnv(short_config, decisions=DecisionSchedule(0.5, 0.5, 1.5))
    env.reset(seed=4)
    times, forced, term, info = [], [], False, {}
    while not term:
        _, _, term, _, info = env.step(0)  # always "wait"
        times.append(info["decision_state"]["time_s"])
        forced.append(info["forced_action"])
    # t = 0 waits to the window start; 0.5 and 1.0 are asked; 1.5 closes whatever the action
    assert times == pytest.approx([0.0, 0.5, 1.0, 1.5]) and forced == [True, False, False, True]
    assert info["outcome"]["close_time_s"] == pytest.approx(1.5)
    # the observations are those the capture code shows a closing rule at the same instants
    seen: dict[float, np.ndarray] = {}

    def record(obs: Any) -> bool:
        seen[round(obs.time_s, 6)] = clip(obs)
        return False

    from capture.sim import simulate
    from policy.env import clip_observation

    def clip(obs: Any) -> np.ndarray:
        return clip_observation(obs)[0]

    vec, info = env.reset(seed=4)
    simulate(Scenario.from_dict(info["scenario"]), record, 4, 0, config=short_config)
    np.testing.assert_array_equal(vec, seen[0.0])
    for t in (0.5, 1.0, 1.5):
        vec, *_ = env.step(0)
        np.testing.assert_array_equal(vec, seen[t])


def _returns(env: CaptureEnv, seed: int, actions: list[int]) -> tuple[list[float], dict[str, Any]]:
    env.reset(seed=seed)
    rewards, info = [], {}
    for a in actions:
        _, r, term, _, info = env.step(a)
        rewards.append(float(r))
        if term:
            break
    return rewards, info


def test_returns_of_both_objectives(short_config: CaptureConfig) -> None:
    from policy.reward import end_reward, reliability_reward, step_reward

    actions = [0, 0, 0, 1]
    seed_env = CaptureEnv(short_config, reward_stage=3, premature_overrules=False)
    rewards, info = _returns(seed_env, 5, actions)
    # by hand from the states the decisions were taken in and the final state
    env = CaptureEnv(short_config, reward_stage=3, premature_overrules=False)
    env.reset(seed=5)
    hand = []
    for a in actions:
        _, _, term, _, inf = env.step(a)
        d = inf["decision_state"]
        args = (d["volume_mismatch"], d["area_mismatch"], d["position_term"], d["n_locked"])
        hand.append(step_reward(d["time_s"], *args, premature_close=inf["premature"]))
    f = inf["final_state"]
    fargs = (f["volume_mismatch"], f["area_mismatch"], f["position_term"], f["n_locked"])
    hand[-1] += end_reward(True, env.stages[3].end, *fargs)
    assert rewards == pytest.approx(hand)
    gamma = 0.999
    assert sum(gamma**k * r for k, r in enumerate(rewards)) == pytest.approx(
        sum(gamma**k * r for k, r in enumerate(hand))
    )
    # the same run under the reliability objective: 0, 0, 0, 1[success] - 0.01 min(CQI, 5)
    rel_env = CaptureEnv(short_config, objective="reliability")
    rel_rewards, rel_info = _returns(rel_env, 5, actions)
    out = rel_info["outcome"]
    assert out["close_time_s"] == info["outcome"]["close_time_s"]
    assert out["cqi"] == info["outcome"]["cqi"]  # the same physics
    terminal = reliability_reward(out["success"], out["cqi"])
    assert rel_rewards == [0.0, 0.0, 0.0, pytest.approx(terminal)]
    assert terminal == pytest.approx(float(out["success"]) - 0.01 * min(out["cqi"], 5.0))
    # a premature close under the reliability objective is not penalised: the window runs
    rel_env.reset(seed=0, options={"scenario": Scenario(30.0)})
    _, r, term, _, info = rel_env.step(1)
    assert term and info["outcome"]["premature"] and "simulated" not in info["outcome"]
    assert rel_env.sim.run.done and rel_env.sim.run.step > 0
    assert r == pytest.approx(
        reliability_reward(info["outcome"]["success"], info["outcome"]["cqi"])
    )


def test_objective_and_decision_config(tmp_path: Path) -> None:
    base = {"env": {"objective": "reliability"}}
    cfg = PolicyConfig.from_dict(base)
    assert cfg.gamma == 1.0 and cfg.ppo.gamma is None and PolicyConfig().gamma == 0.999
    assert PolicyConfig.from_dict({"env": {"objective": "reliability"}, "ppo": {"gamma": 1.0}})
    with pytest.raises(PolicyConfigError, match=r"ppo\.gamma = 0\.999 conflicts with"):
        PolicyConfig.from_dict({"env": {"objective": "reliability"}, "ppo": {"gamma": 0.999}})
    assert PolicyConfig.from_dict(cfg.to_dict()) == cfg
    d = PolicyConfig.from_dict({"env": {"decision_interval_s": 0.5, "close_window_s": [5, 40]}})
    sched = d.env.decisions()
    assert (sched.interval_s, sched.first_time_s, sched.last_time_s) == (0.5, 5.0, 40.0)
    for env, match in (
        ({"objective": "greedy"}, r"env\.objective = 'greedy' must be one of"),
        ({"decision_interval_s": 0}, r"env\.decision_interval_s = 0 is outside"),
        ({"close_window_s": [40, 5]}, r"must have start < end"),
        ({"close_window_s": [0, 70]}, r"env\.close_window_s\[1\] = 70 is outside"),
        ({"close_window_s": [5]}, r"must be \[start, end\]"),
        ({"tie_break_cqi_weight": 0.5}, r"env\.tie_break_cqi_weight = 0\.5 is outside"),
    ):
        with pytest.raises(PolicyConfigError, match=match):
            PolicyConfig.from_dict({"env": env})
