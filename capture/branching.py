"""Reuse of shared flight: many fixed close times of one run from a single simulated flight.

Before the net closes, a fixed-close-time run's physics does not depend on the close time:
no observation is drawn (a fixed rule never looks at the sensors) and nothing but the clock
drives the net.  So for one ``(scenario, seed, sample_index)`` the flight from launch to the
earliest close time is the same for every candidate close time.  :class:`SharedFlight` flies
the net once and, at each requested close time (in ascending order), saves the MuJoCo
integration state (``mj_getState(..., mjSTATE_INTEGRATION)``: time, qpos, qvel, act,
warm-start accelerations, ctrl, eq_active, ...), the model copy's ``eq_data`` (lock anchors),
MuJoCo's warning counters and the run's mutable event state, commands closing, runs the
capture window to the end, records the outcome, restores the saved state and flies on.

Every outcome's :meth:`~capture.sim.CaptureOutcome.physics_fields` is bit-identical to
:func:`capture.simulate` with the same close time, seed and sample index (tested in
``tests/capture/test_branching.py``): events fall on integer step counts and ``mj_step`` is
deterministic however the steps are chunked.  Only the timings differ (``wall_time_s``,
``cpu_time_s``): a branch reports those of its own capture window plus the shared flight up to
its close time.

Cost: a flight to ``max(T)`` plus one capture window per close time, instead of
``sum(T_i + window)``; ``benchmarks/bench_branching.py`` measures the saving.

Example::

    from capture import Scenario
    from capture.branching import simulate_close_times

    outs = simulate_close_times(Scenario(distance_m=30.0), [14.0, 16.0, 18.0], seed=0)
    print([o.success for o in outs])
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from capture.config import CaptureConfig
from capture.scenario import Scenario
from capture.sim import CaptureOutcome, CaptureRun, CaptureSim
from capture.uncertainty import UncertaintyModel

__all__ = ["SharedFlight", "simulate_close_times"]

#: The mutable Python fields of a :class:`~capture.sim.CaptureRun` that a branch changes.
_RUN_FIELDS: tuple[str, ...] = (
    "step",
    "close_command_step",
    "close_start_step",
    "end_step",
    "locked",
    "lock_time_s",
    "lock_gap_m",
    "done",
    "diverged_reason",
    "premature",
    "net_target_distance_at_close_m",
    "noise",
    "window",
)

_STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION


@dataclass
class _Snapshot:
    """Everything a branch may change, saved at a branch point."""

    mj_state: NDArray[np.float64]
    eq_data: NDArray[np.float64]
    warnings: list[tuple[int, int]]
    run_fields: dict[str, Any]


class SharedFlight:
    """One run's flight, branched into fixed-close-time captures in ascending time order.

    :param scenario: target distance, orientation, spin (None: nominal).
    :param seed: study seed; with ``sample_index`` it fixes every noise draw.
    :param sample_index: index of the run in its study.
    :param config: model configuration (default seed Table 1: ``CaptureConfig()``).
    :param uncertainty: noise model (default ``config.uncertainty``).

    Example::

        flight = SharedFlight(Scenario(), seed=0)
        a = flight.branch(15.0)   # == capture.simulate(Scenario(), 15.0, 0)
        b = flight.branch(17.5)   # flies on from 15 s, not from launch
    """

    def __init__(
        self,
        scenario: Scenario | None = None,
        seed: int = 0,
        sample_index: int = 0,
        *,
        config: CaptureConfig | None = None,
        uncertainty: UncertaintyModel | None = None,
    ) -> None:
        self._sim = CaptureSim(config, uncertainty)
        self.config = self._sim.config
        #: wall and CPU time (s) spent flying (shared by every branch).
        self.flight_wall_s = 0.0
        self.flight_cpu_s = 0.0
        #: the outcome if the flight itself ended (diverged) before a close time.
        self._ended: CaptureOutcome | None = None
        self._begin(scenario, seed, sample_index)

    def _begin(self, scenario: Scenario | None, seed: int, sample_index: int) -> None:
        """Start the run (:meth:`CaptureSim.reset`: its first observation is drawn)."""
        self._sim.reset(scenario, seed, sample_index)
        self._physics = self._sim._physics
        self._run: CaptureRun = self._sim.run

    @property
    def time_s(self) -> float:
        """Current flight time (s): the earliest close time a branch may still use."""
        return self._run.time_s

    @property
    def step(self) -> int:
        """Current flight step count."""
        return self._run.step

    def _check_close_time(self, close_time_s: float) -> int:
        if isinstance(close_time_s, bool) or not isinstance(close_time_s, int | float):
            raise TypeError(f"close_time_s = {close_time_s!r} must be a number of seconds")
        t = float(close_time_s)
        deadline = self.config.closing.close_deadline_s
        if not (math.isfinite(t) and 0.0 <= t <= deadline):
            raise ValueError(
                f"close_time_s = {close_time_s!r} is outside the allowed range "
                f"[0, {deadline:g}] s (closing.close_deadline_s)"
            )
        step = self._run._to_step(t)
        if step < self._run.step:
            raise ValueError(
                f"close_time_s = {close_time_s!r} is before the current flight time "
                f"{self._run.time_s:g} s; branch close times in ascending order"
            )
        return step

    def _run_events(self, until_step: int | None = None) -> None:
        """The run's event loop: step to each next event and handle it, until the run is
        done or (with ``until_step``) has reached that step."""
        run, physics = self._run, self._physics
        while not run.done and (until_step is None or run.step < until_step):
            n = run.steps_to_next_event(until_step)
            if n:
                physics.step(n)
            run.handle_events(n)

    def _fly_to(self, step: int) -> None:
        """Advance the shared flight (no close commanded) to ``step``."""
        run = self._run
        t0, c0 = time.perf_counter(), time.thread_time()
        self._run_events(step)
        self.flight_wall_s += time.perf_counter() - t0
        self.flight_cpu_s += time.thread_time() - c0
        if run.done and self._ended is None:
            # The flight diverged before the close time: so would a plain run (it closes
            # only at its close step), with no close commanded.
            run.wall_time_s, run.cpu_time_s = self.flight_wall_s, self.flight_cpu_s
            self._ended = run.outcome()

    def _save(self) -> _Snapshot:
        model, data, run = self._physics.model, self._physics.data, self._run
        state = np.empty(mujoco.mj_stateSize(model, _STATE_SPEC))
        mujoco.mj_getState(model, data, state, _STATE_SPEC)
        warnings = [(int(w.number), int(w.lastinfo)) for w in data.warning]
        fields = {name: copy.deepcopy(getattr(run, name)) for name in _RUN_FIELDS}
        return _Snapshot(state, model.eq_data.copy(), warnings, fields)

    def _restore(self, snap: _Snapshot) -> None:
        model, data, run = self._physics.model, self._physics.data, self._run
        mujoco.mj_setState(model, data, snap.mj_state, _STATE_SPEC)
        model.eq_data[:] = snap.eq_data
        for w, (number, lastinfo) in zip(data.warning, snap.warnings, strict=True):
            w.number, w.lastinfo = number, lastinfo
        for name, value in snap.run_fields.items():
            setattr(run, name, copy.deepcopy(value))

    def branch(self, close_time_s: float) -> CaptureOutcome:
        """Fly on to ``close_time_s``, capture from there and return that run's outcome.

        The flight is left at ``close_time_s``, so the next branch must not be earlier.

        :param close_time_s: when closing is commanded (s), in [0, close deadline] and not
            before :attr:`time_s`.
        :raises ValueError: naming a close time out of range or before the flight time.
        """
        step = self._check_close_time(close_time_s)
        self._fly_to(step)
        if self._ended is not None:
            return self._ended

        def capture() -> None:
            self._run.command_close()
            self._run_events()

        return self._branch_outcome(capture, then=self._save())

    def _branch_outcome(self, fly: Callable[[], None], then: _Snapshot) -> CaptureOutcome:
        """The outcome of a branch: ``fly`` flies it on from the current state to its end;
        it reports the shared flight's time plus its own (wall and CPU, s), and the flight is
        restored to ``then`` after."""
        run = self._run
        t0, c0 = time.perf_counter(), time.thread_time()
        fly()
        run.wall_time_s = self.flight_wall_s + (time.perf_counter() - t0)
        run.cpu_time_s = self.flight_cpu_s + (time.thread_time() - c0)
        out = run.outcome()
        self._restore(then)
        return out


def simulate_close_times(
    scenario: Scenario | None,
    close_times_s: Sequence[float],
    seed: int = 0,
    sample_index: int = 0,
    *,
    config: CaptureConfig | None = None,
    uncertainty: UncertaintyModel | None = None,
) -> list[CaptureOutcome]:
    """Outcomes of run ``(seed, sample_index)`` for each fixed close time, from one flight.

    Equivalent to ``[capture.simulate(scenario, t, seed, sample_index, config=...,
    uncertainty=...) for t in close_times_s]`` (bit-identical ``physics_fields()``), but the
    flight before each close time is simulated once (see :class:`SharedFlight`).

    :param scenario: target distance, orientation, spin (None: nominal).
    :param close_times_s: close times (s), any order, repeats allowed; each in
        [0, ``config.closing.close_deadline_s``].
    :param seed: study seed.
    :param sample_index: index of the run in its study.
    :param config: model configuration (default seed Table 1).
    :param uncertainty: noise model (default ``config.uncertainty``).
    :return: one :class:`~capture.sim.CaptureOutcome` per close time, in the order given.
    :raises ValueError: naming a close time that is not finite or outside [0, deadline].
    """
    times = list(close_times_s)
    if not times:
        return []
    cfg = config if config is not None else CaptureConfig()
    deadline = cfg.closing.close_deadline_s
    for t in times:
        if isinstance(t, bool) or not isinstance(t, int | float | np.floating | np.integer):
            raise TypeError(f"close_times_s entry {t!r} must be a number of seconds")
        if not (math.isfinite(float(t)) and 0.0 <= float(t) <= deadline):
            raise ValueError(
                f"close_times_s entry {t!r} is outside the allowed range [0, {deadline:g}] s "
                "(closing.close_deadline_s)"
            )
    flight = SharedFlight(scenario, seed, sample_index, config=cfg, uncertainty=uncertainty)
    order = sorted(range(len(times)), key=lambda i: float(times[i]))
    out: list[CaptureOutcome | None] = [None] * len(times)
    for i in order:
        out[i] = flight.branch(float(times[i]))
    return [o for o in out if o is not None]
