"""Shared fixtures: a small net and short runs keep the suite fast on 2 cores."""

from __future__ import annotations

import dataclasses

import pytest

from capture.config import CaptureConfig, ClosingConfig, preset


@pytest.fixture(scope="session")
def small_config() -> CaptureConfig:
    """9x9-node net (same size and mass as the seed's), closing window shortened to 3 s."""
    base = preset("small")
    return dataclasses.replace(base, closing=ClosingConfig(capture_window_s=3.0))
