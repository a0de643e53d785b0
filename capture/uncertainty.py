"""Observation and actuation uncertainty (seed Table 5).

All noise is zero-mean Gaussian.  Seed Table 5 gives each source as a margin
``±m`` that is read as a **2σ** margin, so ``σ = m / 2`` throughout.

Step-wise noise (re-drawn at every observation the closing rule makes)
    * target orientation: ±[π/36, π/36, π/36] rad (Euler-angle error);
    * target angular velocity: ±[π/36, π/36, π/36] rad/s;
    * corner-mass positions: ±[0.1, 0.1, 0.25] m, an independent draw for
      each of the 4 corner masses (shape (4, 3)).

One-shot noise (drawn once per run)
    * estimated target position (centre of mass): ±[0.1, 0.1, 0.25] m;
    * launch velocity: ±[0.05, 0.05, 0.1] m/s.  This is an *actuation* error.
      One 3-vector error ``e`` is shared by the whole run and is added to the
      nominal launch-velocity magnitude pattern ``V_eb = (V_x, V_y, V_z)``;
      the simulator then applies each corner's outward x/y signs, i.e. corner
      ``i`` is launched with ``(s_xi (V_x + e_x), s_yi (V_y + e_y), V_z + e_z)``
      where ``s_xi, s_yi ∈ {-1, +1}``.  The net therefore stays symmetric but
      is launched faster/slower and wider/narrower than commanded;
    * closing delay: the delay between the closing command and the closing
      mechanism actually firing.  Seed Table 5 gives **no value** for it (the
      seed only lists the timing of triggering as an uncertainty source in its
      text), so the 2σ margin is configurable and defaults to 0.2 s.  The
      delay is half-normal, ``|N(0, σ)|`` (s): a mechanism cannot fire early.

Note on the seed: its text says the one-shot sources are "target orientation
and launching velocity", while its Table 5 lists target *position* and
launching velocity as one-shot (and orientation as step-wise).  This module
follows the table.

Random streams and common random numbers
----------------------------------------
A run is identified by ``(seed, sample_index)``.  :func:`run_seed_sequence`
returns ``SeedSequence(seed, spawn_key=(sample_index,))``, which equals
``SeedSequence(seed).spawn(n)[sample_index]`` for any ``n > sample_index``.
It is split with ``.spawn(2)`` into two independent streams: child 0 feeds
the one-shot draws (in the fixed order target position, launch velocity,
close delay) and child 1 feeds the step-wise draws.  The one-shot draws of a
run thus never depend on how many observations a closing rule takes, so two
closing rules evaluated on the same ``(seed, sample_index)`` see the same
one-shot errors (common random numbers).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from capture.settings import check_keys

__all__ = [
    "N_CORNERS",
    "OneShotNoise",
    "RunNoise",
    "StepNoise",
    "UncertaintyModel",
    "run_seed_sequence",
]

Vec3 = tuple[float, float, float]

#: Number of corner masses of the net (one step-wise position draw each).
N_CORNERS: int = 4

_VEC_FIELDS: tuple[str, ...] = (
    "target_orientation_margin_rad",
    "target_angular_velocity_margin_rad_s",
    "corner_position_margin_m",
    "target_position_margin_m",
    "launch_velocity_margin_m_s",
)
_ALL_FIELDS: tuple[str, ...] = (*_VEC_FIELDS, "close_delay_margin_s")

#: The largest 2σ margin of each field that still describes a sensor or an actuator (far
#: above seed Table 5's, e.g. 40x its launch-velocity margin): beyond them every run
#: diverges or the "noise" is larger than the quantity measured.
MAX_MARGINS: dict[str, float] = {
    "target_orientation_margin_rad": math.pi,
    "target_angular_velocity_margin_rad_s": 1.0,
    "corner_position_margin_m": 10.0,
    "target_position_margin_m": 10.0,
    "launch_velocity_margin_m_s": 2.0,
    "close_delay_margin_s": 10.0,
}


def _check_index(value: Any, name: str) -> int:
    """Validate a non-negative integer (seed or sample index)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or int(value) < 0:
        raise ValueError(f"{name} must be a non-negative int, got {value!r}")
    return int(value)


def _zero_fix(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Turn ``-0.0`` (from ``0 * negative``) into ``+0.0``; other values unchanged."""
    return x + 0.0


def run_seed_sequence(seed: int, sample_index: int) -> np.random.SeedSequence:
    """Seed sequence of run ``(seed, sample_index)``.

    Returns ``np.random.SeedSequence(seed, spawn_key=(sample_index,))``, which is
    identical to ``np.random.SeedSequence(seed).spawn(n)[sample_index]`` for any
    ``n > sample_index``, but needs neither ``n`` nor spawning the siblings.
    """
    seed = _check_index(seed, "seed")
    sample_index = _check_index(sample_index, "sample_index")
    return np.random.SeedSequence(seed, spawn_key=(sample_index,))


@dataclass(frozen=True)
class UncertaintyModel:
    """Noise levels as 2σ margins (σ = margin / 2), seed Table 5 by default.

    Attributes:
        target_orientation_margin_rad: (3,) step-wise Euler-angle error, rad.
        target_angular_velocity_margin_rad_s: (3,) step-wise angular-velocity
            error, rad/s.
        corner_position_margin_m: (3,) step-wise error of each corner-mass
            position (drawn independently per corner), m.
        target_position_margin_m: (3,) one-shot error of the estimated target
            centre-of-mass position, m.
        launch_velocity_margin_m_s: (3,) one-shot actuation error added to the
            nominal launch-velocity magnitudes (V_x, V_y, V_z), m/s.
        close_delay_margin_s: One-shot closing delay 2σ margin, s (not in seed
            Table 5; delay = ``|N(0, σ)|``).

    Raises:
        ValueError: if a margin is non-finite, negative or not of length 3.
    """

    target_orientation_margin_rad: Vec3 = (math.pi / 36, math.pi / 36, math.pi / 36)
    target_angular_velocity_margin_rad_s: Vec3 = (math.pi / 36, math.pi / 36, math.pi / 36)
    corner_position_margin_m: Vec3 = (0.1, 0.1, 0.25)
    target_position_margin_m: Vec3 = (0.1, 0.1, 0.25)
    launch_velocity_margin_m_s: Vec3 = (0.05, 0.05, 0.1)
    close_delay_margin_s: float = 0.2

    def __post_init__(self) -> None:
        for name in _VEC_FIELDS:
            value = getattr(self, name)
            try:
                arr = np.asarray(value, dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise ValueError(
                    f"UncertaintyModel.{name} must be 3 numbers, got {value!r}"
                ) from exc
            if arr.shape != (3,):
                raise ValueError(
                    f"UncertaintyModel.{name} must have 3 components, got shape {arr.shape}"
                )
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"UncertaintyModel.{name} must be finite, got {arr.tolist()}")
            if np.any(arr < 0.0) or np.any(arr > MAX_MARGINS[name]):
                raise ValueError(
                    f"UncertaintyModel.{name} = {arr.tolist()} is outside the allowed range "
                    f"[0, {MAX_MARGINS[name]:g}] per component"
                )
            object.__setattr__(self, name, (float(arr[0]), float(arr[1]), float(arr[2])))
        delay = self.close_delay_margin_s
        if isinstance(delay, bool):
            raise ValueError(f"UncertaintyModel.close_delay_margin_s must be a number, got {delay}")
        try:
            d = float(delay)
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"UncertaintyModel.close_delay_margin_s must be a number, got {delay!r}"
            ) from exc
        top = MAX_MARGINS["close_delay_margin_s"]
        if not math.isfinite(d) or not 0.0 <= d <= top:
            raise ValueError(
                f"UncertaintyModel.close_delay_margin_s = {d} is outside the allowed range "
                f"[0, {top:g}] s"
            )
        object.__setattr__(self, "close_delay_margin_s", d)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def seed_table5(cls) -> UncertaintyModel:
        """Seed Table 5 levels (plus the default 0.2 s closing-delay margin)."""
        return cls()

    @classmethod
    def none(cls) -> UncertaintyModel:
        """All margins zero: observations and actuation are exact."""
        z = (0.0, 0.0, 0.0)
        return cls(z, z, z, z, z, 0.0)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> UncertaintyModel:
        """Build from a mapping as produced by :meth:`to_dict`.

        Missing keys take the seed Table 5 defaults; unknown keys raise
        ``ValueError`` listing the allowed keys.
        """
        check_keys(d, [f.name for f in fields(cls)], where="UncertaintyModel.from_dict")
        return cls(**dict(d))

    # ------------------------------------------------------------------ views
    def to_dict(self) -> dict[str, Any]:
        """Plain-Python dict (lists of floats and a float)."""
        out: dict[str, Any] = {
            name: [float(x) for x in getattr(self, name)] for name in _VEC_FIELDS
        }
        out["close_delay_margin_s"] = float(self.close_delay_margin_s)
        return out

    def scaled(self, factor: float) -> UncertaintyModel:
        """Copy with every margin multiplied by ``factor`` (finite, >= 0)."""
        f = float(factor)
        if not math.isfinite(f) or f < 0.0:
            raise ValueError(f"scaled: factor must be finite and >= 0, got {factor!r}")
        changes: dict[str, Any] = {
            name: tuple(f * x for x in getattr(self, name)) for name in _VEC_FIELDS
        }
        changes["close_delay_margin_s"] = f * self.close_delay_margin_s
        return replace(self, **changes)

    def sigma(self, name: str) -> NDArray[np.float64]:
        """Standard deviation (margin / 2) of field ``name``; (3,) or () array."""
        if name not in _ALL_FIELDS:
            raise ValueError(f"unknown margin field {name!r}; known fields are {list(_ALL_FIELDS)}")
        return np.asarray(getattr(self, name), dtype=np.float64) / 2.0

    @property
    def is_exact(self) -> bool:
        """True when every margin is zero (noise off)."""
        return all(not any(getattr(self, n)) for n in _VEC_FIELDS) and (
            self.close_delay_margin_s == 0.0
        )

    def draw(self, seed: int, sample_index: int) -> RunNoise:
        """Noise of run ``(seed, sample_index)``; see :class:`RunNoise`."""
        return RunNoise(self, seed, sample_index)


@dataclass(frozen=True)
class OneShotNoise:
    """Noise drawn once per run.

    Attributes:
        target_position_offset_m: (3,) error of the estimated target CoM
            position (estimate = true + offset), m.
        launch_velocity_error_m_s: (3,) error added to the nominal launch
            velocity magnitudes (V_x, V_y, V_z) before the per-corner signs
            are applied, m/s.
        close_delay_s: Delay (>= 0) between the closing command and the
            closing mechanism firing, s.
    """

    target_position_offset_m: Vec3
    launch_velocity_error_m_s: Vec3
    close_delay_s: float

    def to_dict(self) -> dict[str, Any]:
        """Plain-Python dict (lists of floats and a float)."""
        return {
            "target_position_offset_m": [float(x) for x in self.target_position_offset_m],
            "launch_velocity_error_m_s": [float(x) for x in self.launch_velocity_error_m_s],
            "close_delay_s": float(self.close_delay_s),
        }


@dataclass(frozen=True, eq=False)
class StepNoise:
    """Noise of one observation (added to the true values).

    Attributes:
        orientation_rad: (3,) Euler-angle error, rad.
        angular_velocity_rad_s: (3,) angular-velocity error, rad/s.
        corner_positions_m: (4, 3) position error of each corner mass, m.
    """

    orientation_rad: NDArray[np.float64]
    angular_velocity_rad_s: NDArray[np.float64]
    corner_positions_m: NDArray[np.float64]

    def to_dict(self) -> dict[str, Any]:
        """Plain-Python dict (nested lists of floats)."""
        return {
            "orientation_rad": self.orientation_rad.tolist(),
            "angular_velocity_rad_s": self.angular_velocity_rad_s.tolist(),
            "corner_positions_m": self.corner_positions_m.tolist(),
        }


class RunNoise:
    """All noise of one run ``(seed, sample_index)``.

    On construction the one-shot noise is drawn from child 0 of
    :func:`run_seed_sequence` in the fixed order target position, launch
    velocity, close delay.  Each :meth:`observation_noise` call draws the next
    step's noise from child 1 (orientation, angular velocity, corner positions,
    in that order).  Zero margins give exact zeros but still advance the
    streams, so the sequence of draws does not depend on the margins.

    Attributes:
        model: The :class:`UncertaintyModel` used.
        seed: Run seed (non-negative int).
        sample_index: Run index within the seed (non-negative int).
        one_shot: The run's :class:`OneShotNoise`.
        n_observations: Number of :meth:`observation_noise` draws so far.
    """

    def __init__(self, model: UncertaintyModel, seed: int, sample_index: int) -> None:
        self.model: UncertaintyModel = model
        self.seed: int = _check_index(seed, "seed")
        self.sample_index: int = _check_index(sample_index, "sample_index")
        one_shot_ss, step_ss = run_seed_sequence(self.seed, self.sample_index).spawn(2)

        rng = np.random.default_rng(one_shot_ss)
        pos = rng.normal(0.0, model.sigma("target_position_margin_m"), 3)
        vel = rng.normal(0.0, model.sigma("launch_velocity_margin_m_s"), 3)
        delay = abs(float(rng.normal(0.0, model.close_delay_margin_s / 2.0))) + 0.0
        pos, vel = _zero_fix(pos), _zero_fix(vel)
        self.one_shot: OneShotNoise = OneShotNoise(
            target_position_offset_m=(float(pos[0]), float(pos[1]), float(pos[2])),
            launch_velocity_error_m_s=(float(vel[0]), float(vel[1]), float(vel[2])),
            close_delay_s=delay,
        )

        # The step generator is built on first use (cheap runs that never observe).
        self._step_seed_sequence = step_ss
        self._step_rng: np.random.Generator | None = None
        self._sigma_orient = model.sigma("target_orientation_margin_rad")
        self._sigma_omega = model.sigma("target_angular_velocity_margin_rad_s")
        self._sigma_corner = model.sigma("corner_position_margin_m")
        self.n_observations: int = 0

    def observation_noise(self) -> StepNoise:
        """Draw the next observation's :class:`StepNoise` (advances the step stream)."""
        rng = self._step_rng
        if rng is None:
            rng = self._step_rng = np.random.default_rng(self._step_seed_sequence)
        orient = _zero_fix(rng.normal(0.0, self._sigma_orient, 3))
        omega = _zero_fix(rng.normal(0.0, self._sigma_omega, 3))
        corners = _zero_fix(rng.normal(0.0, self._sigma_corner, (N_CORNERS, 3)))
        self.n_observations += 1
        return StepNoise(orient, omega, corners)

    def __repr__(self) -> str:
        return (
            f"RunNoise(seed={self.seed}, sample_index={self.sample_index}, "
            f"one_shot={self.one_shot}, n_observations={self.n_observations})"
        )
