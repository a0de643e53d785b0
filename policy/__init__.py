"""policy: Gymnasium capture environment, the seed's staged reward and PPO training (issue 5).

* :mod:`policy.reward`: seed Eq. (1), Eq. (2) and the Table 3 stages, as pure functions.
* :mod:`policy.env`: :class:`CaptureEnv`, registered as ``tethernet/Capture-v0``, and the
  :class:`ScaledObservation` wrapper.
* :mod:`policy.callbacks`: :class:`RewardStageCallback` (stable-baselines3), which switches the
  reward stage in every environment, worker processes included.
* :mod:`policy.config`: the training configuration (``policy/default.toml``, seed Table 6).
* :mod:`policy.vec_env`: :class:`~policy.vec_env.BatchVecEnv`, all copies in one ``mujoco.batch``.

Importing :mod:`policy` needs gymnasium, not stable-baselines3.
"""

import gymnasium

from policy.env import ENV_ID, CaptureEnv, ScaledObservation
from policy.reward import SEED_STAGES, STAGE_BOUNDARIES, stage_for_step

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="policy.env:CaptureEnv")

__all__ = [
    "ENV_ID",
    "SEED_STAGES",
    "STAGE_BOUNDARIES",
    "CaptureEnv",
    "ScaledObservation",
    "stage_for_step",
]
