"""When the closing policy decides: the decision interval and the window in which closing is
allowed, shared by :class:`policy.env.CaptureEnv` and :class:`policy.rule.PolicyClosingRule`
so that a policy decides at the same instants in training and as a closing rule.

Rules (times in s, Δ = ``interval_s``):

* Decisions fall at ``t_k = k·Δ`` (k = 0, 1, …).  Δ must be a whole multiple of the capture
  model's control interval (``config.sim.control_interval_s``, 0.1 s), which is itself a whole
  multiple of the physics step; a Δ within 1e-9 s of a multiple is rounded to it, any other is
  refused.
* Closing is allowed at the decision times inside ``[window_start_s, window_end_s]``
  (1e-9 s tolerance): the first is ``ceil(start/Δ)·Δ``, the last ``floor(end/Δ)·Δ``.  Before
  the first the policy is not asked (the run waits).
* A window that ends after the capture model's closing deadline ends at the deadline.
* If the window ends before the closing deadline (``config.closing.close_deadline_s``, 60 s),
  the last decision in the window closes whatever the policy says, so every run closes.  If it
  ends at the deadline (the default, as in the seed), a run that has not closed by then fails.

The defaults (Δ = 0.1 s, window [0, 60] s) are the seed's episode: a decision every 0.1 s from
launch, failure at 60 s without a close.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from capture.config import CaptureConfig

__all__ = ["MAX_WINDOW_S", "DecisionSchedule", "DecisionScheduleError", "DecisionTally"]

#: The latest window end allowed (s): the seed's closing deadline.
MAX_WINDOW_S = 60.0
_TOL_S = 1e-9


class DecisionScheduleError(ValueError):
    """A decision interval or window is invalid; the message names the field."""


@dataclass(frozen=True)
class DecisionTally:
    """Who closed a policy's runs: the policy itself, or the window's forced last decision.

    A close at the last decision of a window that forces it is counted as forced even if the
    policy would have closed there too (the two cannot be told apart from the run).

    :ivar n: runs counted.
    :ivar own: runs the policy closed by its own decision, before the forced last one.
    :ivar forced: runs closed by the forced last decision.
    :ivar never: runs that never closed (a window without a forced close).
    :ivar forced_time_s: time of the forced decision (s), None if the window forces none.
    """

    n: int
    own: int
    forced: int
    never: int
    forced_time_s: float | None

    @property
    def own_fraction(self) -> float:
        """``own / n`` (NaN for no runs)."""
        return self.own / self.n if self.n else math.nan

    def to_dict(self) -> dict[str, float | int | None]:
        """JSON-ready fields, with ``own_fraction``."""
        return {
            "n": self.n,
            "own": self.own,
            "forced": self.forced,
            "never": self.never,
            "forced_time_s": self.forced_time_s,
            "own_fraction": self.own_fraction,
        }

    def __str__(self) -> str:
        forced = (
            f"{self.forced} closed by the forced decision at {self.forced_time_s:g} s"
            if self.forced_time_s is not None
            else "no forced close"
        )
        return (
            f"closed by its own decision in {self.own}/{self.n} runs "
            f"({self.own_fraction:.0%}; {forced}; {self.never} never closed)"
        )


@dataclass(frozen=True)
class DecisionSchedule:
    """The decision instants of a closing policy (see the module docstring).

    :param interval_s: Δ, time between decisions (s, > 0).
    :param window_start_s: earliest decision at which closing is allowed (s, >= 0).
    :param window_end_s: latest one (s, <= 60, > ``window_start_s``); before the deadline it
        is a forced close.
    """

    interval_s: float = 0.1
    window_start_s: float = 0.0
    window_end_s: float = MAX_WINDOW_S

    def __post_init__(self) -> None:
        for name in ("interval_s", "window_start_s", "window_end_s"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise DecisionScheduleError(f"{name} = {v!r} must be a finite number of seconds")
        if not 0.0 < self.interval_s <= MAX_WINDOW_S:
            raise DecisionScheduleError(
                f"decision interval_s = {self.interval_s!r} is outside the allowed range "
                f"(0, {MAX_WINDOW_S:g}] s"
            )
        if not 0.0 <= self.window_start_s < self.window_end_s <= MAX_WINDOW_S:
            raise DecisionScheduleError(
                f"close window [{self.window_start_s!r}, {self.window_end_s!r}] s must satisfy "
                f"0 <= start < end <= {MAX_WINDOW_S:g}"
            )
        if self.last_index() < self.first_index():
            raise DecisionScheduleError(
                f"close window [{self.window_start_s:g}, {self.window_end_s:g}] s holds no "
                f"decision time (multiples of {self.interval_s:g} s)"
            )

    # ---- decision times -----------------------------------------------------------------
    def first_index(self) -> int:
        """k of the first decision at which closing is allowed."""
        return math.ceil(self.window_start_s / self.interval_s - _TOL_S)

    def last_index(self) -> int:
        """k of the last decision of the window."""
        return math.floor(self.window_end_s / self.interval_s + _TOL_S)

    @property
    def first_time_s(self) -> float:
        """Time of the first decision at which closing is allowed (s)."""
        return self.first_index() * self.interval_s

    @property
    def last_time_s(self) -> float:
        """Time of the last decision of the window (s)."""
        return self.last_index() * self.interval_s

    def forces_close(self, deadline_s: float) -> bool:
        """Whether the window's last decision closes (the window ends before the deadline)."""
        return self.last_time_s < deadline_s - _TOL_S

    def tally(self, close_times_s: list[float | None], deadline_s: float) -> DecisionTally:
        """Count which of a policy's runs it closed itself (:class:`DecisionTally`).

        :param close_times_s: (n,) each run's commanded close time (s); None: never closed.
        :param deadline_s: the capture model's closing deadline (s).
        """
        forced_at = self.last_time_s if self.forces_close(deadline_s) else None
        times = [None if t is None or math.isnan(t) else float(t) for t in close_times_s]
        never = sum(t is None for t in times)
        forced = 0
        if forced_at is not None:
            forced = sum(t is not None and t >= forced_at - 1e-6 for t in times)
        return DecisionTally(len(times), len(times) - never - forced, forced, never, forced_at)

    def index_of(self, t_s: float) -> int | None:
        """k if ``t_s`` is a decision time ``k·Δ`` (within 1e-6 s), else None."""
        k = round(t_s / self.interval_s)
        return k if abs(k * self.interval_s - t_s) <= 1e-6 else None

    def action_at(self, t_s: float, deadline_s: float) -> str:
        """What happens at time ``t_s``: ``"skip"`` (no decision: not a decision time, or
        before the window), ``"ask"`` (the policy decides) or ``"close"`` (forced close)."""
        k = self.index_of(t_s)
        if k is None or k < self.first_index():
            return "skip"
        if self.forces_close(deadline_s) and k >= self.last_index():
            return "close"
        return "ask"

    # ---- a capture model ----------------------------------------------------------------
    def check(self, config: CaptureConfig) -> DecisionSchedule:
        """This schedule on ``config``: Δ rounded to a whole multiple of its control interval
        (see the module docstring) and a window that ends after its closing deadline cut
        there (then no forced close: the default [0, 60] s on a model with a shorter deadline).

        :raises DecisionScheduleError: otherwise.
        """
        control = config.sim.control_interval_s
        m = round(self.interval_s / control)
        if m < 1 or abs(m * control - self.interval_s) > _TOL_S:
            raise DecisionScheduleError(
                f"decision interval_s = {self.interval_s:g} s must be a whole multiple of the "
                f"capture model's sim.control_interval_s = {control:g} s"
            )
        deadline = config.closing.close_deadline_s
        if self.window_start_s >= deadline - _TOL_S:
            raise DecisionScheduleError(
                f"close window start {self.window_start_s:g} s is not before the capture "
                f"model's closing.close_deadline_s = {deadline:g} s"
            )
        return DecisionSchedule(m * control, self.window_start_s, min(self.window_end_s, deadline))

    def control_steps(self, config: CaptureConfig) -> int:
        """Control intervals of ``config`` per decision interval (>= 1)."""
        return max(1, round(self.interval_s / config.sim.control_interval_s))
