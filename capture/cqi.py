"""Capture Quality Index (CQI), containment guard and premature-closing predicate.

The CQI compares the convex hull of the net's nodes with the target it is meant to
wrap.  From the hull of the node positions (``scipy.spatial.ConvexHull``; point sets
that qhull rejects as degenerate are retried with the joggle option ``"QJ"``) we take
its volume ``V_n`` [m³] and surface area ``S_n`` [m²]; ``q_n`` [m] is the net's
centre of mass, the mass-weighted mean of the node positions (the seed paper's reward
uses the "center-of-mass position of the net").  The target supplies its volume
``V_t``, surface area ``S_t`` and centre of mass ``q_t``::

    CQI = w_V·|V_n − V_t|/V_t + w_S·|S_n − S_t|/S_t + w_q·‖q_n − q_t‖/ℓ_t

* ``w_V, w_S, w_q`` (:class:`CQIWeights`) are dimensionless, default ``(1, 1, 1)``.
* ``ℓ_t`` [m] is the target's characteristic length, which makes the position term
  dimensionless.  For a cylindrical target the default is the cylinder's length
  (:meth:`TargetProperties.cylinder`); the caller passes it in.
* A perfect wrap (hull identical to the target, centred on it) scores 0; every term
  grows with the mismatch.

A run's success is ``CQI < threshold`` (default 2.0) **and** the target held: by default at
least 90% of its volume inside the net's convex hull (:class:`Convention`, :func:`rescore`;
``docs/cqi.md``).  :attr:`CQIResult.success` of one end state uses the older single-point
rule (the target's centre of mass inside the hull).  The second condition is the
*containment guard*.  It
exists because the CQI alone can rate as a capture a net that has balled up short of
the target: a compact bundle whose hull happens to have a volume and area of the
target's order, a few metres away, scores a CQI well under 2 while holding nothing
(Endo, Kojima & Trivailo 2022).  The "CQI-only verdict" (``CQI < threshold``,
ignoring containment) is reported beside the guarded verdict so the two can be
compared; it is not the success criterion.  A hull that could only be built by
joggling (coplanar / collinear nodes, fewer than four nodes) has no genuine interior,
so it never counts as containing the target.

The weights and the threshold are part of the definition of success.  They must be
fixed before results are looked at and must never be tuned to make results look
better; any change must be reported together with the results it produced.

The module also implements the seed paper's premature-closing predicate (Eq. 2), see
:func:`is_premature_closing`.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.spatial import ConvexHull, QhullError

from capture.validation import InputError

__all__ = [
    "CONVENTIONS",
    "DEFAULT_WEIGHTS",
    "CQIResult",
    "CQIWeights",
    "Convention",
    "HullMetrics",
    "NotRescorableError",
    "TargetProperties",
    "Verdict",
    "characteristic_length_m",
    "compute_cqi",
    "contained_fraction",
    "conventions_table",
    "cylinder_interior_points",
    "hull_centroid",
    "hull_of",
    "is_premature_closing",
    "point_in_hull",
    "rescore",
    "window_sample",
]

FloatArray = npt.NDArray[np.float64]


def _require_finite_nonnegative(name: str, value: float) -> None:
    if not isinstance(value, numbers.Real) or isinstance(value, bool):
        raise ValueError(f"{name} must be a real number >= 0, got {value!r}")
    if not math.isfinite(value) or value < 0.0:
        raise ValueError(f"{name} must be finite and >= 0 (allowed range [0, inf)), got {value!r}")


def _require_finite_positive(name: str, value: float) -> None:
    if not isinstance(value, numbers.Real) or isinstance(value, bool):
        raise ValueError(f"{name} must be a real number > 0, got {value!r}")
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f"{name} must be finite and > 0 (allowed range (0, inf)), got {value!r}")


def _as_float_array(name: str, value: Any, shape_desc: str) -> FloatArray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array of shape {shape_desc}: {exc}") from exc
    return arr


def _require_all_finite(name: str, arr: FloatArray) -> None:
    if not np.all(np.isfinite(arr)):
        bad = int(np.count_nonzero(~np.isfinite(arr)))
        raise ValueError(f"{name} must be finite, got {bad} non-finite (NaN/inf) entries")


@dataclass(frozen=True)
class CQIWeights:
    """Dimensionless weights of the three CQI terms.

    Attributes:
        volume: ``w_V``, weight of the relative volume mismatch ``|V_n − V_t|/V_t``.
        area: ``w_S``, weight of the relative surface-area mismatch ``|S_n − S_t|/S_t``.
        position: ``w_q``, weight of the normalised centre-of-mass offset
            ``‖q_n − q_t‖/ℓ_t``.

    Each weight must be finite and >= 0.  Fix them before looking at results; do not
    tune them to improve the outcome.
    """

    volume: float = 1.0
    area: float = 1.0
    position: float = 1.0

    def __post_init__(self) -> None:
        for name in ("volume", "area", "position"):
            _require_finite_nonnegative(f"CQIWeights.{name}", getattr(self, name))


DEFAULT_WEIGHTS = CQIWeights()
"""The design-doc weights ``(w_V, w_S, w_q) = (1, 1, 1)``."""


@dataclass(frozen=True)
class HullMetrics:
    """Size of a convex hull.

    Attributes:
        volume_m3: hull volume [m³] (0 when no hull could be built).
        area_m2: hull surface area [m²] (0 when no hull could be built).
        degenerate: True when the point set needed qhull's joggle option ``"QJ"``
            (fewer than 4 points, or coplanar/collinear points) or no hull could be
            built at all.  Such a hull has no genuine interior.
    """

    volume_m3: float
    area_m2: float
    degenerate: bool


def hull_of(points_m: npt.ArrayLike) -> tuple[ConvexHull | None, HullMetrics]:
    """Convex hull of a 3-D point set, tolerant of degenerate sets.

    Args:
        points_m: node positions [m], shape ``(N, 3)``.

    Returns:
        ``(hull, metrics)``.  ``hull`` is the ``scipy.spatial.ConvexHull`` or ``None``
        when none could be built.  If ``N < 4`` or qhull rejects the set
        (``QhullError``), the hull is retried with ``"QJ"`` (joggled input) and
        ``metrics.degenerate`` is True; if that fails too, ``hull`` is ``None`` and
        the volume and area are 0.

    Raises:
        ValueError: if ``points_m`` is not of shape ``(N, 3)`` or has non-finite
            entries.
    """
    pts = _as_float_array("points_m", points_m, "(N, 3)")
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points_m must have shape (N, 3), got shape {pts.shape}")
    _require_all_finite("points_m", pts)
    n = pts.shape[0]
    if n == 0:
        return None, HullMetrics(volume_m3=0.0, area_m2=0.0, degenerate=True)
    if n >= 4:
        try:
            hull = ConvexHull(pts)
            return hull, HullMetrics(
                volume_m3=float(hull.volume), area_m2=float(hull.area), degenerate=False
            )
        except QhullError:
            pass
    try:
        hull = ConvexHull(pts, qhull_options="QJ")
    except QhullError:
        return None, HullMetrics(volume_m3=0.0, area_m2=0.0, degenerate=True)
    return hull, HullMetrics(
        volume_m3=float(hull.volume), area_m2=float(hull.area), degenerate=True
    )


def point_in_hull(
    hull: ConvexHull | None, point_m: npt.ArrayLike, tolerance_m: float = 1e-9
) -> bool:
    """Whether a point lies inside (or on) a convex hull.

    Uses the facet half-spaces ``hull.equations`` (rows ``[a_x, a_y, a_z, b]`` with
    unit outward normal ``a``, so ``a·x + b`` is the signed distance [m] of ``x`` from
    the facet plane).  The point is inside when ``a·x + b <= tolerance_m`` for every
    facet.

    Args:
        hull: the hull, or ``None`` (then the answer is False).
        point_m: the point [m], shape ``(3,)``.
        tolerance_m: how far outside a facet [m] still counts as inside (>= 0).

    Raises:
        ValueError: if ``point_m`` is not a finite ``(3,)`` vector or the tolerance is
            negative / non-finite.
    """
    _require_finite_nonnegative("tolerance_m", tolerance_m)
    p = _as_float_array("point_m", point_m, "(3,)")
    if p.shape != (3,):
        raise ValueError(f"point_m must have shape (3,), got shape {p.shape}")
    _require_all_finite("point_m", p)
    if hull is None:
        return False
    eq = np.asarray(hull.equations, dtype=np.float64)
    signed = eq[:, :3] @ p + eq[:, 3]
    return bool(np.all(signed <= tolerance_m))


@dataclass(frozen=True)
class TargetProperties:
    """Geometry of the capture target that the CQI compares against.

    Attributes:
        volume_m3: target volume ``V_t`` [m³], > 0.
        area_m2: target surface area ``S_t`` [m²], > 0.
        characteristic_length_m: ``ℓ_t`` [m], > 0, normalises the position term.
    """

    volume_m3: float
    area_m2: float
    characteristic_length_m: float

    def __post_init__(self) -> None:
        for name in ("volume_m3", "area_m2", "characteristic_length_m"):
            _require_finite_positive(f"TargetProperties.{name}", getattr(self, name))

    @classmethod
    def cylinder(cls, radius_m: float, length_m: float) -> TargetProperties:
        """Closed solid cylinder of radius ``radius_m`` [m] and length ``length_m`` [m].

        ``V = π r² L``, ``S = 2π r² + 2π r L``, ``ℓ_t = L``.
        """
        _require_finite_positive("radius_m", radius_m)
        _require_finite_positive("length_m", length_m)
        r, length = float(radius_m), float(length_m)
        return cls(
            volume_m3=math.pi * r * r * length,
            area_m2=2.0 * math.pi * r * r + 2.0 * math.pi * r * length,
            characteristic_length_m=length,
        )


@dataclass(frozen=True)
class CQIResult:
    """Outcome of :func:`compute_cqi`.

    Attributes:
        cqi: the index, ``volume_term + area_term + position_term`` (dimensionless).
        volume_term: ``w_V·|V_n − V_t|/V_t``.
        area_term: ``w_S·|S_n − S_t|/S_t``.
        position_term: ``w_q·‖q_n − q_t‖/ℓ_t``.
        net_volume_m3: hull volume ``V_n`` [m³].
        net_area_m2: hull surface area ``S_n`` [m²].
        net_com_m: net centre of mass ``q_n`` [m], ``(x, y, z)``.
        net_target_distance_m: ``‖q_n − q_t‖`` [m].
        target_contained: whether the target's centre of mass is inside the net's hull
            (always False for a degenerate hull).
        hull_degenerate: whether the hull needed joggling or could not be built.
        threshold: the CQI success threshold used.
    """

    cqi: float
    volume_term: float
    area_term: float
    position_term: float
    net_volume_m3: float
    net_area_m2: float
    net_com_m: tuple[float, float, float]
    net_target_distance_m: float
    target_contained: bool
    hull_degenerate: bool
    threshold: float

    @property
    def success(self) -> bool:
        """Capture verdict: ``cqi < threshold`` and the target is contained."""
        return self.cqi < self.threshold and self.target_contained

    @property
    def cqi_only_success(self) -> bool:
        """CQI-only verdict ``cqi < threshold``, ignoring containment (for comparison)."""
        return self.cqi < self.threshold

    def to_dict(self) -> dict[str, float | bool | list[float]]:
        """Plain-Python (JSON-serialisable) view, including both verdicts."""
        return {
            "cqi": float(self.cqi),
            "volume_term": float(self.volume_term),
            "area_term": float(self.area_term),
            "position_term": float(self.position_term),
            "net_volume_m3": float(self.net_volume_m3),
            "net_area_m2": float(self.net_area_m2),
            "net_com_m": [float(c) for c in self.net_com_m],
            "net_target_distance_m": float(self.net_target_distance_m),
            "target_contained": bool(self.target_contained),
            "hull_degenerate": bool(self.hull_degenerate),
            "threshold": float(self.threshold),
            "success": bool(self.success),
            "cqi_only_success": bool(self.cqi_only_success),
        }


def compute_cqi(
    node_positions_m: npt.ArrayLike,
    node_masses_kg: npt.ArrayLike,
    target_com_m: npt.ArrayLike,
    target: TargetProperties,
    weights: CQIWeights = DEFAULT_WEIGHTS,
    threshold: float = 2.0,
) -> CQIResult:
    """Capture Quality Index of a net configuration against a target.

    Args:
        node_positions_m: net node positions [m], shape ``(N, 3)``, N >= 1.
        node_masses_kg: node masses [kg], shape ``(N,)``, all > 0.  ``q_n`` is the
            mass-weighted mean of the node positions.
        target_com_m: target centre of mass ``q_t`` [m], shape ``(3,)``.
        target: target volume, area and characteristic length ``ℓ_t``.
        weights: CQI term weights (default ``(1, 1, 1)``).
        threshold: CQI success threshold (> 0, default 2.0).

    Returns:
        A :class:`CQIResult`.  Degenerate point sets do not raise: the hull is joggled
        (or absent) and ``target_contained`` is False.

    Raises:
        ValueError: on wrong shapes, non-finite values, non-positive masses or a
            non-positive threshold; the message names the argument, the expected and
            the given value/shape.
    """
    if not isinstance(target, TargetProperties):
        raise ValueError(f"target must be a TargetProperties, got {type(target).__name__}")
    if not isinstance(weights, CQIWeights):
        raise ValueError(f"weights must be a CQIWeights, got {type(weights).__name__}")
    _require_finite_positive("threshold", threshold)

    pos = _as_float_array("node_positions_m", node_positions_m, "(N, 3)")
    if pos.ndim != 2 or pos.shape[1] != 3 or pos.shape[0] < 1:
        raise ValueError(f"node_positions_m must have shape (N, 3) with N >= 1, got {pos.shape}")
    _require_all_finite("node_positions_m", pos)
    n = pos.shape[0]

    masses = _as_float_array("node_masses_kg", node_masses_kg, f"({n},)")
    if masses.shape != (n,):
        raise ValueError(
            f"node_masses_kg must have shape ({n},) to match node_positions_m, got {masses.shape}"
        )
    _require_all_finite("node_masses_kg", masses)
    if np.any(masses <= 0.0):
        raise ValueError(f"node_masses_kg must all be > 0, got minimum {float(masses.min())!r} kg")

    q_t = _as_float_array("target_com_m", target_com_m, "(3,)")
    if q_t.shape != (3,):
        raise ValueError(f"target_com_m must have shape (3,), got shape {q_t.shape}")
    _require_all_finite("target_com_m", q_t)

    hull, metrics = hull_of(pos)
    q_n = (masses @ pos) / float(masses.sum())
    distance = float(np.linalg.norm(q_n - q_t))

    volume_term = weights.volume * abs(metrics.volume_m3 - target.volume_m3) / target.volume_m3
    area_term = weights.area * abs(metrics.area_m2 - target.area_m2) / target.area_m2
    position_term = weights.position * distance / target.characteristic_length_m
    contained = (not metrics.degenerate) and point_in_hull(hull, q_t)

    return CQIResult(
        cqi=float(volume_term + area_term + position_term),
        volume_term=float(volume_term),
        area_term=float(area_term),
        position_term=float(position_term),
        net_volume_m3=metrics.volume_m3,
        net_area_m2=metrics.area_m2,
        net_com_m=(float(q_n[0]), float(q_n[1]), float(q_n[2])),
        net_target_distance_m=distance,
        target_contained=bool(contained),
        hull_degenerate=metrics.degenerate,
        threshold=float(threshold),
    )


def is_premature_closing(
    closure_flag: bool,
    close_time_s: float,
    net_target_distance_m: float,
    corner_mean_target_distance_m: float,
    *,
    t1_s: float = 15.0,
    net_distance_limit_m: float = 12.0,
    corner_distance_limit_m: float = 10.0,
) -> bool:
    """Seed paper's premature-closing predicate (Eq. 2).

    ``premature = closure_flag AND t_close < t1 AND
    (net_to_target_distance > 12 m OR ‖mean corner-mass position − target position‖ > 10 m)``

    The paper writes the first distance condition as "q_n(t_close) > 12 m".  We read
    it as the distance between the net's centre of mass and the target's centre of
    mass at the closing time, ``‖q_n(t_close) − q_t(t_close)‖``, not as a coordinate
    of ``q_n``.  All comparisons are strict: closing at exactly ``t1`` or at exactly
    the distance limits is not premature.

    Args:
        closure_flag: whether the net's closing mechanism was triggered.
        close_time_s: closing time ``t_close`` [s] (ignored when ``closure_flag`` is
            False, so it may then be NaN/inf).
        net_target_distance_m: ``‖q_n − q_t‖`` at ``t_close`` [m], >= 0.
        corner_mean_target_distance_m: distance [m] between the mean position of the
            corner masses and the target position at ``t_close``, >= 0.
        t1_s: time limit ``t1`` [s] (default 15).
        net_distance_limit_m: net–target distance limit [m] (default 12).
        corner_distance_limit_m: corner-mean–target distance limit [m] (default 10).

    Raises:
        ValueError: on non-finite or negative inputs (distances are checked only when
            ``closure_flag`` is True) or non-positive limits.
    """
    _require_finite_positive("t1_s", t1_s)
    _require_finite_positive("net_distance_limit_m", net_distance_limit_m)
    _require_finite_positive("corner_distance_limit_m", corner_distance_limit_m)
    if not closure_flag:
        return False
    if not isinstance(close_time_s, numbers.Real) or not math.isfinite(close_time_s):
        raise ValueError(f"close_time_s must be a finite number of seconds, got {close_time_s!r}")
    _require_finite_nonnegative("net_target_distance_m", net_target_distance_m)
    _require_finite_nonnegative("corner_mean_target_distance_m", corner_mean_target_distance_m)
    if not close_time_s < t1_s:
        return False
    return bool(
        net_target_distance_m > net_distance_limit_m
        or corner_mean_target_distance_m > corner_distance_limit_m
    )


# ---- containment by volume --------------------------------------------------------------

#: Number of quasi-random interior points of the target used for the contained fraction.
N_INTERIOR_POINTS = 1024
_INTERIOR_SEED = 20261215
_UNIT_CYLINDER_CACHE: dict[int, FloatArray] = {}


def cylinder_interior_points(
    radius_m: float, length_m: float, n_points: int = N_INTERIOR_POINTS
) -> FloatArray:
    """Fixed, deterministic points filling a solid cylinder uniformly, in its body frame.

    A scrambled Sobol' sequence (``scipy.stats.qmc.Sobol``, fixed seed) in the unit cube,
    mapped by ``r = R sqrt(u0)``, ``phi = 2 pi u1``, ``z = L (u2 - 1/2)`` (uniform in volume),
    the axis along local z.  Every call returns the same points.

    :param n_points: a power of 2 (Sobol' balance), >= 512 is plenty for a fraction to ~1%.
    :return: ``(n_points, 3)`` positions [m].
    """
    _require_finite_positive("radius_m", radius_m)
    _require_finite_positive("length_m", length_m)
    if n_points < 1 or n_points & (n_points - 1):
        raise ValueError(f"n_points = {n_points} must be a power of 2")
    if n_points not in _UNIT_CYLINDER_CACHE:
        from scipy.stats import qmc

        u = qmc.Sobol(d=3, scramble=True, seed=_INTERIOR_SEED).random(n_points)
        r, phi = np.sqrt(u[:, 0]), 2.0 * np.pi * u[:, 1]
        _UNIT_CYLINDER_CACHE[n_points] = np.column_stack(
            [r * np.cos(phi), r * np.sin(phi), u[:, 2] - 0.5]
        )
    unit = _UNIT_CYLINDER_CACHE[n_points]
    return unit * np.array([radius_m, radius_m, length_m])


def contained_fraction(hull: ConvexHull | None, points_m: npt.ArrayLike) -> float:
    """Fraction of ``points_m`` (``(P, 3)`` [m]) inside or on the convex hull (0 if None)."""
    if hull is None:
        return 0.0
    pts = np.asarray(points_m, dtype=np.float64)
    eq = np.asarray(hull.equations, dtype=np.float64)
    signed = pts @ eq[:, :3].T + eq[:, 3]
    return float(np.mean(np.all(signed <= 1e-9, axis=1)))


def hull_centroid(hull: ConvexHull | None) -> FloatArray | None:
    """Centroid [m] of the solid convex hull (volume-weighted tetrahedra), None without one."""
    if hull is None or hull.volume <= 0.0:
        return None
    pts = np.asarray(hull.points, dtype=np.float64)
    apex = pts[hull.vertices].mean(axis=0)
    tri = pts[hull.simplices]  # (F, 3, 3)
    vol = np.abs(
        np.einsum("ij,ij->i", tri[:, 0] - apex, np.cross(tri[:, 1] - apex, tri[:, 2] - apex))
    )
    centres = (tri.sum(axis=1) + apex) / 4.0
    return np.asarray((vol[:, None] * centres).sum(axis=0) / vol.sum(), dtype=np.float64)


# ---- final-window samples and conventions --------------------------------------------------


def window_sample(
    time_s: float,
    node_positions_m: npt.ArrayLike,
    node_masses_kg: npt.ArrayLike,
    target_com_m: npt.ArrayLike,
    target_points_m: npt.ArrayLike,
    n_locked: int,
) -> dict[str, Any]:
    """The raw quantities of one instant from which any :class:`Convention` scores it.

    :param target_points_m: the target's interior points in the world frame, ``(P, 3)``.
    :return: time, hull volume/area/degeneracy, the three net centres (mass-weighted, node
        mean, hull centroid; the last equals the node mean without a hull), target centre,
        contained fraction, whether the target centre is inside, and N_L.
    """
    pos = np.asarray(node_positions_m, dtype=np.float64)
    masses = np.asarray(node_masses_kg, dtype=np.float64)
    q_t = np.asarray(target_com_m, dtype=np.float64)
    hull, metrics = hull_of(pos)
    genuine = None if metrics.degenerate else hull
    node_mean = pos.mean(axis=0)
    centroid = hull_centroid(genuine)
    return {
        "time_s": float(time_s),
        "net_volume_m3": metrics.volume_m3,
        "net_area_m2": metrics.area_m2,
        "hull_degenerate": bool(metrics.degenerate),
        "q_mass_m": [float(v) for v in (masses @ pos) / float(masses.sum())],
        "q_node_mean_m": [float(v) for v in node_mean],
        "q_hull_centroid_m": [float(v) for v in (node_mean if centroid is None else centroid)],
        "q_target_m": [float(v) for v in q_t],
        "contained_fraction": contained_fraction(genuine, target_points_m),
        "centre_contained": bool(genuine is not None and point_in_hull(genuine, q_t)),
        "n_locked": int(n_locked),
    }


_LENGTHS = ("length", "diameter", "cbrt_volume")
_POSITIONS = ("mass", "node_mean", "hull_centroid")
_SNAPSHOTS = ("end", "mean_final_2s", "worst_final_2s")
_CONTAINMENTS = ("volume", "centre")
_Q_KEY = {"mass": "q_mass_m", "node_mean": "q_node_mean_m", "hull_centroid": "q_hull_centroid_m"}


@dataclass(frozen=True)
class Convention:
    """How a capture is scored: every choice the CQI verdict depends on.

    Attributes:
        characteristic_length: ``ℓ_t`` of the position term: the cylinder's ``"length"``
            (default), its ``"diameter"`` or the cube root of its volume ``"cbrt_volume"``.
        position: ``q_n``: ``"mass"`` (mass-weighted centre, default), ``"node_mean"``
            (unweighted) or ``"hull_centroid"`` (centroid of the solid hull).
        snapshot: when: ``"end"`` (t_close + window, default), ``"mean_final_2s"`` (CQI and
            contained fraction averaged over the final 2 s; centre inside in most samples) or
            ``"worst_final_2s"`` (success only if every sample of the final 2 s succeeds).
        threshold: success needs ``CQI < threshold`` (default 2).
        containment: ``"volume"`` (default: contained fraction >= ``min_contained_fraction``)
            or ``"centre"`` (the target's centre inside the hull: the earlier guard).
        min_contained_fraction: for ``containment = "volume"``, in (0, 1] (default 0.9).
    """

    characteristic_length: str = "length"
    position: str = "mass"
    snapshot: str = "end"
    threshold: float = 2.0
    containment: str = "volume"
    min_contained_fraction: float = 0.9

    def __post_init__(self) -> None:
        for name, allowed in (
            ("characteristic_length", _LENGTHS),
            ("position", _POSITIONS),
            ("snapshot", _SNAPSHOTS),
            ("containment", _CONTAINMENTS),
        ):
            if getattr(self, name) not in allowed:
                raise InputError(
                    f"Convention.{name} = {getattr(self, name)!r} must be one of "
                    + ", ".join(repr(a) for a in allowed)
                )
        _require_finite_positive("Convention.threshold", self.threshold)
        f = self.min_contained_fraction
        if not (isinstance(f, numbers.Real) and 0.0 < f <= 1.0):
            raise InputError(
                f"Convention.min_contained_fraction = {f!r} is outside the allowed range (0, 1]"
            )


#: Named conventions: the default and one variation of each choice.
CONVENTIONS: dict[str, Convention] = {
    "default": Convention(),
    "centre-guard": Convention(containment="centre"),
    "l=diameter": Convention(characteristic_length="diameter"),
    "l=cbrt(V)": Convention(characteristic_length="cbrt_volume"),
    "q=node-mean": Convention(position="node_mean"),
    "q=hull-centroid": Convention(position="hull_centroid"),
    "mean-final-2s": Convention(snapshot="mean_final_2s"),
    "worst-final-2s": Convention(snapshot="worst_final_2s"),
    "threshold=1.5": Convention(threshold=1.5),
}


def characteristic_length_m(convention: Convention, radius_m: float, length_m: float) -> float:
    """``ℓ_t`` [m] of a cylinder under ``convention``."""
    if convention.characteristic_length == "length":
        return float(length_m)
    if convention.characteristic_length == "diameter":
        return 2.0 * float(radius_m)
    return float((math.pi * radius_m**2 * length_m) ** (1.0 / 3.0))


class NotRescorableError(ValueError):
    """A stored outcome lacks the final-window series a re-scoring needs."""


@dataclass(frozen=True)
class Verdict:
    """A run scored under one :class:`Convention`: its CQI, containment and success."""

    cqi: float
    contained_fraction: float
    centre_contained: bool
    success: bool


def _score_sample(
    s: dict[str, Any], convention: Convention, window: dict[str, Any]
) -> tuple[float, float, bool, bool]:
    target = TargetProperties.cylinder(window["target_radius_m"], window["target_length_m"])
    w_v, w_s, w_q = window["weights"]
    ell = characteristic_length_m(convention, window["target_radius_m"], window["target_length_m"])
    q_n = np.asarray(s[_Q_KEY[convention.position]])
    q_t = np.asarray(s["q_target_m"])
    cqi = (
        w_v * abs(s["net_volume_m3"] - target.volume_m3) / target.volume_m3
        + w_s * abs(s["net_area_m2"] - target.area_m2) / target.area_m2
        + w_q * float(np.linalg.norm(q_n - q_t)) / ell
    )
    frac, centre = float(s["contained_fraction"]), bool(s["centre_contained"])
    held = (
        frac >= convention.min_contained_fraction if convention.containment == "volume" else centre
    )
    return cqi, frac, centre, bool(cqi < convention.threshold and held)


def rescore(record: Mapping[str, Any], convention: Convention) -> Verdict:
    """Score a stored outcome (``CaptureOutcome.to_dict()`` form) under ``convention``,
    from its final-window series alone: nothing is simulated.

    A run that never closed or diverged is a failure under every convention.

    :raises NotRescorableError: if the record has no final-window series (stored before
        schema 2) although it closed and did not diverge.
    """
    closed = record.get("close_time_s") is not None
    if record.get("diverged") or not closed:
        return Verdict(math.nan, 0.0, False, False)
    window = record.get("window")
    if not window or not window.get("samples"):
        raise NotRescorableError(
            f"run {record.get('sample_index')!r} has no final-window series (stored before "
            "outcome schema 2): it cannot be re-scored; simulate it again"
        )
    samples = window["samples"]
    end_t = float(samples[-1]["time_s"])
    if convention.snapshot == "end":
        cqi, frac, centre, ok = _score_sample(samples[-1], convention, window)
        return Verdict(cqi, frac, centre, ok)
    final = [s for s in samples if s["time_s"] >= end_t - 2.0 - 1e-9]
    scored = [_score_sample(s, convention, window) for s in final]
    if convention.snapshot == "worst_final_2s":
        worst = max(scored, key=lambda v: (not v[3], v[0]))
        return Verdict(
            worst[0],
            min(v[1] for v in scored),
            all(v[2] for v in scored),
            all(v[3] for v in scored),
        )
    cqi = float(np.mean([v[0] for v in scored]))
    frac = float(np.mean([v[1] for v in scored]))
    centre = sum(v[2] for v in scored) * 2 > len(scored)
    held = (
        frac >= convention.min_contained_fraction if convention.containment == "volume" else centre
    )
    return Verdict(cqi, frac, centre, bool(cqi < convention.threshold and held))


def conventions_table(
    records_by_rule: Mapping[str, Sequence[Mapping[str, Any]]],
    conventions: Mapping[str, Convention] | None = None,
) -> str:
    """Text table of P[success] (successes / runs) of each rule (column) under each named
    convention (row), re-scored from the stored final-window series; ``n/a`` where a rule
    has runs that cannot be re-scored."""
    conventions = CONVENTIONS if conventions is None else conventions
    rules = list(records_by_rule)
    rows = [["convention", *rules]]
    for name, conv in conventions.items():
        row = [name]
        for rule in rules:
            records = records_by_rule[rule]
            try:
                wins = sum(rescore(r, conv).success for r in records)
            except NotRescorableError:
                row.append("n/a")
                continue
            row.append(f"{wins / max(len(records), 1):.3f} ({wins}/{len(records)})")
        rows.append(row)
    widths = [max(len(r[c]) for r in rows) for c in range(len(rows[0]))]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(r, widths, strict=True)) for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)
