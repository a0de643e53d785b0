"""Runners: one interface that executes capture runs serially, on threads, processes or a cluster.

A :class:`~capture.runspec.RunSpec` is one run (a *task* of a runner): what
:func:`capture.simulate` takes (scenario, closing rule, seed, sample index, config,
uncertainty).  Every runner's :meth:`Runner.run` returns one
:class:`~capture.sim.CaptureOutcome` per task, *in task order*, and because every random draw
of a run is fixed by its ``(seed, sample_index)``
(:func:`capture.uncertainty.run_seed_sequence`) all runners give identical outcomes
(:meth:`~capture.sim.CaptureOutcome.physics_fields`) for the same tasks:

=====================  ===================================================================
:class:`SerialRunner`  one run after another in this process
:class:`BatchRunner`   many runs at once in ``mujoco.batch`` threads (:mod:`capture.batch`)
:class:`LokyRunner`    joblib worker processes (backend ``"loky"``)
:class:`DaskRunner`    a ``dask.distributed`` cluster through joblib's Dask backend
=====================  ===================================================================

What is run is the *simulator*: by default :func:`capture.simulate`; any callable with its
signature can stand in (synthetic models for tests; see :mod:`reliability.synthetic`).  It must
be picklable for the process and cluster runners.

Example::

    from capture import Scenario
    from capture import RunSpec
    from reliability.runners import make_runner

    tasks = [RunSpec(Scenario(distance_m=30.0), 16.0, seed=0, sample_index=i) for i in range(4)]
    with make_runner("loky", workers=2) as runner:
        outcomes = runner.run(tasks)
"""

from __future__ import annotations

import functools
import math
import os
import threading
from abc import ABC
from collections.abc import Callable, Sequence
from typing import Any, ClassVar, Protocol, TypeVar

from capture.batch import simulate_batch
from capture.config import CaptureConfig
from capture.runspec import RunSpec
from capture.scenario import Scenario
from capture.sim import CaptureOutcome, ClosingRule
from capture.sim import simulate as capture_simulate
from capture.uncertainty import UncertaintyModel
from capture.validation import check_int
from reliability._lifetime import ClosesOnExit
from reliability._progress import progress_bar

__all__ = [
    "BACKENDS",
    "BatchRunner",
    "DaskRunner",
    "LokyRunner",
    "RunSpec",
    "Runner",
    "SchedulerUnreachableError",
    "SerialRunner",
    "Simulator",
    "make_runner",
    "run_task",
    "simulator_id",
]

#: Backend names accepted by :func:`make_runner`.
BACKENDS: tuple[str, ...] = ("serial", "batch", "loky", "dask")


class Simulator(Protocol):
    """A callable with the signature of :func:`capture.simulate` (extra keywords optional)."""

    def __call__(
        self,
        scenario: Scenario | None,
        closing_rule: ClosingRule,
        seed: int = 0,
        sample_index: int = 0,
        *,
        config: CaptureConfig | None = None,
        uncertainty: UncertaintyModel | None = None,
    ) -> CaptureOutcome: ...


class SchedulerUnreachableError(ConnectionError):
    """The Dask scheduler could not be reached; the message says where and how long we tried."""


def simulator_id(simulator: Simulator) -> str:
    """A stable name of ``simulator`` (part of a stored study's identity).

    An object's ``simulator_id`` attribute if it has one; else ``module.qualname`` of a
    function (``"capture.sim.simulate"``); else the class's ``module.qualname`` and ``repr``
    (give callable objects a readable, address-free ``repr`` or a ``simulator_id``).
    """
    explicit = getattr(simulator, "simulator_id", None)
    if isinstance(explicit, str):
        return explicit
    qualname = getattr(simulator, "__qualname__", None)
    if isinstance(qualname, str):
        return f"{getattr(simulator, '__module__', '?')}.{qualname}"
    cls = type(simulator)
    return f"{cls.__module__}.{cls.__qualname__}:{simulator!r}"


def run_task(task: RunSpec, simulator: Simulator = capture_simulate) -> CaptureOutcome:
    """Run one task with ``simulator`` (what every runner's workers call)."""
    outcome = simulator(
        task.scenario,
        task.closing_rule,
        task.seed,
        task.sample_index,
        config=task.config,
        uncertainty=task.uncertainty,
    )
    if not isinstance(outcome, CaptureOutcome):
        raise TypeError(
            f"the simulator must return a CaptureOutcome, got {type(outcome).__name__} "
            f"for sample_index {task.sample_index}"
        )
    if outcome.sample_index != task.sample_index or outcome.seed != task.seed:
        raise ValueError(
            f"the simulator returned seed={outcome.seed}, sample_index={outcome.sample_index} "
            f"for a task with seed={task.seed}, sample_index={task.sample_index}"
        )
    return outcome


#: Seconds between a worker's checks that the process that started it is still alive.
PARENT_POLL_S = 0.5
_watchdog_lock = threading.Lock()
_watchdog_started = False


def _exit_with_parent() -> None:
    """In a worker process: start (once) a daemon thread that ends this process as soon as
    its parent is gone (it is then re-parented, so ``os.getppid()`` changes).

    loky's reusable workers otherwise wait for their idle timeout (minutes) after a parent
    killed with ``kill -9`` (issue 13); only worker processes call this, never the process a
    user started.
    """
    global _watchdog_started
    with _watchdog_lock:
        if _watchdog_started:
            return
        _watchdog_started = True
    parent = os.getppid()

    def watch() -> None:
        import time

        while os.getppid() == parent:
            time.sleep(PARENT_POLL_S)
        os._exit(3)

    threading.Thread(target=watch, name="tethernet-parent-watchdog", daemon=True).start()


Item = TypeVar("Item")
Result = TypeVar("Result")


def _in_worker(work: Callable[[Item], Result], item: Item) -> Result:
    """``work(item)`` in a worker process that exits with its parent."""
    _exit_with_parent()
    return work(item)


def _check_workers(name: str, value: Any) -> int:
    return check_int(name, value, minimum=1)


class Runner(ClosesOnExit, ABC):
    """Executes :class:`RunSpec` lists; subclasses differ only in where the runs happen.

    :param progress: draw a progress bar with ETA on stderr during :meth:`run` (default off).

    Runners that hold resources (worker pools, cluster connections) release them in
    :meth:`close`; every runner is a context manager.
    """

    #: Backend name (as accepted by :func:`make_runner`).
    name: ClassVar[str] = ""

    def __init__(self, *, progress: bool = False) -> None:
        self.progress = bool(progress)

    @property
    def n_workers(self) -> int:
        """How many runs this runner executes at once."""
        return 1

    def run(
        self,
        tasks: Sequence[RunSpec],
        *,
        simulator: Simulator | None = None,
        progress: bool | None = None,
        on_done: Callable[[int], None] | None = None,
    ) -> list[CaptureOutcome]:
        """Run ``tasks``; returns their outcomes in task order.

        :param tasks: the runs.
        :param simulator: what to run (default :func:`capture.simulate`).
        :param progress: override the runner's ``progress`` setting for this call.
        :param on_done: called with the number of runs just finished, as they finish.
        :return: ``len(tasks)`` outcomes, ``outcomes[i]`` of ``tasks[i]``.
        """
        tasks = list(tasks)
        for i, task in enumerate(tasks):
            if not isinstance(task, RunSpec):
                raise TypeError(f"tasks[{i}] must be a RunSpec, got {type(task).__name__}")
        sim: Simulator = simulator if simulator is not None else capture_simulate
        self._check_simulator(sim)
        if not tasks:
            return []
        show = self.progress if progress is None else bool(progress)
        with progress_bar(len(tasks), f"{self.name} x{self.n_workers}", show) as bar:

            def done(k: int) -> None:
                bar.advance(k)
                if on_done is not None:
                    on_done(k)

            outcomes = self._run(tasks, sim, done)
        if len(outcomes) != len(tasks):  # pragma: no cover - a backend bug
            raise RuntimeError(f"{self.name} runner returned {len(outcomes)} of {len(tasks)}")
        return outcomes

    def map(
        self,
        work: Callable[[Item], Result],
        items: Sequence[Item],
        *,
        on_done: Callable[[int], None] | None = None,
    ) -> list[Result]:
        """``[work(item) for item in items]``, computed where this runner runs captures, in
        item order: the general form of :meth:`run`, for work other than one capture a task
        (for instance one counterfactual flight that serves several closing rules,
        :mod:`reliability.rule_flights`).  ``work`` and the items must be picklable for the
        process and cluster runners; the batch runner computes them here, one at a time.

        :param on_done: called with the number of items just finished, as they finish.
        """
        items = list(items)
        if not items:
            return []
        return self._map(work, items, on_done if on_done is not None else (lambda k: None))

    def _map(
        self, work: Callable[[Item], Result], items: list[Item], done: Callable[[int], None]
    ) -> list[Result]:
        """:meth:`map`'s work (here: in this process, in order)."""
        results = []
        for item in items:
            results.append(work(item))
            done(1)
        return results

    def _check_simulator(self, simulator: Simulator) -> None:
        """Raise if this runner cannot execute ``simulator``."""
        if not callable(simulator):
            raise TypeError(f"simulator must be callable, got {simulator!r}")

    def _run(
        self, tasks: list[RunSpec], simulator: Simulator, done: Callable[[int], None]
    ) -> list[CaptureOutcome]:
        """Run the (validated, non-empty) tasks; call ``done(k)`` as runs finish.  Here: each
        task's :func:`run_task` as one item of :meth:`_map` (where the backend maps)."""
        return self._map(functools.partial(run_task, simulator=simulator), tasks, done)

    def close(self) -> None:
        """Release worker pools / connections (no-op here)."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}(n_workers={self.n_workers})"


class SerialRunner(Runner):
    """Runs tasks one after another in the calling process (the reference)."""

    name = "serial"


class BatchRunner(Runner):
    """Runs tasks together in ``mujoco.batch`` threads (:func:`capture.batch.simulate_batch`).

    Tasks sharing a (config, uncertainty) pair are stepped as one batch (in chunks of
    ``chunk_size``); tasks that each have their own uncertainty model (a noise sensitivity
    study) therefore run one at a time: prefer :class:`LokyRunner` there.

    :param nthread: threads stepping the batch (>= 1).
    :param chunk_size: at most this many runs per ``mujoco.batch`` (None: all tasks of a group
        at once); smaller chunks update the progress bar more often.
    :param progress: draw a progress bar.

    Only capture's own physics can run here: a custom ``simulator`` is refused.
    """

    name = "batch"

    def __init__(
        self, nthread: int = 2, *, chunk_size: int | None = None, progress: bool = False
    ) -> None:
        super().__init__(progress=progress)
        self.nthread = _check_workers("nthread", nthread)
        self.chunk_size = None if chunk_size is None else _check_workers("chunk_size", chunk_size)

    @property
    def n_workers(self) -> int:
        return self.nthread

    def _check_simulator(self, simulator: Simulator) -> None:
        if simulator is not capture_simulate:
            raise ValueError(
                f"BatchRunner steps capture's own physics in mujoco.batch threads and cannot "
                f"run a custom simulator ({simulator_id(simulator)}); use SerialRunner, "
                "LokyRunner or DaskRunner for it"
            )

    def _run(
        self, tasks: list[RunSpec], simulator: Simulator, done: Callable[[int], None]
    ) -> list[CaptureOutcome]:
        # One mujoco.batch per physics model; noise models may differ run by run.
        groups: dict[CaptureConfig, list[int]] = {}
        for i, task in enumerate(tasks):
            groups.setdefault(task.resolved()[0], []).append(i)
        outcomes: list[CaptureOutcome | None] = [None] * len(tasks)
        for config, idx in groups.items():
            step = self.chunk_size or len(idx)
            for start in range(0, len(idx), step):
                chunk = idx[start : start + step]
                results = simulate_batch(
                    [tasks[i] for i in chunk], config=config, nthread=self.nthread
                )
                for i, out in zip(chunk, results, strict=True):
                    outcomes[i] = out
                done(len(chunk))
        return [o for o in outcomes if o is not None]

    def __repr__(self) -> str:
        return f"BatchRunner(nthread={self.nthread}, chunk_size={self.chunk_size})"


def _import_joblib(backend: str) -> Any:
    try:
        import joblib
    except ImportError as err:  # pragma: no cover - depends on the environment
        raise ImportError(
            f"the {backend!r} runner needs joblib: pip install 'tethernet[parallel]'"
        ) from err
    return joblib


class LokyRunner(Runner):
    """Runs tasks in joblib worker processes (backend ``"loky"``; the pool is reused).

    :param n_jobs: worker processes (>= 1).
    :param progress: draw a progress bar.

    The simulator, closing rules and configs are pickled (cloudpickle) to the workers; each
    worker compiles the model once per config and keeps it.  A worker exits within
    :data:`PARENT_POLL_S` of its parent's death (even a ``kill -9``), busy or idle.
    """

    name = "loky"

    def __init__(self, n_jobs: int = 2, *, progress: bool = False) -> None:
        super().__init__(progress=progress)
        self.n_jobs = _check_workers("n_jobs", n_jobs)
        self._joblib = _import_joblib("loky")

    @property
    def n_workers(self) -> int:
        return self.n_jobs

    def _map(
        self, work: Callable[[Item], Result], items: list[Item], done: Callable[[int], None]
    ) -> list[Result]:
        jl = self._joblib
        parallel = jl.Parallel(n_jobs=self.n_jobs, backend="loky", return_as="generator")
        results = []
        for out in parallel(jl.delayed(_in_worker)(work, item) for item in items):
            results.append(out)
            done(1)
        return results

    def __repr__(self) -> str:
        return f"LokyRunner(n_jobs={self.n_jobs})"


class DaskRunner(Runner):
    """Runs tasks on a ``dask.distributed`` cluster through joblib's Dask backend.

    :param scheduler_address: address of a running scheduler (``"tcp://host:8786"``); with
        neither it nor ``client``, a local cluster of ``n_workers`` single-threaded worker
        processes on 127.0.0.1 is started (and shut down by :meth:`close`).
    :param client: an existing ``dask.distributed.Client`` to use (not closed by :meth:`close`).
    :param n_workers: worker processes of the local cluster (>= 1; only without address/client).
    :param timeout_s: how long to try to reach the scheduler before giving up (s, > 0).
    :param progress: draw a progress bar.

    :raises SchedulerUnreachableError: if the scheduler does not answer within ``timeout_s``.
    """

    name = "dask"

    def __init__(
        self,
        scheduler_address: str | None = None,
        *,
        client: Any = None,
        n_workers: int = 2,
        timeout_s: float = 10.0,
        progress: bool = False,
    ) -> None:
        super().__init__(progress=progress)
        if scheduler_address is not None and client is not None:
            raise ValueError("give DaskRunner a scheduler_address or a client, not both")
        if not (isinstance(timeout_s, int | float) and math.isfinite(timeout_s) and timeout_s > 0):
            raise ValueError(f"timeout_s = {timeout_s!r} must be a number of seconds > 0")
        self._joblib = _import_joblib("dask")
        try:
            import distributed
        except ImportError as err:  # pragma: no cover - depends on the environment
            raise ImportError(
                "the 'dask' runner needs dask.distributed: pip install 'tethernet[parallel]'"
            ) from err
        self._cluster: Any = None
        self._owns_client = client is None
        self.scheduler_address = scheduler_address
        if client is not None:
            self.client = client
        elif scheduler_address is not None:
            try:
                self.client = distributed.Client(
                    scheduler_address, timeout=f"{timeout_s}s", set_as_default=False
                )
            except (OSError, TimeoutError) as err:
                detail = " ".join(str(err).split())
                raise SchedulerUnreachableError(
                    f"cannot reach the Dask scheduler at {scheduler_address!r} within "
                    f"{timeout_s:g} s ({type(err).__name__}: {detail}); check the address "
                    "or start one with `dask scheduler`"
                ) from None
        else:
            import logging

            n = _check_workers("n_workers", n_workers)
            self._cluster = distributed.LocalCluster(
                n_workers=n,
                processes=True,
                threads_per_worker=1,
                host="127.0.0.1",
                dashboard_address=None,
                silence_logs=logging.ERROR,
            )
            self.client = distributed.Client(self._cluster, set_as_default=False)

    @property
    def n_workers(self) -> int:
        try:
            return max(1, len(self.client.scheduler_info()["workers"]))
        except Exception:  # pragma: no cover - a closed client
            return 1

    def _map(
        self, work: Callable[[Item], Result], items: list[Item], done: Callable[[int], None]
    ) -> list[Result]:
        jl = self._joblib
        results = []
        with jl.parallel_config(backend="dask", client=self.client):
            parallel = jl.Parallel(n_jobs=-1, return_as="generator")
            for out in parallel(jl.delayed(_in_worker)(work, item) for item in items):
                results.append(out)
                done(1)
        return results

    def close(self) -> None:
        """Close the client (if this runner opened it) and the local cluster (if any)."""
        if self._owns_client and getattr(self, "client", None) is not None:
            self.client.close()
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    def __repr__(self) -> str:
        where = self.scheduler_address or ("local cluster" if self._cluster else "client")
        return f"DaskRunner({where!r})"


def make_runner(
    backend: str,
    workers: int = 1,
    scheduler: str | None = None,
    *,
    progress: bool = False,
    timeout_s: float = 10.0,
) -> Runner:
    """Build a runner by backend name (what the CLI's ``--backend`` / ``--workers`` select).

    :param backend: one of :data:`BACKENDS`: ``"serial"``, ``"batch"`` (mujoco.batch threads),
        ``"loky"`` (processes), ``"dask"`` (cluster).
    :param workers: threads (batch), processes (loky) or local-cluster workers (dask without a
        scheduler); must be 1 for serial.
    :param scheduler: Dask scheduler address (dask only; None starts a local cluster).
    :param progress: draw progress bars.
    :param timeout_s: Dask connection timeout (s).
    :raises ValueError: on an unknown backend or bad worker count.
    :raises SchedulerUnreachableError: if the Dask scheduler cannot be reached.
    """
    if backend not in BACKENDS:
        allowed = ", ".join(repr(b) for b in BACKENDS)
        raise ValueError(
            f"backend = {backend!r} is not a known runner; allowed backends: {allowed}"
        )
    workers = _check_workers("workers", workers)
    if scheduler is not None and backend != "dask":
        raise ValueError(
            f"scheduler = {scheduler!r} is only used with backend 'dask' (got {backend!r})"
        )
    if backend == "serial":
        if workers != 1:
            raise ValueError(
                f"workers = {workers} but backend 'serial' runs one at a time; use "
                "backend 'batch' or 'loky' for more workers"
            )
        return SerialRunner(progress=progress)
    if backend == "batch":
        return BatchRunner(workers, progress=progress)
    if backend == "loky":
        return LokyRunner(workers, progress=progress)
    return DaskRunner(scheduler, n_workers=workers, timeout_s=timeout_s, progress=progress)
