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
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium

from policy.config import PolicyConfig, PolicyConfigError
from policy.env import ENV_ID, CaptureEnv, ScaledObservation
from policy.reward import SEED_STAGES, STAGE_BOUNDARIES, stage_for_step

if TYPE_CHECKING:
    from capture.scenario import DoESampler, Scenario
    from policy.rule import PolicyClosingRule
    from policy.select import CheckpointSelection
    from policy.train import TrainResult
    from reliability.runners import Runner

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="policy.env:CaptureEnv")


def load_rule(path: str | Path, actions: str = "deterministic") -> PolicyClosingRule:
    """A trained policy as a closing rule of :func:`reliability.estimate`
    (:func:`policy.rule.load_rule`).

    :param path: a model ``.safetensors`` (with its ``.json`` description), or a training run
        directory (its ``best_model``, else its last ``checkpoints/step_*`` model).
    :param actions: ``"deterministic"`` (the most probable action), ``"stochastic"``
        (actions sampled as in training, with a generator seeded by each run) or
        ``"median"`` (close at the median of the sampled policy's close time in the run).
    :return: a :class:`policy.rule.PolicyClosingRule` (``rule_id`` ``"policy:<sha256[:12]>"``
        of the model file, ``:stochastic`` / ``:median`` appended for those modes;
        ``capture_config`` the model it was trained on).  The model is loaded and its
        observation shape checked now.
    :raises PolicyConfigError: if there is no model there, it belongs to another
        environment, or it is a legacy ``.zip`` (never unpickled).
    """
    from policy.rule import load_rule as _load_rule

    return _load_rule(path, actions)


def select_checkpoint(
    run_dir: str | Path,
    *,
    n_eval: int = 50,
    n_confirm: int = 100,
    eval_seed: int = 1000000,
    confirm_seed: int = 2000000,
    runner: Runner | None = None,
    scenarios: Scenario | DoESampler | None = None,
    actions: str = "deterministic",
    progress: bool = False,
    min_step: int = 0,
) -> CheckpointSelection:
    """Best checkpoint of a training run by P[success] over the DoE, confirmed on fresh runs
    (:func:`policy.select.select_checkpoint`).

    :param run_dir: a training run directory (:func:`train`).
    :param n_eval: runs per checkpoint in the selection set.
    :param n_confirm: runs of the confirmation set (seed: 100 validation episodes).
    :param eval_seed: study seed of the selection set.
    :param confirm_seed: study seed of the confirmation set (must differ from ``eval_seed``).
    :param runner: how runs are executed (default serial).
    :param scenarios: where to evaluate (default the seed Table 4 DoE, uniform).
    :param actions: ``"deterministic"``, ``"stochastic"`` or ``"median"`` policy actions.
    :param progress: draw progress bars.
    :param min_step: only checkpoints at or after this many environment steps are candidates.
    :return: a :class:`policy.select.CheckpointSelection`; the chosen model is copied to
        ``run_dir/best_model.safetensors``.
    :raises PolicyConfigError: if the run has no checkpoints at or after ``min_step`` or the
        seeds coincide.
    """
    from policy.select import select_checkpoint as _select

    return _select(
        run_dir,
        n_eval=n_eval,
        n_confirm=n_confirm,
        eval_seed=eval_seed,
        confirm_seed=confirm_seed,
        runner=runner,
        scenarios=scenarios,
        actions=actions,
        progress=progress,
        min_step=min_step,
    )


#: Result types exported lazily (their modules import stable-baselines3 / torch on use).
_LAZY = {
    "PolicyClosingRule": "policy.rule",
    "CheckpointSelection": "policy.select",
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
