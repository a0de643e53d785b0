"""Synthetic closing models with known success curves (no physics), for optimiser tests.

:class:`BumpSimulator` has :func:`capture.simulate`'s signature; its success probability is a
Gaussian bump in the close time, so the optimum is known exactly.  :class:`ScenarioBumpSimulator`
moves the bump's peak with the target distance (a known optimal close time ``t*(distance)``) and
drives callable / episodic closing rules with synthetic observations, for the scenario-aware
baseline's tests.  Its draws use child 3 of
the run's seed sequence (as :mod:`reliability.synthetic`), and one uniform ``u`` per run is
shared by every close time: success = ``u < p(T)``, so two close times evaluated with the same
seed are paired (common random numbers) exactly as physics runs are.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from capture.runspec import RunSpec
from capture.sim import CaptureOutcome, Observation
from reliability.synthetic import RunSimulator, bernoulli_outcome

__all__ = ["BumpSimulator", "ScenarioBumpSimulator"]


class _Bump(RunSimulator):
    """Base of the simulators whose success probability is a Gaussian bump in the close time
    (fields ``width_s``, ``p_max``, ``p_min`` of the dataclass): ``__post_init__`` checks
    ``0 <= p_min <= p_max <= 1`` and ``width_s > 0``.

    :raises ValueError: naming the simulator's class and the values.
    """

    width_s: float
    p_max: float
    p_min: float

    def __post_init__(self) -> None:
        name, width_s, p_min, p_max = type(self).__name__, self.width_s, self.p_min, self.p_max
        if not (0.0 <= p_min <= p_max <= 1.0):
            raise ValueError(
                f"{name}: need 0 <= p_min <= p_max <= 1, got p_min = {p_min!r}, p_max = {p_max!r}"
            )
        if not (math.isfinite(width_s) and width_s > 0):
            raise ValueError(f"{name}: width_s = {width_s!r} must be > 0 s")


@dataclass(frozen=True)
class BumpSimulator(_Bump):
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

    def simulate_run(self, run: RunSpec) -> CaptureOutcome:
        rule = run.closing_rule
        close: float | None
        if isinstance(rule, int | float) and not isinstance(rule, bool):
            close = float(rule)
        elif rule is not None:
            close = self.peak_s
        else:
            close = None
        return bernoulli_outcome(run, self.p(close) if close is not None else 0.0, close)


@dataclass(frozen=True)
class ScenarioBumpSimulator(_Bump):
    """A :class:`BumpSimulator` whose optimal close time is a known linear function of distance::

        t*(d) = peak_at_30m_s + slope_s_per_m (d - 30 m)
        p(T; d) = p_min + (p_max - p_min) exp(-((T - t*(d)) / width_s)^2 / 2)

    :param peak_at_30m_s: optimal close time for a target 30 m away (s).
    :param slope_s_per_m: change of the optimal close time per metre of distance (s/m).
    :param width_s: standard deviation of the bump (s), > 0.
    :param p_max: success probability at the peak, in [0, 1].
    :param p_min: far from the peak, in [0, p_max].

    Closing rules: a number closes then; a callable or an object with ``new_episode()`` (one
    episode per run) is asked at ``t = 0, dt, 2 dt, ...`` (``dt = config.sim.control_interval_s``,
    0.1 s by default) up to the closing deadline and closes at its first True; None never
    closes (a failure).  The observations are synthetic: the target is frozen at its initial
    state (position ``(0, 0, d)``, the scenario's Euler angles and angular velocity) plus the
    run's noise from ``uncertainty`` (default ``config.uncertainty``, seed Table 5): the
    one-shot target-position offset and a fresh step-wise draw per observation, exactly the
    streams :class:`capture.sim.CaptureRun` uses.  Success draws use child 3 of the run's seed
    sequence (one uniform per run shared by every close time: common random numbers).
    """

    peak_at_30m_s: float = 16.0
    slope_s_per_m: float = 0.6
    width_s: float = 1.5
    p_max: float = 0.95
    p_min: float = 0.05

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("peak_at_30m_s", "slope_s_per_m"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"ScenarioBumpSimulator: {name} must be finite")

    @property
    def simulator_id(self) -> str:
        """Stable identity for result stores."""
        return (
            "surrogates.synthetic.ScenarioBumpSimulator("
            f"peak_at_30m_s={self.peak_at_30m_s!r}, slope_s_per_m={self.slope_s_per_m!r}, "
            f"width_s={self.width_s!r}, p_max={self.p_max!r}, p_min={self.p_min!r})"
        )

    def optimal_close_time_s(self, distance_m: float | np.ndarray) -> Any:
        """The true optimal close time ``t*(distance_m)`` (s); arrays broadcast."""
        out = self.peak_at_30m_s + self.slope_s_per_m * (np.asarray(distance_m, float) - 30.0)
        return float(out) if np.ndim(out) == 0 else out

    def p(self, close_time_s: float, distance_m: float) -> float:
        """True success probability of closing at ``close_time_s`` (s) at ``distance_m`` (m)."""
        z = (float(close_time_s) - self.optimal_close_time_s(distance_m)) / self.width_s
        return float(self.p_min + (self.p_max - self.p_min) * math.exp(-0.5 * z * z))

    def simulate_run(self, run: RunSpec) -> CaptureOutcome:
        rule, scenario = run.closing_rule, run.scenario
        close: float | None = None
        if isinstance(rule, int | float) and not isinstance(rule, bool):
            close = float(rule)
        elif rule is not None:
            close = self._drive(run)
        p = self.p(close, scenario.distance_m) if close is not None else 0.0
        return bernoulli_outcome(run, p, close)

    @staticmethod
    def _drive(run: RunSpec) -> float | None:
        """Ask the rule at every decision time; the first True's time (s), or None."""
        closing_rule, scenario = run.closing_rule, run.scenario
        seed, sample_index = run.seed, run.sample_index
        config, unc = run.resolved()
        new_episode = getattr(closing_rule, "new_episode", None)
        decide = new_episode(seed, sample_index) if callable(new_episode) else closing_rule
        if not callable(decide):
            raise TypeError(f"closing_rule must be a number, a callable or None: {closing_rule!r}")
        noise = unc.draw(seed, sample_index)
        position = scenario.target_position_m() + np.asarray(
            noise.one_shot.target_position_offset_m
        )
        orientation = np.asarray(scenario.orientation_rad, dtype=float)
        omega = scenario.target_angular_velocity_world()
        launch = np.asarray(config.net.launch_velocity_m_s, dtype=float)
        dt = config.sim.control_interval_s
        n_decisions = round(config.closing.close_deadline_s / dt)
        for k in range(n_decisions):
            step = noise.observation_noise()
            obs = Observation(
                time_s=k * dt,
                target_position_m=position.copy(),
                target_orientation_rad=orientation + step.orientation_rad,
                target_angular_velocity_rad_s=omega + step.angular_velocity_rad_s,
                corner_positions_m=step.corner_positions_m.copy(),
                closure_flag=False,
                launch_velocity_m_s=launch.copy(),
            )
            if bool(decide(obs)):
                return k * dt
        return None
