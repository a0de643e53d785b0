"""Synthetic simulators (no physics) with :func:`capture.simulate`'s signature.

They produce :class:`~capture.sim.CaptureOutcome` records whose statistics are known exactly,
to test the estimation machinery (intervals, resumption, runners) in milliseconds.  Their
random draws come from child 3 of the run's seed sequence,
``SeedSequence(seed, spawn_key=(sample_index, 3))``, independent of capture's noise streams
(children 0 and 1) and of the DoE scenario draw (child 2).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from capture.config import CaptureConfig
from capture.runspec import RunSpec
from capture.scenario import Scenario
from capture.sim import CaptureOutcome, ClosingRule
from capture.uncertainty import UncertaintyModel

__all__ = ["BernoulliSimulator", "RunSimulator", "bernoulli_outcome", "synthetic_outcome"]


class RunSimulator(ABC):
    """A simulator written against one :class:`~capture.runspec.RunSpec`.

    Calling it with :func:`capture.simulate`'s signature (what runners do) builds the run's
    record and hands it to :meth:`simulate_run`, which subclasses implement.
    """

    def __call__(
        self,
        scenario: Scenario | None,
        closing_rule: ClosingRule,
        seed: int = 0,
        sample_index: int = 0,
        *,
        config: CaptureConfig | None = None,
        uncertainty: UncertaintyModel | None = None,
    ) -> CaptureOutcome:
        scenario = scenario if scenario is not None else Scenario()
        run = RunSpec(scenario, closing_rule, seed, sample_index, config, uncertainty)
        return self.simulate_run(run)

    @abstractmethod
    def simulate_run(self, run: RunSpec) -> CaptureOutcome:
        """The outcome of ``run``."""


def bernoulli_outcome(
    run: RunSpec, p: float, close_time_s: float | None, *, wall_time_s: float = 0.0
) -> CaptureOutcome:
    """A run that succeeds with probability ``p`` if it closes (at ``close_time_s``; None:
    never, a failure), from ``u ~ U(0, 1)`` on child 3 of the run's seed sequence; its
    declared wall and CPU time are ``wall_time_s`` (s).

    Success = ``u < p``; CQI = ``1 + u / p`` on success (in [1, 2)) and ``2 + (u - p) / (1 -
    p)`` otherwise (in [2, 3)); the target is enclosed exactly on success, all 12 pairs lock.
    """
    seed, index = run.seed, run.sample_index
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index, 3)))
    u = float(rng.random())
    success = u < p
    cqi = 1.0 + u / p if success else 2.0 + (u - p) / max(1e-12, 1.0 - p)
    window = run.config.closing.capture_window_s if run.config is not None else 20.0
    return synthetic_outcome(
        seed,
        index,
        success=success and close_time_s is not None,
        cqi=cqi,
        scenario=run.scenario,
        close_time_s=close_time_s,
        capture_window_s=window,
        n_locked=12 if close_time_s is not None else 0,
        wall_time_s=wall_time_s,
    )


def synthetic_outcome(
    seed: int,
    sample_index: int,
    *,
    success: bool,
    cqi: float,
    scenario: Scenario | None = None,
    close_time_s: float | None = 16.0,
    capture_window_s: float = 20.0,
    target_contained: bool | None = None,
    contained_fraction: float | None = None,
    n_locked: int = 12,
    diverged: bool = False,
    wall_time_s: float = 0.0,
) -> CaptureOutcome:
    """A :class:`~capture.sim.CaptureOutcome` with the given verdict and CQI (other fields
    plausible placeholders).

    :param success: the run's verdict (CQI < 2 with the target enclosed).
    :param cqi: Capture Quality Index (NaN for a diverged run).
    :param target_contained: default ``success`` (so CQI-only success = CQI < 2).
    :param contained_fraction: fraction of the target's volume inside the net's hull; default
        1 if the target is contained, else 0 (NaN for a diverged run).  No final-window series
        is made (``window`` is empty): a synthetic run cannot be re-scored under another
        convention (:func:`capture.cqi.rescore` says so).
    :param wall_time_s: the run's declared wall and CPU time (s).
    """
    scenario = scenario if scenario is not None else Scenario()
    contained = success if target_contained is None else target_contained
    closed = close_time_s is not None
    end = (close_time_s if close_time_s is not None else 60.0) + (
        capture_window_s if closed else 0.0
    )
    nan = float("nan")
    if contained_fraction is None:
        contained_fraction = 1.0 if contained else 0.0
    return CaptureOutcome(
        seed=seed,
        sample_index=sample_index,
        scenario=scenario.to_dict(),
        noise={},
        close_time_s=close_time_s,
        close_start_time_s=close_time_s,
        end_time_s=float(end),
        cqi=float(cqi),
        volume_term=nan if diverged else float(cqi) / 3.0,
        area_term=nan if diverged else float(cqi) / 3.0,
        position_term=nan if diverged else float(cqi) / 3.0,
        target_contained=bool(contained) and not diverged,
        cqi_only_success=bool(math.isfinite(cqi) and cqi < 2.0 and closed and not diverged),
        success=bool(success) and not diverged,
        n_locked=int(n_locked),
        premature=False,
        net_target_distance_at_close_m=None,
        max_thread_penetration_m=0.0,
        diverged=bool(diverged),
        diverged_reason="synthetic divergence" if diverged else "",
        wall_time_s=float(wall_time_s),
        contained_fraction=nan if diverged else float(contained_fraction),
        cpu_time_s=float(wall_time_s),
    )


@dataclass(frozen=True)
class BernoulliSimulator(RunSimulator):
    """Success ~ Bernoulli(``p``) independently per run; no physics.

    With ``u ~ U(0, 1)`` from the run's child-3 stream: success = ``u < p``; CQI =
    ``1 + u / p`` on success (in [1, 2)) and ``2 + (u - p) / (1 - p)`` otherwise (in [2, 3)),
    the target is enclosed exactly on success, all 12 pairs lock, nothing diverges.

    :param p: success probability in [0, 1].
    :param p_by_rule: optional per-closing-rule probabilities ``((rule, p), ...)``; a float
        closing rule found here uses its own p (the same ``u``, so rules are paired).
    """

    p: float = 0.5
    p_by_rule: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        for p in (self.p, *(q for _, q in self.p_by_rule)):
            if not (isinstance(p, int | float) and 0.0 <= p <= 1.0):
                raise ValueError(f"BernoulliSimulator: p = {p!r} must be in [0, 1]")

    @property
    def simulator_id(self) -> str:
        """Stable identity for result stores."""
        return (
            f"reliability.synthetic.BernoulliSimulator(p={self.p!r}, p_by_rule={self.p_by_rule!r})"
        )

    def simulate_run(self, run: RunSpec) -> CaptureOutcome:
        p = self.p
        close: float | None = None
        rule = run.closing_rule
        if isinstance(rule, int | float) and not isinstance(rule, bool):
            close = float(rule)
            p = dict(self.p_by_rule).get(close, p)
        elif rule is not None:
            close = 16.0
        return bernoulli_outcome(run, p, close)
