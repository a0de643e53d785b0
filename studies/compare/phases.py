"""The long phases of the comparison: producing a missing baseline or policy, the sensitivity
study, the frame strip (each cached in the output folder).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from studies.compare import inputs
from studies.compare.records import Plan
from studies.outputs import dumps, json_ready, write_text

__all__ = ["find_progress_csv", "read_progress"]


def produce_baseline(
    plan: Plan, store: Any, simulator: Any, progress: bool, say: Callable[[str], None]
) -> dict[str, Any]:
    from studies.baseline import run_baseline

    say(f"no --baseline given: running the baseline study into {plan.baseline_dir}")
    run_baseline(
        plan.baseline_settings,
        plan.baseline_dir,
        simulator=simulator,
        store=store,
        verbose=progress,
    )
    summary = inputs._read_baseline_summary(plan.baseline_dir)
    inputs._check_baseline_summary(
        summary, plan.baseline_dir, plan.config, plan.scenario, plan.settings
    )
    return summary


def produce_policy(
    plan: Plan, runner: Any, store: Any, progress: bool, say: Callable[[str], None]
) -> tuple[Any, dict[str, Any]]:
    import policy as policy_pkg
    import policy.train

    s = plan.settings
    if s.policy_seeds > 1:
        return _produce_seeds(plan, runner, progress, say)
    run_dir = plan.policy_path
    info: dict[str, Any] = {"produced": True, "run_dir": str(run_dir)}
    resume = (run_dir / "state.json").is_file()
    total = plan.policy_config.train.total_steps
    say(
        f"no --policy given: training PPO for {total} steps into {run_dir}"
        + (" (resuming)" if resume else "")
    )
    t0 = time.perf_counter()
    res = policy.train.train(
        plan.policy_config, run_dir=run_dir, resume=resume, progress_bar=progress
    )
    info["train_wall_time_s"] = time.perf_counter() - t0
    info["global_step"] = getattr(res, "global_step", None)
    info["checkpoints"] = [str(c) for c in getattr(res, "checkpoints", ()) or ()]
    say(
        f"selecting the best checkpoint ({s.select_n_eval} runs each, {s.select_n_confirm} "
        "confirmation runs)"
    )
    t0 = time.perf_counter()
    # Selection keeps its runs in run_dir/evaluation.sqlite (policy.select's own store).
    sel = policy_pkg.select_checkpoint(run_dir, **_selection(s, runner, progress))
    info["select_wall_time_s"] = time.perf_counter() - t0
    to_dict = getattr(sel, "to_dict", None)
    info["selection"] = to_dict() if callable(to_dict) else repr(sel)
    rule = inputs._load_policy_rule(run_dir, s.policy_actions)
    inputs._check_policy_rule(rule, plan.config, run_dir)
    return rule, info


def _selection(s: Any, runner: Any, progress: bool) -> dict[str, Any]:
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


def _produce_seeds(
    plan: Plan, runner: Any, progress: bool, say: Callable[[str], None]
) -> tuple[Any, dict[str, Any]]:
    """``policy_seeds`` independent PPO seeds in ``OUT/policy/seed_<s>`` (one after another,
    resumed where interrupted), each selected as one run; the best seed is evaluated (and
    ``plan.policy_path``, ``plan.seeds``, ``plan.chosen_seed`` set to it)."""
    from policy import seeds as policy_seeds

    s = plan.settings
    root = plan.policy_path
    k = s.policy_seeds
    info: dict[str, Any] = {"produced": True, "run_dir": str(root), "seeds": k}
    say(f"no --policy given: training {k} PPO seeds into {root}/seed_<s>")
    t0 = time.perf_counter()
    policy_seeds.train_seeds(plan.policy_config, root, k, resume=True, progress_bar=progress)
    info["train_wall_time_s"] = time.perf_counter() - t0
    say(f"selecting each seed's best checkpoint ({s.select_n_eval} runs each)")
    t0 = time.perf_counter()
    policy_seeds.select_seeds(root, **_selection(s, runner, progress))
    info["select_wall_time_s"] = time.perf_counter() - t0
    plan.seeds, plan.chosen_seed = inputs.read_seeds(root)
    plan.policy_path = root / f"seed_{plan.chosen_seed}"
    info["chosen_seed"] = plan.chosen_seed
    rule = inputs._load_policy_rule(plan.policy_path, s.policy_actions)
    inputs._check_policy_rule(rule, plan.config, plan.policy_path)
    return rule, info


def policy_info(path: Path) -> dict[str, Any]:
    """What a policy run directory says about itself: selection.json, training steps."""
    run_dir = path if path.is_dir() else path.parent
    info: dict[str, Any] = {"path": str(path)}
    sel = run_dir / "selection.json"
    if sel.is_file():
        try:
            info["selection"] = json.loads(sel.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError):
            info["selection"] = "unreadable"
    return info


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


def _cached(cache: Path, key: Any, field: str) -> dict[str, Any] | None:
    """``field`` of the JSON file ``cache`` when it was stored under ``key``; None when the
    file is missing, unreadable or of other settings (the phase then runs again)."""
    if cache.is_file():
        try:
            stored = json.loads(cache.read_text(encoding="utf-8"))
            if stored.get("key") == key:
                return dict(stored[field])
        except (OSError, json.JSONDecodeError, AttributeError):
            pass
    return None


def sensitivity(
    plan: Plan, rule: Any, runner: Any, simulator: Any, progress: bool
) -> dict[str, Any]:
    """SALib sensitivity of the policy, cached in ``OUT/sensitivity.json`` by its settings."""
    s = plan.settings
    if not s.sensitivity:
        why = "skipped in this REDUCED run" if s.reduced else "disabled in the config"
        return {"skipped": why}
    key = json_ready(
        {
            "rule_id": rule.rule_id,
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
        return cached
    try:
        from reliability import MonteCarlo, SensitivitySettings, sensitivity
    except ImportError as err:  # pragma: no cover - SALib is in the dev extra
        return {"skipped": f"SALib is not installed ({err})"}
    settings = SensitivitySettings(
        method=s.sensitivity_method,
        n_base=s.sensitivity_n_base,
        max_runs=100_000,
        seed=s.sensitivity_seed,
        num_levels=s.sensitivity_num_levels,
    )
    res = sensitivity(
        rule,
        settings=settings,
        mc=MonteCarlo(config=plan.config, runner=runner, simulator=simulator),
        rule_id=rule.rule_id,
        progress=progress,
    )
    out = json_ready(res.to_dict())
    write_text(cache, dumps({"key": key, "result": out}, indent=2) + "\n")
    return dict(out)


def render(plan: Plan, rule: Any, simulator: Any, fig_dir: Path) -> dict[str, Any]:
    """A frame strip of the policy's run 0 on the baseline scenario (``figures/frames.png``).

    Uses :mod:`capture.render` when it exists (``render_frames`` + ``save_filmstrip``).
    HOOK: until then, a matplotlib 3-D fallback of the recorded node positions
    (:func:`studies.report.fallback_filmstrip`).  Cached in ``OUT/render.json``.
    """
    s = plan.settings
    if not s.render:
        return {"skipped": "disabled in the config"}
    if simulator is not None:
        return {"skipped": "the runs came from a synthetic simulator (no physics to render)"}
    path = fig_dir / "frames.png"
    key = json_ready(
        {
            "rule_id": rule.rule_id,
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
        return cached
    info: dict[str, Any] = {
        "path": "figures/frames.png",
        "rule": "policy",
        "seed": s.seed,
        "sample_index": 0,
    }
    capture_render: Any
    try:
        from capture import render as capture_render
    except ImportError:
        capture_render = None
    if capture_render is not None and hasattr(capture_render, "render_frames"):
        from capture.runspec import RunSpec

        res = capture_render.render_frames(
            RunSpec(plan.scenario, rule, s.seed, 0, plan.config),
            n_frames=s.render_frames,
            size_px=(s.render_width, s.render_height),
            backend=s.render_backend,
        )
        capture_render.save_filmstrip(res.frames, res.times_s, path)
        out = getattr(res, "outcome", None)
        info.update(
            backend=str(getattr(res, "backend", s.render_backend)),
            times_s=[float(t) for t in res.times_s],
            success=None if out is None else bool(out.success),
            cqi=None if out is None else json_ready(out.cqi),
        )
    else:
        from studies.report import fallback_filmstrip

        info.update(
            fallback_filmstrip(
                plan.scenario,
                rule,
                s.seed,
                0,
                config=plan.config,
                n_frames=s.render_frames,
                path=path,
            )
        )
        info["backend"] = "matplotlib 3-D fallback (capture.render not available)"
    info = json_ready(info)
    write_text(cache, dumps({"key": key, "info": info}, indent=2) + "\n")
    return dict(info)
