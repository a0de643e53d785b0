"""stable-baselines3 callbacks of the policy training."""

from __future__ import annotations

from collections.abc import Sequence

from stable_baselines3.common.callbacks import BaseCallback

from policy.reward import SEED_STAGES, RewardStage, stage_for_step

__all__ = ["RewardStageCallback"]


class RewardStageCallback(BaseCallback):
    """Switches the reward stage (seed Table 3) of every environment by the global step count.

    At the start of training and after every environment step it computes
    ``stage_for_step(model.num_timesteps)``; when that differs from the stage last broadcast it
    calls ``set_reward_stage(k)`` on every environment through ``VecEnv.env_method`` (so
    environments in :class:`~stable_baselines3.common.vec_env.SubprocVecEnv` workers are
    updated too) and checks that each reports ``k`` back.  Calls happen only at stage changes,
    so there is no per-step inter-process traffic.  Steps are counted as SB3 counts them
    (``n_envs`` per vectorised step), so a switch lands within ``n_envs`` steps of the
    boundary.

    :param stages: the stage table (default seed Table 3).
    :param verbose: 1 prints each switch.
    """

    def __init__(self, stages: Sequence[RewardStage] = SEED_STAGES, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.stages = tuple(stages)
        self.current_stage: int | None = None
        #: (num_timesteps, stage) of every broadcast.
        self.switches: list[tuple[int, int]] = []

    def _broadcast(self) -> None:
        stage = stage_for_step(int(self.model.num_timesteps), self.stages)
        if stage == self.current_stage:
            return
        reported = self.training_env.env_method("set_reward_stage", stage)
        if any(int(r) != stage for r in reported):
            raise RuntimeError(f"environments reported stages {reported} after setting {stage}")
        self.current_stage = stage
        self.switches.append((int(self.model.num_timesteps), stage))
        self.logger.record("reward/stage", stage)
        if self.verbose:
            print(f"reward stage {stage} from step {self.model.num_timesteps}")

    def _on_training_start(self) -> None:
        self._broadcast()

    def _on_step(self) -> bool:
        self._broadcast()
        return True
