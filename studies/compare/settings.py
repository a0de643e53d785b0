"""Settings of the comparison study (``studies/compare.toml``): :class:`CompareSettings`,
:func:`load_settings`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from capture.config import PRESETS, is_reduced_preset
from capture.settings import apply_quick as apply_quick_table
from capture.settings import load_toml
from capture.validation import MAX_RUNS, check_int
from studies.compare.records import (
    CONTROL_KEYS,
    POLICY_ACTIONS,
    RULE_KEYS,
    SECOND_POLICY,
    ReportInputError,
)
from studies.runner import RUNNER_KEYS, HasRunner, field_label, runner_section

__all__ = ["CompareSettings", "apply_quick", "load_settings"]

_DEFAULT_CONFIG = Path(__file__).resolve().parent.parent / "compare.toml"


@dataclass(frozen=True)
class CompareSettings(HasRunner):
    """Settings of the comparison study; ``studies/compare.toml`` documents every key.

    :param preset: capture preset of every run (``"full"`` or ``"small"``; small = REDUCED).
    :param model_config: capture TOML applied over the preset (None: none).
    :param seed: study seed of the comparison runs (common random numbers).
    :param scenario_n: runs per rule on the baseline's own scenario.
    :param doe_n: runs per rule over the seed Table 4 DoE.
    :param distance_bins: DoE region bins of target distance (25-35 m).
    :param omega_bins: DoE region bins of ``|angular velocity|`` (0 - sqrt(2) pi/18 rad/s).
    :param n_bootstrap: bootstrap resamples of the CQI and paired intervals.
    :param baseline_config: ``tethernet baseline`` TOML used when no baseline is given.
    :param baseline_overrides: BaselineSettings fields set over that file.
    :param policy_config: policy training TOML used when no policy is given.
    :param policy_total_steps: PPO environment steps (None: the policy config's).
    :param policy_n_envs: parallel environments (None: the policy config's).
    :param policy_checkpoint_interval: steps between checkpoints (None: the policy config's).
    :param policy_seeds: independent training seeds of the produced policy
        (:func:`policy.seeds.train_seeds`, in ``OUT/policy/seed_<s>``); the report shows each
        seed's confirmed result and evaluates the best one.
    :param select_n_eval: runs per checkpoint in checkpoint selection.
    :param select_n_confirm: fresh runs confirming the selected checkpoint.
    :param select_seed: seed of the selection runs.
    :param policy_actions: how the policy acts when evaluated: ``"deterministic"`` (most
        probable action), ``"stochastic"`` (sampled, seeded by the run) or ``"median"``
        (close at the median of the sampled policy's close time in the run; see
        :mod:`policy.rule`).
    :param sensitivity: run a SALib sensitivity study of the policy.
    :param sensitivity_method: ``"morris"`` or ``"sobol"``.
    :param sensitivity_n_base: Morris trajectories / Sobol base samples.
    :param sensitivity_num_levels: Morris grid levels.
    :param sensitivity_seed: seed of the sensitivity design and runs.
    :param render: render a frame strip of one capture.
    :param render_frames: frames in the strip.
    :param render_width: px per frame; ``render_height`` likewise.
    :param render_backend: :mod:`capture.render` backend.
    :param backend: runner backend (serial | batch | loky | dask).
    :param workers: runner workers.
    :param scheduler: Dask scheduler address (backend dask; None: a local cluster).
    :param scheduler_timeout_s: how long to try to reach it (s).
    :param rules: more closing rules to compare, from the file's ``[[rules]]`` tables: each
        ``{"key": ..., "kind": ..., "label": ... (optional), "parameters": {...}}``, a kind
        of :func:`reliability.rules.rule_kinds` with its parameters; each is run on the same
        runs of both sections and compared with the fixed close time and the policy.
    :param reduced: REDUCED settings (``--quick`` or a small preset); every output says so.
    :param quick_applied: the ``[quick]`` section was applied (the baseline then starts from
        its own ``[quick]`` settings).
    :param quick: the ``[quick]`` section (applied by :func:`load_settings` with ``quick``).
    :param source: the TOML file these settings came from (None: built in Python).
    """

    preset: str = "full"
    model_config: str | None = None
    seed: int = 100
    scenario_n: int = 100
    doe_n: int = 100
    distance_bins: int = 3
    omega_bins: int = 2
    n_bootstrap: int = 2000
    baseline_config: str | None = None
    baseline_overrides: dict[str, Any] = field(default_factory=dict)
    policy_config: str | None = None
    policy_total_steps: int | None = 1_500_000
    policy_n_envs: int | None = None
    policy_checkpoint_interval: int | None = None
    policy_seeds: int = 1
    select_n_eval: int = 50
    select_n_confirm: int = 100
    select_seed: int = 10
    policy_actions: str = "deterministic"
    sensitivity: bool = True
    sensitivity_method: str = "morris"
    sensitivity_n_base: int = 4
    sensitivity_num_levels: int = 4
    sensitivity_seed: int = 200
    render: bool = True
    render_frames: int = 6
    render_width: int = 480
    render_height: int = 360
    render_backend: str = "auto"
    backend: str = "batch"
    workers: int = 2
    scheduler: str | None = None
    scheduler_timeout_s: float = 10.0
    rules: tuple[dict[str, Any], ...] = ()
    reduced: bool = False
    quick_applied: bool = False
    quick: dict[str, Any] = field(default_factory=dict, repr=False)
    source: str | None = None

    def __post_init__(self) -> None:
        for name, lo in (
            ("seed", 0),
            ("scenario_n", 1),
            ("doe_n", 2),
            ("distance_bins", 1),
            ("omega_bins", 1),
            ("n_bootstrap", 0),
            ("policy_seeds", 1),
            ("select_n_eval", 1),
            ("select_n_confirm", 1),
            ("select_seed", 0),
            ("sensitivity_n_base", 2),
            ("sensitivity_num_levels", 2),
            ("sensitivity_seed", 0),
            ("render_frames", 1),
            ("render_width", 16),
            ("render_height", 16),
        ):
            check_int(_name(name), getattr(self, name), minimum=lo, maximum=_MAXIMA.get(name))
        for name in ("policy_total_steps", "policy_n_envs", "policy_checkpoint_interval"):
            if getattr(self, name) is not None:
                check_int(_name(name), getattr(self, name), minimum=1, maximum=10**10)
        self.runner  # noqa: B018  (validates the [runner] fields)
        if self.preset not in PRESETS:
            raise ReportInputError(
                f"preset = {self.preset!r} must be one of {', '.join(map(repr, PRESETS))}"
            )
        if self.policy_actions not in POLICY_ACTIONS:
            raise ReportInputError(
                f"policy.actions = {self.policy_actions!r} must be 'deterministic', "
                "'stochastic' or 'median'"
            )
        if self.render_backend not in ("auto", "mujoco", "matplotlib"):
            raise ReportInputError(
                f"render backend = {self.render_backend!r} must be auto, mujoco or matplotlib"
            )
        if self.sensitivity_method not in ("morris", "sobol"):
            raise ReportInputError(
                f"sensitivity method = {self.sensitivity_method!r} must be 'morris' or 'sobol'"
            )
        if not isinstance(self.baseline_overrides, Mapping):
            raise ReportInputError(
                f"baseline overrides must be a table, got {self.baseline_overrides!r}"
            )
        if is_reduced_preset(self.preset) and not self.reduced:
            object.__setattr__(self, "reduced", True)
        object.__setattr__(self, "rules", _checked_rules(self.rules))

    def to_dict(self) -> dict[str, Any]:
        """Plain, JSON-serialisable dict of the effective settings (``quick`` left out, and
        ``rules`` when there are none, as before they existed)."""
        out = dataclasses.asdict(self)
        out.pop("quick")
        if not out["rules"]:
            out.pop("rules")
        else:
            out["rules"] = [dict(r) for r in self.rules]
        return out


#: Keys the report gives its own rules (a ``[[rules]]`` key may not take one), and prefixes.
_RESERVED_KEYS = (*RULE_KEYS, *CONTROL_KEYS, SECOND_POLICY)
_RESERVED_PREFIXES = ("policy_", f"{SECOND_POLICY}_")


def _checked_rules(entries: Any) -> tuple[dict[str, Any], ...]:
    """The ``[[rules]]`` entries checked (key, kind, label, parameters) and normalised; a
    one-line :class:`ReportInputError` naming the entry and the field otherwise."""
    from reliability.rules import rule_kind

    if not isinstance(entries, list | tuple):
        raise ReportInputError(f"rules = {entries!r} must be a list of [[rules]] tables")
    out: list[dict[str, Any]] = []
    for i, entry in enumerate(entries):
        where = f"[[rules]] #{i + 1}"
        if not isinstance(entry, Mapping):
            raise ReportInputError(f"{where} = {entry!r} must be a table")
        unknown = sorted(set(entry) - {"key", "kind", "label", "parameters"})
        if unknown:
            raise ReportInputError(
                f"{where}: unknown field(s) {', '.join(unknown)}; allowed: key, kind, label, "
                "parameters"
            )
        key, kind, label = entry.get("key"), entry.get("kind"), entry.get("label")
        if not isinstance(key, str) or not key.isidentifier():
            raise ReportInputError(f"{where}: key = {key!r} must be a name (letters, _, digits)")
        if key in _RESERVED_KEYS or key.startswith(_RESERVED_PREFIXES):
            raise ReportInputError(
                f"{where}: key = {key!r} is the report's own; choose another (not "
                f"{', '.join(_RESERVED_KEYS)}, nor policy_* / second_policy_*)"
            )
        if key in {r["key"] for r in out}:
            raise ReportInputError(f"{where}: key = {key!r} is given twice")
        if label is not None and (not isinstance(label, str) or not label.strip()):
            raise ReportInputError(f"{where}: label = {label!r} must be a non-empty text")
        params = entry.get("parameters", {})
        if not isinstance(params, Mapping):
            raise ReportInputError(f"{where}: parameters = {params!r} must be a table")
        try:
            checked = rule_kind(str(kind)).check(dict(params))
        except ValueError as err:
            raise ReportInputError(f"{where} ({key}): {err}") from None
        out.append(
            {"key": key, "kind": kind, **({"label": label} if label else {}), "parameters": checked}
        )
    return tuple(out)


#: Upper bounds of the counts (run budgets: MAX_RUNS).
_MAXIMA: dict[str, int] = {
    "seed": 2**63 - 1,
    "scenario_n": MAX_RUNS,
    "doe_n": MAX_RUNS,
    "distance_bins": 100,
    "omega_bins": 100,
    "n_bootstrap": MAX_RUNS,
    "policy_seeds": 100,
    "select_n_eval": MAX_RUNS,
    "select_n_confirm": MAX_RUNS,
    "select_seed": 2**63 - 1,
    "sensitivity_n_base": MAX_RUNS,
    "sensitivity_num_levels": 1000,
    "sensitivity_seed": 2**63 - 1,
    "render_frames": 10_000,
    "render_width": 8192,
    "render_height": 8192,
}


def _name(field_name: str) -> str:
    return field_label(_KEYS, field_name)


#: TOML (section, key) -> CompareSettings field.
_KEYS: dict[tuple[str, str], str] = {
    ("model", "preset"): "preset",
    ("model", "config"): "model_config",
    ("study", "seed"): "seed",
    ("study", "scenario_n"): "scenario_n",
    ("study", "doe_n"): "doe_n",
    ("study", "distance_bins"): "distance_bins",
    ("study", "omega_bins"): "omega_bins",
    ("study", "n_bootstrap"): "n_bootstrap",
    ("baseline", "config"): "baseline_config",
    ("baseline", "overrides"): "baseline_overrides",
    ("policy", "config"): "policy_config",
    ("policy", "total_steps"): "policy_total_steps",
    ("policy", "n_envs"): "policy_n_envs",
    ("policy", "checkpoint_interval"): "policy_checkpoint_interval",
    ("policy", "seeds"): "policy_seeds",
    ("policy", "select_n_eval"): "select_n_eval",
    ("policy", "select_n_confirm"): "select_n_confirm",
    ("policy", "select_seed"): "select_seed",
    ("policy", "actions"): "policy_actions",
    ("sensitivity", "enabled"): "sensitivity",
    ("sensitivity", "method"): "sensitivity_method",
    ("sensitivity", "n_base"): "sensitivity_n_base",
    ("sensitivity", "num_levels"): "sensitivity_num_levels",
    ("sensitivity", "seed"): "sensitivity_seed",
    ("render", "enabled"): "render",
    ("render", "n_frames"): "render_frames",
    ("render", "width"): "render_width",
    ("render", "height"): "render_height",
    ("render", "backend"): "render_backend",
    **{("runner", key): key for key in RUNNER_KEYS},
}
_PATH_FIELDS = ("model_config", "baseline_config", "policy_config")


def _baseline_fields() -> set[str]:
    from studies.baseline import BaselineSettings

    return {f.name for f in fields(BaselineSettings)} - {"quick", "reduced"}


def _check_baseline_overrides(where: str, table: Mapping[str, Any]) -> dict[str, Any]:
    allowed = _baseline_fields()
    for key in table:
        if key not in allowed:
            raise ReportInputError(
                f"{where}: unknown baseline setting {key!r}; allowed: {', '.join(sorted(allowed))}"
            )
    return {k: tuple(v) if isinstance(v, list) else v for k, v in table.items()}


def load_settings(path: str | Path | None = None, *, quick: bool = False) -> CompareSettings:
    """Read a compare TOML file (default ``studies/compare.toml``).

    Relative paths in it are resolved against the file's folder.  ``quick`` applies its
    ``[quick]`` section (flat CompareSettings field names, plus ``[quick.baseline]`` overrides
    of the baseline settings over the baseline file's own ``[quick]`` section) and marks the
    settings REDUCED.

    :raises ReportInputError: on an unreadable file, malformed TOML, an unknown section or key.
    """
    path = _DEFAULT_CONFIG if path is None else Path(path)
    data = load_toml(path)
    if quick and "quick" not in data:
        apply_quick_table(data, quick=True, path=path)  # refuses: no [quick] section
    if isinstance(data.get("runner"), Mapping):
        runner_section(data["runner"], where=f"{path} [runner]")
    names = {f.name for f in fields(CompareSettings)} - {
        "quick",
        "source",
        "reduced",
        "quick_applied",
        "rules",
    }
    sections = {s for s, _ in _KEYS} | {"quick"}
    values: dict[str, Any] = {"source": str(path.resolve())}
    if "rules" in data:
        values["rules"] = _rules_table(data.pop("rules"), path)
    for section, table in data.items():
        if section not in sections or not isinstance(table, dict):
            raise ReportInputError(
                f"{path}: unknown section [{section}]; allowed: {', '.join(sorted(sections))}"
            )
        if section == "quick":
            quick_table = dict(table)
            for key, value in quick_table.items():
                if key == "baseline":
                    quick_table[key] = _check_baseline_overrides(f"{path} [quick.baseline]", value)
                elif key not in names:
                    raise ReportInputError(f"{path}: unknown key {key!r} in [quick]")
            values["quick"] = quick_table
            continue
        for key, value in table.items():
            if (section, key) not in _KEYS:
                allowed = ", ".join(k for s, k in _KEYS if s == section)
                raise ReportInputError(
                    f"{path}: unknown key {key!r} in [{section}]; allowed: {allowed}"
                )
            name = _KEYS[(section, key)]
            if name == "baseline_overrides":
                value = _check_baseline_overrides(f"{path} [baseline.overrides]", value)
            values[name] = value
    for name in _PATH_FIELDS:
        if values.get(name):
            p = Path(values[name])
            values[name] = str(p if p.is_absolute() else (path.parent / p).resolve())
    settings = CompareSettings(**values)
    return apply_quick(settings) if quick else settings


def _rules_table(entries: Any, path: Path) -> list[Any]:
    """The ``[[rules]]`` tables of ``path`` with a relative ``parameters.path`` resolved
    against the file's folder (checked by :class:`CompareSettings`)."""
    if not isinstance(entries, list):
        raise ReportInputError(f"{path}: rules must be [[rules]] tables, got {entries!r}")
    out: list[Any] = []
    for entry in entries:
        params = entry.get("parameters") if isinstance(entry, Mapping) else None
        if isinstance(params, Mapping) and isinstance(params.get("path"), str):
            p = Path(params["path"])
            params = {**params, "path": str(p if p.is_absolute() else (path.parent / p).resolve())}
            entry = {**entry, "parameters": params}
        out.append(entry)
    return out


def apply_quick(settings: CompareSettings) -> CompareSettings:
    """``settings`` with its ``[quick]`` section applied and marked REDUCED."""
    over = dict(settings.quick)
    quick_baseline = over.pop("baseline", {})
    out = replace(settings, **over, reduced=True, quick_applied=True)
    return replace(out, baseline_overrides={**out.baseline_overrides, **quick_baseline})
