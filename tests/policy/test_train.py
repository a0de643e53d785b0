"""PPO training (policy.train), the policy closing rule (policy.rule), checkpoint selection
(policy.select) and the train / evaluate commands: checkpoints, resume, adapter fidelity."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import tomli_w
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback

from capture.scenario import Scenario
from capture.sim import CaptureSim, simulate
from policy.config import PolicyConfig, PolicyConfigError
from policy.env import CaptureEnv, ScaledObservation
from policy.rule import PolicyClosingRule, load_rule
from policy.select import select_checkpoint
from policy.serialization import load_policy, save_policy
from policy.train import (
    PROGRESS_COLUMNS,
    capture_config_of,
    read_progress,
    train,
    training_simulated_s,
)
from reliability import SuccessEstimate
from reliability.context import MonteCarlo
from studies.cli import main
from tests.helpers import small_policy_config, train_once, zeroed_policy

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


#: 512 steps in 2 environments, checkpoints every 256 steps and at the stage boundaries
TRAIN: dict[str, Any] = {
    "total_steps": 512,
    "n_envs": 2,
    "vec_env": "dummy",
    "checkpoint_interval": 256,
    "stage_boundaries": [128, 300, 400],
}


def _config(tmp_path: Path, **train_over: Any) -> PolicyConfig:
    ppo = {"n_steps": 64, "initial_close_probability": 0.03}
    return small_policy_config(tmp_path, ppo, {**TRAIN, **train_over})


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> tuple[PolicyConfig, Path]:
    return train_once(tmp_path_factory, "ppo", _config)


@pytest.mark.slow
def test_checkpoints_at_stage_boundaries_and_interval(
    trained: tuple[PolicyConfig, Path],
) -> None:
    cfg, run = trained
    state = json.loads((run / "state.json").read_text())
    # rollouts of 64 x 2 = 128 steps: marks 128 (stage 1), 256 (interval), 300 -> 384
    # (stage 2, first rollout start after it), 400 -> 512 (stage 3), 512 (interval, final)
    assert [c["step"] for c in state["checkpoints"]] == [128, 256, 384, 512]
    assert [c["stage"] for c in state["checkpoints"]] == [1, 1, 2, 3]
    assert state["global_step"] == 512 and state["finished"] is True
    for c in state["checkpoints"]:
        assert (run / "checkpoints" / c["file"]).exists()
    assert PolicyConfig.from_toml(run / "config.toml") == cfg
    assert list((run / "tb").iterdir()), "no TensorBoard event file"


@pytest.mark.slow
def test_progress_log_has_one_row_per_episode(trained: tuple[PolicyConfig, Path]) -> None:
    _, run = trained
    header = (run / "progress.csv").read_text().splitlines()[0].split(",")
    assert tuple(header) == PROGRESS_COLUMNS
    rows = read_progress(run)
    assert len(rows) >= 2
    assert [r["episode"] for r in rows] == list(range(len(rows)))
    steps = [r["global_step"] for r in rows]
    assert steps == sorted(steps) and steps[-1] <= 512
    # mean10 is the running mean of the last 10 R_A values
    ra = [r["episode_mean_reward"] for r in rows]
    for i, r in enumerate(rows):
        assert r["mean10"] == pytest.approx(np.mean(ra[max(0, i - 9) : i + 1]))
    # an episode's length is its number of decisions; closing episodes log a close time
    for r in rows:
        assert r["length"] >= 1
        if not math.isnan(r["close_time_s"]):
            assert r["close_time_s"] == pytest.approx((r["length"] - 1) * 0.1, abs=1e-9)


def test_training_cost_in_simulated_seconds_counts_each_episode_once(tmp_path: Path) -> None:
    """Flight to the close (or every decision when it never closed) plus the capture window
    when a capture was simulated (a finite CQI); episodes after the step are not counted."""
    rows = [
        # episode, global_step, close_time_s, cqi, length
        (0, 30, 2.9, math.nan, 30),  # premature close: the episode ends there
        (1, 280, 24.9, 1.7, 250),  # closed and captured
        (2, 880, math.nan, 2.4, 600),  # never closed: 600 decisions, then captured
        (3, 1130, 24.9, 1.9, 250),  # after the step asked for
    ]
    header = ",".join(PROGRESS_COLUMNS)
    lines = [header]
    for ep, step, close, cqi, length in rows:
        row = dict.fromkeys(PROGRESS_COLUMNS, "0")
        row.update(episode=str(ep), global_step=str(step), close_time_s=str(close), cqi=str(cqi))
        row["length"] = str(length)
        lines.append(",".join(row[c] for c in PROGRESS_COLUMNS))
    (tmp_path / "progress.csv").write_text("\n".join(lines) + "\n")
    expected = 2.9 + (24.9 + 20.0) + (600 * 0.1 + 20.0)
    assert training_simulated_s(tmp_path, 880, 0.1) == pytest.approx(expected)
    assert training_simulated_s(tmp_path, 879, 0.1) == pytest.approx(2.9 + 44.9)
    assert training_simulated_s(tmp_path, 880, 0.1, capture_window_s=0.0) == pytest.approx(
        2.9 + 24.9 + 60.0
    )


def test_initial_close_probability_sets_the_untrained_policy(tmp_path: Path) -> None:
    from policy.train import _set_initial_close_probability, make_vec_env

    cfg = _config(tmp_path)
    venv = make_vec_env(cfg)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=32, seed=0, device="cpu")
    _set_initial_close_probability(model, 0.03)
    obs = torch.as_tensor(venv.reset())
    probs = model.policy.get_distribution(obs).distribution.probs[:, 1]
    # the orthogonal init with gain 0.01 leaves the features' contribution small
    assert probs.detach().numpy() == pytest.approx([0.03, 0.03], abs=0.005)
    venv.close()


class _Interrupt(BaseCallback):
    def __init__(self, at_step: int) -> None:
        super().__init__()
        self.at_step = at_step

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.at_step:
            raise KeyboardInterrupt
        return True


@pytest.mark.slow
def test_resume_gives_same_steps_stage_and_checkpoints(
    trained: tuple[PolicyConfig, Path], tmp_path: Path
) -> None:
    cfg, uninterrupted = trained
    run = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        train(cfg, run, progress_bar=False, callbacks=[_Interrupt(300)])
    state = json.loads((run / "state.json").read_text())
    assert state["global_step"] == 256  # last rollout start before the interrupt
    with pytest.raises(PolicyConfigError, match="already holds a training run"):
        train(cfg, run, progress_bar=False)
    result = train(None, run, resume=True, progress_bar=False)
    ref = json.loads((uninterrupted / "state.json").read_text())
    got = json.loads((run / "state.json").read_text())
    assert result.global_step == ref["global_step"] == 512
    assert got["reward_stage"] == ref["reward_stage"] == 3
    assert [c["file"] for c in got["checkpoints"]] == [c["file"] for c in ref["checkpoints"]]
    # no episode is logged twice and the resumed episodes are new runs
    rows = read_progress(run)
    assert [r["episode"] for r in rows] == list(range(len(rows)))
    raw = (run / "progress.csv").read_bytes()  # one line ending throughout (the csv writer's)
    assert raw.count(b"\n") == raw.count(b"\r\n") == len(rows) + 1
    counters = got["env_counters"]
    assert all(idx >= 1 for _, idx in counters)
    # Resuming the finished run trains nothing and writes nothing (no empty TensorBoard file).
    before = {f: f.stat().st_mtime_ns for f in run.rglob("*") if f.is_file()}
    assert train(None, run, resume=True, progress_bar=False).global_step == 512
    assert {f: f.stat().st_mtime_ns for f in run.rglob("*") if f.is_file()} == before


@pytest.mark.slow  # a training process with two worker processes, interrupted, then resumed
def test_ctrl_c_is_one_line_exit_130_and_the_run_resumes(tmp_path: Path) -> None:
    """Ctrl-C reaches the whole process group: the SubprocVecEnv workers stop too, and closing
    their pipes must not replace the interrupt with a traceback (it did: EOFError, exit 1)."""
    import os
    import signal
    import subprocess
    import sys
    import time

    cfg = _config(tmp_path, vec_env="subproc", total_steps=100_000)
    (tmp_path / "c.toml").write_text(tomli_w.dumps(cfg.to_dict()))
    run = tmp_path / "run"
    argv = ["train", "--config", str(tmp_path / "c.toml"), "--out", str(run), "--seeds", "1"]
    root = Path(__file__).resolve().parents[2]
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")]),
    }
    proc = subprocess.Popen(
        [sys.executable, "-m", "studies.cli", *argv, "--no-progress"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, as a terminal's job is
        env=env,
    )
    resume = run / "seed_0" / "resume.json"
    deadline = time.monotonic() + 300.0
    while not resume.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    assert resume.exists(), "no resume point written"
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert f"tethernet train --resume {run} --seeds 1" in err
    step = json.loads(resume.read_text())["global_step"]
    assert step >= 128 and step % 128 == 0  # whole rollouts of 64 steps x 2 environments
    # the kept resume point continues, for one more rollout
    more = ["--seeds", "1", "--total-steps", str(step + 128), "--no-progress"]
    assert main(["train", "--resume", str(run), *more]) == 0
    assert json.loads(resume.read_text())["global_step"] == step + 128
    rows = read_progress(run / "seed_0")
    assert [r["episode"] for r in rows] == list(range(len(rows)))


def test_resume_refuses_a_missing_run_and_another_config(tmp_path: Path) -> None:
    with pytest.raises(PolicyConfigError, match="no resume point"):
        train(None, tmp_path / "nothing", resume=True, progress_bar=False)


def _time_threshold_policy(cfg: PolicyConfig, path: Path, close_at_s: float) -> Path:
    """Save a PPO policy whose deterministic action is 'close' iff the time >= close_at_s,
    as train() saves its checkpoints (weights + JSON description)."""
    from policy.train import _model_meta

    model = zeroed_policy(cfg)
    t_scaled = 2.0 * close_at_s / 120.0 - 1.0
    with torch.no_grad():
        l1, l2 = model.policy.mlp_extractor.policy_net[0], model.policy.mlp_extractor.policy_net[2]
        l1.weight[0, 0] = 50.0  # h1 = tanh(50 (t_scaled - threshold)) ~ sign
        l1.bias[0] = -50.0 * (t_scaled - 0.0005)
        l2.weight[0, 0] = 3.0  # h2 = tanh(3 h1) ~ sign
        model.policy.action_net.weight[1, 0] = 10.0  # logit(close) - logit(wait) = 10 h2
    return save_policy(model.policy, path, _model_meta(cfg, 0))


def test_rule_decides_as_the_policy_in_the_env(tmp_path: Path) -> None:
    cfg = _config(tmp_path)
    model_path = _time_threshold_policy(cfg, tmp_path / "policy.safetensors", close_at_s=2.0)
    rule = load_rule(model_path)
    assert rule.rule_id.startswith("policy:") and len(rule.rule_id) == len("policy:") + 12
    capture = capture_config_of(cfg)
    scen = Scenario(distance_m=28.0)
    # the rule's observation vector is the environment's, step by step
    env = ScaledObservation(CaptureEnv(capture))
    vec, _ = env.reset(seed=7, options={"scenario": scen})
    sim = CaptureSim(capture)
    obs = sim.reset(scen, seed=7, sample_index=0)
    np.testing.assert_array_equal(rule.vector(obs), vec)
    model = load_policy(model_path)
    n = 0
    while True:
        action, _ = model.predict(vec, deterministic=True)
        assert rule(obs) == bool(action == 1)
        vec, _, done, _, info = env.step(int(action))
        n += 1
        if done:
            break
        obs = sim.advance(capture.sim.control_interval_s)
    env_close_s = info["outcome"]["close_time_s"]
    assert env_close_s == pytest.approx(2.0)
    # and as a closing rule of the capture code it closes at the same time
    out = simulate(scen, rule, seed=7, sample_index=0, config=capture)
    assert out.close_time_s == pytest.approx(env_close_s)


@pytest.mark.slow  # physics episodes in the env and the simulator
@pytest.mark.parametrize(("close_at_s", "expected_s"), [(1.6, 2.0), (50.0, 2.5)])
def test_rule_decides_as_the_policy_in_the_env_with_a_decision_window(
    tmp_path: Path, close_at_s: float, expected_s: float
) -> None:
    # decisions every 0.5 s, closing allowed from 1 s to 2.5 s (then forced)
    cfg = PolicyConfig.from_dict(
        {"env": {"decision_interval_s": 0.5, "close_window_s": [1.0, 2.5]}}, base=_config(tmp_path)
    )
    model_path = _time_threshold_policy(cfg, tmp_path / "policy.safetensors", close_at_s=close_at_s)
    rule = load_rule(model_path)
    assert rule.decisions == cfg.env.decisions()
    capture = capture_config_of(cfg)
    scen = Scenario(distance_m=28.0)
    env = ScaledObservation(CaptureEnv(capture, decisions=cfg.env.decisions()))
    vec, _ = env.reset(seed=7, options={"scenario": scen})
    env_vectors = {0.0: vec}
    model = load_policy(model_path)
    while True:
        action, _ = model.predict(vec, deterministic=True)
        vec, _, done, _, info = env.step(int(action))
        if done:
            break
        env_vectors[round(info["time_s"], 6)] = vec
    assert info["outcome"]["close_time_s"] == pytest.approx(expected_s)
    # the capture code asks the rule every 0.1 s; at the env's decision instants it sees the
    # env's observation, and it closes at the same time
    seen = {}

    def recording(obs: Any) -> bool:
        seen[round(obs.time_s, 6)] = rule.vector(obs)
        return rule(obs)

    out = simulate(scen, recording, seed=7, sample_index=0, config=capture)
    assert out.close_time_s == pytest.approx(expected_s)
    assert set(env_vectors) <= set(seen) and len(env_vectors) >= 3
    for t, v in env_vectors.items():
        np.testing.assert_array_equal(seen[t], v)
    assert simulate(scen, rule, seed=7, config=capture).close_time_s == pytest.approx(expected_s)


def test_rule_is_picklable_and_reloads_lazily(tmp_path: Path) -> None:
    import pickle

    cfg = _config(tmp_path)
    rule = load_rule(_time_threshold_policy(cfg, tmp_path / "p.safetensors", 1.0))
    clone = pickle.loads(pickle.dumps(rule))
    assert clone._policy is None and clone.rule_id == rule.rule_id
    obs = CaptureSim(capture_config_of(cfg)).reset(Scenario(distance_m=30.0), seed=0)
    assert clone(obs) == rule(obs) is False


def test_bad_models_are_refused(tmp_path: Path) -> None:
    import gymnasium as gym

    with pytest.raises(PolicyConfigError, match="holds no policy model"):
        load_rule(tmp_path)
    cfg = _config(tmp_path)
    other = PPO("MlpPolicy", gym.make("CartPole-v1"), n_steps=64, batch_size=64, device="cpu")
    from policy.train import _model_meta

    path = save_policy(other.policy, tmp_path / "cartpole.safetensors", _model_meta(cfg, 0))
    meta = path.with_suffix(".json").read_text()
    path.with_suffix(".json").unlink()
    with pytest.raises(PolicyConfigError, match="metadata"):
        load_rule(path)
    path.with_suffix(".json").write_text(meta)
    with pytest.raises(PolicyConfigError, match=r"observation shape \(4,\)"):
        load_rule(path)


@pytest.mark.slow
def test_select_checkpoint_picks_the_capturing_policy(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = _config(tmp_path, total_steps=512)
    # the seed's 20 s capture window: a 16 s close needs it to wrap the target
    cfg = PolicyConfig.from_dict({"env": {"capture_config": ""}}, base=cfg)
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    # step 100: closes at 1 s (premature, fails); step 200: closes at 16 s (captures)
    _time_threshold_policy(cfg, run / "checkpoints" / "step_000000100.safetensors", 1.0)
    _time_threshold_policy(cfg, run / "checkpoints" / "step_000000200.safetensors", 16.0)
    sel = select_checkpoint(run, n_eval=2, n_confirm=2, scenarios=Scenario(distance_m=30.0))
    (_, e_est), (late, l_est) = sel.checkpoints
    assert e_est.p_hat == 0.0 and l_est.p_hat > 0.0
    assert sel.best == late
    assert (run / "best_model.safetensors").read_bytes() == late.read_bytes()
    assert load_rule(run).rule_id == PolicyClosingRule(late).rule_id
    data = json.loads((run / "selection.json").read_text())
    assert data["best"] == late.name and data["confirmation"]["n"] == 2
    # confirmation runs are a fresh set: other noise draws than the selection set's
    sel_cqi = [r["cqi"] for r in l_est.records]
    conf_cqi = [r["cqi"] for r in sel.confirmation.records]
    assert sel_cqi != conf_cqi
    # the file holds summaries and the confirmation's records, not the runs' series (those
    # are in evaluation.sqlite); the records still rebuild the confirmation's estimate
    assert all("records" not in c["estimate"] for c in data["checkpoints"])
    assert all("window" not in r for r in data["confirmation"]["records"])
    assert all("window" in r for r in sel.confirmation.records)
    again = SuccessEstimate.from_outcomes(data["confirmation"]["records"], "again", n_bootstrap=0)
    assert (again.k, again.n, again.n_diverged) == (
        sel.confirmation.k,
        sel.confirmation.n,
        sel.confirmation.n_diverged,
    )
    assert [r["cqi"] for r in again.records] == conf_cqi
    # --from-step: only later checkpoints are candidates (their stored runs are reused)
    later = select_checkpoint(
        run, n_eval=2, n_confirm=2, scenarios=Scenario(distance_m=30.0), min_step=150
    )
    assert [p for p, _ in later.checkpoints] == [late] and later.best == late
    assert later.confirmation.k == sel.confirmation.k
    with pytest.raises(PolicyConfigError, match=r"at or after step 300 .*steps: 100, 200"):
        select_checkpoint(run, n_eval=2, min_step=300)
    assert main(["evaluate", str(run), "--from-step", "150"]) == 2
    assert "give --select too" in capsys.readouterr().err


@pytest.mark.slow
def test_train_and_evaluate_commands(
    trained: tuple[PolicyConfig, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _, run = trained
    assert main(["train", "--total-steps", "-5", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--total-steps = -5" in err
    assert main(["evaluate", str(tmp_path / "missing")]) == 2
    assert "not a policy model file" in capsys.readouterr().err
    assert main(["evaluate", str(run), "--n", "2", "--distance-m", "30", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["policy"]["n"] == 2 and out["policy"]["rule_id"].startswith("policy:")
    bad = tmp_path / "bad.toml"
    bad.write_text("[train]\ntotal_step = 5\n")
    assert main(["train", "--config", str(bad), "--out", str(tmp_path / "y")]) == 2
    assert "unknown key 'total_step' in [train]" in capsys.readouterr().err


@pytest.mark.slow  # physics runs through the serial and batch runners
def test_stochastic_rule_is_seeded_by_the_run(tmp_path: Path) -> None:
    from reliability.estimate import estimate
    from reliability.runners import make_runner

    cfg = _config(tmp_path)
    path = _time_threshold_policy(cfg, tmp_path / "p.safetensors", close_at_s=0.5)
    policy = load_policy(path)
    with torch.no_grad():  # soften the head: P[close] ~ 0.27 before 0.5 s, ~ 0.73 after
        policy.action_net.weight[1, 0] = 1.0
    from policy.train import _model_meta

    save_policy(policy, path, _model_meta(cfg, 0))
    det, sto = load_rule(path), load_rule(path, actions="stochastic")
    assert sto.rule_id == det.rule_id + ":stochastic"
    capture = capture_config_of(cfg)
    scen = Scenario(distance_m=30.0)
    runs = {}
    for backend, workers in (("serial", 1), ("batch", 2)):
        with make_runner(backend, workers) as runner:
            est = estimate(
                sto, scen, 4, seed=3, n_bootstrap=0, mc=MonteCarlo(config=capture, runner=runner)
            )
        runs[backend] = [r["close_time_s"] for r in est.records]
    assert runs["serial"] == runs["batch"]
    assert len(set(runs["serial"])) > 1  # sampled: the runs close at different times
    det_close = simulate(scen, det, seed=3, sample_index=0, config=capture).close_time_s
    assert det_close == pytest.approx(0.5)  # deterministic: the threshold time


@pytest.mark.slow  # trains PPO twice
def test_several_seeds_train_in_their_own_run_dirs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from policy.seeds import seed_dirs, summarise_seeds, train_seeds
    from reliability import SuccessEstimate
    from reliability.synthetic import synthetic_outcome

    cfg = _config(tmp_path, total_steps=128, checkpoint_interval=128, stage_boundaries=[32, 64, 96])
    cfg = PolicyConfig.from_dict({"train": {"seed": 5}}, base=cfg)
    (tmp_path / "c.toml").write_text(tomli_w.dumps(cfg.to_dict()))
    results = train_seeds(cfg, tmp_path / "multi", 2)
    dirs = seed_dirs(tmp_path / "multi")
    assert list(dirs) == [5, 6] and [r.run_dir for r in results] == list(dirs.values())
    assert [PolicyConfig.from_toml(p / "config.toml").train.seed for p in dirs.values()] == [5, 6]
    w = [load_policy(r.checkpoints[-1]).action_net.weight for r in results]
    assert not torch.equal(w[0], w[1])  # independent seeds learn different weights
    with pytest.raises(PolicyConfigError, match="n_seeds = 0"):
        train_seeds(cfg, tmp_path / "none", 0)
    assert main(["train", "--seeds", "0", "--out", str(tmp_path / "z")]) == 2
    assert "--seeds = 0 must be >= 1" in capsys.readouterr().err
    with pytest.raises(PolicyConfigError, match="already holds a training run"):
        train_seeds(cfg, tmp_path / "multi", 2)
    # one seed now, a second later from the stored config (not the package default): the
    # grown run's second seed is the two-seed run's, bit for bit
    grow_args = ["train", "--config", str(tmp_path / "c.toml"), "--seeds", "1", "--no-progress"]
    assert main([*grow_args, "--out", str(tmp_path / "grow")]) == 0
    assert list(seed_dirs(tmp_path / "grow")) == [5]
    with pytest.raises(PolicyConfigError, match="holds no seed_<s> training run to resume"):
        train_seeds(None, tmp_path / "empty", 2, resume=True)  # not the package default
    grow = ["train", "--resume", str(tmp_path / "grow"), "--seeds", "2", "--no-progress"]
    assert main(grow) == 0
    assert list(seed_dirs(tmp_path / "grow")) == [5, 6]
    grown = PolicyConfig.from_toml(tmp_path / "grow" / "seed_6" / "config.toml")
    assert grown == PolicyConfig.from_dict({"train": {"seed": 6}}, base=cfg)
    w_grown = load_policy(
        tmp_path / "grow" / "seed_6" / results[1].checkpoints[-1].relative_to(results[1].run_dir)
    ).state_dict()
    w_multi = load_policy(results[1].checkpoints[-1]).state_dict()
    assert all(torch.equal(w_grown[k], w_multi[k]) for k in w_multi)
    # the spread of the seeds' confirmed results, by hand: P 0.5 and 0.75, mean CQI 2 and 1
    ests = {}
    for seed, succ, cqi in ((5, [1, 0, 1, 0], 2.0), (6, [1, 1, 1, 0], 1.0)):
        outs = [synthetic_outcome(0, i, success=bool(s), cqi=cqi) for i, s in enumerate(succ)]
        ests[seed] = SuccessEstimate.from_outcomes(outs, f"s{seed}", n_bootstrap=0)
    summary = summarise_seeds(ests)
    assert [o.p_success for o in summary.seeds] == [0.5, 0.75]
    assert summary.p_success_mean == pytest.approx(0.625)
    assert summary.p_success_sd == pytest.approx(0.25 / math.sqrt(2))
    assert summary.mean_cqi_mean == pytest.approx(1.5) and summary.mean_cqi_range == (1.0, 2.0)
    assert "2 training seeds" in str(summary) and json.dumps(summary.to_dict())


@pytest.mark.slow  # trains four PPO runs, two of them in loky worker processes
def test_seeds_in_parallel_workers_equal_sequential(tmp_path: Path) -> None:
    from policy.seeds import train_seeds

    cfg = _config(tmp_path, total_steps=128, checkpoint_interval=128, stage_boundaries=[32, 64, 96])
    seq = train_seeds(cfg, tmp_path / "seq", 2)
    par = train_seeds(cfg, tmp_path / "par", 2, workers=2)  # one loky process per seed
    for a, b in zip(seq, par, strict=True):
        wa = load_policy(a.checkpoints[-1]).state_dict()
        wb = load_policy(b.checkpoints[-1]).state_dict()
        assert all(torch.equal(wa[k], wb[k]) for k in wa)  # same seed, same bits


@pytest.mark.slow  # physics runs for 5 rules
def test_evaluate_prints_every_mode_and_the_state_blind_controls(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = _config(tmp_path)
    path = _time_threshold_policy(cfg, tmp_path / "p.zip", close_at_s=0.5)
    args = ["evaluate", str(path), "--n", "3", "--distance-m", "30", "--backend", "serial"]
    args += ["--store", str(tmp_path / "eval.sqlite")]
    assert main([*args, "--controls", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["actions"] == "deterministic" and out["other_mode"]["actions"] == "stochastic"
    policy_times = {r["close_time_s"] for r in out["policy"]["records"]}
    assert len(policy_times) == 1 and min(policy_times) == pytest.approx(0.5)
    # both controls on the same runs: the median is the policy's one close time
    assert set(out["controls"]) == {"random_close", "median_close"}
    assert out["controls"]["median_close"]["rule_id"] == f"fixed:{min(policy_times)!r}"
    seeds = [r["seed"] for r in out["policy"]["records"]]
    assert list(out["other_modes"]) == ["stochastic", "median"]
    others = [m["estimate"] for m in out["other_modes"].values()]
    for est in (*out["controls"].values(), *others):
        assert [r["seed"] for r in est["records"]] == seeds
    # P[close] jumps from ~5e-5 to ~1 at 0.5 s: the median of its close time is 0.5 s too
    median_times = {r["close_time_s"] for r in out["other_modes"]["median"]["estimate"]["records"]}
    assert median_times == policy_times
    paired = out["paired_all"]
    assert set(paired) == {
        "policy_vs_random_close",
        "policy_vs_median_close",
        "stochastic_vs_deterministic",
        "median_vs_deterministic",
    }
    from reliability import holm

    raw = [paired[k]["mcnemar_pvalue"] for k in paired]
    assert [paired[k]["mcnemar_pvalue_holm"] for k in paired] == list(holm(raw))
    # the default window [0, 60] s forces no close: all 3 closes are the policy's own; one
    # close time and one scenario give no R² (no spread to explain)
    tally = out["decisions"]["deterministic"]["tally"]
    assert (tally["own"], tally["forced"], tally["never"]) == (3, 0, 0)
    assert out["decisions"]["deterministic"]["close_time_r2"] is None
    # the text output: both modes and the Holm line; the runs come from the store
    assert main([*args, "--controls"]) == 0
    text = capsys.readouterr().out
    assert "with stochastic actions, on the same runs" in text
    assert "with median actions, on the same runs" in text
    assert "closed by its own decision in 3/3 runs" in text
    assert text.count("Holm-adjusted McNemar p (across the 4 comparisons)") == 4
