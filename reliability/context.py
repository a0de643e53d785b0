"""Where the runs of a study go: :class:`MonteCarlo`, one context for every Monte Carlo function.

:func:`reliability.estimate`, :func:`surrogates.grid_search`, :func:`surrogates.evaluate_point`,
:func:`surrogates.optimise_close_time`, :func:`surrogates.fit_scenario_aware` and
:func:`reliability.sensitivity` take one ``mc=MonteCarlo(...)``: the config, uncertainty,
runner, store, study name and simulator of their runs::

    from reliability import MonteCarlo, estimate
    from reliability.runners import BatchRunner

    mc = MonteCarlo(config=preset("small"), runner=BatchRunner(2), store="runs.sqlite")
    est = estimate(16.0, Scenario(), n=100, mc=mc)
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from capture.config import CaptureConfig
from capture.sim import simulate as capture_simulate
from capture.uncertainty import UncertaintyModel
from capture.validation import check_type
from reliability.runners import Runner, SerialRunner, Simulator
from reliability.store import ResultStore

__all__ = ["MonteCarlo", "monte_carlo_or_default", "settings_or_default"]


@dataclass(frozen=True)
class MonteCarlo:
    """How and where the runs of a Monte Carlo study are done and kept.

    :param config: model configuration (None: seed Table 1, ``CaptureConfig()``).
    :param uncertainty: noise model (None: ``config.uncertainty``).
    :param runner: where runs execute (None: a :class:`~reliability.runners.SerialRunner`).
    :param store: a :class:`~reliability.store.ResultStore` or a path to one (None: runs are
        not kept); finished runs are loaded instead of rerun, so a killed study resumes.
    :param study: study name in the store (None: each function's default, e.g. ``"default"``
        for :func:`~reliability.estimate`, ``"bo"`` for the optimiser).
    :param simulator: what a run is (None: :func:`capture.simulate`; a callable with its
        signature, e.g. :class:`reliability.synthetic.BernoulliSimulator`).
    """

    config: CaptureConfig | None = None
    uncertainty: UncertaintyModel | None = None
    runner: Runner | None = None
    store: ResultStore | str | Path | None = None
    study: str | None = None
    simulator: Simulator | None = None

    def __post_init__(self) -> None:
        for field, expected, what in (
            ("config", CaptureConfig, "a CaptureConfig"),
            ("uncertainty", UncertaintyModel, "an UncertaintyModel"),
            ("runner", Runner, "a reliability Runner"),
        ):
            check_type(field, getattr(self, field), expected, what, none_ok=True)
        if self.study is not None and not isinstance(self.study, str):
            raise TypeError(f"study must be a string, got {self.study!r}")

    # ---- resolved values ----------------------------------------------------------------
    @property
    def capture_config(self) -> CaptureConfig:
        """The model configuration, default filled in."""
        return self.config if self.config is not None else CaptureConfig()

    @property
    def noise(self) -> UncertaintyModel:
        """The noise model, default (``capture_config.uncertainty``) filled in."""
        return self.uncertainty if self.uncertainty is not None else self.capture_config.uncertainty

    @property
    def run_with(self) -> Runner:
        """The runner, default (a new :class:`SerialRunner`) filled in."""
        return self.runner if self.runner is not None else SerialRunner()

    @property
    def sim(self) -> Simulator:
        """The simulator, default (:func:`capture.simulate`) filled in."""
        return self.simulator if self.simulator is not None else capture_simulate

    def study_name(self, default: str) -> str:
        """The study name, or ``default`` (the calling function's) if none was given."""
        return self.study if self.study is not None else default

    def replace(self, **changes: Any) -> MonteCarlo:
        """A copy with fields replaced, e.g. ``mc.replace(study="bo:confirm")``."""
        return dataclasses.replace(self, **changes)

    @contextmanager
    def opened(self) -> Iterator[MonteCarlo]:
        """This context with its store opened: a path is opened as a
        :class:`~reliability.store.ResultStore` for the block and closed after it; a store
        object given by the caller is used as is (and left open)."""
        if self.store is None or isinstance(self.store, ResultStore):
            yield self
            return
        db = ResultStore(self.store)
        try:
            yield self.replace(store=db)
        finally:
            db.close()

    @property
    def result_store(self) -> ResultStore | None:
        """The store, if it is open (inside :meth:`opened`); a bare path raises."""
        if self.store is None or isinstance(self.store, ResultStore):
            return self.store
        raise RuntimeError("MonteCarlo.store is a path: use it inside `with mc.opened()`")


def monte_carlo_or_default(mc: MonteCarlo | None) -> MonteCarlo:
    """``mc``, or ``MonteCarlo()`` (every default) if it is None.

    :raises TypeError: if ``mc`` is not a :class:`MonteCarlo`.
    """
    if mc is None:
        return MonteCarlo()
    if not isinstance(mc, MonteCarlo):
        raise TypeError(f"mc must be a MonteCarlo, got {type(mc).__name__}")
    return mc


_S = TypeVar("_S")


def settings_or_default(
    settings_type: type[_S], settings: _S | None, *, caller: str, default: _S | None = None
) -> _S:
    """``settings``, or ``default`` (else ``settings_type()``) if it is None.

    :param settings_type: a dataclass of settings (e.g. :class:`surrogates.BOSettings`).
    :param caller: the public function's name, for the message.
    :raises TypeError: if ``settings`` is not a ``settings_type``.
    """
    if settings is None:
        return default if default is not None else settings_type()
    if not isinstance(settings, settings_type):
        raise TypeError(
            f"{caller}(): settings must be an instance of {settings_type.__name__}, got "
            f"{type(settings).__name__}"
        )
    return settings
