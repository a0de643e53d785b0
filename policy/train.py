"""PPO training of the closing policy (seed §III, Table 6) with stable-baselines3.

:func:`train` runs stable-baselines3's :class:`~stable_baselines3.PPO` on copies of
:class:`policy.env.CaptureEnv` with the configuration of :mod:`policy.config` (defaults: seed
Table 6 with the SB2 → SB3 mapping ``batch_size = n_steps·n_envs/4``,
``n_epochs = 4``, ``clip_range_vf = 0.2``), and keeps everything a long run needs in its run
directory::

    run_dir/
      config.toml              the resolved PolicyConfig (what ``--config`` reads back)
      state.json               global step, reward stage, checkpoints, wall time, finished?
      progress.csv             one row per finished episode (appended as they finish)
      checkpoints/step_*.safetensors  at every reward-stage boundary and every checkpoint_interval
      checkpoints/step_*.json         architecture and environment settings of a checkpoint
      resume.json, resume_*.safetensors  the latest resume point (every rollout)
      tb/                      TensorBoard event files (``tensorboard --logdir run_dir/tb``)

``progress.csv`` columns: ``episode, global_step, env, reward_stage, episode_reward`` (the
undiscounted sum PPO sees), ``episode_mean_reward`` (the seed's R_A), ``mean10`` (the
running 10-episode mean of R_A, as seed Fig. 4), ``length`` (decisions), ``close_time_s``
(NaN: never closed), ``cqi``, ``success``.

**Checkpoints and resumption.**  Saving happens at the start of a rollout, when the model has
been updated with every step taken so far (no half-collected rollout is lost in a model
file).  Models and resume points are safetensors weights with a JSON description
(:mod:`policy.serialization`): loading them runs no code from the files.  A checkpoint is
written at the first rollout start at or after each stage boundary and each multiple of
``checkpoint_interval`` (so at most one rollout, ``n_steps·n_envs`` steps, after the nominal
mark), and at the end.  The resume point (model with its Adam state and step count, torch/numpy
RNG states, the reward stage and each environment's episode counter) is rewritten at every
rollout start.  ``train(..., resume=True)`` loads it, restores the counters so no episode is
repeated, and continues.  The steps of the rollout that was being collected when the run stopped
are lost (at most ``n_steps·n_envs``): no update saw them, so their ``progress.csv`` rows are
dropped and their episodes replaced. A resumed run ends with the same step count, stage
switches and checkpoint set as an uninterrupted one (tested); its weights differ because the
lost episodes are replaced by new ones.

**Initial close probability.**  The seed does not say how its policy was initialised.  With
stable-baselines3's default (action logits ≈ 0, P[close] = 0.5 per decision) nearly every
early episode closes within a few decisions and then simulates the whole 20 s capture window
for one or two learning steps, so most early compute buys almost no data.  We set the action
head's bias so the untrained policy closes with ``ppo.initial_close_probability`` (default
0.01) per 0.1 s decision: its first close time is geometric with median 6.9 s and 22% of
episodes still open at 15 s, which covers the close times that matter.  PPO's entropy bonus
and updates then move it as the reward says.

Example::

    from policy import train
    result = train("policy/default.toml", "runs/ppo", total_steps=20_000, n_envs=2)
    print(result.global_step, result.checkpoints[-1])
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import json
import math
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv

from capture.config import CaptureConfig
from capture.outputs import write_bytes
from policy.callbacks import RewardStageCallback
from policy.config import PolicyConfig, PolicyConfigError
from policy.decisions import DecisionSchedule
from policy.env import CaptureEnv, ScaledObservation, make_config
from policy.reward import Objective, RewardStage, stage_for_step, stages_with_boundaries
from policy.serialization import (
    MODEL_FORMAT,
    ResumePoint,
    load_resume,
    read_resume,
    save_policy,
    save_resume,
)
from policy.vec_env import BatchVecEnv, EpisodeRules

__all__ = [
    "PROGRESS_COLUMNS",
    "TrainResult",
    "capture_config_of",
    "make_vec_env",
    "read_progress",
    "stages_of",
    "train",
    "training_simulated_s",
]

PROGRESS_COLUMNS = (
    "episode",
    "global_step",
    "env",
    "reward_stage",
    "episode_reward",
    "episode_mean_reward",
    "mean10",
    "length",
    "close_time_s",
    "cqi",
    "success",
)


@dataclass(frozen=True)
class TrainResult:
    """What :func:`train` leaves behind.

    :ivar run_dir: the run directory.
    :ivar global_step: environment steps taken in total (all sessions of the run).
    :ivar reward_stage: the stage in force at the end.
    :ivar checkpoints: checkpoint files, in step order.
    :ivar wall_time_s: wall time of all sessions of the run (s).
    :ivar episodes: episodes finished in total.
    :ivar finished: whether ``total_steps`` was reached.
    """

    run_dir: Path
    global_step: int
    reward_stage: int
    checkpoints: tuple[Path, ...]
    wall_time_s: float
    episodes: int
    finished: bool


# ---------------------------------------------------------------------------- environments
def capture_config_of(config: PolicyConfig) -> CaptureConfig:
    """The capture model of a policy config: its preset with ``env.capture_config`` over it."""
    if config.env.capture_config:
        return CaptureConfig.from_toml(
            config.env.capture_config, base=make_config(config.env.preset)
        )
    return make_config(config.env.preset)


def stages_of(config: PolicyConfig) -> tuple[RewardStage, ...]:
    """Seed Table 3 with the boundaries of ``config.train.stage_boundaries``."""
    return stages_with_boundaries(config.train.stage_boundaries)


def _make_env(
    capture: CaptureConfig,
    position_mode: str,
    normalize: bool,
    stages: tuple[RewardStage, ...],
    premature_overrules: bool,
    objective: Objective | None = None,
    decisions: DecisionSchedule | None = None,
) -> gym.Env[Any, Any]:
    env: gym.Env[Any, Any] = CaptureEnv(
        capture,
        stages=stages,
        position_mode=position_mode,  # type: ignore[arg-type]
        premature_overrules=premature_overrules,
        objective=objective or "seed",
        decisions=decisions,
    )
    return ScaledObservation(env) if normalize else env


def make_vec_env(config: PolicyConfig, n_envs: int | None = None) -> VecEnv:
    """The vectorised environment of a training run (``train.vec_env``: subproc/dummy/batch).

    Not yet seeded: :func:`train` seeds it (environment ``i`` gets reset seed
    ``train.seed + i``), or restores the episode counters when resuming.
    """
    n = int(n_envs if n_envs is not None else config.train.n_envs)
    capture = capture_config_of(config)
    stages = stages_of(config)
    try:
        config.env.decisions().check(capture)
    except ValueError as err:
        raise PolicyConfigError(f"env: {err}") from None
    if config.train.vec_env == "batch":
        return BatchVecEnv(
            n,
            capture,
            stages=stages,
            position_mode=config.env.position_mode,  # type: ignore[arg-type]
            nthread=config.train.nthread,
            scale_observations=config.env.normalize_observations,
            rules=EpisodeRules(
                premature_overrules=config.env.premature_overrules,
                objective=config.env.objective_spec(),
                decisions=config.env.decisions(),
            ),
        )
    factory = functools.partial(
        _make_env,
        capture,
        config.env.position_mode,
        config.env.normalize_observations,
        stages,
        config.env.premature_overrules,
        config.env.objective_spec(),
        config.env.decisions(),
    )
    if config.train.vec_env == "subproc" and n > 1:
        return SubprocVecEnv([factory] * n)
    return DummyVecEnv([factory] * n)


# ---------------------------------------------------------------------------- callbacks
class EpisodeLogCallback(BaseCallback):
    """Appends one row per finished episode to ``progress.csv`` and records TensorBoard
    scalars (``episode/*``): episodic reward, R_A, its 10-episode mean, length, close time,
    CQI and success."""

    def __init__(self, path: Path, episodes: int = 0, recent: Sequence[float] = ()) -> None:
        super().__init__()
        self.path = path
        self.episodes = episodes
        self.recent: deque[float] = deque(recent, maxlen=10)
        self._sums: np.ndarray | None = None

    def _on_training_start(self) -> None:
        self._sums = np.zeros(self.training_env.num_envs)
        new = not self.path.exists()
        self._file = self.path.open("a", newline="", encoding="utf-8")
        self._writer = csv.writer(self._file)
        if new:
            self._writer.writerow(PROGRESS_COLUMNS)

    def _on_step(self) -> bool:
        assert self._sums is not None
        rewards, dones, infos = self.locals["rewards"], self.locals["dones"], self.locals["infos"]
        self._sums += rewards
        for i in np.flatnonzero(dones):
            info = infos[i]
            outcome = info.get("outcome", {})
            r_a = float(info.get("episode_mean_reward", math.nan))
            self.recent.append(r_a)
            mean10 = float(np.mean(self.recent))
            close = outcome.get("close_time_s")
            cqi = outcome.get("cqi")
            row = {
                "episode": self.episodes,
                "global_step": int(self.num_timesteps),
                "env": int(i),
                "reward_stage": int(info.get("reward_stage", -1)),
                "episode_reward": float(self._sums[i]),
                "episode_mean_reward": r_a,
                "mean10": mean10,
                "length": int(info.get("n_decisions", 0)),
                "close_time_s": math.nan if close is None else float(close),
                "cqi": math.nan if cqi is None else float(cqi),
                "success": int(bool(outcome.get("success", False))),
            }
            self._writer.writerow([row[c] for c in PROGRESS_COLUMNS])
            for key in ("episode_reward", "episode_mean_reward", "mean10", "length"):
                self.logger.record_mean(f"episode/{key}", row[key])
            if close is not None:
                self.logger.record_mean("episode/close_time_s", row["close_time_s"])
            if cqi is not None and math.isfinite(row["cqi"]):
                self.logger.record_mean("episode/cqi", row["cqi"])
            self.logger.record_mean("episode/success", row["success"])
            self._sums[i] = 0.0
            self.episodes += 1
        if dones.any():
            self._file.flush()
        return True

    def _on_training_end(self) -> None:
        self._file.close()


class CheckpointCallback(BaseCallback):
    """Resume point at every rollout start; checkpoints at stage boundaries and intervals.

    See the module docstring for when files are written and what they hold.
    """

    def __init__(self, run: _RunFiles, config: PolicyConfig, log: EpisodeLogCallback) -> None:
        super().__init__()
        self.run, self.config, self.log = run, config, log
        marks = set(config.train.stage_boundaries)
        step = config.train.checkpoint_interval
        marks.update(range(step, config.train.total_steps + 1, step))
        self.marks = sorted(m for m in marks if m <= config.train.total_steps)
        self.wall_before_s = 0.0
        self._t0 = time.perf_counter()

    def _on_training_start(self) -> None:
        self._t0 = time.perf_counter()

    def wall_time_s(self) -> float:
        return self.wall_before_s + time.perf_counter() - self._t0

    def _due(self) -> bool:
        state = self.run.read_state()
        saved = max((c["step"] for c in state["checkpoints"]), default=0)
        n = int(self.num_timesteps)
        return any(saved < m <= n for m in self.marks)

    def save(self, final: bool = False) -> None:
        assert isinstance(self.model, PPO)
        n = int(self.model.num_timesteps)
        if n == 0:
            return
        state = self.run.read_state()
        checkpoints = state["checkpoints"]
        if (self._due() or final) and not any(c["step"] == n for c in checkpoints):
            path = save_policy(
                self.model.policy, self.run.checkpoint_path(n), _model_meta(self.config, n)
            )
            checkpoints.append(
                {"step": n, "stage": stage_for_step(n, stages_of(self.config)), "file": path.name}
            )
        # SB3 seeds and draws from the legacy global NumPy RNG; the resume point keeps it.
        save_resume(self.model, self.run.root, _model_meta(self.config, n))
        counters = self.training_env.env_method("get_episode_counter")
        state.update(
            global_step=n,
            reward_stage=stage_for_step(n, stages_of(self.config)),
            episodes=self.log.episodes,
            recent_mean_rewards=list(self.log.recent),
            env_counters=[list(c) for c in counters],
            wall_time_s=self.wall_time_s(),
            finished=final and n >= self.config.train.total_steps,
            checkpoints=sorted(checkpoints, key=lambda c: c["step"]),
        )
        self.run.write_state(state)

    def _on_rollout_start(self) -> None:
        self.save()

    def _on_step(self) -> bool:
        return True


class ProgressCallback(BaseCallback):
    """A rich progress bar over environment steps, with episodes and the 10-episode mean."""

    def __init__(self, total_steps: int, log: EpisodeLogCallback) -> None:
        super().__init__()
        self.total_steps, self.log = total_steps, log

    def _on_training_start(self) -> None:
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self._progress = Progress(
            TextColumn("PPO"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
            TextColumn("{task.fields[status]}"),
        )
        self._progress.start()
        self._task = self._progress.add_task(
            "train", total=self.total_steps, completed=int(self.num_timesteps), status=""
        )

    def _on_step(self) -> bool:
        if self.n_calls % 16 == 0:
            mean = f"{self.log.recent[-1]:.2f}" if self.log.recent else "-"
            self._progress.update(
                self._task,
                completed=int(self.num_timesteps),
                status=f"episodes {self.log.episodes}  mean10 R_A {mean}",
            )
        return True

    def _on_training_end(self) -> None:
        self._progress.update(self._task, completed=int(self.num_timesteps))
        self._progress.stop()


# ---------------------------------------------------------------------------- run files
def _write_json(path: Path, data: Any) -> None:
    write_bytes(path, json.dumps(data, indent=2).encode("utf-8"))  # atomic, never via a link


def _model_meta(config: PolicyConfig, step: int) -> dict[str, Any]:
    """What a saved model needs to be used as a closing rule (see :mod:`policy.rule`)."""
    return {
        "format": MODEL_FORMAT,
        "global_step": step,
        "env": dataclasses.asdict(config.env),
        "capture_config": capture_config_of(config).to_dict(),
        "observation_size": 26,
    }


class _RunFiles:
    """Paths and state file of a run directory."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.state_path = root / "state.json"
        self.config_path = root / "config.toml"
        self.progress_path = root / "progress.csv"
        self.checkpoint_dir = root / "checkpoints"
        self.resume_path = root / "resume.json"
        self.tb_dir = root / "tb"

    def checkpoint_path(self, step: int) -> Path:
        return self.checkpoint_dir / f"step_{step:09d}.safetensors"

    def read_state(self) -> dict[str, Any]:
        if not self.state_path.exists():
            return {"global_step": 0, "checkpoints": []}
        try:
            data = json.loads(self.state_path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
            raise PolicyConfigError(f"{self.state_path} is not readable JSON ({err})") from None
        if not isinstance(data, dict) or not isinstance(data.get("checkpoints", []), list):
            raise PolicyConfigError(f"{self.state_path} is not a training state file")
        data.setdefault("checkpoints", [])
        return data

    def write_state(self, state: dict[str, Any]) -> None:
        _write_json(self.state_path, state)


def _write_config(path: Path, config: PolicyConfig) -> None:
    import tomli_w

    write_bytes(path, tomli_w.dumps(config.to_dict()).encode("utf-8"))


def _resolve_config(
    config: PolicyConfig | str | Path | None,
    total_steps: int | None,
    n_envs: int | None,
) -> PolicyConfig:
    if isinstance(config, PolicyConfig):
        cfg = config
    else:
        cfg = PolicyConfig.from_toml(config)
    over: dict[str, Any] = {}
    if total_steps is not None:
        over["total_steps"] = total_steps
    if n_envs is not None:
        over["n_envs"] = n_envs
    if over:
        cfg = PolicyConfig.from_dict({"train": over}, base=cfg)
    return cfg


def _truncate_progress(path: Path, episodes: int) -> None:
    """Keep the first ``episodes`` rows: later ones belong to the rollout the interruption
    lost (no model update saw them), and the resumed run replaces them."""
    if not path.exists():
        return
    # Bytes, not text: the csv writer ends rows with \r\n, which a text round trip would turn
    # into \n for the kept rows only (mixed line endings after every resume).
    lines = path.read_bytes().splitlines(keepends=True)
    if len(lines) > episodes + 1:
        write_bytes(path, b"".join(lines[: episodes + 1]))


def _set_initial_close_probability(model: PPO, p_close: float) -> None:
    """Bias the action head so the untrained policy closes with ``p_close`` per decision."""
    head = model.policy.action_net
    assert isinstance(head, torch.nn.Linear) and head.out_features == 2
    with torch.no_grad():
        head.bias[0] = 0.0
        head.bias[1] = math.log(p_close / (1.0 - p_close))


# ---------------------------------------------------------------------------- train
def _new_model(cfg: PolicyConfig, venv: VecEnv) -> PPO:
    """A fresh PPO of the configuration (seeded by ``train.seed``)."""
    ppo = cfg.ppo
    return PPO(
        "MlpPolicy",
        venv,
        learning_rate=ppo.learning_rate,
        n_steps=ppo.n_steps,
        batch_size=ppo.batch_size(cfg.train.n_envs),
        n_epochs=ppo.n_epochs,
        gamma=cfg.gamma,
        gae_lambda=ppo.gae_lambda,
        clip_range=ppo.clip_range,
        clip_range_vf=ppo.clip_range_vf,
        ent_coef=ppo.ent_coef,
        vf_coef=ppo.vf_coef,
        max_grad_norm=ppo.max_grad_norm,
        policy_kwargs={"net_arch": list(ppo.net_arch)},
        seed=cfg.train.seed,
        device="cpu",
        verbose=0,
    )


def _env_counters(state: dict[str, Any], n_envs: int, where: Path) -> list[tuple[int, int]]:
    counters = state.get("env_counters")
    ok = (
        isinstance(counters, list)
        and len(counters) == n_envs
        and all(
            isinstance(c, list) and len(c) == 2 and all(isinstance(x, int) for x in c)
            for c in counters
        )
    )
    if not ok or not isinstance(counters, list):
        raise PolicyConfigError(
            f"--resume {where}: state.json env_counters must be {n_envs} [seed, index] pairs"
        )
    return [(int(a), int(b)) for a, b in counters]


def train(
    config: PolicyConfig | str | Path | None = None,
    run_dir: str | Path = "runs/policy",
    *,
    total_steps: int | None = None,
    n_envs: int | None = None,
    resume: bool = False,
    progress_bar: bool = True,
    callbacks: Sequence[BaseCallback] = (),
    torch_threads: int = 1,
) -> TrainResult:
    """Train the closing policy with PPO; resumable.

    :param config: a :class:`PolicyConfig`, a TOML path, or None (``policy/default.toml``).
        When resuming, the run's own ``config.toml`` is used and this must be None or equal.
    :param run_dir: the run directory (created; see the module docstring for its contents).
    :param total_steps: overrides ``train.total_steps`` (environment steps over all envs);
        when resuming it may be raised to train on.
    :param n_envs: overrides ``train.n_envs``.
    :param resume: continue the run in ``run_dir`` from its resume point.
    :param progress_bar: draw a rich progress bar.
    :param callbacks: extra stable-baselines3 callbacks (run after the built-in ones).
    :param torch_threads: torch CPU threads for the updates (1 leaves the cores to MuJoCo).
    :return: a :class:`TrainResult`.
    :raises PolicyConfigError: for a bad config, a run dir that exists when not resuming,
        or a missing / mismatched / damaged resume point (nothing on disk is changed then).
    """
    root = Path(run_dir)
    run = _RunFiles(root)
    if root.exists() and not root.is_dir():
        raise PolicyConfigError(f"run directory {root} exists and is not a directory")
    point: ResumePoint | None = None
    counters: list[tuple[int, int]] = []
    state: dict[str, Any] = {"global_step": 0, "checkpoints": []}
    if resume:
        if not run.state_path.exists():
            raise PolicyConfigError(
                f"--resume {root}: no resume point there (expected {run.state_path.name} and "
                f"{run.resume_path.name}); start a new run without --resume"
            )
        stored = PolicyConfig.from_toml(run.config_path)
        if config is not None and _resolve_config(config, None, None) != stored:
            raise PolicyConfigError(
                f"--resume {root}: the config given differs from the run's {run.config_path}; "
                "resume without --config, or start a new run"
            )
        cfg = _resolve_config(stored, total_steps, n_envs)
        if cfg.train.n_envs != stored.train.n_envs:
            raise PolicyConfigError(
                f"--resume {root}: n_envs = {cfg.train.n_envs} differs from the run's "
                f"{stored.train.n_envs} (the step count and checkpoints depend on it)"
            )
        state = run.read_state()
        counters = _env_counters(state, cfg.train.n_envs, root)
        point = read_resume(root)
        done = point.data["counters"]["num_timesteps"]
        rollout = stored.ppo.n_steps * stored.train.n_envs
        noted = state.get("global_step")
        # the resume point is written just before state.json: a kill between the two leaves
        # it one rollout ahead, never more
        if not (isinstance(noted, int) and 0 <= done - noted <= rollout):
            raise PolicyConfigError(
                f"--resume {root}: resume.json counters.num_timesteps = {done} does not fit "
                f"state.json global_step = {noted!r} (equal, or one rollout of {rollout} "
                "steps ahead); a damaged or edited run"
            )
        # a run never passes its budget by more than one rollout
        most = stored.train.total_steps + rollout
        if done > most:
            raise PolicyConfigError(
                f"--resume {root}: resume.json counters.num_timesteps = {done} is past the "
                f"run's budget of {stored.train.total_steps} steps (+ one rollout: at most "
                f"{most}); a damaged or edited run"
            )
    else:
        cfg = _resolve_config(config, total_steps, n_envs)
        if run.state_path.exists():
            raise PolicyConfigError(
                f"run directory {root} already holds a training run; use --resume {root} to "
                "continue it or choose another directory"
            )
    torch.set_num_threads(max(1, int(torch_threads)))

    venv = make_vec_env(cfg)
    interrupted = True  # until learn() returns: close() must not wait on the workers then
    try:
        model = _new_model(cfg, venv)
        if point is not None:
            # Everything is read and checked before the run directory is touched.
            model = load_resume(point, model)
            for i, (seed, index) in enumerate(counters):
                venv.env_method("set_episode_counter", seed, index, indices=[i])
        else:
            _set_initial_close_probability(model, cfg.ppo.initial_close_probability)
            venv.seed(cfg.train.seed)
        remaining = cfg.train.total_steps - int(model.num_timesteps)
        if remaining <= 0:  # a finished run resumed (``--seeds K`` grew): leave it as it is
            return _result(run)
        root.mkdir(parents=True, exist_ok=True)
        run.checkpoint_dir.mkdir(exist_ok=True)
        _write_config(run.config_path, cfg)
        if point is not None:
            _truncate_progress(run.progress_path, int(state.get("episodes", 0)))
        model.set_logger(configure(str(run.tb_dir), ["tensorboard"]))
        log = EpisodeLogCallback(
            run.progress_path,
            int(state.get("episodes", 0)),
            state.get("recent_mean_rewards", ()),
        )
        ckpt = CheckpointCallback(run, cfg, log)
        ckpt.wall_before_s = float(state.get("wall_time_s", 0.0))
        cbs: list[BaseCallback] = [RewardStageCallback(stages_of(cfg)), log, ckpt]
        if progress_bar:
            cbs.append(ProgressCallback(cfg.train.total_steps, log))
        cbs.extend(callbacks)
        model.learn(remaining, callback=CallbackList(cbs), reset_num_timesteps=not resume)
        ckpt.save(final=True)
        interrupted = False
    finally:
        _close_vec_env(venv, interrupted=interrupted)
    return _result(run)


def _close_vec_env(venv: VecEnv, *, interrupted: bool = False) -> None:
    """Close ``venv``; worker processes that are already gone are reaped, not an error.

    Ctrl-C in a terminal sends SIGINT to the whole process group, so a ``SubprocVecEnv``'s
    workers stop with the trainer and ``SubprocVecEnv.close`` then fails on their closed pipes
    (``EOFError`` / ``BrokenPipeError``).  Raised from a ``finally`` block, that error would
    replace the interrupt (or the worker's own error) the user needs to see.

    ``interrupted`` (an exception, SIGINT or SIGTERM to the trainer alone, left training): the
    workers are terminated, not asked to close.  ``SubprocVecEnv.close`` first waits for the
    answers of a step in flight, and when the interrupt came between two workers' answers it
    waited for ever on a pipe that had already been read.  Nothing is lost: the resume point
    of the last finished rollout is already on disk.
    """
    processes = list(getattr(venv, "processes", ()))
    if interrupted and processes:
        _terminate(processes)
        for remote in getattr(venv, "remotes", ()):
            remote.close()
        venv.closed = True  # type: ignore[attr-defined]
        return
    try:
        venv.close()
    except (EOFError, BrokenPipeError, ConnectionResetError):
        _terminate(processes)


def _terminate(processes: list[Any]) -> None:
    """Stop worker processes: SIGTERM, then SIGKILL for any still alive after 5 s."""
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(timeout=5.0)
        if process.is_alive():
            process.kill()
            process.join(timeout=5.0)


def _result(run: _RunFiles) -> TrainResult:
    state = run.read_state()
    return TrainResult(
        run_dir=run.root,
        global_step=int(state.get("global_step", 0)),
        reward_stage=int(state.get("reward_stage", 0)),
        checkpoints=tuple(run.checkpoint_dir / c["file"] for c in state["checkpoints"]),
        wall_time_s=float(state.get("wall_time_s", 0.0)),
        episodes=int(state.get("episodes", 0)),
        finished=bool(state.get("finished", False)),
    )


def read_progress(run_dir: str | Path) -> list[dict[str, float]]:
    """The rows of a run's ``progress.csv`` as floats (one dict per episode)."""
    path = Path(run_dir) / "progress.csv"
    with path.open(newline="", encoding="utf-8") as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def training_simulated_s(
    run_dir: str | Path,
    global_step: int,
    decision_interval_s: float,
    capture_window_s: float = 20.0,
) -> float:
    """Simulated seconds of the episodes a run finished by ``global_step`` (its training cost
    in captures' currency), from its ``progress.csv``: each episode's flight to its close
    instant (``length × decision_interval_s`` when it never closed) plus the capture window
    when its capture was simulated (a finite CQI; a premature close ends the episode at once).
    The closing delay (≤ 0.2 s an episode) is left out."""
    total = 0.0
    for row in read_progress(run_dir):
        if row["global_step"] > global_step:
            break
        close = row["close_time_s"]
        total += close if math.isfinite(close) else row["length"] * decision_interval_s
        if math.isfinite(row["cqi"]):
            total += capture_window_s
    return total
