"""capture: the MuJoCo tether-net capture simulation.

Model (:mod:`capture.model`) built from typed configs (:mod:`capture.config`, seed Table 1
defaults), scenarios and the DoE (:mod:`capture.scenario`, seed Table 4), the uncertainty model
(:mod:`capture.uncertainty`, seed Table 5), the Capture Quality Index (:mod:`capture.cqi`),
single runs (:mod:`capture.sim`) and many runs in ``mujoco.batch`` threads
(:mod:`capture.batch`).  This package imports nothing else from tethernet.
"""

from capture.batch import simulate_batch
from capture.config import CaptureConfig, ConfigError, preset
from capture.cqi import CQIResult, CQIWeights, compute_cqi, is_premature_closing
from capture.scenario import DOE_BOUNDS, DoESampler, Scenario
from capture.sim import (
    CaptureOutcome,
    CaptureSim,
    ClosingRule,
    Observation,
    TrueState,
    simulate,
    simulate_recorded,
)
from capture.uncertainty import UncertaintyModel

__all__ = [
    "DOE_BOUNDS",
    "CQIResult",
    "CQIWeights",
    "CaptureConfig",
    "CaptureOutcome",
    "CaptureSim",
    "ClosingRule",
    "ConfigError",
    "DoESampler",
    "Observation",
    "Scenario",
    "TrueState",
    "UncertaintyModel",
    "compute_cqi",
    "is_premature_closing",
    "preset",
    "simulate",
    "simulate_batch",
    "simulate_recorded",
]
