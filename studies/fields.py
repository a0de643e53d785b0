"""Settings fields that several studies declare alike: a run count and a seed
(:func:`capture.settings.setting` with their unit and range fixed)."""

from __future__ import annotations

from capture.settings import setting
from capture.validation import MAX_RUNS

__all__ = ["MAX_SEED", "runs_setting", "seed_setting"]

#: The largest seed a settings file may give (a non-negative signed 64-bit integer).
MAX_SEED = 2**63 - 1


def runs_setting(default: int, toml: str, doc: str = "", *, minimum: int = 1) -> int:
    """A dataclass field of Monte Carlo runs at TOML key ``toml``: an integer in
    [``minimum``, MAX_RUNS] (:func:`capture.settings.setting`; typed as its value, as
    :func:`dataclasses.field` is)."""
    field: int = setting(
        default, toml=toml, doc=doc, unit="runs", minimum=minimum, maximum=MAX_RUNS
    )
    return field


def seed_setting(default: int, toml: str, doc: str = "") -> int:
    """A dataclass field of a seed at TOML key ``toml``: an integer in [0, :data:`MAX_SEED`]."""
    field: int = setting(default, toml=toml, doc=doc, minimum=0, maximum=MAX_SEED)
    return field
