"""Policy-training configuration: ``[env]``, ``[ppo]``, ``[train]`` tables of a TOML file, and a
``[quick]`` table of the same schema for ``tethernet train --quick``.

Defaults (``policy/default.toml``) are seed Table 6 with the SB2 → SB3 mapping of
:mod:`policy.train`.  Every key is optional; an unknown section or key, a wrong type or a value
outside its range raises :class:`PolicyConfigError` naming the field, the value and the
allowed range.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from capture.config import PRESETS
from capture.settings import check_keys, plain_table, read_config_file
from capture.validation import InputError
from policy.decisions import MAX_WINDOW_S, DecisionSchedule, DecisionScheduleError
from policy.reward import OBJECTIVES, Objective

__all__ = [
    "DEFAULT_TOML",
    "EnvSettings",
    "PPOSettings",
    "PolicyConfig",
    "PolicyConfigError",
    "TrainSettings",
]

#: The default configuration file shipped with the package.
DEFAULT_TOML = Path(__file__).with_name("default.toml")


#: Bounds of ``ppo.net_arch``: at most 8 hidden layers of at most 1,024 units (8M weights,
#: 32 MB; the seed's MLP is [64, 64]), so a typo cannot ask for a 40 GB network.
MAX_LAYERS = 8
MAX_LAYER_SIZE = 1024


class PolicyConfigError(InputError):
    """A policy configuration key or value is invalid; the message names the field."""


def _number(
    name: str,
    value: Any,
    lo: float,
    hi: float,
    *,
    integer: bool = False,
    lo_open: bool = False,
    hi_open: bool = False,
) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise PolicyConfigError(f"{name} = {value!r} must be a number")
    if integer and not float(value).is_integer():
        raise PolicyConfigError(f"{name} = {value!r} must be an integer")
    v = float(value)
    ok = (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)
    if not (ok and math.isfinite(v)):
        left, right = "(" if lo_open else "[", ")" if hi_open else "]"
        raise PolicyConfigError(
            f"{name} = {value!r} is outside the allowed range {left}{lo:g}, {hi:g}{right}"
        )
    return v


def _choice(name: str, value: Any, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise PolicyConfigError(f"{name} = {value!r} must be one of {list(allowed)}")


@dataclass(frozen=True)
class EnvSettings:
    """The environment.

    :param preset: capture preset, ``"full"`` or ``"small"``.
    :param capture_config: path of a capture TOML applied over the preset ("" = none).
    :param position_mode: reading of the position term (see :mod:`policy.reward`).
    :param normalize_observations: wrap in :class:`policy.env.ScaledObservation`.
    :param premature_overrules: a premature close ends the episode with the Eq. 2 penalty as
        its only reward (see :mod:`policy.reward`); False: r_end is still paid.  Seed
        objective only.
    :param objective: ``"seed"`` (Eq. 1–2 with the Table 3 stages, the default) or
        ``"reliability"`` (terminal reward ``1[success] − w·min(CQI, c)``, γ = 1); see
        :mod:`policy.reward` for both and why.
    :param tie_break_cqi_weight: w of the reliability objective (>= 0, ``w·c < 1``).
    :param tie_break_cqi_clip: c of the reliability objective (> 0).
    :param decision_interval_s: time between decisions (s, a whole multiple of the capture
        model's control interval, 0.1 s); see :mod:`policy.decisions`.
    :param close_window_s: ``[start, end]`` (s, 0 <= start < end <= 60) in which closing is
        allowed; an end before the closing deadline (60 s) makes the last decision a close.
    """

    preset: str = "full"
    capture_config: str = ""
    position_mode: str = "distance_over_length"
    normalize_observations: bool = True
    premature_overrules: bool = True
    objective: str = "seed"
    tie_break_cqi_weight: float = 0.01
    tie_break_cqi_clip: float = 5.0
    decision_interval_s: float = 0.1
    close_window_s: tuple[float, float] = (0.0, MAX_WINDOW_S)

    def __post_init__(self) -> None:
        _choice("env.objective", self.objective, tuple(OBJECTIVES))
        _number("env.tie_break_cqi_clip", self.tie_break_cqi_clip, 0.0, 1e6, lo_open=True)
        _number(
            "env.tie_break_cqi_weight",
            self.tie_break_cqi_weight,
            0.0,
            1.0 / float(self.tie_break_cqi_clip),
            hi_open=True,
        )
        _number(
            "env.decision_interval_s", self.decision_interval_s, 0.0, MAX_WINDOW_S, lo_open=True
        )
        w = self.close_window_s
        if isinstance(w, str) or not hasattr(w, "__iter__") or len(tuple(w)) != 2:
            raise PolicyConfigError(
                f"env.close_window_s = {w!r} must be [start, end] in s (0 <= start < end <= 60)"
            )
        for i, v in enumerate(w):
            _number(f"env.close_window_s[{i}]", v, 0.0, MAX_WINDOW_S)
        w = (float(w[0]), float(w[1]))
        if not w[0] < w[1]:
            raise PolicyConfigError(
                f"env.close_window_s = {list(w)} must have start < end (allowed 0 <= start < "
                f"end <= {MAX_WINDOW_S:g})"
            )
        object.__setattr__(self, "close_window_s", w)
        try:
            self.decisions()
        except DecisionScheduleError as err:
            raise PolicyConfigError(f"env: {err}") from None
        if not isinstance(self.premature_overrules, bool):
            raise PolicyConfigError(
                f"env.premature_overrules = {self.premature_overrules!r} must be a bool"
            )
        _choice("env.preset", self.preset, PRESETS)
        _choice(
            "env.position_mode", self.position_mode, ("distance_over_length", "magnitude_ratio")
        )
        if not isinstance(self.capture_config, str):
            raise PolicyConfigError(f"env.capture_config = {self.capture_config!r} must be a path")
        if not isinstance(self.normalize_observations, bool):
            raise PolicyConfigError(
                f"env.normalize_observations = {self.normalize_observations!r} must be a bool"
            )

    def objective_spec(self) -> Objective:
        """The :class:`policy.reward.Objective` of these settings."""
        return Objective(self.objective, self.tie_break_cqi_weight, self.tie_break_cqi_clip)

    def decisions(self) -> DecisionSchedule:
        """The :class:`policy.decisions.DecisionSchedule` of these settings."""
        return DecisionSchedule(self.decision_interval_s, *self.close_window_s)


@dataclass(frozen=True)
class PPOSettings:
    """PPO hyper-parameters (seed Table 6; SB2 nminibatches/noptepochs mapped).

    :param learning_rate: Adam step size.
    :param gamma: discount factor; unset (None): the objective's (seed 0.999, seed Table 6;
        reliability 1), see :attr:`PolicyConfig.gamma`.
    :param n_steps: rollout length per environment.
    :param ent_coef: entropy bonus coefficient.
    :param clip_range: policy ratio clip.
    :param clip_range_vf: value-function clip (SB2 PPO2 behaviour).
    :param vf_coef: value loss coefficient.
    :param max_grad_norm: gradient clipping norm.
    :param gae_lambda: GAE λ.
    :param n_minibatches: minibatches per epoch; ``batch_size = n_steps·n_envs/n_minibatches``.
    :param n_epochs: optimisation epochs per rollout.
    :param net_arch: hidden layer sizes of the policy and value MLPs.
    :param initial_close_probability: P[close] per decision of the untrained policy (set
        through the bias of the action head).  Not in the seed, which does not state its
        initialisation; stable-baselines3's default is 0.5, under which almost every early
        episode closes within a few decisions and then simulates the 20 s capture window
        (see :mod:`policy.train`).
    """

    learning_rate: float = 2.5e-4
    gamma: float | None = None
    n_steps: int = 128
    ent_coef: float = 0.01
    clip_range: float = 0.2
    clip_range_vf: float = 0.2
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    gae_lambda: float = 0.95
    n_minibatches: int = 4
    n_epochs: int = 4
    net_arch: tuple[int, ...] = (64, 64)
    initial_close_probability: float = 0.01

    def __post_init__(self) -> None:
        _number(
            "ppo.initial_close_probability",
            self.initial_close_probability,
            0.0,
            1.0,
            lo_open=True,
            hi_open=True,
        )
        _number("ppo.learning_rate", self.learning_rate, 0.0, 1.0, lo_open=True)
        if self.gamma is not None:
            _number("ppo.gamma", self.gamma, 0.0, 1.0)
        _number("ppo.n_steps", self.n_steps, 1, 1e7, integer=True)
        _number("ppo.ent_coef", self.ent_coef, 0.0, 10.0)
        _number("ppo.clip_range", self.clip_range, 0.0, 10.0, lo_open=True)
        _number("ppo.clip_range_vf", self.clip_range_vf, 0.0, 10.0, lo_open=True)
        _number("ppo.vf_coef", self.vf_coef, 0.0, 100.0)
        _number("ppo.max_grad_norm", self.max_grad_norm, 0.0, 1e6, lo_open=True)
        _number("ppo.gae_lambda", self.gae_lambda, 0.0, 1.0)
        _number("ppo.n_minibatches", self.n_minibatches, 1, 1e6, integer=True)
        _number("ppo.n_epochs", self.n_epochs, 1, 1e4, integer=True)
        arch = self.net_arch
        if (
            isinstance(arch, str)
            or not hasattr(arch, "__iter__")
            or not 1 <= len(tuple(arch)) <= MAX_LAYERS
        ):
            raise PolicyConfigError(
                f"ppo.net_arch = {arch!r} must be a list of 1-{MAX_LAYERS} layer sizes"
            )
        for i, n in enumerate(arch):
            _number(f"ppo.net_arch[{i}]", n, 1, MAX_LAYER_SIZE, integer=True)
        object.__setattr__(self, "net_arch", tuple(int(n) for n in arch))
        object.__setattr__(self, "n_steps", int(self.n_steps))
        object.__setattr__(self, "n_minibatches", int(self.n_minibatches))
        object.__setattr__(self, "n_epochs", int(self.n_epochs))

    def batch_size(self, n_envs: int) -> int:
        """``n_steps·n_envs/n_minibatches``; it must divide evenly."""
        total = self.n_steps * n_envs
        if total % self.n_minibatches:
            raise PolicyConfigError(
                f"ppo.n_steps·train.n_envs = {total} is not divisible by ppo.n_minibatches = "
                f"{self.n_minibatches}"
            )
        return total // self.n_minibatches


@dataclass(frozen=True)
class TrainSettings:
    """The training run.

    :param total_steps: environment steps to train for (seed 1.5M).
    :param n_envs: parallel environments.
    :param seed: base seed (environment ``i`` gets reset seed ``seed + i``).
    :param vec_env: ``"subproc"``, ``"dummy"`` or ``"batch"``.
    :param nthread: ``mujoco.batch`` threads for ``vec_env = "batch"``.
    :param checkpoint_interval: steps between periodic checkpoints (stage boundaries are
        always checkpointed).
    :param stage_boundaries: global step counts at which reward stages 1, 2, 3 begin (seed
        Table 3: 66,000 / 300,000 / 800,000).  A shorter training run may compress them; it is
        then a reduced version of the seed's schedule and its outputs say so.
    """

    total_steps: int = 1_500_000
    n_envs: int = 2
    seed: int = 0
    vec_env: str = "subproc"
    nthread: int = 2
    checkpoint_interval: int = 20_000
    stage_boundaries: tuple[int, ...] = (66_000, 300_000, 800_000)

    def __post_init__(self) -> None:
        b = self.stage_boundaries
        if isinstance(b, str) or not hasattr(b, "__iter__") or len(tuple(b)) != 3:
            raise PolicyConfigError(
                f"train.stage_boundaries = {b!r} must be 3 increasing step counts (stages 1-3)"
            )
        for i, n in enumerate(b):
            _number(f"train.stage_boundaries[{i}]", n, 1, 1e12, integer=True)
        b = tuple(int(n) for n in b)
        if not b[0] < b[1] < b[2]:
            raise PolicyConfigError(
                f"train.stage_boundaries = {list(b)} must be strictly increasing"
            )
        object.__setattr__(self, "stage_boundaries", b)
        _number("train.total_steps", self.total_steps, 0, 1e12, integer=True)
        _number("train.n_envs", self.n_envs, 1, 4096, integer=True)
        _number("train.seed", self.seed, 0, 2**63 - 1, integer=True)
        _choice("train.vec_env", self.vec_env, ("subproc", "dummy", "batch"))
        _number("train.nthread", self.nthread, 1, 1024, integer=True)
        _number("train.checkpoint_interval", self.checkpoint_interval, 1, 1e12, integer=True)
        for name in ("total_steps", "n_envs", "seed", "nthread", "checkpoint_interval"):
            object.__setattr__(self, name, int(getattr(self, name)))


_SECTIONS: dict[str, type] = {"env": EnvSettings, "ppo": PPOSettings, "train": TrainSettings}


@dataclass(frozen=True)
class PolicyConfig:
    """The whole training configuration."""

    env: EnvSettings = field(default_factory=EnvSettings)
    ppo: PPOSettings = field(default_factory=PPOSettings)
    train: TrainSettings = field(default_factory=TrainSettings)

    def __post_init__(self) -> None:
        self.ppo.batch_size(self.train.n_envs)
        need = OBJECTIVES[self.env.objective]
        if self.env.objective == "reliability" and self.ppo.gamma not in (None, need):
            raise PolicyConfigError(
                f"ppo.gamma = {self.ppo.gamma!r} conflicts with env.objective = 'reliability', "
                "whose return is undiscounted over the decision sequence: set ppo.gamma = 1 "
                "or leave it out"
            )

    @property
    def gamma(self) -> float:
        """The PPO discount in force: ``ppo.gamma``, or the objective's when unset."""
        return OBJECTIVES[self.env.objective] if self.ppo.gamma is None else float(self.ppo.gamma)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], base: PolicyConfig | None = None) -> PolicyConfig:
        """Build from a nested mapping (parsed TOML) over ``base`` (default: the defaults)."""
        base = base if base is not None else cls()
        if not isinstance(data, Mapping):
            raise PolicyConfigError(f"a policy config must be a table, got {type(data).__name__}")
        kwargs: dict[str, Any] = {}
        try:
            check_keys(data, _SECTIONS, where="the policy config (top-level sections)")
            for name, table in data.items():
                if not isinstance(table, Mapping):
                    raise PolicyConfigError(f"[{name}] must be a table, got {table!r}")
                current = getattr(base, name)
                check_keys(table, [f.name for f in dataclasses.fields(current)], where=f"[{name}]")
        except PolicyConfigError:
            raise
        except InputError as err:  # from check_keys
            raise PolicyConfigError(str(err)) from err
        for name, table in data.items():
            current = getattr(base, name)
            values = {k: tuple(v) if isinstance(v, list) else v for k, v in table.items()}
            kwargs[name] = dataclasses.replace(current, **values)
        return dataclasses.replace(base, **kwargs)

    @classmethod
    def from_toml(cls, path: str | Path | None = None, *, quick: bool = False) -> PolicyConfig:
        """Load a TOML file (default :data:`DEFAULT_TOML`) over the built-in defaults,
        validating the whole file (every section and key).

        A ``[quick]`` table has the file's schema (``[quick.train] total_steps = 8192``) and is
        validated with it; ``quick`` lays it over the rest, its values replacing the full ones
        (the one ``[quick]`` meaning of every settings file, :mod:`capture.settings`).

        :raises PolicyConfigError: on an unreadable, non-UTF-8 or malformed file, any bad
            section, key or value (the message starts with the file's path; ``(with
            [quick])`` when the overlay made it), or ``quick`` on a file without ``[quick]``.
        """
        path = Path(path) if path is not None else DEFAULT_TOML

        def build(data: dict[str, Any]) -> PolicyConfig:
            over = data.pop("quick", None)
            if over is not None and not isinstance(over, Mapping):
                raise PolicyConfigError(f"[quick] must be a table, got {over!r}")
            if quick and over is None:
                raise PolicyConfigError(
                    "has no [quick] section; add one with the reduced settings or drop --quick"
                )
            config = cls.from_dict(data)
            if over is None:
                return config
            try:
                reduced = cls.from_dict(over, base=config)
            except PolicyConfigError as err:
                raise PolicyConfigError(f"(with [quick]) {err}") from err
            return reduced if quick else config

        return read_config_file(path, build, PolicyConfigError)

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict that :meth:`from_dict` reads back."""
        return {name: plain_table(getattr(self, name), drop_none=True) for name in _SECTIONS}
