"""One run, described once: :class:`RunSpec` (scenario, closing rule, seed, sample index).

The same frozen record is what :func:`capture.batch.simulate_batch` steps, what every
:class:`reliability.runners.Runner` executes and
what a study's runs are made of; with its ``(seed, sample_index)`` every random draw of the run
is fixed (:func:`capture.uncertainty.run_seed_sequence`).
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass

from capture.config import CaptureConfig
from capture.scenario import Scenario
from capture.sim import ClosingRule
from capture.uncertainty import UncertaintyModel
from capture.validation import check_type

__all__ = ["RunSpec"]


@dataclass(frozen=True)
class RunSpec:
    """One capture run: the arguments of :func:`capture.simulate`.

    :param scenario: initial target state.
    :param closing_rule: close time in s, a callable of the observation, or None (never close).
    :param seed: study seed (non-negative int); with ``sample_index`` it fixes every draw.
    :param sample_index: index of the run in its study (non-negative int).
    :param config: model configuration (None: seed Table 1 defaults, or the batch's).
    :param uncertainty: noise model of this run (None: ``config.uncertainty``, or the batch's);
        per run so that a sensitivity study can vary the noise margins run by run.
    """

    scenario: Scenario
    closing_rule: ClosingRule
    seed: int
    sample_index: int
    config: CaptureConfig | None = None
    uncertainty: UncertaintyModel | None = None

    def __post_init__(self) -> None:
        cls = type(self).__name__
        check_type(f"{cls}.scenario", self.scenario, Scenario, "a Scenario")
        for name in ("seed", "sample_index"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 0:
                raise ValueError(f"{cls}.{name} = {value!r} must be a non-negative int")
            object.__setattr__(self, name, int(value))
        check_type(
            f"{cls}.config", self.config, CaptureConfig, "a CaptureConfig or None", none_ok=True
        )
        check_type(
            f"{cls}.uncertainty",
            self.uncertainty,
            UncertaintyModel,
            "an UncertaintyModel or None",
            none_ok=True,
        )

    def resolved(self) -> tuple[CaptureConfig, UncertaintyModel]:
        """The (config, uncertainty) this run uses on its own, defaults filled in."""
        config = self.config if self.config is not None else CaptureConfig()
        unc = self.uncertainty if self.uncertainty is not None else config.uncertainty
        return config, unc
