"""policy: Gymnasium capture environment, the seed's staged reward and PPO training (issue 5).

* :mod:`policy.reward`: the objectives: seed Eq. (1), Eq. (2) and the Table 3 stages as pure
  functions, and the reliability objective (:class:`~policy.reward.Objective`).
* :mod:`policy.decisions`: the decision interval and close window
  (:class:`~policy.decisions.DecisionSchedule`), shared by the env and the closing rule.
* :mod:`policy.env`: :class:`CaptureEnv`, registered as ``tethernet/Capture-v0``, and the
  :class:`ScaledObservation` wrapper.
* :mod:`policy.callbacks`: :class:`RewardStageCallback` (stable-baselines3), which switches the
  reward stage in every environment, worker processes included.
* :mod:`policy.config`: the training configuration (``policy/default.toml``, seed Table 6).
* :mod:`policy.vec_env`: :class:`~policy.vec_env.BatchVecEnv`, all copies in one ``mujoco.batch``.

* :mod:`policy.train`: :func:`policy.train.train`, resumable PPO training with checkpoints and
  logs.
* :mod:`policy.rule`: :func:`load_rule`, a trained policy as a closing rule of
  :func:`reliability.estimate`.
* :mod:`policy.select`: :func:`select_checkpoint`, the seed's checkpoint selection plus a
  fresh confirmation.
* :mod:`policy.seeds`: several training seeds of one config, selected per seed, and their
  spread.

Importing :mod:`policy` needs gymnasium; :func:`load_rule` and :func:`select_checkpoint`
import stable-baselines3 and torch when first called, :mod:`policy.train` when it is imported
(``from policy.train import train``).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

import gymnasium

from policy.config import PolicyConfig, PolicyConfigError
from policy.env import ENV_ID, CaptureEnv, ScaledObservation
from policy.reward import SEED_STAGES, STAGE_BOUNDARIES, stage_for_step

if TYPE_CHECKING:
    from policy.rule import PolicyClosingRule, load_rule
    from policy.select import CheckpointSelection, select_checkpoint
    from policy.train import TrainResult

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="policy.env:CaptureEnv")


#: Names exported lazily, from the module that defines them (:mod:`policy.select` imports
#: reliability; stable-baselines3 and torch are imported on use): ``policy.load_rule`` is
#: :func:`policy.rule.load_rule`, ``policy.select_checkpoint`` is
#: :func:`policy.select.select_checkpoint`.
_LAZY = {
    "PolicyClosingRule": "policy.rule",
    "load_rule": "policy.rule",
    "CheckpointSelection": "policy.select",
    "select_checkpoint": "policy.select",
    "TrainResult": "policy.train",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "ENV_ID",
    "SEED_STAGES",
    "STAGE_BOUNDARIES",
    "CaptureEnv",
    "CheckpointSelection",
    "PolicyClosingRule",
    "PolicyConfig",
    "PolicyConfigError",
    "ScaledObservation",
    "TrainResult",
    "load_rule",
    "select_checkpoint",
    "stage_for_step",
]
