"""policy: Gymnasium capture environment, the seed's staged reward and PPO training (issue 5).

* :mod:`policy.reward`: seed Eq. (1), Eq. (2) and the Table 3 stages, as pure functions.
* :mod:`policy.env`: :class:`CaptureEnv`, registered as ``tethernet/Capture-v0``, and the
  :class:`ScaledObservation` wrapper.
* :mod:`policy.callbacks`: :class:`RewardStageCallback` (stable-baselines3), which switches the
  reward stage in every environment, worker processes included.
* :mod:`policy.config`: the training configuration (``policy/default.toml``, seed Table 6).
* :mod:`policy.vec_env`: :class:`~policy.vec_env.BatchVecEnv`, all copies in one ``mujoco.batch``.

* :mod:`policy.train`: :func:`train`, resumable PPO training with checkpoints and logs.
* :mod:`policy.rule`: :func:`load_rule`, a trained policy as a closing rule of
  :func:`reliability.estimate`.
* :mod:`policy.select`: :func:`select_checkpoint`, the seed's checkpoint selection plus a
  fresh confirmation.

Importing :mod:`policy` needs gymnasium; :func:`train`, :func:`load_rule` and
:func:`select_checkpoint` import stable-baselines3 and torch when first called.
"""

from typing import Any

import gymnasium

from policy.env import ENV_ID, CaptureEnv, ScaledObservation
from policy.reward import SEED_STAGES, STAGE_BOUNDARIES, stage_for_step

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="policy.env:CaptureEnv")


def train(*args: Any, **kwargs: Any) -> Any:
    """:func:`policy.train.train` (imported on first use: it needs stable-baselines3)."""
    from policy.train import train as _train

    return _train(*args, **kwargs)


def load_rule(path: Any) -> Any:
    """:func:`policy.rule.load_rule`: a trained policy (run dir or .zip) as a closing rule."""
    from policy.rule import load_rule as _load_rule

    return _load_rule(path)


def select_checkpoint(*args: Any, **kwargs: Any) -> Any:
    """:func:`policy.select.select_checkpoint`: best checkpoint by P[success], confirmed."""
    from policy.select import select_checkpoint as _select

    return _select(*args, **kwargs)


__all__ = [
    "ENV_ID",
    "SEED_STAGES",
    "STAGE_BOUNDARIES",
    "CaptureEnv",
    "ScaledObservation",
    "load_rule",
    "select_checkpoint",
    "stage_for_step",
    "train",
]
