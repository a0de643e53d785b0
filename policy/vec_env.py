"""A stable-baselines3 ``VecEnv`` that steps all environment copies together in
``mujoco.batch`` threads.

Each copy is a manual :class:`capture.sim.CaptureRun` on one row of a shared
``mujoco.batch.Batch`` with the reward and termination logic of
:class:`policy.env.EpisodeCore`, exactly as in :class:`policy.env.CaptureEnv`.  One vectorised
step takes every copy's decision, then advances all of them through their control interval
(and a closing copy to the end of its run) in calls into MuJoCo's C code on ``nthread``
threads, each call up to the earliest next event of any copy (lock checks every 10 ms while
closing), with no Python between the physics steps of a call.  Because events fall on whole
steps and ``mujoco.batch`` is bit-identical to ``mj_step``, observations, rewards and infos
equal those of a :class:`~stable_baselines3.common.vec_env.DummyVecEnv` or
``SubprocVecEnv`` of :class:`~policy.env.CaptureEnv` with the same seeds.

A copy that closes runs its whole capture window (20 s of simulated time) within that one
vectorised step, so the others wait for it; that is the price of the seed's "one env step to
the end" episode design.  Finished copies reset automatically (SB3 convention:
``infos[i]["terminal_observation"]``).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import mujoco.batch
import numpy as np
from numpy.typing import NDArray
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

from capture.batch import BatchRow, advance_batch
from capture.config import CaptureConfig
from capture.scenario import DOE_BOUNDS, DoEBounds, Scenario
from capture.sim import CaptureRun, compiled_model
from capture.uncertainty import UncertaintyModel
from policy.decisions import DecisionSchedule
from policy.env import (
    OBS_LOW,
    CaptureEnv,
    EpisodeCore,
    clip_observation,
    scale_observation,
)
from policy.reward import SEED_STAGES, Objective, PositionMode, RewardStage
from reliability.context import settings_or_default

__all__ = ["BatchVecEnv", "EpisodeRules"]


@dataclass(frozen=True)
class EpisodeRules:
    """How each copy's episode decides and is scored (the :class:`~policy.env.CaptureEnv`
    arguments of the same names).

    :param premature_overrules: a premature close ends the episode with the Eq. 2 penalty.
    :param objective: the :class:`~policy.reward.Objective` (or its name).
    :param decisions: the decision interval and close window
        (:class:`~policy.decisions.DecisionSchedule`; default the seed's episode).
    """

    premature_overrules: bool = True
    objective: Objective | str = "seed"
    decisions: DecisionSchedule | None = None


class BatchVecEnv(VecEnv):
    """``n_envs`` copies of :class:`~policy.env.CaptureEnv` stepped in one ``mujoco.batch``.

    :param n_envs: number of environment copies (>= 1).
    :param config: capture configuration, preset name, mapping or None (as for CaptureEnv).
    :param uncertainty: noise model (default ``config.uncertainty``).
    :param scenario: fixed scenario (default: sampled from the DoE per episode).
    :param doe_bounds: DoE box (default seed Table 4).
    :param reward_stage: initial reward stage.
    :param stages: the stage table (default seed Table 3).
    :param position_mode: reading of the position term.
    :param nthread: ``mujoco.batch`` threads (1 = the calling thread only).
    :param scale_observations: map observations to [−1, 1] as
        :class:`~policy.env.ScaledObservation` does.
    :param rules: premature-close rule, objective and decision schedule
        (:class:`EpisodeRules`; default ``EpisodeRules()``, the seed's episode).
    """

    def __init__(
        self,
        n_envs: int,
        config: CaptureConfig | str | None = None,
        uncertainty: UncertaintyModel | None = None,
        scenario: Scenario | None = None,
        doe_bounds: DoEBounds = DOE_BOUNDS,
        reward_stage: int = 0,
        stages: Sequence[RewardStage] = SEED_STAGES,
        position_mode: PositionMode = "distance_over_length",
        nthread: int = 2,
        scale_observations: bool = False,
        rules: EpisodeRules | None = None,
    ) -> None:
        rules = settings_or_default(EpisodeRules, rules, caller="BatchVecEnv")
        if isinstance(n_envs, bool) or not isinstance(n_envs, int) or n_envs < 1:
            raise ValueError(f"n_envs = {n_envs!r} must be an int >= 1")
        if isinstance(nthread, bool) or not isinstance(nthread, int) or nthread < 1:
            raise ValueError(f"nthread = {nthread!r} must be an int >= 1")
        #: per-copy environments: episode bookkeeping, seeding and the reward stage (their own
        #: serial simulators are not stepped).
        self.envs = [
            CaptureEnv(
                config,
                uncertainty,
                scenario,
                doe_bounds,
                reward_stage,
                stages,
                position_mode,
                rules.premature_overrules,
                rules.objective,
                rules.decisions,
            )
            for _ in range(n_envs)
        ]
        env0 = self.envs[0]
        self.config = env0.config
        self.scale_observations = bool(scale_observations)
        space: gym.spaces.Space[Any] = env0.observation_space
        if self.scale_observations:
            space = gym.spaces.Box(-1.0, 1.0, shape=OBS_LOW.shape, dtype=np.float32)
        super().__init__(n_envs, space, env0.action_space)
        self.model, self.index = compiled_model(self.config)
        self.nthread = nthread
        self.batch = mujoco.batch.Batch(self.model, nsim=n_envs, nthread=nthread)
        arrays = BatchRow.bind(self.batch)
        self._eq_data = arrays["eq_data"]
        self._dt = float(self.model.opt.timestep)
        self.rows = [BatchRow(i, arrays, self._dt) for i in range(n_envs)]
        self.runs: list[CaptureRun | None] = [None] * n_envs
        self.cores: list[EpisodeCore | None] = [None] * n_envs
        self._actions: NDArray[np.int64] | None = None

    # ---- episodes -----------------------------------------------------------------------
    def _vector(self, vec: NDArray[np.float32]) -> NDArray[np.float32]:
        return scale_observation(vec) if self.scale_observations else vec

    def _reset_one(
        self, i: int, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        env = self.envs[i]
        gym.Env.reset(env, seed=seed)
        study_seed, index, scen = env.episode_spec(seed, options)
        env.current_scenario = scen
        ids = np.array([i])
        self.batch.reset(ids=ids)
        self._eq_data[i] = self.model.eq_data
        row = self.rows[i]
        row.expected_step = 0
        run = CaptureRun(
            self.model,
            self.index,
            self.config,
            row,
            scen,
            study_seed,
            index,
            env.uncertainty,
            manual=True,
        )
        self.batch.forward(ids=ids)
        obs = run.observe()
        core = env.make_core(run)
        self.runs[i], self.cores[i] = run, core
        vec, n_clipped = clip_observation(obs)
        info = {
            "study_seed": study_seed,
            "sample_index": index,
            "scenario": scen.to_dict(),
            "noise": run.noise.one_shot.to_dict(),
            "reward_stage": env.reward_stage,
            "state": core._metrics.to_dict(),
            "n_clipped": n_clipped,
        }
        return self._vector(vec), info

    def reset(self) -> VecEnvObs:
        """Reset every copy (with the seeds/options given to :meth:`seed`/``set_options``)."""
        obs = np.zeros((self.num_envs, len(OBS_LOW)), dtype=np.float32)
        for i in range(self.num_envs):
            obs[i], self.reset_infos[i] = self._reset_one(i, self._seeds[i], self._options[i])
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: NDArray[Any]) -> None:
        self._actions = np.asarray(actions).reshape(self.num_envs).astype(np.int64)

    def _advance(self, until: list[int]) -> None:
        """Step every run to its ``until`` step (or its end) in batch calls."""
        runs = [r for r in self.runs if r is not None]
        assert len(runs) == self.num_envs
        advance_batch(self.batch, runs, self.rows, until)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("call step_async() before step_wait()")
        if any(c is None for c in self.cores):
            raise RuntimeError("call reset() before step()")
        until = []
        for i, (env, core, run) in enumerate(zip(self.envs, self.cores, self.runs, strict=True)):
            assert core is not None and run is not None
            core.stage = env.stages[env.reward_stage]
            duration = core.begin_step(int(self._actions[i]))
            until.append(run.step + round(duration / self._dt))
        self._advance(until)
        obs = np.zeros((self.num_envs, len(OBS_LOW)), dtype=np.float32)
        rewards = np.zeros(self.num_envs, dtype=np.float32)
        dones = np.zeros(self.num_envs, dtype=bool)
        infos: list[dict[str, Any]] = []
        for i, (core, run) in enumerate(zip(self.cores, self.runs, strict=True)):
            assert core is not None and run is not None
            o = run.observe()
            reward, terminated, info = core.end_step()
            vec, info["n_clipped"] = clip_observation(o)
            obs[i] = self._vector(vec)
            rewards[i], dones[i] = reward, terminated
            if terminated:
                info["terminal_observation"] = obs[i].copy()
                info["TimeLimit.truncated"] = False
                obs[i], self.reset_infos[i] = self._reset_one(i)
            infos.append(info)
        self._actions = None
        return obs, rewards, dones, infos

    def close(self) -> None:
        """Nothing to release (the batch is freed with the object)."""

    # ---- attributes and methods of the copies -----------------------------------------
    def _targets(self, indices: VecEnvIndices) -> list[CaptureEnv]:
        return [self.envs[i] for i in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(env, attr_name) for env in self._targets(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for env in self._targets(indices):
            setattr(env, attr_name, value)

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        """Call a :class:`~policy.env.CaptureEnv` method on copies (e.g. ``set_reward_stage``;
        it takes effect from the next step, as in a single environment)."""
        return [
            getattr(env, method_name)(*method_args, **method_kwargs)
            for env in self._targets(indices)
        ]

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper[Any, Any, Any, Any]], indices: VecEnvIndices = None
    ) -> list[bool]:
        return [False for _ in self._targets(indices)]

    def _get_indices(self, indices: VecEnvIndices) -> Iterable[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return indices
