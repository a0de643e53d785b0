"""Every input of the comparison checked before any long work: output folder, policy, baseline
report, budgets, store.  Each problem is one :class:`ReportInputError`.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Mapping
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, SupportsFloat

from capture.records import ClosingRule
from capture.validation import InputError
from studies.compare.jsontypes import JsonObject
from studies.compare.plan import BaselineReport, Plan
from studies.compare.provenance import config_difference, describe_config
from studies.compare.records import STUDY_DOE, STUDY_SCENARIO, ReportInputError
from studies.compare.settings import CompareSettings
from studies.outputs import JSONValue, check_output_dir, claim_output_dir, json_ready
from studies.runner import RUNNER_KEYS

if TYPE_CHECKING:
    from capture.config import CaptureConfig
    from capture.scenario import DoESampler, Scenario
    from policy.config import PolicyConfig
    from policy.seeds import SeedSummary
    from reliability.runners import Simulator
    from reliability.store import ResultStore
    from studies.baseline import BaselineSettings
    from surrogates.scenario_aware import ScenarioAwareCloseTime

__all__ = ["claim_output", "find_policy_model", "prepare"]


def claim_output(plan: Plan) -> None:
    """Claim the report folder :func:`prepare` checked (:func:`capture.outputs.claim_output_dir`:
    with ``--force``, the files a previous tethernet output listed are removed now)."""
    if plan.output is not None:
        try:
            claim_output_dir(plan.output)
        except InputError as err:
            raise ReportInputError(str(err)) from err


def _capture_config(settings: CompareSettings) -> CaptureConfig:
    from capture.config import CaptureConfig, preset

    base = preset(settings.preset)
    if settings.model_config is None:
        return base
    return CaptureConfig.from_toml(settings.model_config, base)


def _without_runner(settings: JsonObject) -> dict[str, JSONValue]:
    return {k: v for k, v in settings.items() if k not in RUNNER_KEYS}


def _load_policy_rule(path: Path, actions: str = "deterministic") -> ClosingRule:
    """:func:`policy.load_rule` (the hook tests replace with a fake)."""
    try:
        from policy import load_rule
    except ImportError as err:
        raise ReportInputError(
            f"cannot load policy {path}: this tethernet has no policy.load_rule ({err})"
        ) from err
    try:
        return load_rule(path, actions)
    except (OSError, ValueError) as err:
        raise ReportInputError(f"cannot load policy {path}: {err}") from err


def _load_scenario_aware(path: Path) -> ScenarioAwareCloseTime:
    """:meth:`surrogates.scenario_aware.ScenarioAwareCloseTime.load` (tests replace it)."""
    try:
        from surrogates.scenario_aware import ScenarioAwareCloseTime
    except ImportError as err:
        raise ReportInputError(
            f"{path} holds a scenario-aware baseline, but this tethernet cannot load it (no "
            f"surrogates.scenario_aware.ScenarioAwareCloseTime: {err})"
        ) from err
    return ScenarioAwareCloseTime.load(path)


def find_policy_model(path: Path) -> Path:
    """The model file a policy path stands for (the layout of :func:`policy.train`): the file
    itself (a ``.safetensors``, or a legacy ``.zip``: refused when loaded), or in a run
    directory ``best_model``, else its latest checkpoint ``checkpoints/step_*``.

    :raises ReportInputError: if there is no model there.
    """
    if not path.exists():
        raise ReportInputError(f"policy {path} does not exist")
    if path.is_file():
        if path.suffix not in (".safetensors", ".zip"):
            raise ReportInputError(
                f"policy {path} is not a model file (.safetensors) or a training run directory"
            )
        return path
    for best in (path / "best_model.safetensors", path / "best_model.zip"):
        if best.is_file():
            return best
    found = {p.stem: p for p in (path / "checkpoints").glob("step_*.zip")}
    found.update({p.stem: p for p in (path / "checkpoints").glob("step_*.safetensors")})
    if not found:
        raise ReportInputError(
            f"policy directory {path} has no model: no best_model.safetensors and no "
            "checkpoints/step_*.safetensors (train one with `tethernet train`, or pass the run "
            "directory that has them)"
        )
    return found[max(found)]


def _check_policy_rule(rule: ClosingRule, config: CaptureConfig, where: Path) -> None:
    if not callable(rule) and not callable(getattr(rule, "new_episode", None)):
        raise ReportInputError(f"policy {where} did not load as a closing rule: {rule!r}")
    rid = getattr(rule, "rule_id", None)
    if not isinstance(rid, str) or not rid.strip():
        raise ReportInputError(f"policy {where} has no rule_id to key its stored runs by")
    trained_on = getattr(rule, "capture_config", None)
    if trained_on is None:
        raise ReportInputError(
            f"policy {where} does not say which capture model it was trained on "
            "(no capture_config); cannot check it matches the report's"
        )
    if trained_on != config:
        raise ReportInputError(
            f"policy {where} was trained on {describe_config(trained_on)}, but the report "
            f"evaluates every rule on {describe_config(config)} "
            f"({config_difference(trained_on, config)}); the policy and the baseline must use "
            "the same capture model: pass --quick / --config to match, or another --policy"
        )


def _baseline_settings(settings: CompareSettings) -> BaselineSettings:
    from studies.baseline import load_settings as load_baseline

    path = None if settings.baseline_config is None else Path(settings.baseline_config)
    try:
        bs = load_baseline(path, quick=settings.quick_applied)
    except ValueError as err:
        raise ReportInputError(str(err)) from err
    over: dict[str, Any] = dict(settings.baseline_overrides)  # any BaselineSettings fields
    # the report's capture model and runner, whatever the baseline file says
    over.update({k: getattr(settings, k) for k in ("preset", "model_config", *RUNNER_KEYS)})
    if settings.reduced:
        over["reduced"] = True
    try:
        return replace(bs, **over)
    except (TypeError, ValueError) as err:
        raise ReportInputError(f"baseline settings: {err}") from err


def _number(x: object) -> float:
    if isinstance(x, SupportsFloat | str):
        return float(x)
    raise TypeError(f"{x!r} is not a number")


def _numbers(x: object) -> list[float]:
    if isinstance(x, str) or not isinstance(x, list | tuple):
        raise TypeError(f"{x!r} is not a list of numbers")
    return [_number(v) for v in x]


def _scenario_of(d: Mapping[str, object]) -> Scenario:
    from capture.scenario import Scenario

    o = _numbers(d["orientation_rad"])
    w = _numbers(d["angular_velocity_rad_s"])
    if len(o) != 3 or len(w) != 3:
        raise ValueError("orientation_rad and angular_velocity_rad_s need 3 components each")
    return Scenario(
        distance_m=_number(d["distance_m"]),
        orientation_rad=(o[0], o[1], o[2]),
        angular_velocity_rad_s=(w[0], w[1], w[2]),
    )


def _read_baseline_summary(baseline_dir: Path) -> BaselineReport:
    path = baseline_dir / "summary.json"
    if not baseline_dir.is_dir():
        raise ReportInputError(f"baseline report {baseline_dir} is not a directory")
    try:
        summary = json.loads(path.read_text(encoding="utf-8"))
    except OSError as err:
        raise ReportInputError(
            f"baseline report {baseline_dir} has no readable summary.json ({err.strerror}); "
            "give a directory written by `tethernet baseline`"
        ) from err
    except json.JSONDecodeError as err:
        raise ReportInputError(f"baseline report {path} is not valid JSON: {err}") from err
    if not isinstance(summary, dict) or not isinstance(summary.get("settings"), dict):
        raise ReportInputError(f"baseline report {path} has no settings section")
    t = summary.get("best_close_time_s")
    if isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t):
        raise ReportInputError(f"baseline report {path} has no best_close_time_s")
    return BaselineReport(
        best_close_time_s=float(t),
        reduced=bool(summary.get("reduced")),
        runs=summary.get("runs"),
        settings=summary["settings"],
    )


def _check_baseline_summary(
    summary: BaselineReport,
    baseline_dir: Path,
    config: CaptureConfig,
    scenario: Scenario,
    settings: CompareSettings,
) -> None:
    from capture.config import CaptureConfig, preset

    bs = summary.settings
    where = f"baseline report {baseline_dir}"
    try:
        base = preset(str(bs.get("preset", "full")))
        model_config = bs.get("model_config")
        if model_config:
            mc = Path(str(model_config))
            if not mc.is_absolute() and not mc.exists():
                mc = baseline_dir / mc
            their = CaptureConfig.from_toml(mc, base)
        else:
            their = base
    except (OSError, ValueError) as err:
        raise ReportInputError(f"{where}: cannot rebuild its capture model: {err}") from err
    if their != config:
        raise ReportInputError(
            f"{where} was optimised on {describe_config(their)}, but the report evaluates every "
            f"rule on {describe_config(config)} ({config_difference(their, config)}); use a "
            "baseline of the same capture model (pass --quick / --config to match)"
        )
    try:
        theirs = _scenario_of(bs)
    except (KeyError, TypeError, ValueError) as err:
        raise ReportInputError(f"{where}: no valid scenario in its settings ({err})") from err
    if theirs != scenario:
        raise ReportInputError(
            f"{where} optimised the close time for another scenario definition "
            f"({theirs.to_dict()}) than the report's ({scenario.to_dict()}, from "
            f"{settings.baseline_config or 'studies/baseline.toml'}); use a baseline of that "
            "scenario"
        )
    if summary.reduced and not settings.reduced:
        raise ReportInputError(
            f"{where} is REDUCED (--quick) but this report uses full settings; pass --quick "
            "or a full baseline report"
        )
    deadline = config.closing.close_deadline_s
    t = summary.best_close_time_s
    if not 0.0 <= t <= deadline:
        raise ReportInputError(f"{where}: best_close_time_s = {t} is outside [0, {deadline:g}] s")


def _policy_config(settings: CompareSettings) -> PolicyConfig:
    from policy.config import PolicyConfig

    try:
        base = PolicyConfig.from_toml(settings.policy_config)
        train: dict[str, int] = {}
        if settings.policy_total_steps is not None:
            train["total_steps"] = settings.policy_total_steps
        if settings.policy_n_envs is not None:
            train["n_envs"] = settings.policy_n_envs
        if settings.policy_checkpoint_interval is not None:
            train["checkpoint_interval"] = settings.policy_checkpoint_interval
        data: dict[str, object] = {
            "env": {"preset": settings.preset, "capture_config": settings.model_config or ""}
        }
        if train:
            data["train"] = train
        return PolicyConfig.from_dict(data, base)
    except ValueError as err:
        raise ReportInputError(f"policy settings: {err}") from err


def prepare(
    settings: CompareSettings,
    policy_dir: Path | None,
    baseline_dir: Path | None,
    out_dir: Path,
    *,
    force: bool = False,
    second_policy_dir: Path | None = None,
) -> Plan:
    """Validate every input; nothing long runs here (loading a given policy at most).

    ``second_policy_dir``: a second trained
    policy to evaluate beside the first (same checks; a ``--seeds`` folder gives its chosen
    seed).
    """
    try:  # checked now; claimed (--force's removals) once every input has validated
        claimed = check_output_dir(out_dir, "tethernet report", force=force)
    except InputError as err:
        raise ReportInputError(str(err)) from err
    try:
        config = _capture_config(settings)
    except (OSError, ValueError) as err:
        raise ReportInputError(f"capture model: {err}") from err
    bsettings = _baseline_settings(settings)
    try:
        scenario = _scenario_of(
            {
                "distance_m": bsettings.distance_m,
                "orientation_rad": bsettings.orientation_rad,
                "angular_velocity_rad_s": bsettings.angular_velocity_rad_s,
            }
        )
    except ValueError as err:
        raise ReportInputError(f"baseline scenario: {err}") from err

    summary: BaselineReport | None = None
    given = baseline_dir is not None
    bdir = Path(baseline_dir) if baseline_dir is not None else out_dir / "baseline"
    if given:
        summary = _read_baseline_summary(bdir)
        _check_baseline_summary(summary, bdir, config, scenario, settings)
    elif (bdir / "summary.json").is_file():
        # A baseline this study produced before: reuse it only if made with these settings.
        summary = _read_baseline_summary(bdir)
        # The runner does not change the results: only the other settings must agree.
        want = json_ready(_without_runner(bsettings.to_dict()))
        theirs = json_ready(_without_runner(summary.settings))
        if theirs != want:
            diff = sorted(k for k in set(want) | set(theirs) if want.get(k) != theirs.get(k))
            raise ReportInputError(
                f"{bdir} holds a baseline made with other settings (differ in: "
                f"{', '.join(diff[:5])}); remove it, use another --out, or pass it as --baseline"
            )
        _check_baseline_summary(summary, bdir, config, scenario, settings)
    else:
        if bdir.parent.exists() and not (bdir.parent.is_dir() and os.access(bdir.parent, os.W_OK)):
            raise ReportInputError(f"cannot create the baseline report in {bdir}")

    policy_rule: ClosingRule = None
    pconfig = None
    pgiven = policy_dir is not None
    ppath = Path(policy_dir) if policy_dir is not None else out_dir / "policy"
    seeds: SeedSummary | None = None
    chosen: int | None = None
    if pgiven:
        ppath, policy_rule, seeds, chosen = _given_policy(ppath, settings, config)
    else:
        pconfig = _policy_config(settings)
        selected = (ppath / "selection.json").is_file() and any(
            (ppath / f"best_model{suffix}").is_file() for suffix in (".safetensors", ".zip")
        )
        if settings.policy_seeds > 1:
            first = pconfig.train.seed
            want = [ppath / f"seed_{s}" for s in range(first, first + settings.policy_seeds)]
            selected = all((d / "selection.json").is_file() for d in want)
            if selected:
                seeds, chosen = read_seeds(ppath)
                ppath = ppath / f"seed_{chosen}"
        if selected:
            policy_rule = _load_policy_rule(ppath, settings.policy_actions)
            _check_policy_rule(policy_rule, config, ppath)
        else:
            try:
                import policy.train  # noqa: F401 - training needs stable-baselines3 and torch
            except ImportError as err:
                raise ReportInputError(f"cannot train a policy: {err}") from err
    second_path, second_rule = _second_policy(second_policy_dir, settings, config, policy_rule)
    return Plan(
        settings=settings,
        config=config,
        out_dir=out_dir,
        scenario=scenario,
        baseline_settings=bsettings,
        baseline_dir=bdir,
        baseline_given=given,
        baseline_summary=summary,
        policy_path=ppath,
        policy_given=pgiven,
        policy_rule=policy_rule,
        policy_config=pconfig,
        seeds=seeds,
        chosen_seed=chosen,
        second_policy_path=second_path,
        second_policy_rule=second_rule,
        output=claimed,
    )


def _given_policy(
    path: Path, settings: CompareSettings, config: CaptureConfig
) -> tuple[Path, ClosingRule, SeedSummary | None, int | None]:
    """A policy given by path, loaded and checked against the capture model: its path (the
    chosen seed's run for a ``--seeds`` folder), rule, seeds record and chosen seed (None, None
    for a single run)."""
    seeds: SeedSummary | None = None
    chosen: int | None = None
    if _is_multi_seed(path):
        seeds, chosen = read_seeds(path)
        path = path / f"seed_{chosen}"
    model = find_policy_model(path)
    rule = _load_policy_rule(path, settings.policy_actions)
    _check_policy_rule(rule, config, model)
    return path, rule, seeds, chosen


def _second_policy(
    path: Path | None, settings: CompareSettings, config: CaptureConfig, first: ClosingRule
) -> tuple[Path | None, ClosingRule]:
    """The second policy's path and rule (:func:`_given_policy`); it must be another model
    than the first."""
    if path is None:
        return None, None
    path, rule, _, _ = _given_policy(Path(path), settings, config)
    rule_id = getattr(rule, "rule_id", None)
    if first is not None and rule_id == getattr(first, "rule_id", None):
        raise ReportInputError(
            f"--second-policy {path} is the same model as --policy ({rule_id}); give "
            "another trained policy"
        )
    return path, rule


def _is_multi_seed(path: Path) -> bool:
    """A ``tethernet train --seeds K`` folder: ``seed_<s>`` runs and no model of its own."""
    from policy.seeds import seed_dirs

    has_model = any((path / f"best_model{suffix}").is_file() for suffix in (".safetensors", ".zip"))
    return path.is_dir() and not has_model and bool(seed_dirs(path))


def read_seeds(path: Path) -> tuple[SeedSummary, int]:
    """The seeds' confirmed results of a multi-seed folder (each ``seed_<s>/selection.json``)
    as a :class:`policy.seeds.SeedSummary`, and the seed the report evaluates: the best
    confirmed P[success], ties by lower mean CQI, then the lower seed.

    :raises ReportInputError: if a seed has no readable selection with its confirmation runs.
    """
    import math

    from policy.seeds import SeedOutcome, seed_dirs, summarise_seeds
    from reliability import SuccessEstimate

    confirmed: dict[int, SuccessEstimate] = {}
    for seed, run_dir in seed_dirs(path).items():
        sel = run_dir / "selection.json"
        try:
            data = json.loads(sel.read_text(encoding="utf-8"))
            conf = data["confirmation"]
            confirmed[seed] = SuccessEstimate.from_outcomes(
                conf["records"], str(conf["rule_id"]), n_bootstrap=0
            )
        except (OSError, ValueError, KeyError, TypeError) as err:
            raise ReportInputError(
                f"policy seed folder {run_dir} has no readable selection.json with its "
                f"confirmation runs ({type(err).__name__}: {err}); select every seed first "
                f"(`tethernet evaluate {run_dir} --select`)"
            ) from err
    summary = summarise_seeds(confirmed)

    def rank(o: SeedOutcome) -> tuple[float, float, int]:
        cqi = o.mean_cqi if math.isfinite(o.mean_cqi) else math.inf
        return (-o.p_success, cqi, o.seed)

    return summary, min(summary.seeds, key=rank).seed


def open_studies(
    store: ResultStore,
    plan: Plan,
    simulator: Simulator | None,
    scenario_source: Callable[[Scenario | DoESampler], JsonObject],
) -> None:
    """Register (or check) both comparison studies in the store before any run, so a store
    holding another configuration is refused up front."""
    from capture.scenario import DoESampler
    from capture.sim import simulate as capture_simulate
    from reliability.runners import simulator_id

    sim = simulator if simulator is not None else capture_simulate
    for name, source in ((STUDY_SCENARIO, plan.scenario), (STUDY_DOE, DoESampler())):
        try:
            store.open_study(
                config=plan.config,
                uncertainty=plan.config.uncertainty,
                seed=plan.settings.seed,
                scenario_source=scenario_source(source),
                simulator=simulator_id(sim),
                name=name,
            )
        except ValueError as err:
            raise ReportInputError(str(err)) from err
