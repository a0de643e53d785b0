"""A trained policy as a closing rule of :func:`reliability.estimate`.

:class:`PolicyClosingRule` forms the observation vector exactly as
:class:`policy.env.CaptureEnv` does (clipped to the seed Table 2 box, then scaled to [−1, 1]
if the policy was trained on scaled observations) and decides from it:

* ``actions="deterministic"`` (default): the policy's most probable action (close = 1);
* ``actions="stochastic"``: an action sampled from the policy's distribution, as in
  training, with random numbers from ``SeedSequence(seed, spawn_key=(sample_index, 3))`` of
  the run, so a run's decisions are the same on any backend and worker count.  A PPO policy
  can learn a *hazard*: a small P[close] per 0.1 s decision that rises at the right time.
  Sampled, it closes then; its most probable action may never be "close".
* ``actions="median"``: the deterministic rule of that hazard.  Closing is a stopping
  decision, so the sampled policy defines, in each run, a distribution of close times:
  P[closed by decision k] = 1 − Π_{j≤k} (1 − p_j), with p_j its P[close] at decision j (the
  observations before a close do not depend on the actions, so this is exact).  This mode
  closes at the first decision where that probability reaches 1/2: the median of the
  policy's own close time in this run, read from the state it observed.  Where the most
  probable action of every single decision is "wait" (p_j < 1/2), this still closes when the
  policy's accumulated intent says so.

All three are honest closing rules; reports say which one was evaluated.

It decides at the instants the policy decided in training (:mod:`policy.decisions`: its
``env.decision_interval_s`` and ``env.close_window_s``, saved in the model's metadata): asked
at every control interval by the capture code, it waits at the instants in between and before
the close window and closes at the window's last decision when the window ends before the
deadline.  Models saved before these settings existed decide every 0.1 s from launch.

It is evaluated by the same capture code and on the same common-random-number runs as a
fixed close time, so the two can be compared run by run.

The model (``NAME.safetensors`` with ``NAME.json``: :mod:`policy.serialization`; loading it
runs no code from the files) is loaded lazily and dropped when pickled, so the rule travels
cheaply to process workers (loky, Dask), each of which loads it once.  A legacy
stable-baselines3 ``.zip`` is always refused (it loads only by unpickling).  Its metadata is
checked against a schema (:func:`_read_meta`: types and ranges) before anything is built from
it.  Its ``rule_id`` is
``"policy:<first 12 hex digits of the weights file's SHA-256>"`` (``…:stochastic`` for sampled
actions): stored runs are keyed by the exact weights, never by a file name that may be
overwritten.

Example::

    from policy import load_rule
    from reliability import MonteCarlo, estimate
    from capture import DoESampler

    rule = load_rule("runs/ppo")            # run dir: best_model, else last checkpoint
    mc = MonteCarlo(config=rule.capture_config)
    est = estimate(rule, DoESampler("uniform"), n=100, seed=1_000, mc=mc)
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from capture.config import CaptureConfig
from capture.sim import Observation
from policy.config import EnvSettings, PolicyConfigError
from policy.decisions import DecisionSchedule
from policy.env import clip_observation, scale_observation
from policy.serialization import (
    LEGACY_SUFFIX,
    WEIGHTS_SUFFIX,
    UnsafeFileError,
    file_sha256,
    load_policy,
    model_files,
    read_model_meta,
)

__all__ = ["ACTION_MODES", "PolicyClosingRule", "UnsafeFileError", "load_rule", "model_path_of"]

#: How a policy acts as a closing rule (see the module docstring).
ACTION_MODES: tuple[str, ...] = ("deterministic", "stochastic", "median")

#: ``actions="median"`` closes once P[closed by now] under the sampled policy reaches this.
MEDIAN_CLOSE_PROBABILITY = 0.5


def model_path_of(path: str | Path) -> Path:
    """The model file a path names: a ``.safetensors`` weights file (or its ``.json``), a
    legacy ``.zip`` (refused when loaded), or a run directory's ``best_model``, else its last
    checkpoint.

    :raises PolicyConfigError: if there is no model there.
    """
    p = Path(path)
    if p.is_dir():
        for best in (p / f"best_model{WEIGHTS_SUFFIX}", p / f"best_model{LEGACY_SUFFIX}"):
            if best.exists():
                return best
        checkpoints = model_files(p / "checkpoints")
        if checkpoints:
            return checkpoints[-1]
        raise PolicyConfigError(
            f"{p} holds no policy model (no best_model{WEIGHTS_SUFFIX} and no "
            f"checkpoints/step_*{WEIGHTS_SUFFIX})"
        )
    if p.suffix == ".json" and p.with_suffix(WEIGHTS_SUFFIX).is_file():
        return p.with_suffix(WEIGHTS_SUFFIX)
    if p.suffix not in (WEIGHTS_SUFFIX, LEGACY_SUFFIX) or not p.is_file():
        raise PolicyConfigError(
            f"{p} is not a policy model file ({WEIGHTS_SUFFIX}) or a training run dir"
        )
    return p


def _number(where: str, value: Any, lo: float, hi: float) -> float:
    if (
        not isinstance(value, int | float)
        or isinstance(value, bool)
        or not math.isfinite(value)
        or not lo <= value <= hi
    ):
        raise PolicyConfigError(f"{where} = {value!r}: expected a number in [{lo:g}, {hi:g}]")
    return float(value)


def _read_meta(model_path: Path) -> dict[str, Any]:
    """The model's metadata, checked against its schema before anything is built from it:
    ``observation_size`` (an integer, this version's), ``global_step`` (a non-negative
    integer), ``env`` (``normalize_observations`` a bool; ``decision_interval_s`` a number in
    (0, 60]; ``close_window_s`` two numbers in [0, 600]) and ``capture_config`` (a table).

    :raises PolicyConfigError: one line naming the field, the value and what is allowed.
    """
    meta = read_model_meta(model_path)
    where = model_path.with_suffix(".json")
    size = meta.get("observation_size")
    if not isinstance(size, int) or isinstance(size, bool) or size != Observation.SIZE:
        raise PolicyConfigError(
            f"{where}: observation_size = {size!r}: expected the integer {Observation.SIZE} "
            "(this version's observation)"
        )
    step = meta.get("global_step", 0)
    if not isinstance(step, int) or isinstance(step, bool) or not 0 <= step <= 10**12:
        raise PolicyConfigError(f"{where}: global_step = {step!r}: expected an integer >= 0")
    env = meta.get("env")
    if not isinstance(env, dict) or not isinstance(env.get("normalize_observations"), bool):
        raise PolicyConfigError(f"{where}: env.normalize_observations must be true or false")
    if "decision_interval_s" in env:
        interval = _number(f"{where}: env.decision_interval_s", env["decision_interval_s"], 0, 60)
        if interval <= 0:
            raise PolicyConfigError(f"{where}: env.decision_interval_s = {interval!r}: must be > 0")
    if "close_window_s" in env:
        window = env["close_window_s"]
        if not isinstance(window, list) or len(window) != 2:
            raise PolicyConfigError(
                f"{where}: env.close_window_s = {window!r}: expected [start, end] in s"
            )
        for x in window:
            _number(f"{where}: env.close_window_s", x, 0, 600)
    capture = meta.get("capture_config")
    if not isinstance(capture, dict):
        raise PolicyConfigError(
            f"{where}: capture_config must be a table of the capture model the policy was "
            f"trained on, got {type(capture).__name__}"
        )
    return meta


def _decisions_of(env_meta: dict[str, Any]) -> DecisionSchedule:
    """The decision schedule saved in a model's metadata (defaults where it predates it)."""
    d = EnvSettings()
    interval = env_meta.get("decision_interval_s", d.decision_interval_s)
    window = env_meta.get("close_window_s", d.close_window_s)
    return DecisionSchedule(float(interval), float(window[0]), float(window[1]))


class PolicyClosingRule:
    """A trained PPO policy deciding, from each observation, whether to close now.

    :param model_path: the weights file ``NAME.safetensors`` (with its ``NAME.json``).
    :param actions: ``"deterministic"`` (most probable action), ``"stochastic"`` (sampled
        with the run's own seeded generator) or ``"median"`` (close at the median of the
        sampled policy's close time in the run); see the module docstring.
    :ivar rule_id: ``"policy:<sha256[:12]>"`` of the weights file (``:stochastic`` or
        ``:median`` appended for those modes).
    :ivar capture_config: the capture model the policy was trained on.
    :ivar normalize_observations: whether observations are scaled to [−1, 1].
    :ivar decisions: when it decides (:class:`~policy.decisions.DecisionSchedule`).
    """

    def __init__(self, model_path: str | Path, actions: str = "deterministic") -> None:
        if actions not in ACTION_MODES:
            raise PolicyConfigError(
                f"actions = {actions!r} must be one of {', '.join(map(repr, ACTION_MODES))}"
            )
        self.actions = actions
        self.model_path = Path(model_path)
        meta = _read_meta(self.model_path)  # refuses a legacy .zip, loading nothing
        self.meta = meta
        try:
            self.capture_config = CaptureConfig.from_dict(meta["capture_config"])
        except (TypeError, ValueError, KeyError, AttributeError, IndexError, OverflowError) as err:
            where = self.model_path.with_suffix(".json")
            raise PolicyConfigError(f"{where}: capture_config: {err}") from None
        self.normalize_observations = bool(meta["env"]["normalize_observations"])
        try:
            self.decisions = _decisions_of(meta["env"]).check(self.capture_config)
        except ValueError as err:
            raise PolicyConfigError(f"{self.model_path}: {err}") from None
        self._deadline_s = self.capture_config.closing.close_deadline_s
        digest = file_sha256(self.model_path)
        self.rule_id = f"policy:{digest[:12]}" + (
            "" if actions == "deterministic" else f":{actions}"
        )
        self._policy: Any = None

    def _load(self) -> Any:
        if self._policy is None:
            import torch

            torch.set_num_threads(1)
            policy = load_policy(self.model_path)
            shape = tuple(policy.observation_space.shape or ())
            if shape != (Observation.SIZE,):
                raise PolicyConfigError(
                    f"{self.model_path}: the model's observation shape {shape} is not "
                    f"({Observation.SIZE},) (a model of another environment)"
                )
            self._policy = policy
        return self._policy

    def vector(self, obs: Observation) -> np.ndarray:
        """(26,) float32 observation as the policy saw it in training."""
        vec, _ = clip_observation(obs)
        return scale_observation(vec) if self.normalize_observations else vec

    def close_probability(self, obs: Observation) -> float:
        """The policy's P[close now] for this observation."""
        import torch

        policy = self._load()
        with torch.no_grad():
            x = torch.as_tensor(self.vector(obs)[None, :])
            probs = policy.get_distribution(x).distribution.probs
        return float(probs[0, 1])

    def _scheduled(self, obs: Observation) -> bool | None:
        """What the decision schedule says at this instant without asking the policy: wait
        (False) before the window and between decisions, close (True) at a forced last
        decision; None at a decision the policy takes."""
        what = self.decisions.action_at(obs.time_s, self._deadline_s)
        return None if what == "ask" else what == "close"

    def __call__(self, obs: Observation) -> bool:
        """Deterministic action: close iff P[close] > P[wait] (in every mode: a stochastic or
        median rule is asked through :meth:`new_episode` by the capture code), at the policy's
        decision instants (see the module docstring)."""
        scheduled = self._scheduled(obs)
        if scheduled is not None:
            return scheduled
        policy = self._load()
        action, _ = policy.predict(self.vector(obs), deterministic=True)
        return bool(int(np.asarray(action).item()) == 1)

    def new_episode(self, seed: int, sample_index: int) -> Callable[[Observation], bool]:
        """The decision function of run ``(seed, sample_index)``
        (:class:`~capture.sim.EpisodicClosingRule`)."""
        if self.actions == "deterministic":
            return self
        if self.actions == "median":
            return self._median_episode()
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(sample_index, 3)))

        def decide(obs: Observation) -> bool:
            scheduled = self._scheduled(obs)
            if scheduled is not None:
                return scheduled
            return bool(rng.random() < self.close_probability(obs))

        return decide

    def _median_episode(self) -> Callable[[Observation], bool]:
        """One run's ``actions="median"`` decisions: close at the first decision where the
        sampled policy would have closed by now with probability >= 1/2."""
        survival = 1.0  # P[the sampled policy has not closed yet]

        def decide(obs: Observation) -> bool:
            nonlocal survival
            scheduled = self._scheduled(obs)
            if scheduled is not None:
                return scheduled
            survival *= 1.0 - self.close_probability(obs)
            return 1.0 - survival >= MEDIAN_CLOSE_PROBABILITY

        return decide

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_policy"] = None
        return state

    def __repr__(self) -> str:
        return (
            f"PolicyClosingRule({str(self.model_path)!r}, actions={self.actions!r}, "
            f"rule_id={self.rule_id!r})"
        )


def load_rule(path: str | Path, actions: str = "deterministic") -> PolicyClosingRule:
    """A trained policy as a closing rule of :func:`reliability.estimate` (also exported as
    ``policy.load_rule``); checks the model's observation shape now, not mid-study.

    :param path: a model ``.safetensors`` (with its ``.json`` description), or a training run
        directory (its ``best_model``, else its last ``checkpoints/step_*`` model;
        :func:`model_path_of`).
    :param actions: one of :data:`ACTION_MODES`: ``"deterministic"`` (the most probable
        action), ``"stochastic"`` (actions sampled as in training, with a generator seeded by
        each run) or ``"median"`` (close at the median of the sampled policy's close time in
        the run; see :class:`PolicyClosingRule`).
    :return: a :class:`PolicyClosingRule` (``rule_id`` ``"policy:<sha256[:12]>"`` of the model
        file, ``:stochastic`` / ``:median`` appended for those modes; ``capture_config`` the
        model it was trained on).  The model is loaded and its observation shape checked now.
    :raises PolicyConfigError: if there is no model there or it belongs to another
        environment; :class:`UnsafeFileError` (a PolicyConfigError) for a legacy
        stable-baselines3 ``.zip`` (never unpickled).
    """
    rule = PolicyClosingRule(model_path_of(path), actions)
    rule._load()
    return rule
