"""Provenance of a comparison report: what the capture model is, package versions, git state, the
provenance section of ``summary.json``.
"""

from __future__ import annotations

import subprocess
from collections.abc import Mapping
from pathlib import Path
from typing import Any

__all__ = ["PACKAGES", "config_difference", "describe_config", "git_state", "package_versions"]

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


def _flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, Mapping):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def describe_config(config: Any) -> str:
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


def config_difference(a: Any, b: Any, limit: int = 3) -> str:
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


def git_state() -> dict[str, Any]:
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
        return {"commit": None, "dirty": None}
    return {"commit": commit or None, "dirty": bool(dirty)}


def read_text(path: str | None) -> str | None:
    if path is None:
        return None
    try:
        return Path(path).read_text(encoding="utf-8")
    except OSError:
        return None
