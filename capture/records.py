"""What one capture run sees and returns: :class:`Observation`, :class:`TrueState`,
:class:`Trajectory`, :class:`CaptureOutcome`, and what may decide when to close
(:data:`ClosingRule`).  :mod:`capture.sim` produces them (and re-exports them)."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from capture.config import CaptureConfig

__all__ = [
    "TIMING_FIELDS",
    "CaptureOutcome",
    "ClosingRule",
    "EpisodicClosingRule",
    "Observation",
    "Trajectory",
    "TrueState",
    "physics_record",
]

FloatArray = NDArray[np.float64]

#: The fields of an outcome record that measure the machine, not the physics: they differ
#: between two runs of the same seed and are left out when records are compared.
TIMING_FIELDS = ("wall_time_s", "cpu_time_s")


def physics_record(record: Mapping[str, Any]) -> dict[str, Any]:
    """An outcome record (``CaptureOutcome.to_dict()`` form, or a stored one) without its
    timings (:data:`TIMING_FIELDS`): what must be identical for the same seed."""
    return {k: v for k, v in record.items() if k not in TIMING_FIELDS}


@dataclass(frozen=True)
class Observation:
    """What the chaser's sensors report (seed Table 2), physical units, noise applied.

    :ivar time_s: simulation time (s).
    :ivar target_position_m: (3,) estimated target centre of mass (one-shot noise).
    :ivar target_orientation_rad: (3,) target Euler angles, scipy "xyz" (step-wise noise).
    :ivar target_angular_velocity_rad_s: (3,) world-frame angular velocity (step-wise noise).
    :ivar corner_positions_m: (4, 3) corner-mass positions (step-wise noise).
    :ivar closure_flag: whether closing has been commanded (seed f_C).
    :ivar launch_velocity_m_s: (3,) the commanded launch velocity V_eb; the actuation error
        that made the real launch differ is unknown to the chaser.
    """

    time_s: float
    target_position_m: FloatArray
    target_orientation_rad: FloatArray
    target_angular_velocity_rad_s: FloatArray
    corner_positions_m: FloatArray
    closure_flag: bool
    launch_velocity_m_s: FloatArray

    #: Length of :meth:`as_vector`.
    SIZE = 1 + 3 + 3 + 3 + 12 + 1 + 3

    def as_vector(self) -> FloatArray:
        """(26,) flat vector: time, target pos, orientation, angular velocity, corners (12),
        closure flag, launch velocity."""
        return np.concatenate(
            [
                [self.time_s],
                self.target_position_m,
                self.target_orientation_rad,
                self.target_angular_velocity_rad_s,
                self.corner_positions_m.ravel(),
                [1.0 if self.closure_flag else 0.0],
                self.launch_velocity_m_s,
            ]
        )


@dataclass(frozen=True)
class TrueState:
    """The simulator's true state, for rewards and diagnostics (not available to sensors).

    :ivar node_positions_m: (N, 3) net node positions.
    :ivar net_com_m: (3,) net centre of mass (corner masses included).
    :ivar target_quaternion_wxyz: (4,) target orientation.
    :ivar target_angular_velocity_rad_s: (3,) world frame.
    :ivar corner_positions_m: (4, 3).
    """

    time_s: float
    node_positions_m: FloatArray
    net_com_m: FloatArray
    target_position_m: FloatArray
    target_quaternion_wxyz: FloatArray
    target_angular_velocity_rad_s: FloatArray
    corner_positions_m: FloatArray
    closure_flag: bool
    closing_started: bool
    n_locked: int


class EpisodicClosingRule(Protocol):
    """A closing rule with per-run state (e.g. one that fixes a close time from the first
    observation, or a stochastic policy).  Each run calls :meth:`new_episode` once, before its
    first decision, with its ``(seed, sample_index)``, and asks the returned callable at every
    decision; so one rule object can serve many runs at once (batch and process runners)
    without their states mixing, and a rule that draws random numbers can seed them from the
    run's identity (the same draws on any backend and worker count)."""

    def new_episode(self, seed: int, sample_index: int) -> Callable[[Observation], bool]: ...


#: A closing rule: a fixed close time in seconds, a callable deciding from each observation
#: whether to close now, an :class:`EpisodicClosingRule`, or None (never close).
ClosingRule = float | int | Callable[[Observation], bool] | EpisodicClosingRule | None


@dataclass
class Trajectory:
    """Recorded samples of a run, enough to recompute the CQI.

    :ivar time_s: (T,).
    :ivar node_positions_m: (T, N, 3).
    :ivar target_position_m: (T, 3).
    :ivar target_quaternion_wxyz: (T, 4).
    """

    time_s: list[float] = field(default_factory=list)
    node_positions_m: list[FloatArray] = field(default_factory=list)
    target_position_m: list[FloatArray] = field(default_factory=list)
    target_quaternion_wxyz: list[FloatArray] = field(default_factory=list)

    def save_npz(self, path: str | Path, node_masses_kg: FloatArray, config: CaptureConfig) -> None:
        """Write the trajectory, node masses and target dimensions to a compressed ``.npz``."""
        np.savez_compressed(
            path,
            time_s=np.asarray(self.time_s),
            node_positions_m=np.asarray(self.node_positions_m),
            target_position_m=np.asarray(self.target_position_m),
            target_quaternion_wxyz=np.asarray(self.target_quaternion_wxyz),
            node_masses_kg=node_masses_kg,
            target_radius_m=config.target.radius_m,
            target_length_m=config.target.length_m,
            nodes_per_side=config.net.nodes_per_side,
        )


@dataclass(frozen=True)
class CaptureOutcome:
    """The result of one capture run.  ``success`` = CQI < threshold and target enclosed.

    ``close_time_s`` is when closing was commanded (None: never); the drawstring started
    pulling at ``close_start_time_s`` (after the closing delay).  ``cqi`` and its terms are
    taken at ``end_time_s`` (NaN if the run diverged).  A diverged run is a failure with
    ``diverged_reason`` saying why.  ``max_thread_penetration_m`` is how deep any thread passes
    inside the target at the end (with ``contact.thread_collision`` threads collide, so this
    is the contact's own softness; without it, a large value means the target slipped
    between nodes).

    ``wall_time_s`` is the run's elapsed time (s; in a :func:`capture.simulate_batch` batch, the
    batch's elapsed time over its runs, which shrinks with its threads); ``cpu_time_s`` is
    the CPU time it cost (s; a batch's process CPU time over its runs; NaN in records made
    before it was kept): what a run costs a core, whatever the parallelism or the load.

    The verdict follows ``config.cqi``'s :class:`~capture.cqi.Convention`: ``success`` = CQI <
    threshold and the target held (default: ``contained_fraction`` >= 0.9, the fraction of
    the target's volume inside the net's hull); ``cqi`` is the CQI under that convention (the
    three terms are those of the end state); ``target_contained`` is whether the target's
    centre is inside the hull at the end.  ``window`` holds the final-window series
    (:data:`capture.sim.FINAL_WINDOW_S`, every :data:`capture.sim.WINDOW_SAMPLE_S`): target
    dimensions, CQI weights and per sample the raw hull and centre quantities
    (:func:`capture.cqi.window_sample`), from which :func:`capture.cqi.rescore` scores the
    run under any convention.
    """

    seed: int
    sample_index: int
    scenario: dict[str, Any]
    noise: dict[str, Any]
    close_time_s: float | None
    close_start_time_s: float | None
    end_time_s: float
    cqi: float
    volume_term: float
    area_term: float
    position_term: float
    target_contained: bool
    cqi_only_success: bool
    success: bool
    n_locked: int
    premature: bool
    net_target_distance_at_close_m: float | None
    max_thread_penetration_m: float
    diverged: bool
    diverged_reason: str
    wall_time_s: float
    contained_fraction: float = math.nan
    window: dict[str, Any] = field(default_factory=dict)
    cpu_time_s: float = math.nan

    def to_dict(self) -> dict[str, Any]:
        """Plain dict of every field, strict-JSON-serialisable: NaN (diverged runs) -> None."""
        out = {k: getattr(self, k) for k in self.__dataclass_fields__}
        return {
            k: None if isinstance(v, float) and not math.isfinite(v) else v for k, v in out.items()
        }

    def physics_fields(self) -> dict[str, Any]:
        """Every field except the timings (:data:`TIMING_FIELDS`): what must be identical for
        the same seed."""
        return physics_record(self.to_dict())
