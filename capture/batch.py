"""Many capture runs at once, stepped on threads with ``mujoco.batch``.

Each run keeps its own :class:`~capture.sim.CaptureRun` (the same event logic as a serial
run); the batch steps every unfinished run to the earliest next event of any of them in one
call into MuJoCo's C code on ``nthread`` threads.  Because events fall on integer step counts
and ``mujoco.batch`` is bit-identical to a loop of ``mj_step``, every outcome equals the serial
:func:`capture.sim.simulate` result for the same arguments, at any thread count.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import mujoco
import mujoco.batch
import numpy as np
from numpy.typing import NDArray

from capture.config import CaptureConfig
from capture.runspec import RunSpec
from capture.sim import MUJOCO_RESET_REASON, CaptureOutcome, CaptureRun, compiled_model
from capture.uncertainty import UncertaintyModel

__all__ = ["BatchRow", "advance_batch", "simulate_batch"]


class BatchRow:
    """The :class:`~capture.sim.PhysicsRow` of simulation ``i`` in a ``mujoco.batch`` (live views).

    :param i: the simulation's index in the batch.
    :param arrays: the batch's bound ``qpos``, ``qvel``, ``ctrl``, ``eq_active``, ``time`` and
        expanded ``eq_data`` arrays, each ``(nsim, ...)``.
    :param dt: the timestep (s).

    The driver sets ``expected_step`` before each :meth:`CaptureRun.handle_events` so that a
    simulation MuJoCo reset (its clock disagrees) is reported as diverged.
    """

    FIELDS = ("qpos", "qvel", "ctrl", "eq_active", "eq_data", "time")

    def __init__(self, i: int, arrays: dict[str, NDArray[np.float64]], dt: float) -> None:
        self.i = i
        self.qpos, self.qvel, self.ctrl = arrays["qpos"][i], arrays["qvel"][i], arrays["ctrl"][i]
        self.eq_active, self.eq_data = arrays["eq_active"][i], arrays["eq_data"][i]
        self._time = arrays["time"]
        self._dt = dt
        self.expected_step = 0

    @staticmethod
    def bind(batch: mujoco.batch.Batch) -> dict[str, NDArray[np.float64]]:
        """The arrays a row needs, bound (and ``eq_data`` expanded) on ``batch``."""
        arrays = {name: batch.bind(name) for name in ("qpos", "qvel", "ctrl", "eq_active", "time")}
        arrays["eq_data"] = batch.expand("eq_data")
        return arrays

    def unstable(self) -> str:
        # MuJoCo resets a simulation whose accelerations blow up; its clock then disagrees.
        if abs(float(self._time[self.i]) - self.expected_step * self._dt) > 0.5 * self._dt:
            return MUJOCO_RESET_REASON
        return ""


def advance_batch(
    batch: mujoco.batch.Batch,
    runs: Sequence[CaptureRun],
    rows: Sequence[BatchRow],
    until: Sequence[int] | None = None,
) -> None:
    """Step every unfinished run of ``batch`` to its end (or to step ``until[i]``).

    The one stepping loop of ``mujoco.batch`` runs (:func:`simulate_batch` and the policy's
    ``BatchVecEnv``): each call into MuJoCo steps every active run up to the earliest next
    event of any of them, then each run handles its events.  A run MuJoCo reports as failed
    is recorded as diverged.

    :param batch: the batch; simulation ``i`` is ``runs[i]`` on ``rows[i]``.
    :param runs: one run per simulation of the batch (finished ones are skipped).
    :param rows: their :class:`BatchRow` views (``expected_step`` is kept up to date).
    :param until: per run, the step to stop at (None: run to the end).  A manual run (no
        closing rule) that passes its close deadline without closing is finished.
    """
    while True:
        active = [
            i for i, r in enumerate(runs) if not r.done and (until is None or r.step < until[i])
        ]
        if not active:
            return
        n = min(runs[i].steps_to_next_event(None if until is None else until[i]) for i in active)
        if n:
            try:
                batch.step(ids=np.asarray(active), nstep=n)
            except mujoco.batch.SimulationError as err:
                for j in err.ids:
                    runs[int(j)].diverged_reason = f"MuJoCo error: {batch.error(int(j))}"
                    runs[int(j)].done = True
        for i in active:
            run = runs[i]
            if run.done:
                continue
            rows[i].expected_step = run.step + n
            run.handle_events(n)
            # a manual run never reaches its deadline event: it ends there (a no-op otherwise)
            if run.end_step is None and run.step >= run.deadline_step:
                run.done = True


def _batch_config(runs: Sequence[RunSpec], config: CaptureConfig | None) -> CaptureConfig:
    """The one physics model of a batch: ``config``, else the runs' own, else the default."""
    own = {spec.config for spec in runs if spec.config is not None}
    if config is None:
        if len(own) > 1:
            raise ValueError(
                "the runs of one batch must share one CaptureConfig (the physics model); "
                "group them by config first"
            )
        return own.pop() if own else CaptureConfig()
    if own - {config}:
        raise ValueError("a run's config differs from the batch's config")
    return config


def simulate_batch(
    runs: Sequence[RunSpec],
    *,
    config: CaptureConfig | None = None,
    uncertainty: UncertaintyModel | None = None,
    nthread: int = 2,
) -> list[CaptureOutcome]:
    """Simulate ``runs`` together on ``nthread`` threads; outcomes in the order given.

    :param runs: the runs (scenario, closing rule, seed, sample index each); a run's own
        ``config`` must be the batch's, its own ``uncertainty`` overrides the batch's.
    :param config: model configuration shared by all runs (default: the runs' own, else seed
        Table 1).
    :param uncertainty: noise model of runs without their own (default ``config.uncertainty``).
    :param nthread: threads for ``mujoco.batch`` (1 = all in the calling thread).
    :return: one :class:`~capture.sim.CaptureOutcome` per run; each run's ``wall_time_s`` is
        the batch's wall time divided by the number of runs, its ``cpu_time_s`` the process's
        CPU time over the batch (every thread) divided by the number of runs.
    """
    if nthread < 1:
        raise ValueError(f"nthread = {nthread} must be >= 1")
    if not runs:
        return []
    config = _batch_config(runs, config)
    uncertainty = uncertainty if uncertainty is not None else config.uncertainty
    model, index = compiled_model(config)
    nsim = len(runs)
    # Process CPU time counts the batch's threads: per run, it is what a run costs a core.
    wall0, cpu0 = time.perf_counter(), time.process_time()
    batch = mujoco.batch.Batch(model, nsim=nsim, nthread=nthread)
    arrays = BatchRow.bind(batch)
    dt = float(model.opt.timestep)
    rows = [BatchRow(i, arrays, dt) for i in range(nsim)]
    controllers = [
        CaptureRun(
            model,
            index,
            config,
            rows[i],
            spec.scenario,
            spec.seed,
            spec.sample_index,
            spec.uncertainty if spec.uncertainty is not None else uncertainty,
            closing_rule=spec.closing_rule,
        )
        for i, spec in enumerate(runs)
    ]
    batch.forward()
    for run in controllers:
        run.start()
    advance_batch(batch, controllers, rows)
    wall = (time.perf_counter() - wall0) / nsim
    cpu = (time.process_time() - cpu0) / nsim
    outcomes = []
    for run in controllers:
        run.wall_time_s, run.cpu_time_s = wall, cpu
        outcomes.append(run.outcome())
    return outcomes
