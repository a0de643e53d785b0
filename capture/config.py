"""Typed configuration of the capture model, with seed Table 1 as the defaults.

Every physical parameter of the simulation lives in one of the frozen dataclasses below,
grouped by the part of the system it describes.  :class:`CaptureConfig` gathers them and
loads from / saves to TOML.  Validation is one general mechanism: each numeric field declares
its allowed range (and unit) in its dataclass ``metadata`` and :func:`_validate` checks every
field against it, so a bad value is reported as, e.g.::

    net.thread_stiffness_n_per_m = -5.0 is outside the allowed range (0, 1e+09] N/m

Values that are not in the seed are documented assumptions (see ``docs/model.md``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Literal, TypeVar

from capture.cqi import Convention, CQIWeights
from capture.settings import check_keys, plain_table, read_config_file
from capture.uncertainty import UncertaintyModel
from capture.validation import InputError

__all__ = [
    "PRESETS",
    "PRESET_NODES_PER_SIDE",
    "CQIConfig",
    "CaptureConfig",
    "ChaserConfig",
    "ClosingConfig",
    "ConfigError",
    "ContactConfig",
    "NetConfig",
    "SimConfig",
    "TargetConfig",
    "TetherConfig",
    "contact_preset",
    "is_reduced_preset",
    "preset",
]


class ConfigError(InputError):
    """A configuration value or key is invalid; the message names the field."""


def _check_keys(data: Mapping[str, Any], allowed: Iterable[str], where: str) -> None:
    """:func:`capture.settings.check_keys`, raising :class:`ConfigError`."""
    try:
        check_keys(data, allowed, where=where)
    except InputError as err:
        raise ConfigError(str(err)) from err


def _num(
    default: float,
    lo: float,
    hi: float,
    unit: str = "",
    *,
    lo_open: bool = False,
    integer: bool = False,
) -> Any:
    """A numeric dataclass field with its allowed range recorded for validation."""
    return field(
        default=default,
        metadata={"range": (lo, hi), "unit": unit, "lo_open": lo_open, "integer": integer},
    )


def _vec3(default: tuple[float, float, float], lo: float, hi: float, unit: str = "") -> Any:
    return field(default=default, metadata={"range": (lo, hi), "unit": unit, "vec": 3})


def _check_number(name: str, value: Any, meta: Mapping[str, Any]) -> float:
    lo, hi = meta["range"]
    unit = f" {meta['unit']}" if meta.get("unit") else ""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{name} = {value!r} must be a number{unit}")
    if meta.get("integer") and not float(value).is_integer():
        raise ConfigError(f"{name} = {value!r} must be an integer")
    value = float(value)
    lo_ok = value > lo if meta.get("lo_open") else value >= lo
    if not math.isfinite(value) or not lo_ok or value > hi:
        bracket = "(" if meta.get("lo_open") else "["
        raise ConfigError(
            f"{name} = {value!r} is outside the allowed range {bracket}{lo:g}, {hi:g}]{unit}"
        )
    return value


def _validate(obj: Any, section: str) -> None:
    """Check every ranged field of a config dataclass; normalise vectors to float tuples."""
    for f in dataclasses.fields(obj):
        meta = f.metadata
        if "range" not in meta:
            continue
        value = getattr(obj, f.name)
        name = f"{section}.{f.name}"
        if "vec" in meta:
            if isinstance(value, str) or not hasattr(value, "__len__") or len(value) != 3:
                raise ConfigError(f"{name} = {value!r} must be a list of 3 numbers")
            checked: Any = tuple(
                _check_number(f"{name}[{i}]", v, meta) for i, v in enumerate(value)
            )
        else:
            checked = _check_number(name, value, meta)
            if meta.get("integer"):
                checked = int(checked)
        object.__setattr__(obj, f.name, checked)


class _Section:
    """Base of a config section dataclass (``class NetConfig(_Section, section="net")``):
    ``__post_init__`` checks every ranged field by :func:`_validate`, messages naming
    ``section.field``.  A section with more checks extends ``__post_init__``."""

    _section: ClassVar[str]

    def __init_subclass__(cls, *, section: str, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        cls._section = section

    def __post_init__(self) -> None:
        _validate(self, self._section)


def _require_whole_steps(name: str, interval_s: float, timestep_s: float) -> None:
    """Events fall on whole steps: an interval must be a positive multiple of the timestep."""
    steps = interval_s / timestep_s
    if round(steps) < 1 or abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
        raise ConfigError(
            f"{name} = {interval_s:g} s must be a whole multiple (>= 1) of sim.timestep_s = "
            f"{timestep_s:g} s"
        )


@dataclass(frozen=True)
class NetConfig(_Section, section="net"):
    """The square net, its threads and the corner masses (seed Table 1).

    The net is ``nodes_per_side x nodes_per_side`` lumped point masses (the knots), joined by
    threads along the two mesh directions.  Each thread is a tension-only Kelvin-Voigt element:
    spring and damper act only while it is stretched past its rest length (the mesh length).
    The corner masses are lumped into the four corner nodes.

    :param side_length_m: side of the deployed square net, seed L = 22.0 m.
    :param nodes_per_side: knots along a side; 17 gives 16 meshes of 1.375 m (seed L_mesh).
    :param thread_radius_m: thread radius, seed r_n = 6 mm (sets the Kevlar-like EA/L reference).
    :param net_mass_kg: total net mass, seed m_n = 100 kg, shared equally by the nodes.
    :param corner_mass_kg: mass of each of the 4 corner masses, seed m_c = 10 kg.
    :param thread_stiffness_n_per_m: axial stiffness k of one mesh-length thread.  The default
        8e4 N/m is softer than Kevlar's EA/L ~ 5.8e6 N/m so that a 1/600 s step is stable; the
        fidelity study (docs/fidelity.md) measures what this costs in CQI and success rate.
    :param thread_damping_ratio: damping ratio zeta of one thread between two nodes,
        c = 2 zeta sqrt(k m_node / 2).  It acts only while the thread is taut.
    :param node_contact_radius_m: radius of the collision sphere at each node (net-target
        contact).  Larger than the thread so that a node cannot pass through the target hull.
    :param folded_spacing_fraction: the stowed net's knots sit at this fraction of the mesh
        length apart (a compact fold just in front of the chaser).
    :param launch_velocity_m_s: seed V_eb, the corner masses' launch velocity magnitudes; each
        corner gets the x/y signs pointing outward from the net centre, z along +z.
    """

    side_length_m: float = _num(22.0, 0.0, 1000.0, "m", lo_open=True)
    nodes_per_side: int = _num(17, 3, 101, integer=True)
    thread_radius_m: float = _num(0.006, 0.0, 0.1, "m", lo_open=True)
    net_mass_kg: float = _num(100.0, 0.0, 1e5, "kg", lo_open=True)
    corner_mass_kg: float = _num(10.0, 0.0, 1e4, "kg")
    thread_stiffness_n_per_m: float = _num(8.0e4, 0.0, 1e9, "N/m", lo_open=True)
    thread_damping_ratio: float = _num(0.1, 0.0, 10.0)
    node_contact_radius_m: float = _num(0.1, 0.0, 5.0, "m", lo_open=True)
    folded_spacing_fraction: float = _num(0.05, 0.0, 1.0, lo_open=True)
    launch_velocity_m_s: tuple[float, float, float] = _vec3((3.30, 3.54, 7.16), 0.0, 100.0, "m/s")

    @property
    def mesh_length_m(self) -> float:
        """Rest length of one thread (m)."""
        return self.side_length_m / (self.nodes_per_side - 1)

    @property
    def n_nodes(self) -> int:
        return self.nodes_per_side**2

    @property
    def node_mass_kg(self) -> float:
        """Mass of one knot, without the corner mass (kg)."""
        return self.net_mass_kg / self.n_nodes

    @property
    def thread_damping_n_s_per_m(self) -> float:
        """Damping coefficient c of one thread (N s/m), from the damping ratio."""
        reduced_mass_kg = self.node_mass_kg / 2.0
        return (
            2.0
            * self.thread_damping_ratio
            * math.sqrt(self.thread_stiffness_n_per_m * reduced_mass_kg)
        )


@dataclass(frozen=True)
class TetherConfig(_Section, section="tether"):
    """Main tether from the chaser to the net centre: a chain of tension-only segments.

    The seed models it as slender rigid bodies with relaxed prismatic joints; here it is a chain
    of point masses joined by tension-only spring-dampers (the same element as the threads),
    stowed coiled at the chaser.  It matters only once the net has flown its full length.

    :param length_m: unstretched length (m).  50 m lets the net reach a target 35 m away.
    :param n_segments: number of segments (``n_segments - 1`` interior point masses).
    :param mass_kg: total tether mass (kg), shared by the interior points.
    :param segment_stiffness_n_per_m: axial stiffness of one segment (N/m); kept soft enough
        for the default 1/600 s step with light tether points (omega_max dt = 1.45).
    :param damping_ratio: damping ratio of one segment, as for the net threads.
    """

    length_m: float = _num(50.0, 0.0, 1e4, "m", lo_open=True)
    n_segments: int = _num(20, 1, 1000, integer=True)
    mass_kg: float = _num(1.0, 0.0, 1e4, "kg", lo_open=True)
    segment_stiffness_n_per_m: float = _num(1.0e4, 0.0, 1e9, "N/m", lo_open=True)
    damping_ratio: float = _num(0.1, 0.0, 10.0)


@dataclass(frozen=True)
class ChaserConfig(_Section, section="chaser"):
    """The chaser spacecraft: a free rigid cube at the origin, launching along +z.

    :param side_m: cube side (m).
    :param mass_kg: mass (kg).
    """

    side_m: float = _num(2.0, 0.0, 100.0, "m", lo_open=True)
    mass_kg: float = _num(1500.0, 0.0, 1e7, "kg", lo_open=True)


@dataclass(frozen=True)
class TargetConfig(_Section, section="target"):
    """The debris: a free rigid cylinder (default a Zenit-2-like rocket body).

    Its axis lies along +z (end-on to the chaser) at zero orientation.

    :param radius_m: cylinder radius (m); 3.9 m diameter.
    :param length_m: cylinder length (m); also the CQI's characteristic length.
    :param mass_kg: mass (kg).

    Net-target friction is in :class:`ContactConfig` (``target.friction`` in a TOML file is
    still read, as ``contact.kinetic_friction``).
    """

    radius_m: float = _num(1.95, 0.0, 100.0, "m", lo_open=True)
    length_m: float = _num(10.4, 0.0, 200.0, "m", lo_open=True)
    mass_kg: float = _num(8300.0, 0.0, 1e7, "kg", lo_open=True)


#: Ratio of static to kinetic friction of the seed group's Vortex contact inputs.
STATIC_TO_KINETIC_FRICTION = 1.25


def restitution_damping_ratio(restitution: float) -> float:
    """Damping ratio of a linear spring-damper contact whose impact has coefficient of
    restitution ``restitution`` (0 <= e < 1): ``zeta = -ln e / sqrt(pi^2 + ln^2 e)``; e = 0 gives
    1 (critically damped: no rebound).  MuJoCo's soft contact is such a spring-damper in the
    constraint space (``solref = (time constant, damping ratio)``)."""
    if restitution <= 0.0:
        return 1.0
    log_e = math.log(restitution)
    return -log_e / math.sqrt(math.pi**2 + log_e**2)


@dataclass(frozen=True)
class ContactConfig(_Section, section="contact"):
    """Net-target contact (knots and threads against the target); see ``docs/model.md``.

    MuJoCo's soft contact acts as a spring-damper in constraint space.  ``time_constant_s``
    fixes its stiffness (natural frequency ``1 / (d_max time_constant_s)``, ``d_max = 0.95``
    the default ``solimp``) and ``restitution`` its damping ratio zeta
    (:func:`restitution_damping_ratio`): ``solref = (time_constant_s / zeta, zeta)``, so that
    zeta = 1 gives MuJoCo's ``solref = (time_constant_s, 1)`` and a lower zeta leaves the
    stiffness unchanged (MuJoCo's time constant alone would stiffen it as 1 / zeta^2).
    Named sets: :func:`contact_preset` (``"default"``, ``"mujoco-default"``, ``"knots-only"``,
    ``"bouncy"``); a TOML ``[contact]`` table may name one with ``preset = "..."`` and
    override single keys.

    :param thread_collision: threads collide with the target along their length (a 1-D flex
        over the thread elements used as a collision skin only: no elasticity of its own, the
        tension-only actuators stay the thread force model).  False: only the knots collide
        (the model before issue 11; threads then pass through the target).
    :param time_constant_s: contact time constant (s), MuJoCo's ``solref[0]`` at critical
        damping.  Default 5 ms
        = 3 timesteps: a thread on an aluminium shell is, at these masses and speeds, rigid,
        so the contact is as stiff as the step resolves (MuJoCo needs >= 2 steps; 3 is what the
        drawstring locks use).  MuJoCo's own default is 20 ms.
    :param restitution: coefficient of restitution of a normal impact, in [0, 0.95].  Default
        0: a braided fibre thread striking a metal shell dissipates its normal impact energy in
        the fibres (an assumption; no measured value for this pair is in the sources).
        MuJoCo's discrete soft contact rebounds somewhat more than the continuous
        spring-damper: a knot striking a wall at 2 m/s rebounds with about 0.15 at e = 0 and
        0.6 at e = 0.5 (``tests/capture/test_model.py``).
    :param static_friction: static friction coefficient.  MuJoCo's friction cone has a single
        coefficient and cannot tell static from kinetic friction: the simulation uses
        ``kinetic_friction``; this field records the pair's static value and must be
        ``>= kinetic_friction``.  Default ``0.3 * 1.25``, the seed group's Vortex ratio.
    :param kinetic_friction: sliding friction coefficient used by MuJoCo (both tangential
        directions).  Default 0.3, the value the model used since the start (polymer fibre on
        bare aluminium, in the 0.1-0.4 range of handbook polymer-on-metal values; an
        assumption, not a measurement).
    """

    thread_collision: bool = True
    time_constant_s: float = _num(0.005, 0.0, 1.0, "s", lo_open=True)
    restitution: float = _num(0.0, 0.0, 0.95)
    static_friction: float = _num(0.3 * STATIC_TO_KINETIC_FRICTION, 0.0, 5.0)
    kinetic_friction: float = _num(0.3, 0.0, 5.0)

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.thread_collision, bool):
            raise ConfigError(
                f"contact.thread_collision = {self.thread_collision!r} must be true or false"
            )
        if self.static_friction < self.kinetic_friction:
            raise ConfigError(
                f"contact.static_friction = {self.static_friction:g} must be >= "
                f"contact.kinetic_friction = {self.kinetic_friction:g}"
            )

    @property
    def damping_ratio(self) -> float:
        """MuJoCo ``solref[1]`` from the restitution."""
        return restitution_damping_ratio(self.restitution)

    @property
    def solref(self) -> tuple[float, float]:
        """MuJoCo ``solref = (time constant s, damping ratio)``, stiffness kept at zeta < 1."""
        zeta = self.damping_ratio
        return (self.time_constant_s / zeta, zeta)


def contact_preset(name: str) -> ContactConfig:
    """Named contact models (docs/model.md):

    - ``"default"``: threads collide, 5 ms time constant, no rebound, kinetic friction 0.3.
    - ``"mujoco-default"``: the contact of the model before issue 11 (MuJoCo's default
      20 ms, critically damped: the net sticks), with threads colliding.
    - ``"knots-only"``: ``"mujoco-default"`` with only the knots colliding: the old model.
    - ``"bouncy"``: ``"default"`` with restitution 0.5.
    """
    presets = {
        "default": ContactConfig(),
        "mujoco-default": ContactConfig(time_constant_s=0.02, restitution=0.0),
        "knots-only": ContactConfig(time_constant_s=0.02, thread_collision=False),
        "bouncy": ContactConfig(restitution=0.5),
    }
    if name not in presets:
        raise ConfigError(
            f"contact.preset = {name!r} is not a contact preset; choose one of "
            + ", ".join(repr(k) for k in presets)
        )
    return presets[name]


@dataclass(frozen=True)
class ClosingConfig(_Section, section="closing"):
    """The drawstring closing mechanism (seed §II).

    The drawstring passes through 12 perimeter nodes (the 4 corners and 2 more per side,
    evenly spaced).  On trigger a constant force pulls each of the 12 adjacent pairs together;
    a pair whose nodes come within ``lock_distance_m`` ("touch") is locked for the rest of the
    run by an equality constraint anchored at its pose at that instant.

    :param force_n: constant pulling force per pair (N).  Not given in the seed; 50 N closes
        the 22 m net's mouth in a few seconds.
    :param lock_distance_m: centre distance at which a pair counts as touching (m); twice the
        default node contact radius plus a margin.
    :param check_interval_s: how often pair distances are checked for locking (s).
    :param capture_window_s: a run ends this long after closing starts, where the CQI is taken
        (seed: t_close + 20 s).
    :param close_deadline_s: closing must start by this time or the run is a failure (seed 60 s).
    """

    force_n: float = _num(50.0, 0.0, 1e6, "N")
    lock_distance_m: float = _num(0.3, 0.0, 10.0, "m", lo_open=True)
    check_interval_s: float = _num(0.01, 0.0, 1.0, "s", lo_open=True)
    capture_window_s: float = _num(20.0, 0.0, 60.0, "s", lo_open=True)
    close_deadline_s: float = _num(60.0, 0.0, 100.0, "s", lo_open=True)


@dataclass(frozen=True)
class SimConfig(_Section, section="sim"):
    """Integration settings.

    :param timestep_s: physics step (s).  Thread stiffness sets the stable step: semi-implicit
        Euler needs omega_max dt < 2 with omega_max = 2 sqrt(k / m_node) for a chain of nodes,
        i.e. dt < sqrt(m_node / k) = 2.1 ms for the default 8e4 N/m and 0.35 kg nodes (less
        with damping).  The default 1/600 s (omega_max dt = 1.60) runs at about 3x real time
        on one core and makes the 10 ms lock checks and 0.1 s decisions whole numbers of steps
        (6 and 60); the fidelity study (docs/fidelity.md) compares it with 1 ms and with
        stiffer threads.  ``control_interval_s`` and ``closing.check_interval_s`` must be whole
        multiples of it.
    :param integrator: MuJoCo integrator; semi-implicit Euler is the cheapest and, since
        thread stiffness and damping enter as actuator forces, the implicit ones gain nothing.
    :param control_interval_s: default interval between observations / closing decisions (s).
    :param max_time_s: hard limit on simulated time (s); seed Table 2 bounds time to 120 s.
    :param divergence_speed_m_s: a body faster than this counts as diverged (m/s).
    """

    timestep_s: float = _num(1.0 / 600.0, 0.0, 0.01, "s", lo_open=True)
    integrator: Literal["euler", "implicitfast", "rk4"] = "euler"
    control_interval_s: float = _num(0.1, 0.0, 10.0, "s", lo_open=True)
    max_time_s: float = _num(120.0, 0.0, 120.0, "s", lo_open=True)
    divergence_speed_m_s: float = _num(500.0, 0.0, 1e6, "m/s", lo_open=True)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.integrator not in ("euler", "implicitfast", "rk4"):
            raise ConfigError(
                f"sim.integrator = {self.integrator!r} must be one of 'euler', "
                "'implicitfast', 'rk4'"
            )
        _require_whole_steps("sim.control_interval_s", self.control_interval_s, self.timestep_s)


@dataclass(frozen=True)
class CQIConfig(_Section, section="cqi"):
    """Capture Quality Index weights and the verdict's convention (docs/cqi.md).

    Never tune these to make results look better: calibrate the physics, report the metric.
    The convention fields are those of :class:`capture.cqi.Convention`; a stored study can be
    re-scored under another convention without simulating (:func:`capture.cqi.rescore`).

    :param weight_volume: w_V.
    :param weight_area: w_S.
    :param weight_position: w_q.
    :param threshold: success needs CQI below this (and the target held, see containment).
    :param min_contained_fraction: with ``containment = "volume"``, success needs at least
        this fraction of the target's volume inside the net's convex hull (default 0.9).
    :param containment: ``"volume"`` (default) or ``"centre"`` (the target's centre inside
        the hull: the guard used before issue 11).
    :param characteristic_length: ``ℓ_t``: ``"length"`` (default), ``"diameter"`` or
        ``"cbrt_volume"``.
    :param position: ``q_n``: ``"mass"`` (default), ``"node_mean"`` or ``"hull_centroid"``.
    :param snapshot: ``"end"`` (default, t_close + 20 s as in the seed), ``"mean_final_2s"``
        or ``"worst_final_2s"``.
    """

    weight_volume: float = _num(1.0, 0.0, 1e3)
    weight_area: float = _num(1.0, 0.0, 1e3)
    weight_position: float = _num(1.0, 0.0, 1e3)
    threshold: float = _num(2.0, 0.0, 1e3, lo_open=True)
    min_contained_fraction: float = _num(0.9, 0.0, 1.0, lo_open=True)
    containment: str = "volume"
    characteristic_length: str = "length"
    position: str = "mass"
    snapshot: str = "end"

    def __post_init__(self) -> None:
        super().__post_init__()
        try:
            self.convention  # noqa: B018 - validates the string fields
        except ValueError as err:
            raise ConfigError(str(err).replace("Convention.", "cqi.")) from None

    @property
    def weights(self) -> CQIWeights:
        return CQIWeights(self.weight_volume, self.weight_area, self.weight_position)

    @property
    def convention(self) -> Convention:
        """The verdict's :class:`capture.cqi.Convention`."""
        return Convention(**{f.name: getattr(self, f.name) for f in dataclasses.fields(Convention)})


_C = TypeVar("_C")


def _section_from_dict(base: _C, data: Any, section: str) -> _C:
    """``base`` with the keys of ``data`` replaced (validated again)."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"[{section}] must be a table, got {type(data).__name__}")
    names = {f.name for f in dataclasses.fields(base)}  # type: ignore[arg-type]
    _check_keys(data, names, f"[{section}]")
    kwargs = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
    return dataclasses.replace(base, **kwargs)  # type: ignore[type-var]


def _legacy_keys(data: Mapping[str, Any]) -> dict[str, Any]:
    """Translate older keys: ``target.friction`` (now ``contact.kinetic_friction``, with the
    static value 1.25 times it unless given) and ``contact.preset`` (a named starting set)."""
    out = dict(data)
    contact = out.get("contact", {})
    if not isinstance(contact, Mapping):
        return out
    contact = dict(contact)
    target = out.get("target")
    if isinstance(target, Mapping) and "friction" in target:
        target = dict(target)
        mu = target.pop("friction")
        out["target"] = target
        contact.setdefault("kinetic_friction", mu)
        if isinstance(mu, int | float) and not isinstance(mu, bool):
            contact.setdefault("static_friction", mu * STATIC_TO_KINETIC_FRICTION)
    if "preset" in contact:
        name = contact.pop("preset")
        start = dataclasses.asdict(contact_preset(str(name)))
        contact = {**start, **contact}
    if contact or "contact" in out:
        out["contact"] = contact
    return out


_SECTIONS = ("net", "tether", "chaser", "target", "contact", "closing", "sim", "cqi")


@dataclass(frozen=True)
class CaptureConfig:
    """Everything that defines a capture simulation (the scenario and seed come per run).

    Load with :meth:`from_toml` / :meth:`from_dict`; every section is optional and every
    missing key takes its default.  Unknown sections or keys are errors, so a typo is caught
    instead of silently ignored.
    """

    net: NetConfig = field(default_factory=NetConfig)
    tether: TetherConfig = field(default_factory=TetherConfig)
    chaser: ChaserConfig = field(default_factory=ChaserConfig)
    target: TargetConfig = field(default_factory=TargetConfig)
    contact: ContactConfig = field(default_factory=ContactConfig)
    closing: ClosingConfig = field(default_factory=ClosingConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    cqi: CQIConfig = field(default_factory=CQIConfig)
    uncertainty: UncertaintyModel = field(default_factory=UncertaintyModel.seed_table5)

    def __post_init__(self) -> None:
        _require_whole_steps(
            "closing.check_interval_s", self.closing.check_interval_s, self.sim.timestep_s
        )
        # Physical consistency across sections.
        mesh = self.net.mesh_length_m
        if self.closing.lock_distance_m >= mesh:
            raise ConfigError(
                f"closing.lock_distance_m = {self.closing.lock_distance_m} must be below the "
                f"mesh length {mesh:.3f} m (net.side_length_m / (net.nodes_per_side - 1))"
            )

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], base: CaptureConfig | None = None) -> CaptureConfig:
        """Build from a nested mapping such as a parsed TOML file.

        Keys not given keep their value in ``base`` (default: the seed defaults).
        """
        base = base if base is not None else cls()
        if not isinstance(data, Mapping):
            raise ConfigError(f"a capture config must be a table, got {type(data).__name__}")
        _check_keys(data, [*_SECTIONS, "uncertainty"], "the capture config (top-level sections)")
        data = _legacy_keys(data)
        kwargs: dict[str, Any] = {
            name: _section_from_dict(getattr(base, name), data[name], name)
            for name in _SECTIONS
            if name in data
        }
        if "uncertainty" in data:
            try:
                merged = {**base.uncertainty.to_dict(), **data["uncertainty"]}
                kwargs["uncertainty"] = UncertaintyModel.from_dict(merged)
            except (TypeError, ValueError) as err:
                raise ConfigError(f"[uncertainty]: {err}") from err
        return dataclasses.replace(base, **kwargs)

    @classmethod
    def from_toml(cls, path: str | Path, base: CaptureConfig | None = None) -> CaptureConfig:
        """Load a TOML file over ``base``, validating the whole file (every section and key).

        :raises ConfigError: on an unreadable, non-UTF-8 or malformed file, or any bad section,
            key or value; the message starts with the file's path.
        """
        return read_config_file(path, lambda data: cls.from_dict(data, base), ConfigError)

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict (TOML/JSON-serialisable) that :meth:`from_dict` reads back."""
        out: dict[str, Any] = {name: plain_table(getattr(self, name)) for name in _SECTIONS}
        out["uncertainty"] = self.uncertainty.to_dict()
        return out

    def replace(self, **sections: Any) -> CaptureConfig:
        """A copy with whole sections replaced, e.g. ``cfg.replace(net=small_net)``."""
        return dataclasses.replace(self, **sections)


#: Preset name -> nodes per side of its net (same size, mass and everything else).  Only
#: ``"full"`` is the seed's model; the others are reduced models for tests, ``--quick`` and
#: cheap fidelities, and every output made with one says so (:func:`is_reduced_preset`).
PRESET_NODES_PER_SIDE: dict[str, int] = {"full": 17, "small": 9, "tiny": 7}

#: The preset names, full model first.
PRESETS: tuple[str, ...] = tuple(PRESET_NODES_PER_SIDE)


def is_reduced_preset(name: str) -> bool:
    """Whether preset ``name`` is a reduced model (anything but ``"full"``)."""
    return name != "full"


def preset(name: str) -> CaptureConfig:
    """Named configurations (:data:`PRESETS`).

    - ``"full"``: seed Table 1 net (17x17 nodes), the default.
    - ``"small"``: a 9x9-node net of the same size and mass, for tests and quick checks; its
      results are not the full model's and reports label them as reduced.
    - ``"tiny"``: a 7x7-node net (about 0.6 of a 9x9 run's CPU time, 0.78 of its wall time
      in ``design --quick``'s measured costs): the cheap fidelity of ``tethernet design
      --quick``.  Reduced like ``"small"``; a 5x5 net was tried and held at most 81% of the
      target's volume in six runs, so it would never pass the 90% volume guard.
    """
    if name == "full":
        return CaptureConfig()
    if name in PRESET_NODES_PER_SIDE:
        return CaptureConfig(net=NetConfig(nodes_per_side=PRESET_NODES_PER_SIDE[name]))
    raise ConfigError(f"unknown preset {name!r}; choose one of {', '.join(map(repr, PRESETS))}")
