"""Provenance of a comparison report: what the capture model is, package versions, git state, the
provenance section of ``summary.json`` (:func:`collect`).
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

from studies.compare.result import GitState, Provenance, StudySeeds
from studies.outputs import json_ready

if TYPE_CHECKING:
    from capture.config import CaptureConfig
    from reliability.runners import Simulator
    from studies.compare.plan import Plan

__all__ = [
    "PACKAGES",
    "collect",
    "config_difference",
    "describe_config",
    "git_state",
    "package_versions",
]

_REPO_DIR = Path(__file__).resolve().parent.parent.parent

#: Packages whose versions the report records.
PACKAGES: tuple[str, ...] = (
    "tethernet",
    "mujoco",
    "numpy",
    "scipy",
    "torch",
    "botorch",
    "gpytorch",
    "stable-baselines3",
    "gymnasium",
    "SALib",
    "scikit-learn",
    "matplotlib",
)


def _flatten(d: Mapping[str, object], prefix: str = "") -> dict[str, object]:
    out: dict[str, object] = {}
    for k, v in d.items():
        if isinstance(v, Mapping):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def describe_config(config: CaptureConfig) -> str:
    """``"preset 'small'"`` for a preset, else which fields differ from the nearest one."""
    from capture.config import PRESETS, preset

    best: tuple[int, str, list[str]] | None = None
    mine = _flatten(config.to_dict())
    for name in PRESETS:
        ref = _flatten(preset(name).to_dict())
        diff = sorted(k for k in set(mine) | set(ref) if mine.get(k) != ref.get(k))
        if not diff:
            return f"preset {name!r}"
        if best is None or len(diff) < best[0]:
            best = (len(diff), name, diff)
    assert best is not None
    shown = ", ".join(f"{k} = {mine.get(k)!r}" for k in best[2][:3])
    more = f" and {len(best[2]) - 3} more" if len(best[2]) > 3 else ""
    return f"preset {best[1]!r} with {shown}{more}"


def config_difference(a: CaptureConfig, b: CaptureConfig, limit: int = 3) -> str:
    """The first ``limit`` fields in which two CaptureConfigs differ (``net.x: 9 vs 17``)."""
    fa, fb = _flatten(a.to_dict()), _flatten(b.to_dict())
    diff = sorted(k for k in set(fa) | set(fb) if fa.get(k) != fb.get(k))
    text = "; ".join(f"{k}: {fa.get(k)!r} vs {fb.get(k)!r}" for k in diff[:limit])
    return text + (f"; and {len(diff) - limit} more" if len(diff) > limit else "")


def package_versions() -> dict[str, str | None]:
    """Installed versions of :data:`PACKAGES` (None: not installed)."""
    from importlib import metadata

    out: dict[str, str | None] = {}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def git_state() -> GitState:
    """Commit of the source tree and whether tracked files differ from it (None: no git)."""
    try:
        commit = subprocess.run(
            ["git", "-C", str(_REPO_DIR), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(_REPO_DIR), "diff", "--quiet", "HEAD", "--"],
            capture_output=True,
            timeout=30,
        ).returncode
    except (OSError, subprocess.SubprocessError):
        return GitState(None, None)
    return GitState(commit or None, bool(dirty))


def collect(plan: Plan, simulator: Simulator | None) -> Provenance:
    """The provenance of a report made now from ``plan`` (its settings, the baseline's and the
    policy's), with ``simulator`` (None: the MuJoCo physics)."""
    settings = plan.settings
    return Provenance(
        settings=json_ready(settings.to_dict()),
        config_file=settings.source,
        config_text=read_text(settings.source),
        baseline_settings=json_ready(plan.baseline_settings.to_dict()),
        policy_config=None
        if plan.policy_config is None
        else json_ready(plan.policy_config.to_dict()),
        seeds=StudySeeds(
            comparison=settings.seed,
            baseline_search=plan.baseline_settings.seed,
            policy_selection=settings.select_seed,
            sensitivity=settings.sensitivity_seed,
        ),
        runs_per_rule={"scenario": settings.scenario_n, "doe": settings.doe_n},
        simulator="capture.sim.simulate (MuJoCo)"
        if simulator is None
        else str(getattr(simulator, "simulator_id", repr(simulator))),
        packages=package_versions(),
        python=sys.version.split()[0],
        platform=platform.platform(),
        cpu_count=os.cpu_count(),
        git=git_state(),
        command=" ".join(sys.argv) if sys.argv else None,
        created=time.strftime("%Y-%m-%d %H:%M:%S %z"),
    )


def read_text(path: str | None) -> str | None:
    if path is None:
        return None
    try:
        return Path(path).read_text(encoding="utf-8")
    except OSError:
        return None
