"""The long phases of the comparison: producing a missing baseline or policy, the sensitivity
study, the frame strip (each cached in the output folder).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Literal, TypedDict

from capture.records import ClosingRule
from studies.compare import inputs
from studies.compare.jsontypes import JsonObject, as_object
from studies.compare.plan import BaselineReport, Plan, StudyRun
from studies.compare.result import PolicyInfo, PolicyTraining, RenderInfo, SensitivityResult
from studies.outputs import JSONValue, dumps, json_ready, write_text

if TYPE_CHECKING:
    from capture.render import Backend
    from reliability.runners import Runner, Simulator
    from studies.compare.settings import CompareSettings

__all__ = ["ProducedPolicy", "find_progress_csv", "read_progress"]


def produce_baseline(run: StudyRun) -> BaselineReport:
    """Run the baseline study into ``plan.baseline_dir`` and read its report back (checked
    as a given one is)."""
    from studies.baseline import run_baseline

    plan = run.plan
    run.say(f"no --baseline given: running the baseline study into {plan.baseline_dir}")
    run_baseline(
        plan.baseline_settings,
        plan.baseline_dir,
        simulator=run.simulator,
        store=run.store,
        verbose=run.progress,
    )
    summary = inputs._read_baseline_summary(plan.baseline_dir)
    inputs._check_baseline_summary(
        summary, plan.baseline_dir, plan.config, plan.scenario, plan.settings
    )
    return summary


@dataclass(frozen=True)
class ProducedPolicy:
    """A policy the study trained and selected.

    :ivar plan: the plan with the policy's path (a multi-seed folder's chosen seed, and the
        seeds' results) filled in.
    :ivar rule: the selected policy, loaded and checked.
    :ivar training: how it was trained and selected.
    :ivar selection: the selection's own description (one seed; its ``selection.json`` is
        shown instead where there is one).
    """

    plan: Plan
    rule: ClosingRule
    training: PolicyTraining
    selection: JSONValue = None


def produce_policy(run: StudyRun) -> ProducedPolicy:
    """Train PPO into ``plan.policy_path`` (resumed where interrupted) and select its best
    checkpoint; ``policy_seeds`` > 1 trains and selects every seed
    (:func:`_produce_seeds`)."""
    import policy as policy_pkg
    import policy.train

    plan = run.plan
    s = plan.settings
    if s.policy_seeds > 1:
        return _produce_seeds(run)
    assert plan.policy_config is not None  # prepare() made it: no policy was given
    run_dir = plan.policy_path
    resume = (run_dir / "state.json").is_file()
    total = plan.policy_config.train.total_steps
    run.say(
        f"no --policy given: training PPO for {total} steps into {run_dir}"
        + (" (resuming)" if resume else "")
    )
    t0 = time.perf_counter()
    res = policy.train.train(
        plan.policy_config, run_dir=run_dir, resume=resume, progress_bar=run.progress
    )
    train_s = time.perf_counter() - t0
    run.say(
        f"selecting the best checkpoint ({s.select_n_eval} runs each, {s.select_n_confirm} "
        "confirmation runs)"
    )
    t0 = time.perf_counter()
    # Selection keeps its runs in run_dir/evaluation.sqlite (policy.select's own store).
    sel = policy_pkg.select_checkpoint(run_dir, **_selection(s, run.runner, run.progress))
    training = PolicyTraining(
        run_dir=str(run_dir),
        train_wall_time_s=train_s,
        select_wall_time_s=time.perf_counter() - t0,
        global_step=getattr(res, "global_step", None),
        checkpoints=tuple(str(c) for c in getattr(res, "checkpoints", ()) or ()),
    )
    to_dict = getattr(sel, "to_dict", None)
    selection = json_ready(to_dict()) if callable(to_dict) else repr(sel)
    rule = inputs._load_policy_rule(run_dir, s.policy_actions)
    inputs._check_policy_rule(rule, plan.config, run_dir)
    return ProducedPolicy(plan, rule, training, selection)


class SelectionArgs(TypedDict):
    """Keyword arguments of :func:`policy.select_checkpoint`."""

    n_eval: int
    n_confirm: int
    eval_seed: int
    confirm_seed: int
    runner: Runner
    actions: str
    progress: bool


def _selection(s: CompareSettings, runner: Runner, progress: bool) -> SelectionArgs:
    """Keyword arguments of :func:`policy.select_checkpoint` from the compare settings."""
    return {
        "n_eval": s.select_n_eval,
        "n_confirm": s.select_n_confirm,
        "eval_seed": s.select_seed,
        "confirm_seed": s.select_seed + 1,
        "runner": runner,
        "actions": s.policy_actions,
        "progress": progress,
    }


def _produce_seeds(run: StudyRun) -> ProducedPolicy:
    """``policy_seeds`` independent PPO seeds in ``OUT/policy/seed_<s>`` (one after another,
    resumed where interrupted), each selected as one run; the best seed is evaluated (the
    plan's ``policy_path``, ``seeds`` and ``chosen_seed`` say which)."""
    from policy import seeds as policy_seeds

    plan = run.plan
    s = plan.settings
    root = plan.policy_path
    k = s.policy_seeds
    run.say(f"no --policy given: training {k} PPO seeds into {root}/seed_<s>")
    t0 = time.perf_counter()
    policy_seeds.train_seeds(plan.policy_config, root, k, resume=True, progress_bar=run.progress)
    train_s = time.perf_counter() - t0
    run.say(f"selecting each seed's best checkpoint ({s.select_n_eval} runs each)")
    t0 = time.perf_counter()
    policy_seeds.select_seeds(root, **_selection(s, run.runner, run.progress))
    select_s = time.perf_counter() - t0
    seeds, chosen = inputs.read_seeds(root)
    plan = replace(plan, seeds=seeds, chosen_seed=chosen, policy_path=root / f"seed_{chosen}")
    rule = inputs._load_policy_rule(plan.policy_path, s.policy_actions)
    inputs._check_policy_rule(rule, plan.config, plan.policy_path)
    training = PolicyTraining(
        run_dir=str(root),
        train_wall_time_s=train_s,
        select_wall_time_s=select_s,
        n_seeds=k,
        chosen_seed=chosen,
    )
    return ProducedPolicy(plan, rule, training)


def read_selection(path: Path) -> JSONValue:
    """The ``selection.json`` of a policy path's run directory (``"unreadable"``; None: there
    is none)."""
    run_dir = path if path.is_dir() else path.parent
    sel = run_dir / "selection.json"
    if not sel.is_file():
        return None
    try:
        selection: JSONValue = json.loads(sel.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return "unreadable"
    return selection


def policy_info(path: Path, produced: ProducedPolicy | None = None) -> PolicyInfo:
    """What the report says of a given policy, or of one the study ``produced``: its path,
    its ``selection.json`` (what the selection returned, where there is none) and how it was
    trained."""
    selection = read_selection(path)
    if produced is None:
        return PolicyInfo(str(path), selection, produced=False)
    if selection is None:
        selection = produced.selection
    return PolicyInfo(str(path), selection, produced=True, training=produced.training)


def find_progress_csv(path: Path) -> Path | None:
    """The training log ``progress.csv`` of a policy path (its run directory, or the folder
    of a model file and that folder's parent)."""
    candidates = [path] if path.is_dir() else []
    base = path if path.is_dir() else path.parent
    candidates += [base, base.parent]
    for c in candidates:
        p = c / "progress.csv"
        if p.is_file():
            return p
    return None


def read_progress(path: Path) -> list[dict[str, float]]:
    """Rows of a training ``progress.csv`` as floats (non-numeric cells -> NaN)."""
    import csv

    rows: list[dict[str, float]] = []
    with path.open(newline="", encoding="utf-8") as fh:
        for row in csv.DictReader(fh):
            out: dict[str, float] = {}
            for k, v in row.items():
                if k is None:
                    continue
                try:
                    out[k] = float(v) if v not in (None, "") else float("nan")
                except ValueError:
                    out[k] = 1.0 if v == "True" else 0.0 if v == "False" else float("nan")
            rows.append(out)
    return rows


def _cached(cache: Path, key: JSONValue, field: str) -> JsonObject | None:
    """``field`` of the JSON file ``cache`` when it was stored under ``key``; None when the
    file is missing, unreadable or of other settings (the phase then runs again)."""
    if cache.is_file():
        try:
            stored = json.loads(cache.read_text(encoding="utf-8"))
            if stored.get("key") == key:
                return dict(as_object(stored[field], f"{cache} {field}"))
        except (OSError, json.JSONDecodeError, AttributeError, KeyError, ValueError):
            pass
    return None


def sensitivity(run: StudyRun, rule: ClosingRule) -> SensitivityResult:
    """SALib sensitivity of the policy ``rule``, cached in ``OUT/sensitivity.json`` by its
    settings."""
    plan, simulator = run.plan, run.simulator
    s = plan.settings
    if not s.sensitivity:
        why = "skipped in this REDUCED run" if s.reduced else "disabled in the config"
        return SensitivityResult(skipped=why)
    rule_id = str(getattr(rule, "rule_id", ""))
    key = json_ready(
        {
            "rule_id": rule_id,
            "method": s.sensitivity_method,
            "n_base": s.sensitivity_n_base,
            "num_levels": s.sensitivity_num_levels,
            "seed": s.sensitivity_seed,
            "config": plan.config.to_dict(),
            "simulator": getattr(simulator, "simulator_id", None) if simulator else None,
        }
    )
    cache = plan.out_dir / "sensitivity.json"
    cached = _cached(cache, key, "result")
    if cached is not None:
        return SensitivityResult.from_json(cached, str(cache))
    try:
        from reliability import MonteCarlo, SensitivitySettings, sensitivity
    except ImportError as err:  # pragma: no cover - SALib is in the dev extra
        return SensitivityResult(skipped=f"SALib is not installed ({err})")
    method: Literal["sobol", "morris"] = "sobol" if s.sensitivity_method == "sobol" else "morris"
    settings = SensitivitySettings(
        method=method,
        n_base=s.sensitivity_n_base,
        max_runs=100_000,
        seed=s.sensitivity_seed,
        num_levels=s.sensitivity_num_levels,
    )
    res = sensitivity(
        rule,
        settings=settings,
        mc=MonteCarlo(config=plan.config, runner=run.runner, simulator=simulator),
        rule_id=rule_id,
        progress=run.progress,
    )
    out = json_ready(res.to_dict())
    write_text(cache, dumps({"key": key, "result": out}, indent=2) + "\n")
    return SensitivityResult.from_json(out, str(cache))


#: :data:`capture.render.Backend` of each ``[render] backend`` setting.
_BACKENDS: dict[str, Backend] = {"auto": "auto", "mujoco": "mujoco", "matplotlib": "matplotlib"}


def render(plan: Plan, rule: ClosingRule, simulator: Simulator | None, fig_dir: Path) -> RenderInfo:
    """A frame strip of the policy's run 0 on the baseline scenario (``figures/frames.png``).

    Uses :mod:`capture.render` (``render_frames`` + ``save_filmstrip``); where it lacks them,
    a matplotlib 3-D drawing of the recorded node positions
    (:func:`studies.report.fallback_filmstrip`).  Cached in ``OUT/render.json``.
    """
    s = plan.settings
    if not s.render:
        return RenderInfo(skipped="disabled in the config")
    if simulator is not None:
        return RenderInfo(skipped="the runs came from a synthetic simulator (no physics to render)")
    path = fig_dir / "frames.png"
    key = json_ready(
        {
            "rule_id": getattr(rule, "rule_id", None),
            "seed": s.seed,
            "sample_index": 0,
            "scenario": plan.scenario.to_dict(),
            "n_frames": s.render_frames,
            "size": [s.render_width, s.render_height],
            "backend": s.render_backend,
            "config": plan.config.to_dict(),
        }
    )
    cache = plan.out_dir / "render.json"
    cached = _cached(cache, key, "info") if path.is_file() else None
    if cached is not None:
        try:
            return RenderInfo.from_json(cached, str(cache))
        except (KeyError, ValueError):
            pass  # a cache of an older layout: render again
    from capture import render as capture_render

    if hasattr(capture_render, "render_frames"):
        from capture.runspec import RunSpec

        res = capture_render.render_frames(
            RunSpec(plan.scenario, rule, s.seed, 0, plan.config),
            n_frames=s.render_frames,
            size_px=(s.render_width, s.render_height),
            backend=_BACKENDS[s.render_backend],
        )
        capture_render.save_filmstrip(res.frames, res.times_s, path)
        out = getattr(res, "outcome", None)
        backend = str(getattr(res, "backend", s.render_backend))
        times_s = tuple(float(t) for t in res.times_s)
        success = None if out is None else bool(out.success)
        cqi = None if out is None else float(out.cqi)
    else:
        from studies.report import fallback_filmstrip

        strip = fallback_filmstrip(
            plan.scenario, rule, s.seed, 0, config=plan.config, n_frames=s.render_frames, path=path
        )
        backend = "matplotlib 3-D fallback (capture.render not available)"
        times_s, success, cqi = strip.times_s, strip.success, strip.cqi
    info = RenderInfo(
        path="figures/frames.png",
        rule="policy",
        seed=s.seed,
        sample_index=0,
        backend=backend,
        times_s=times_s,
        success=success,
        cqi=cqi,
    )
    write_text(cache, dumps({"key": key, "info": info.to_json()}, indent=2) + "\n")
    return RenderInfo.from_json(json_ready(info.to_json()), str(cache))
