"""capture: the MuJoCo tether-net capture simulation.

Model (:mod:`capture.model`) built from typed configs (:mod:`capture.config`, seed Table 1
defaults), scenarios and the DoE (:mod:`capture.scenario`, seed Table 4), the uncertainty model
(:mod:`capture.uncertainty`, seed Table 5), the Capture Quality Index (:mod:`capture.cqi`),
single runs (:mod:`capture.sim`), many runs in ``mujoco.batch`` threads
(:mod:`capture.batch`; one run is a :class:`capture.runspec.RunSpec`), input checks
(:mod:`capture.validation`, :mod:`capture.settings`) and frames of a run
(:mod:`capture.render`).  This package imports nothing else from tethernet.
"""

from capture.batch import simulate_batch
from capture.config import (
    PRESETS,
    CaptureConfig,
    ChaserConfig,
    ClosingConfig,
    ConfigError,
    ContactConfig,
    CQIConfig,
    NetConfig,
    SimConfig,
    TargetConfig,
    TetherConfig,
    contact_preset,
    is_reduced_preset,
    preset,
)
from capture.cqi import (
    CONVENTIONS,
    Convention,
    CQIResult,
    CQIWeights,
    TargetProperties,
    compute_cqi,
    is_premature_closing,
    rescore,
)
from capture.render import (
    RenderError,
    RenderResult,
    available_gl_platform,
    render_frames,
    save_animation,
    save_filmstrip,
    save_render,
)
from capture.runspec import RunSpec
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
    "CONVENTIONS",
    "DOE_BOUNDS",
    "PRESETS",
    "CQIConfig",
    "CQIResult",
    "CQIWeights",
    "CaptureConfig",
    "CaptureOutcome",
    "CaptureSim",
    "ChaserConfig",
    "ClosingConfig",
    "ClosingRule",
    "ConfigError",
    "ContactConfig",
    "Convention",
    "DoESampler",
    "NetConfig",
    "Observation",
    "RenderError",
    "RenderResult",
    "RunSpec",
    "Scenario",
    "SimConfig",
    "TargetConfig",
    "TargetProperties",
    "TetherConfig",
    "TrueState",
    "UncertaintyModel",
    "available_gl_platform",
    "compute_cqi",
    "contact_preset",
    "is_premature_closing",
    "is_reduced_preset",
    "preset",
    "render_frames",
    "rescore",
    "save_animation",
    "save_filmstrip",
    "save_render",
    "simulate",
    "simulate_batch",
    "simulate_recorded",
]
