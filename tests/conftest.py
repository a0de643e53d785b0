"""Shared fixtures: a small net and short runs keep the suite fast on 2 cores.

Helpers that are not fixtures (fake rules, study inputs, TOML writers) are in ``helpers.py``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from capture.config import CaptureConfig, ClosingConfig, preset
from tests.helpers import write_capture_toml


@pytest.fixture(scope="session")
def small_config() -> CaptureConfig:
    """9x9-node net (same size and mass as the seed's), closing window shortened to 3 s."""
    base = preset("small")
    return dataclasses.replace(base, closing=ClosingConfig(capture_window_s=3.0))


@pytest.fixture(scope="session")
def tiny_config(small_config: CaptureConfig) -> CaptureConfig:
    """Small net, capture window 0.5 s: a run closing at ~0.3 s costs ~0.1 s of CPU."""
    return dataclasses.replace(small_config, closing=ClosingConfig(capture_window_s=0.5))


@pytest.fixture()
def model_toml(tmp_path: Path) -> Path:
    """``tmp_path/model.toml``: over the small preset it equals the small_config fixture."""
    return write_capture_toml(tmp_path / "model.toml")


@pytest.fixture()
def tiny_toml(tmp_path: Path) -> Path:
    """``tmp_path/tiny.toml``: over the small preset it equals the tiny_config fixture."""
    return write_capture_toml(tmp_path / "tiny.toml", capture_window_s=0.5)


# ---------------------------------------------------------------- running in xdist workers
def _module_fixtures(item: pytest.Item) -> list[str]:
    """Names of the module-scoped fixtures ``item`` uses that its own test module defines."""
    module_id = item.nodeid.split("::")[0]
    defs = getattr(getattr(item, "_fixtureinfo", None), "name2fixturedefs", {})
    return sorted(
        name
        for name, fixturedefs in defs.items()
        if fixturedefs and fixturedefs[-1].scope == "module" and fixturedefs[-1].baseid == module_id
    )


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Prepare the collection for the worker processes of pytest-xdist (``-n``, see addopts).

    * Tests that share a module-scoped fixture of their module (a trained policy, a fit, a
      physics run) get ``xdist_group`` marks, so ``--dist loadgroup`` sends them to one worker
      and the fixture is computed once, not once per worker.
    * ``slow`` tests come first: the workers start the long tests early and the short ones
      even out their finishing times, instead of one long test running alone at the end.
    """
    for item in items:
        shared = _module_fixtures(item)
        if shared:
            group = f"{item.nodeid.split('::')[0]}::{shared[0]}"
            item.add_marker(pytest.mark.xdist_group(group))
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
