"""Where a study's runs execute: the ``[runner]`` settings every study shares.

Every study command (``reliability``, ``sensitivity``, ``baseline``, ``report``, ``evaluate``)
takes the same runner options (``--backend``, ``--workers``, ``--scheduler``,
``--scheduler-timeout-s``) and every study TOML file the same ``[runner]`` section with the
same fields; both end in a :class:`RunnerSettings`, validated by one function.

Example::

    settings = RunnerSettings(backend="dask", scheduler="tcp://10.0.0.5:8786")
    with settings.make_runner() as runner:
        mc = reliability.MonteCarlo(runner=runner)
        est = reliability.estimate(16.0, DoESampler(), 100, 0, mc=mc)
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any, Protocol

from capture.settings import setting
from capture.validation import InputError, check_choice, check_float, check_int

if TYPE_CHECKING:
    from capture.outputs import OutputDir
    from reliability.runners import Runner
    from studies.outputs import JSONObject

__all__ = [
    "RUNNER_KEYS",
    "HasRunner",
    "RunnerSettings",
    "claimed_runner",
    "runner_setting",
]

#: The backends of :func:`reliability.runners.make_runner` (kept here so that validating a
#: settings file does not import the runners).
BACKENDS: tuple[str, ...] = ("serial", "batch", "loky", "dask")

#: Most workers a runner may be asked for (threads, processes or local Dask workers).
MAX_WORKERS = 1024


class _RunnerFields(Protocol):
    """A study's settings with the ``[runner]`` fields."""

    @property
    def backend(self) -> str: ...
    @property
    def workers(self) -> int: ...
    @property
    def scheduler(self) -> str | None: ...
    @property
    def scheduler_timeout_s(self) -> float: ...


@dataclass(frozen=True)
class RunnerSettings:
    """The runner of a study (the fields of a ``[runner]`` section).

    :param backend: ``"serial"``, ``"batch"`` (mujoco.batch threads), ``"loky"`` (worker
        processes) or ``"dask"`` (a dask.distributed cluster).
    :param workers: threads (batch), processes (loky) or local Dask workers; 1 for serial.
    :param scheduler: address of a running Dask scheduler (``tcp://host:port``; backend dask
        only); None starts a local cluster of ``workers`` processes.
    :param scheduler_timeout_s: how long to try to reach the scheduler, in s.
    :param where: how messages name the settings (e.g. ``"baseline.toml [runner]"``).
    """

    backend: str = "batch"
    workers: int = 2
    scheduler: str | None = None
    scheduler_timeout_s: float = 10.0
    where: str = "[runner]"

    def __post_init__(self) -> None:
        w = self.where
        check_choice(f"{w} backend", self.backend, BACKENDS)
        check_int(f"{w} workers", self.workers, minimum=1, maximum=MAX_WORKERS)
        check_float(
            f"{w} scheduler_timeout_s", self.scheduler_timeout_s, minimum=0.0,
            exclusive_minimum=True, maximum=3600.0,
        )  # fmt: skip
        if self.scheduler is not None:
            if not isinstance(self.scheduler, str) or not self.scheduler.strip():
                raise InputError(f"{w} scheduler = {self.scheduler!r}: expected an address")
            if self.backend != "dask":
                raise InputError(
                    f"{w} scheduler = {self.scheduler!r} is only used with backend 'dask' "
                    f"(backend = {self.backend!r})"
                )
        if self.backend == "serial" and self.workers != 1:
            raise InputError(f"{w} workers = {self.workers}: backend 'serial' runs one")

    @classmethod
    def of(cls, settings: _RunnerFields, where: str = "[runner]") -> RunnerSettings:
        """The runner fields (``backend``, ``workers``, ``scheduler``,
        ``scheduler_timeout_s``) of a study's settings object."""
        return cls(
            settings.backend,
            settings.workers,
            settings.scheduler,
            settings.scheduler_timeout_s,
            where=where,
        )

    def to_dict(self) -> JSONObject:
        """The section's fields (``where`` left out)."""
        return {k: getattr(self, k) for k in RUNNER_KEYS}

    def make_runner(self) -> Runner:
        """The :class:`reliability.Runner` these settings describe (a context manager).

        :raises InputError: when the scheduler cannot be reached or an extra is missing.
        """
        from reliability.runners import make_runner

        try:
            return make_runner(
                self.backend, self.workers, self.scheduler, timeout_s=self.scheduler_timeout_s
            )
        except (ConnectionError, ImportError, OSError) as err:
            raise InputError(str(err)) from err


class HasRunner:
    """Base of a study's settings dataclass that has the ``[runner]`` fields (``backend``,
    ``workers``, ``scheduler``, ``scheduler_timeout_s``): gives it :attr:`runner`."""

    @property
    def runner(self: _RunnerFields) -> RunnerSettings:
        """The ``[runner]`` settings."""
        return RunnerSettings.of(self)


#: The keys of a ``[runner]`` section.
RUNNER_KEYS: tuple[str, ...] = tuple(f.name for f in fields(RunnerSettings) if f.name != "where")


def runner_setting(name: str) -> Any:  # a dataclass field, as dataclasses.field() is typed
    """The settings-dataclass field of ``[runner] name`` (one of :data:`RUNNER_KEYS`) with
    :class:`RunnerSettings`'s default; :class:`RunnerSettings` checks its value."""
    default = {f.name: f.default for f in fields(RunnerSettings)}[name]
    return setting(default, toml=f"runner.{name}", kind="", unit="s" if name.endswith("_s") else "")


@contextmanager
def claimed_runner(out: OutputDir, settings: RunnerSettings) -> Iterator[Runner]:
    """A study's runner (:meth:`RunnerSettings.make_runner`), closed on exit; once it has
    started, the checked output folder ``out`` (:func:`capture.outputs.check_output_dir`) is
    claimed, so that ``--force``'s removals happen only when the inputs and the runner are
    good."""
    from capture.outputs import claim_output_dir

    with settings.make_runner() as runner:
        claim_output_dir(out)
        yield runner
