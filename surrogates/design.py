"""The launch-and-closing design space of reliability-based design optimisation (issue 15).

A :class:`Design` fixes four levers of one capture (seed Table 1):

====================  =======  =================================================================
variable              unit     meaning
====================  =======  =================================================================
``speed_scale``       --       corner-mass launch speed as a multiple of the seed's ``|V_eb|``
                               (8.64 m/s for V_eb = (3.30, 3.54, 7.16) m/s)
``launch_angle_deg``  deg      angle of each corner mass's launch velocity from the shooting axis
                               (+z): the split between its radial (outward, x/y) and axial (z)
                               parts at the scaled speed; the seed's is 34.06 deg
``close_force_n``     N        the drawstring's constant pulling force per pair
                               (``closing.force_n``)
``close_time_s``      s        when closing starts (a fixed-close-time rule)
====================  =======  =================================================================

:meth:`Design.to_config` maps a design onto a :class:`~capture.config.CaptureConfig`
(``net.launch_velocity_m_s`` and ``closing.force_n`` replaced) and :attr:`Design.close_time_s`
is its closing rule, so every run goes through :func:`reliability.estimate` with its store and
common random numbers.  The launch velocity keeps the seed's azimuth of the radial part
(``atan2(3.54, 3.30)``); each corner gets the x/y signs pointing outward (capture's convention)::

    |v| = speed_scale |V_eb|,  v_radial = |v| sin(angle),  v_z = |v| cos(angle)
    (v_x, v_y) = v_radial (cos phi, sin phi),  phi = atan2(V_eb_y, V_eb_x)

**Cost** (the RBDO objective, :meth:`Design.cost_j`): the launch kinetic energy of the four
corner masses, ``4 * 1/2 * m_c * |v|^2`` in J (1494 J for the seed's design with m_c = 10 kg).
It depends on the speed only (the angle redistributes the same energy).  The closing force's
work is *not* added: it is ``F`` times the distance each pair is pulled, which depends on the
run (how far the mouth is open when closing starts, when pairs lock); a bound such as
``F * 4 L`` (the whole perimeter) would dominate the launch energy without measuring anything.
Its design range is kept in the space, so it still matters through P[success].

A :class:`DesignSpace` holds each variable's bounds; a variable with equal bounds is fixed
(not searched).  It reads the ``[design]`` table of a TOML file (:meth:`DesignSpace.from_dict`)::

    [design]
    speed_scale = [0.6, 1.4]
    launch_angle_deg = [20.0, 50.0]
    close_force_n = [20.0, 100.0]
    close_time_s = [8.0, 25.0]

Bad values raise :class:`~capture.validation.InputError` (a :class:`ValueError`) naming the
field, the value and the allowed range.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from capture.config import CaptureConfig, ClosingConfig, NetConfig
from capture.validation import InputError

__all__ = [
    "DESIGN_VARIABLES",
    "SEED_LAUNCH_VELOCITY_M_S",
    "Design",
    "DesignSpace",
    "DesignVariable",
    "seed_design",
]

#: Seed Table 1's corner-mass launch velocity V_eb (m/s).
SEED_LAUNCH_VELOCITY_M_S: tuple[float, float, float] = NetConfig().launch_velocity_m_s


@dataclass(frozen=True)
class DesignVariable:
    """One design variable: its name, unit, the range any bounds must lie in, and its meaning."""

    name: str
    unit: str
    allowed: tuple[float, float]
    default_bounds: tuple[float, float]
    description: str


#: The design variables in their fixed order (the columns of a design matrix).
DESIGN_VARIABLES: tuple[DesignVariable, ...] = (
    DesignVariable(
        "speed_scale", "", (0.05, 5.0), (0.6, 1.4), "launch speed / seed |V_eb| (8.64 m/s)"
    ),
    DesignVariable(
        "launch_angle_deg",
        "deg",
        (0.0, 89.0),
        (20.0, 50.0),
        "launch angle from the shooting axis +z (seed 34.06 deg)",
    ),
    DesignVariable(
        "close_force_n", "N", (0.0, 1e6), (20.0, 100.0), "drawstring force per pair (seed 50 N)"
    ),
    DesignVariable(
        "close_time_s", "s", (0.0, 60.0), (8.0, 25.0), "close time of a fixed-close-time rule"
    ),
)
_NAMES = tuple(v.name for v in DESIGN_VARIABLES)


def _seed_angle_deg(v: Sequence[float]) -> float:
    return math.degrees(math.atan2(math.hypot(v[0], v[1]), v[2]))


@dataclass(frozen=True)
class Design:
    """A point of the design space (see the module docstring for the variables and units)."""

    speed_scale: float = 1.0
    launch_angle_deg: float = _seed_angle_deg(SEED_LAUNCH_VELOCITY_M_S)
    close_force_n: float = ClosingConfig().force_n
    close_time_s: float = 16.0

    def __post_init__(self) -> None:
        for var in DESIGN_VARIABLES:
            value = getattr(self, var.name)
            lo, hi = var.allowed
            unit = f" {var.unit}" if var.unit else ""
            if isinstance(value, bool) or not isinstance(value, int | float | np.floating):
                raise InputError(f"design.{var.name} = {value!r} must be a number{unit}")
            if not (math.isfinite(float(value)) and lo <= float(value) <= hi):
                raise InputError(
                    f"design.{var.name} = {value!r} is outside the allowed range "
                    f"[{lo:g}, {hi:g}]{unit}"
                )
            object.__setattr__(self, var.name, float(value))

    # ---- views ----------------------------------------------------------------------------
    def to_vector(self) -> NDArray[np.float64]:
        """(4,) values in :data:`DESIGN_VARIABLES` order."""
        return np.array([getattr(self, n) for n in _NAMES], dtype=float)

    @classmethod
    def from_vector(cls, x: ArrayLike) -> Design:
        """From (4,) values in :data:`DESIGN_VARIABLES` order."""
        arr = np.asarray(x, dtype=float).reshape(-1)
        if arr.size != len(_NAMES):
            raise InputError(f"a design vector has {len(_NAMES)} values ({_NAMES}), got {arr}")
        return cls(**{n: float(v) for n, v in zip(_NAMES, arr, strict=True)})

    def to_dict(self) -> dict[str, float]:
        return {n: float(getattr(self, n)) for n in _NAMES}

    @property
    def key(self) -> str:
        """Short stable id (used in store study names)."""
        return (
            f"v{self.speed_scale:.4f}-a{self.launch_angle_deg:.3f}-f{self.close_force_n:.3f}"
            f"-t{self.close_time_s:.3f}"
        )

    @property
    def closing_rule(self) -> float:
        """The closing rule this design runs: close at ``close_time_s`` (s)."""
        return self.close_time_s

    # ---- mapping --------------------------------------------------------------------------
    def launch_velocity_m_s(
        self, seed_velocity_m_s: Sequence[float] = SEED_LAUNCH_VELOCITY_M_S
    ) -> tuple[float, float, float]:
        """Corner-mass launch velocity magnitudes ``(v_x, v_y, v_z)`` (m/s) of this design,
        the seed's radial azimuth kept (module docstring)."""
        vx0, vy0, vz0 = (float(v) for v in seed_velocity_m_s)
        speed = self.speed_scale * math.sqrt(vx0 * vx0 + vy0 * vy0 + vz0 * vz0)
        angle = math.radians(self.launch_angle_deg)
        phi = math.atan2(vy0, vx0)
        radial = speed * math.sin(angle)
        return (radial * math.cos(phi), radial * math.sin(phi), speed * math.cos(angle))

    def to_config(self, base: CaptureConfig | None = None) -> CaptureConfig:
        """``base`` (default seed Table 1) with this design's launch velocity (scaled from
        ``base.net.launch_velocity_m_s``) and closing force; validated by capture."""
        base = base if base is not None else CaptureConfig()
        net = dataclasses.replace(
            base.net, launch_velocity_m_s=self.launch_velocity_m_s(base.net.launch_velocity_m_s)
        )
        closing = dataclasses.replace(base.closing, force_n=self.close_force_n)
        return base.replace(net=net, closing=closing)

    def cost_j(self, corner_mass_kg: float = NetConfig().corner_mass_kg) -> float:
        """Launch kinetic energy of the four corner masses, ``4 * 1/2 * m_c * |v|^2`` (J)."""
        v = self.launch_velocity_m_s()
        return 2.0 * float(corner_mass_kg) * float(sum(c * c for c in v))


def seed_design(close_time_s: float = 16.0) -> Design:
    """The seed's launch (V_eb, 34.06 deg) and 50 N closing force, closing at ``close_time_s``."""
    return Design(close_time_s=close_time_s)


@dataclass(frozen=True)
class DesignSpace:
    """Bounds of each design variable (``(lower, upper)`` in its unit; equal bounds fix it).

    :param speed_scale: launch speed / seed ``|V_eb|`` (default (0.6, 1.4)).
    :param launch_angle_deg: launch angle from +z (deg; default (20, 50)).
    :param close_force_n: drawstring force per pair (N; default (20, 100)).
    :param close_time_s: close time (s; default (8, 25)).
    """

    speed_scale: tuple[float, float] = DESIGN_VARIABLES[0].default_bounds
    launch_angle_deg: tuple[float, float] = DESIGN_VARIABLES[1].default_bounds
    close_force_n: tuple[float, float] = DESIGN_VARIABLES[2].default_bounds
    close_time_s: tuple[float, float] = DESIGN_VARIABLES[3].default_bounds

    def __post_init__(self) -> None:
        for var in DESIGN_VARIABLES:
            value = getattr(self, var.name)
            unit = f" {var.unit}" if var.unit else ""
            a, b = var.allowed
            try:
                lo, hi = (float(v) for v in value)
            except (TypeError, ValueError) as err:
                raise InputError(
                    f"design.{var.name} = {value!r} must be [lower, upper]{unit}"
                ) from err
            if not (math.isfinite(lo) and math.isfinite(hi) and a <= lo <= hi <= b):
                raise InputError(
                    f"design.{var.name} = [{lo:g}, {hi:g}] must satisfy {a:g} <= lower <= "
                    f"upper <= {b:g}{unit}"
                )
            object.__setattr__(self, var.name, (lo, hi))
        if not self.active:
            raise InputError("design: every variable is fixed (lower = upper); nothing to search")

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> DesignSpace:
        """From a ``[design]`` table ``{name: [lower, upper] or a number (fixed)}``."""
        if not isinstance(data, Mapping):
            raise InputError(f"[design] must be a table, got {type(data).__name__}")
        unknown = sorted(set(data) - set(_NAMES))
        if unknown:
            raise InputError(
                f"unknown key design.{unknown[0]}; allowed keys in [design]: {', '.join(_NAMES)}"
            )
        kwargs: dict[str, Any] = {}
        for name, value in data.items():
            is_number = isinstance(value, int | float) and not isinstance(value, bool)
            kwargs[name] = (value, value) if is_number else value
        return cls(**kwargs)

    def to_dict(self) -> dict[str, list[float]]:
        return {n: list(getattr(self, n)) for n in _NAMES}

    # ---- geometry --------------------------------------------------------------------------
    @property
    def bounds(self) -> NDArray[np.float64]:
        """(2, 4) lower and upper bounds in :data:`DESIGN_VARIABLES` order."""
        return np.array([getattr(self, n) for n in _NAMES], dtype=float).T

    @property
    def active(self) -> tuple[int, ...]:
        """Indices of the searched variables (lower < upper)."""
        b = self.bounds
        return tuple(i for i in range(len(_NAMES)) if b[0, i] < b[1, i])

    @property
    def active_names(self) -> tuple[str, ...]:
        return tuple(_NAMES[i] for i in self.active)

    @property
    def dim(self) -> int:
        """Number of searched variables."""
        return len(self.active)

    def to_unit(self, designs: Sequence[Design]) -> NDArray[np.float64]:
        """(m, dim) coordinates of ``designs`` in the unit cube of the searched variables."""
        b = self.bounds[:, list(self.active)]
        x = np.array([d.to_vector()[list(self.active)] for d in designs], dtype=float)
        return (x.reshape(-1, self.dim) - b[0]) / (b[1] - b[0])

    def from_unit(self, u: ArrayLike) -> list[Design]:
        """Designs at unit-cube coordinates ``u`` (m, dim) of the searched variables (fixed
        variables at their bound); coordinates are clipped to [0, 1]."""
        arr = np.clip(np.asarray(u, dtype=float).reshape(-1, self.dim), 0.0, 1.0)
        b = self.bounds
        out = []
        for row in arr:
            x = b[0].copy()
            for j, i in enumerate(self.active):
                x[i] = b[0, i] + row[j] * (b[1, i] - b[0, i])
            out.append(Design.from_vector(x))
        return out

    def contains(self, design: Design) -> bool:
        x, b = design.to_vector(), self.bounds
        return bool(np.all(x >= b[0] - 1e-12) and np.all(x <= b[1] + 1e-12))
