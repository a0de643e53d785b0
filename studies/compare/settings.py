"""Settings of the comparison study (``studies/compare.toml``): :class:`CompareSettings`,
:func:`load_settings`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING

from capture.config import PRESETS, is_reduced_preset
from capture.settings import apply_quick as apply_quick_overlay
from capture.settings import check_settings, load_settings_file, setting
from capture.validation import MAX_RUNS
from studies.compare.jsontypes import JsonObject, as_object, as_str
from studies.compare.records import (
    CONTROL_KEYS,
    POLICY_ACTIONS,
    RULE_KEYS,
    SECOND_POLICY,
    ReportInputError,
)
from studies.outputs import JSONValue
from studies.runner import HasRunner, runner_setting

if TYPE_CHECKING:
    from reliability.rules import Rule

__all__ = [
    "CompareSettings",
    "RulesFile",
    "apply_quick",
    "load_rules_file",
    "load_settings",
    "settings_rule",
]

_DEFAULT_CONFIG = Path(__file__).resolve().parent.parent / "compare.toml"
_SEED = 2**63 - 1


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

    preset: str = setting("full", toml="model.preset", kind="", choices=PRESETS)
    model_config: str | None = setting(None, toml="model.config", kind="", relative=True)
    seed: int = setting(100, toml="study.seed", minimum=0, maximum=_SEED)
    scenario_n: int = setting(
        100, toml="study.scenario_n", unit="runs", minimum=1, maximum=MAX_RUNS
    )
    doe_n: int = setting(100, toml="study.doe_n", unit="runs", minimum=2, maximum=MAX_RUNS)
    distance_bins: int = setting(3, toml="study.distance_bins", minimum=1, maximum=100)
    omega_bins: int = setting(2, toml="study.omega_bins", minimum=1, maximum=100)
    n_bootstrap: int = setting(2000, toml="study.n_bootstrap", minimum=0, maximum=MAX_RUNS)
    baseline_config: str | None = setting(None, toml="baseline.config", kind="", relative=True)
    baseline_overrides: dict[str, JSONValue] = setting(  # noqa: RUF009  (a dataclass field)
        toml="baseline.overrides", kind="", default_factory=dict
    )
    policy_config: str | None = setting(None, toml="policy.config", kind="", relative=True)
    policy_total_steps: int | None = setting(
        1_500_000,
        toml="policy.total_steps",
        unit="steps",
        minimum=1,
        maximum=10**10,
        optional=True,
    )
    policy_n_envs: int | None = setting(
        None, toml="policy.n_envs", kind="int", minimum=1, maximum=10**10
    )
    policy_checkpoint_interval: int | None = setting(
        None,
        toml="policy.checkpoint_interval",
        kind="int",
        unit="steps",
        minimum=1,
        maximum=10**10,
    )
    policy_seeds: int = setting(1, toml="policy.seeds", minimum=1, maximum=100)
    select_n_eval: int = setting(
        50, toml="policy.select_n_eval", unit="runs", minimum=1, maximum=MAX_RUNS
    )
    select_n_confirm: int = setting(
        100, toml="policy.select_n_confirm", unit="runs", minimum=1, maximum=MAX_RUNS
    )
    select_seed: int = setting(10, toml="policy.select_seed", minimum=0, maximum=_SEED)
    policy_actions: str = setting(
        "deterministic", toml="policy.actions", kind="", choices=POLICY_ACTIONS
    )
    sensitivity: bool = setting(True, toml="sensitivity.enabled", kind="")
    sensitivity_method: str = setting(
        "morris", toml="sensitivity.method", kind="", choices=("morris", "sobol")
    )
    sensitivity_n_base: int = setting(4, toml="sensitivity.n_base", minimum=2, maximum=MAX_RUNS)
    sensitivity_num_levels: int = setting(4, toml="sensitivity.num_levels", minimum=2, maximum=1000)
    sensitivity_seed: int = setting(200, toml="sensitivity.seed", minimum=0, maximum=_SEED)
    render: bool = setting(True, toml="render.enabled", kind="")
    render_frames: int = setting(6, toml="render.n_frames", minimum=1, maximum=10_000)
    render_width: int = setting(480, toml="render.width", unit="px", minimum=16, maximum=8192)
    render_height: int = setting(360, toml="render.height", unit="px", minimum=16, maximum=8192)
    render_backend: str = setting(
        "auto", toml="render.backend", kind="", choices=("auto", "mujoco", "matplotlib")
    )
    backend: str = runner_setting("backend")
    workers: int = runner_setting("workers")
    scheduler: str | None = runner_setting("scheduler")
    scheduler_timeout_s: float = runner_setting("scheduler_timeout_s")
    rules: tuple[JsonObject, ...] = setting((), toml="rules", kind="")
    reduced: bool = False
    quick_applied: bool = False
    quick: dict[str, object] = field(default_factory=dict, repr=False)
    source: str | None = None

    def __post_init__(self) -> None:
        check_settings(self)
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
        object.__setattr__(
            self, "baseline_overrides", _check_baseline_overrides(self.baseline_overrides)
        )
        if is_reduced_preset(self.preset) and not self.reduced:
            object.__setattr__(self, "reduced", True)
        object.__setattr__(self, "rules", _checked_rules(self.rules))

    def to_dict(self) -> dict[str, object]:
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


def _checked_rules(entries: object) -> tuple[JsonObject, ...]:
    """The ``[[rules]]`` entries checked (key, kind, label, parameters) and normalised; a
    one-line :class:`ReportInputError` naming the entry and the field otherwise."""
    from reliability.rules import rule_kind

    if not isinstance(entries, list | tuple):
        raise ReportInputError(f"rules = {entries!r} must be a list of [[rules]] tables")
    out: list[JsonObject] = []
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


def _baseline_fields() -> set[str]:
    from studies.baseline import BaselineSettings

    return {f.name for f in fields(BaselineSettings)} - {"quick", "reduced"}


def _check_baseline_overrides(table: object) -> dict[str, JSONValue]:
    """``[baseline] overrides``: BaselineSettings fields (TOML arrays as tuples)."""
    where = "[baseline] overrides"
    if not isinstance(table, Mapping):
        raise ReportInputError(f"{where} = {table!r}: expected a table of baseline settings")
    allowed = _baseline_fields()
    for key in table:
        if key not in allowed:
            raise ReportInputError(
                f"{where}: unknown baseline setting {key!r}; allowed: {', '.join(sorted(allowed))}"
            )
    return {k: tuple(v) if isinstance(v, list) else v for k, v in table.items()}


def load_settings(path: str | Path | None = None, *, quick: bool = False) -> CompareSettings:
    """Read a compare TOML file (default ``studies/compare.toml``) with the one settings
    loader (:func:`capture.settings.load_settings_file`).

    Relative paths in it are resolved against the file's folder.  ``quick`` applies its
    ``[quick]`` section (same schema; ``[quick.baseline.overrides]`` merges over
    ``[baseline.overrides]``, which apply over the baseline file's own ``[quick]``) and marks
    the settings REDUCED.  The older ``[quick.baseline]`` table of baseline settings is read
    as ``[quick.baseline.overrides]``.

    :raises InputError: on an unreadable file, malformed TOML, an unknown section or key, a
        bad value (naming the file, its ``[section] key``, the value and the allowed range).
    """
    path = _DEFAULT_CONFIG if path is None else Path(path)
    return load_settings_file(
        CompareSettings, path, quick=quick, prepare=_prepare, source=str(path.resolve())
    )


@dataclass(frozen=True)
class RulesFile:
    """A TOML file of ``[[rules]]`` tables only (``tethernet flights --rules``): closing rules
    as a compare settings file declares them (key, kind, label, parameters), checked the same
    way (:func:`load_rules_file`)."""

    rules: tuple[JsonObject, ...] = setting((), toml="rules", kind="")

    def __post_init__(self) -> None:
        check_settings(self)
        object.__setattr__(self, "rules", _checked_rules(self.rules))


def load_rules_file(path: str | Path) -> RulesFile:
    """The ``[[rules]]`` tables of ``path`` (a relative ``parameters.path`` is the file's
    folder's), with the one settings loader.

    :raises InputError: one line naming the file, the entry and the field.
    """
    return load_settings_file(RulesFile, Path(path), prepare=_prepare)


def settings_rule(entry: JsonObject) -> Rule:
    """The :class:`~reliability.rules.Rule` of one checked ``[[rules]]`` entry of the settings
    (:attr:`CompareSettings.rules`), built by its registered kind.

    :raises ReportInputError: when its kind cannot build it (e.g. a file it names is bad).
    """
    from reliability.rules import make_rule

    key = as_str(entry["key"], "[[rules]] key")
    label = entry.get("label")
    try:
        return make_rule(
            as_str(entry["kind"], f"[[rules]] {key} kind"),
            as_object(entry["parameters"], f"[[rules]] {key} parameters"),
            key=key,
            label=None if label is None else as_str(label, f"[[rules]] {key} label"),
        )
    except (OSError, ValueError) as err:
        raise ReportInputError(f"[[rules]] {key}: {err}") from None


def _prepare(data: dict[str, object], path: Path) -> dict[str, object]:
    """The parsed file with the paths of ``[[rules]]`` and ``[[quick.rules]]`` resolved and an
    older ``[quick.baseline]`` (baseline settings) moved to ``[quick.baseline.overrides]``."""
    if "rules" in data:
        data["rules"] = _rules_table(data["rules"], path)
    quick = data.get("quick")
    if isinstance(quick, Mapping) and "rules" in quick:  # [[quick.rules]] replaces [[rules]]
        quick = data["quick"] = {**quick, "rules": _rules_table(quick["rules"], path)}
    if isinstance(quick, Mapping) and isinstance(quick.get("baseline"), Mapping):
        table = quick["baseline"]
        if set(table) - {"config", "overrides"}:
            data["quick"] = {**quick, "baseline": {"overrides": dict(table)}}
    return data


def _rules_table(entries: object, path: Path) -> list[object]:
    """The ``[[rules]]`` tables of ``path`` with a relative ``parameters.path`` resolved
    against the file's folder (checked by :class:`CompareSettings`)."""
    if not isinstance(entries, list):
        raise ReportInputError(f"{path}: rules must be [[rules]] tables, got {entries!r}")
    out: list[object] = []
    for entry in entries:
        params = entry.get("parameters") if isinstance(entry, Mapping) else None
        if isinstance(params, Mapping) and isinstance(params.get("path"), str):
            p = Path(params["path"])
            params = {**params, "path": str(p if p.is_absolute() else (path.parent / p).resolve())}
            entry = {**entry, "parameters": params}
        out.append(entry)
    return out


def apply_quick(settings: CompareSettings) -> CompareSettings:
    """``settings`` with its ``[quick]`` section applied and marked REDUCED (the one overlay,
    :func:`capture.settings.apply_quick`)."""
    return apply_quick_overlay(settings, where=settings.source)
