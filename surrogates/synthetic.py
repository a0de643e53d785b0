"""A synthetic closing model with a known success curve (no physics), for optimiser tests.

:class:`BumpSimulator` has :func:`capture.simulate`'s signature; its success probability is a
Gaussian bump in the close time, so the optimum is known exactly.  Its draws use child 3 of
the run's seed sequence (as :mod:`reliability.synthetic`), and one uniform ``u`` per run is
shared by every close time: success = ``u < p(T)``, so two close times evaluated with the same
seed are paired (common random numbers) exactly as physics runs are.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from capture.config import CaptureConfig
from capture.scenario import Scenario
from capture.sim import CaptureOutcome, ClosingRule
from reliability.synthetic import synthetic_outcome

__all__ = ["BumpSimulator"]


@dataclass(frozen=True)
class BumpSimulator:
    """Success ~ Bernoulli(p(T)), a Gaussian bump in the close time ``T``::

        p(T) = p_min + (p_max - p_min) exp(-((T - peak_s) / width_s)^2 / 2)

    :param peak_s: close time of maximum success probability (s).
    :param width_s: standard deviation of the bump (s), > 0.
    :param p_max: success probability at the peak, in [0, 1].
    :param p_min: far from the peak, in [0, p_max].

    CQI = ``1 + u / p`` on success (in [1, 2)) and ``2 + (u - p) / (1 - p)`` otherwise.  A
    callable closing rule closes at ``peak_s``; None never closes (a failure).
    """

    peak_s: float = 16.0
    width_s: float = 2.5
    p_max: float = 0.95
    p_min: float = 0.05

    def __post_init__(self) -> None:
        if not (0.0 <= self.p_min <= self.p_max <= 1.0):
            raise ValueError(
                f"BumpSimulator: need 0 <= p_min <= p_max <= 1, got p_min = {self.p_min!r}, "
                f"p_max = {self.p_max!r}"
            )
        if not (math.isfinite(self.width_s) and self.width_s > 0):
            raise ValueError(f"BumpSimulator: width_s = {self.width_s!r} must be > 0 s")

    @property
    def simulator_id(self) -> str:
        """Stable identity for result stores."""
        return (
            f"surrogates.synthetic.BumpSimulator(peak_s={self.peak_s!r}, width_s={self.width_s!r}"
            f", p_max={self.p_max!r}, p_min={self.p_min!r})"
        )

    def p(self, close_time_s: float | np.ndarray) -> Any:
        """True success probability at ``close_time_s`` (s); arrays broadcast."""
        z = (np.asarray(close_time_s, dtype=float) - self.peak_s) / self.width_s
        out = self.p_min + (self.p_max - self.p_min) * np.exp(-0.5 * z * z)
        return float(out) if np.ndim(out) == 0 else out

    def __call__(
        self,
        scenario: Scenario | None,
        closing_rule: ClosingRule,
        seed: int = 0,
        sample_index: int = 0,
        *,
        config: CaptureConfig | None = None,
        uncertainty: Any = None,
    ) -> CaptureOutcome:
        close: float | None
        if isinstance(closing_rule, int | float) and not isinstance(closing_rule, bool):
            close = float(closing_rule)
        elif closing_rule is not None:
            close = self.peak_s
        else:
            close = None
        p = self.p(close) if close is not None else 0.0
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(sample_index, 3)))
        u = float(rng.random())
        success = u < p
        cqi = 1.0 + u / p if success else 2.0 + (u - p) / max(1e-12, 1.0 - p)
        window = config.closing.capture_window_s if config is not None else 20.0
        return synthetic_outcome(
            seed,
            sample_index,
            success=success,
            cqi=cqi,
            scenario=scenario,
            close_time_s=close,
            capture_window_s=window,
            n_locked=12 if close is not None else 0,
        )
