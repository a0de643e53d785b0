"""Helpers shared by the test modules: capture-model TOML files, one-line CLI errors, the fake
closing rules and the input folders of the comparison study (studies.compare).

Nothing from the package under test is imported at module level: ``compare_regression`` uses
this module and is also run against an old checkout (see its docstring).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

#: The comparison study's baseline close time (s) in :func:`write_baseline_dir`.
FIXED_S = 16.0


def write_capture_toml(path: Path, capture_window_s: float = 3.0) -> Path:
    """Write a capture-model TOML at ``path`` that changes only ``[closing]
    capture_window_s`` (s) of the preset it is applied to; return ``path``.

    3 s (the default) over the ``small`` preset equals the ``small_config`` fixture; 0.5 s with
    a close at ~0.3 s makes a run cost ~0.1 s of CPU."""
    path.write_text(f"[closing]\ncapture_window_s = {capture_window_s}\n", encoding="utf-8")
    return path


def simulate_argv(capture_toml: Path, close_time_s: float, *extra: str) -> list[str]:
    """``tethernet simulate`` arguments for one run of the small preset with ``capture_toml``,
    closing at ``close_time_s`` (s), then ``extra``."""
    config = ["--preset", "small", "--config", str(capture_toml)]
    return ["simulate", *config, "--close-time-s", str(close_time_s), *extra]


def cli_error(capsys: Any, argv: list[str]) -> str:
    """Run ``tethernet argv`` in this process; assert it exits 2 with exactly one stderr line
    starting ``tethernet: error: ``, and return that line."""
    from studies.cli import main

    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("tethernet: error: "), err
    return str(err[0])


# ---------------------------------------------------------------------------------- PPO
def small_policy_config(folder: Path, ppo: dict[str, Any], train: dict[str, Any]) -> Any:
    """A policy.PolicyConfig on the small preset with a 3 s capture window (its TOML written
    to ``folder/capture.toml``), with these ``[ppo]`` and ``[train]`` tables."""
    from policy.config import PolicyConfig

    toml = write_capture_toml(folder / "capture.toml")
    env = {"preset": "small", "capture_config": str(toml)}
    return PolicyConfig.from_dict({"env": env, "ppo": ppo, "train": train})


def zeroed_policy(cfg: Any) -> Any:
    """An untrained stable-baselines3 PPO of ``cfg``'s environment (net [4, 4]) whose policy
    net and action head have all weights and biases zero: P[close] = 1/2 whatever it sees
    until a test sets some of them."""
    import torch
    from stable_baselines3 import PPO

    from policy.train import make_vec_env

    venv = make_vec_env(cfg, n_envs=1)
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=64,
        batch_size=64,
        seed=0,
        device="cpu",
        policy_kwargs={"net_arch": [4, 4]},
    )
    venv.close()
    with torch.no_grad():
        for layer in (*model.policy.mlp_extractor.policy_net, model.policy.action_net):
            if isinstance(layer, torch.nn.Linear):
                layer.weight.zero_()
                layer.bias.zero_()
    return model


def train_once(
    tmp_path_factory: Any, name: str, make_config: Callable[[Path], Any]
) -> tuple[Any, Path]:
    """Train PPO with ``make_config(folder)`` in a fresh temporary folder named ``name``, for a
    module- or session-scoped fixture; ``(config, run folder)``."""
    from policy.train import train

    folder = tmp_path_factory.mktemp(name)
    cfg = make_config(folder)
    train(cfg, folder / "run", progress_bar=False)
    return cfg, folder / "run"


# ------------------------------------------------------------- comparison-study stand-ins
@dataclass
class PolicyStandIn:
    """What the comparison study reads of a loaded policy besides its decisions: the capture
    model it was trained on, the action mode it was loaded in, its rule id and model file."""

    capture_config: Any
    actions: str = "deterministic"
    rule_id: str = "policy:fake"
    model_path: Path = field(default_factory=lambda: Path("best_model.zip"))


@dataclass
class FakePolicy(PolicyStandIn):
    """Stands in for policy.PolicyClosingRule: closes once the net has flown ``close_at_s``
    (s)."""

    close_at_s: float = 14.0

    def __call__(self, obs: Any) -> bool:
        return bool(obs.time_s >= self.close_at_s)


class FakeScenarioAware:
    """Stands in for surrogates.scenario_aware.ScenarioAwareCloseTime (an episodic rule):
    closes at ``near_s``, or at ``far_s`` when the observed target is beyond 30 m."""

    def __init__(
        self, rule_id: str = "scenario-aware:fake", near_s: float = 15.0, far_s: float = 15.0
    ) -> None:
        self.rule_id, self.near_s, self.far_s = rule_id, near_s, far_s

    def new_episode(self, seed: int = 0, sample_index: int = 0) -> Any:
        def decide(obs: Any) -> bool:
            far = float(obs.target_position_m[2]) > 30.0
            return bool(obs.time_s >= (self.far_s if far else self.near_s))

        return decide


def write_baseline_dir(
    root: Path,
    model_toml: Path,
    *,
    distance_m: float = 30.0,
    preset_name: str = "small",
    best_close_time_s: float = FIXED_S,
) -> Path:
    """``root/baseline``: the summary.json (and an empty scenario_aware.json) of a finished
    REDUCED baseline study whose best close time is ``best_close_time_s`` (s) at
    ``distance_m`` (m) on ``preset_name`` with ``model_toml``."""
    d = root / "baseline"
    d.mkdir(parents=True, exist_ok=True)
    summary = {
        "reduced": True,
        "best_close_time_s": best_close_time_s,
        "runs": {"bo": 40, "grid": 20},
        "settings": {
            "preset": preset_name,
            "model_config": str(model_toml),
            "distance_m": distance_m,
            "orientation_rad": [0.0, 0.0, 0.0],
            "angular_velocity_rad_s": [0.0, 0.0, 0.0],
        },
    }
    (d / "summary.json").write_text(json.dumps(summary))
    (d / "scenario_aware.json").write_text("{}")
    return d


#: CompareSettings fields every test study shares: the small preset, serial, no figures of runs.
COMPARE_BASE: dict[str, Any] = {
    "preset": "small",
    "scenario_n": 4,
    "distance_bins": 2,
    "omega_bins": 2,
    "n_bootstrap": 200,
    "sensitivity": False,
    "render": False,
    "backend": "serial",
    "workers": 1,
}


def compare_settings(model_toml: Path, **fields: Any) -> Any:
    """A studies.compare.CompareSettings on ``model_toml``: :data:`COMPARE_BASE` updated with
    ``fields``."""
    from studies.compare import CompareSettings

    return CompareSettings(**{**COMPARE_BASE, "model_config": str(model_toml), **fields})


def patch_compare_loaders(
    monkeypatch: Any, policy: Any, scenario_aware: Any = None, hooks: Any = None
) -> None:
    """Make the comparison study load ``policy(path, actions)`` as its policy and
    ``scenario_aware`` (default :class:`FakeScenarioAware`) as its scenario-aware rule.

    ``monkeypatch`` is pytest's fixture (undone after the test), or None to set the loaders
    for good (a script); ``hooks`` is the module holding them (studies.compare.inputs)."""
    if hooks is None:
        from studies.compare import inputs as hooks
    aware = FakeScenarioAware() if scenario_aware is None else scenario_aware
    loaders = {"_load_policy_rule": policy, "_load_scenario_aware": lambda path: aware}
    for name, value in loaders.items():
        if monkeypatch is None:
            setattr(hooks, name, value)
        else:
            monkeypatch.setattr(hooks, name, value)
