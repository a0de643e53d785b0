"""Tests for capture.cqi against analytic answers (not against the code's own output)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from capture.cqi import (
    CQIResult,
    CQIWeights,
    HullMetrics,
    TargetProperties,
    compute_cqi,
    hull_of,
    is_premature_closing,
    point_in_hull,
)

R = 1.95  # target radius [m]
L = 10.4  # target length [m]
V_T = math.pi * R**2 * L
S_T = 2.0 * math.pi * R**2 + 2.0 * math.pi * R * L
TARGET = TargetProperties.cylinder(R, L)
COM = np.array([3.0, -2.0, 7.5])  # target centre of mass [m], deliberately off-origin


def cube_corners(side: float, centre: np.ndarray) -> np.ndarray:
    """The 8 corners of an axis-aligned cube of the given side around ``centre``."""
    h = side / 2.0
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    return centre + h * signs


def cylinder_surface(n: int, centre: np.ndarray) -> np.ndarray:
    """Points on the surface of the r=R, length=L cylinder (axis z), centred on ``centre``.

    Rings of ``n`` points at the cap rims and along the side, plus inner rings on the caps,
    plus the cap centres; the hull is the prism over the regular inscribed n-gon.
    """
    theta = 2.0 * np.pi * np.arange(n) / n
    c, s = np.cos(theta), np.sin(theta)
    pts = []
    for z in np.linspace(-L / 2, L / 2, 5):  # rim rings (z = ±L/2) and side rings
        pts.append(np.column_stack([R * c, R * s, np.full(n, z)]))
    for z in (-L / 2, L / 2):  # rings inside the end caps and the cap centres
        pts.append(np.column_stack([0.5 * R * c, 0.5 * R * s, np.full(n, z)]))
        pts.append(np.array([[0.0, 0.0, z]]))
    return centre + np.vstack(pts)


# --------------------------------------------------------------------------- target


def test_cylinder_target_properties_are_analytic() -> None:
    assert TARGET.volume_m3 == pytest.approx(V_T, rel=1e-15)
    assert TARGET.area_m2 == pytest.approx(S_T, rel=1e-15)
    assert TARGET.characteristic_length_m == L


@pytest.mark.parametrize(("r", "length"), [(0.0, 1.0), (1.0, -1.0), (math.nan, 1.0)])
def test_cylinder_rejects_bad_dimensions(r: float, length: float) -> None:
    with pytest.raises(ValueError, match=r"radius_m|length_m"):
        TargetProperties.cylinder(r, length)


# ------------------------------------------------------------------- known answers


def test_target_surface_points_give_near_zero_cqi() -> None:
    n = 256
    pts = cylinder_surface(n, COM)
    masses = np.ones(len(pts))
    target_com = pts.mean(axis=0)
    res = compute_cqi(pts, masses, target_com, TARGET)

    # Hull = prism over the inscribed regular n-gon.
    x = 2.0 * math.pi / n
    eps_cap = 1.0 - math.sin(x) / x  # relative area error of an inscribed n-gon
    v_prism = 0.5 * n * R**2 * math.sin(x) * L
    s_prism = n * R**2 * math.sin(x) + n * 2.0 * R * math.sin(math.pi / n) * L
    assert v_prism / V_T == pytest.approx(1.0 - eps_cap, rel=1e-15)

    assert res.net_volume_m3 == pytest.approx(v_prism, rel=1e-9)
    assert res.net_area_m2 == pytest.approx(s_prism, rel=1e-9)
    assert res.volume_term == pytest.approx(eps_cap, rel=1e-6)
    # side error 1 - sin(x/2)/(x/2) < eps_cap, so the area error is bounded by eps_cap
    assert res.area_term <= eps_cap * (1.0 + 1e-9)
    assert res.area_term > 0.0
    assert eps_cap < 1.1e-4
    assert res.position_term == pytest.approx(0.0, abs=1e-12)
    assert res.cqi < 0.01
    assert res.target_contained
    assert not res.hull_degenerate
    assert res.success and res.cqi_only_success


@pytest.mark.parametrize("scale", [0.5, 1.0, 1.7])
def test_scaled_cube_terms_match_analytic(scale: float) -> None:
    a = 4.0
    pts = cube_corners(scale * a, COM)
    res = compute_cqi(pts, np.full(8, 0.3), COM, TARGET)
    expected_v = abs(scale**3 * a**3 - V_T) / V_T
    expected_s = abs(6.0 * scale**2 * a**2 - S_T) / S_T
    assert res.volume_term == pytest.approx(expected_v, rel=1e-9)
    assert res.area_term == pytest.approx(expected_s, rel=1e-9)
    assert res.position_term == pytest.approx(0.0, abs=1e-12)
    assert res.cqi == pytest.approx(expected_v + expected_s, rel=1e-9)
    assert res.net_volume_m3 == pytest.approx((scale * a) ** 3, rel=1e-12)
    assert res.net_area_m2 == pytest.approx(6.0 * (scale * a) ** 2, rel=1e-12)
    assert res.target_contained


def test_translated_cube_position_term_is_shift_over_length() -> None:
    a = 4.0
    shift = np.array([0.6, -0.8, 0.0]) * 2.5  # |shift| = 2.5 m
    base = compute_cqi(cube_corners(a, COM), np.ones(8), COM, TARGET)
    moved = compute_cqi(cube_corners(a, COM + shift), np.ones(8), COM, TARGET)
    assert moved.position_term == pytest.approx(2.5 / L, rel=1e-12)
    assert moved.net_target_distance_m == pytest.approx(2.5, rel=1e-12)
    # translation changes neither volume nor area
    assert moved.volume_term == pytest.approx(base.volume_term, rel=1e-12)
    assert moved.area_term == pytest.approx(base.area_term, rel=1e-12)
    assert moved.cqi == pytest.approx(base.cqi + 2.5 / L, rel=1e-12)


def test_net_com_is_mass_weighted() -> None:
    pts = cube_corners(2.0, np.zeros(3))
    masses = np.ones(8)
    masses[pts[:, 0] > 0] = 3.0  # the +x face carries 3x the mass
    # x_com = (4*3*(+1) + 4*1*(-1)) / 16 = 0.5
    res = compute_cqi(pts, masses, np.zeros(3), TARGET)
    assert res.net_com_m == pytest.approx((0.5, 0.0, 0.0), abs=1e-12)
    assert res.position_term == pytest.approx(0.5 / L, rel=1e-12)


# --------------------------------------------------------------------- containment


def test_containment_inside_and_beside() -> None:
    a = 4.0
    around = compute_cqi(cube_corners(a, COM), np.ones(8), COM, TARGET)
    assert around.target_contained
    beside = compute_cqi(cube_corners(a, COM + np.array([1.5 * a, 0, 0])), np.ones(8), COM, TARGET)
    assert not beside.target_contained
    assert not beside.success


def test_point_in_hull_margins() -> None:
    a = 2.0
    hull, metrics = hull_of(cube_corners(a, np.zeros(3)))
    assert hull is not None and not metrics.degenerate
    assert point_in_hull(hull, np.zeros(3))
    assert point_in_hull(hull, [1.0, 0.0, 0.0])  # on the face
    assert point_in_hull(hull, [1.0 - 1e-6, 0.999, -0.999])  # just inside
    assert not point_in_hull(hull, [1.0 + 1e-6, 0.0, 0.0])  # just outside
    assert not point_in_hull(hull, [0.0, 0.0, -1.0 - 1e-6])
    assert point_in_hull(hull, [1.0 + 1e-6, 0.0, 0.0], tolerance_m=1e-5)
    assert not point_in_hull(None, np.zeros(3))


# ---------------------------------------------------------------------- degenerate


def test_planar_net_is_degenerate_and_contains_nothing() -> None:
    g = np.linspace(-3.0, 3.0, 7)
    xx, yy = np.meshgrid(g, g)
    pts = np.column_stack([xx.ravel(), yy.ravel(), np.zeros(xx.size)]) + COM
    res = compute_cqi(pts, np.ones(len(pts)), COM, TARGET)  # COM lies in the net's plane
    assert res.hull_degenerate
    assert not res.target_contained
    assert not res.success
    assert res.net_volume_m3 == pytest.approx(0.0, abs=1e-6)
    assert res.volume_term == pytest.approx(1.0, abs=1e-6)  # |0 - V_t| / V_t


def test_three_points_do_not_raise() -> None:
    pts = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    hull, metrics = hull_of(pts)
    assert hull is None
    assert metrics == HullMetrics(volume_m3=0.0, area_m2=0.0, degenerate=True)
    res = compute_cqi(pts, np.ones(3), np.zeros(3), TARGET)
    assert res.hull_degenerate and not res.target_contained
    assert res.volume_term == pytest.approx(1.0, rel=1e-12)
    assert res.area_term == pytest.approx(1.0, rel=1e-12)
    # COM of the triangle is (1/3, 1/3, 0)
    assert res.position_term == pytest.approx(math.sqrt(2.0) / 3.0 / L, rel=1e-12)


def test_coplanar_hull_of_is_flagged() -> None:
    pts = cube_corners(2.0, np.zeros(3))[:4]  # the x = -1 face only
    hull, metrics = hull_of(pts)
    assert metrics.degenerate
    assert hull is not None  # joggled hull exists
    assert metrics.volume_m3 == pytest.approx(0.0, abs=1e-6)


# ------------------------------------------------------------------------- weights


def test_doubling_volume_weight_doubles_volume_term() -> None:
    pts = cube_corners(3.0, COM + np.array([0.0, 1.0, 0.0]))
    r1 = compute_cqi(pts, np.ones(8), COM, TARGET, CQIWeights(1.0, 1.0, 1.0))
    r2 = compute_cqi(pts, np.ones(8), COM, TARGET, CQIWeights(2.0, 1.0, 1.0))
    assert r1.volume_term > 0
    assert r2.volume_term == pytest.approx(2.0 * r1.volume_term, rel=1e-12)
    assert r2.area_term == pytest.approx(r1.area_term, rel=1e-12)
    assert r2.position_term == pytest.approx(r1.position_term, rel=1e-12)


def test_zero_weights_drop_terms() -> None:
    pts = cube_corners(3.0, COM + np.array([0.0, 1.0, 0.0]))
    full = compute_cqi(pts, np.ones(8), COM, TARGET)
    no_v = compute_cqi(pts, np.ones(8), COM, TARGET, CQIWeights(volume=0.0))
    only_q = compute_cqi(pts, np.ones(8), COM, TARGET, CQIWeights(0.0, 0.0, 1.0))
    assert no_v.volume_term == 0.0
    assert no_v.cqi == pytest.approx(full.area_term + full.position_term, rel=1e-12)
    assert only_q.cqi == pytest.approx(1.0 / L, rel=1e-12)
    assert full.cqi == pytest.approx(
        full.volume_term + full.area_term + full.position_term, rel=1e-15
    )


@pytest.mark.parametrize(
    ("field", "kwargs"),
    [
        ("volume", {"volume": -1.0}),
        ("area", {"area": math.nan}),
        ("position", {"position": math.inf}),
    ],
)
def test_bad_weights_raise(field: str, kwargs: dict[str, float]) -> None:
    with pytest.raises(ValueError, match=rf"CQIWeights\.{field}.*>= 0"):
        CQIWeights(**kwargs)


# ------------------------------------------------------------------------ verdicts


def _result(cqi: float, contained: bool, threshold: float = 2.0) -> CQIResult:
    return CQIResult(
        cqi=cqi,
        volume_term=cqi,
        area_term=0.0,
        position_term=0.0,
        net_volume_m3=1.0,
        net_area_m2=1.0,
        net_com_m=(0.0, 0.0, 0.0),
        net_target_distance_m=0.0,
        target_contained=contained,
        hull_degenerate=False,
        threshold=threshold,
    )


def test_success_logic() -> None:
    assert not _result(1.5, False).success
    assert _result(1.5, False).cqi_only_success
    assert _result(1.5, True).success
    assert not _result(2.0, True).success  # strict inequality
    assert not _result(2.0, True).cqi_only_success
    assert not _result(2.5, True).success
    assert _result(2.5, True, threshold=3.0).success


def test_balled_up_net_short_of_target_is_not_a_capture() -> None:
    """A compact bundle with the target's volume, offset so that CQI = 1.5 exactly."""
    a = V_T ** (1.0 / 3.0)
    area_term = abs(6.0 * a * a - S_T) / S_T
    d = L * (1.5 - area_term)
    assert d > a  # well clear of the target's COM
    pts = cube_corners(a, COM + np.array([0.0, 0.0, -d]))
    res = compute_cqi(pts, np.ones(8), COM, TARGET)
    assert res.volume_term == pytest.approx(0.0, abs=1e-12)
    assert res.cqi == pytest.approx(1.5, rel=1e-12)
    assert res.cqi_only_success
    assert not res.target_contained
    assert not res.success


def test_to_dict_is_json_plain() -> None:
    res = compute_cqi(cube_corners(4.0, COM), np.ones(8), COM, TARGET)
    d = res.to_dict()
    back = json.loads(json.dumps(d))
    assert back == d
    assert isinstance(d["net_com_m"], list)
    assert all(type(v) in (float, bool, list) for v in d.values())
    assert d["success"] is True and d["cqi_only_success"] is True
    assert d["cqi"] == res.cqi


# --------------------------------------------------------------- premature closing


@pytest.mark.parametrize(
    ("flag", "t_close", "net_d", "corner_d", "expected"),
    [
        (True, 10.0, 13.0, 5.0, True),  # net-distance branch
        (True, 10.0, 5.0, 11.0, True),  # corner-distance branch
        (True, 10.0, 13.0, 11.0, True),  # both branches
        (True, 10.0, 5.0, 5.0, False),  # neither branch: close enough
        (True, 10.0, 12.0, 10.0, False),  # exactly at the limits: not premature
        (True, 15.0, 13.0, 11.0, False),  # t_close == t1: not premature
        (True, 14.999, 13.0, 11.0, True),
        (True, 20.0, 13.0, 11.0, False),  # late closing
        (False, 10.0, 13.0, 11.0, False),  # never closed
        (False, math.nan, math.nan, math.nan, False),  # unused values ignored
    ],
)
def test_premature_closing_truth_table(
    flag: bool, t_close: float, net_d: float, corner_d: float, expected: bool
) -> None:
    assert is_premature_closing(flag, t_close, net_d, corner_d) is expected


def test_premature_closing_custom_limits() -> None:
    assert is_premature_closing(True, 18.0, 0.5, 0.0, t1_s=20.0, net_distance_limit_m=0.4)
    assert not is_premature_closing(True, 18.0, 13.0, 11.0, t1_s=18.0)
    assert not is_premature_closing(
        True, 1.0, 13.0, 11.0, net_distance_limit_m=20.0, corner_distance_limit_m=20.0
    )


def test_premature_closing_bad_inputs() -> None:
    with pytest.raises(ValueError, match="close_time_s"):
        is_premature_closing(True, math.nan, 1.0, 1.0)
    with pytest.raises(ValueError, match="net_target_distance_m"):
        is_premature_closing(True, 1.0, -1.0, 1.0)
    with pytest.raises(ValueError, match="t1_s"):
        is_premature_closing(True, 1.0, 1.0, 1.0, t1_s=0.0)


# ---------------------------------------------------------------------- bad inputs


def test_bad_inputs_raise_naming_the_field() -> None:
    pts = cube_corners(2.0, np.zeros(3))
    m = np.ones(8)
    bad = pts.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="node_positions_m"):
        compute_cqi(bad, m, np.zeros(3), TARGET)
    with pytest.raises(ValueError, match=r"node_positions_m.*\(N, 3\).*\(8, 2\)"):
        compute_cqi(pts[:, :2], m, np.zeros(3), TARGET)
    with pytest.raises(ValueError, match=r"node_masses_kg.*\(8,\).*\(7,\)"):
        compute_cqi(pts, m[:7], np.zeros(3), TARGET)
    with pytest.raises(ValueError, match="node_masses_kg"):
        compute_cqi(pts, -m, np.zeros(3), TARGET)
    with pytest.raises(ValueError, match=r"target_com_m.*\(3,\).*\(2,\)"):
        compute_cqi(pts, m, np.zeros(2), TARGET)
    with pytest.raises(ValueError, match="target_com_m"):
        compute_cqi(pts, m, [0.0, math.inf, 0.0], TARGET)
    for thr in (0.0, -1.0, math.nan):
        with pytest.raises(ValueError, match="threshold"):
            compute_cqi(pts, m, np.zeros(3), TARGET, threshold=thr)
    with pytest.raises(ValueError, match="points_m"):
        hull_of(np.array([[0.0, 0.0, math.nan]] * 5))
    with pytest.raises(ValueError, match="point_m"):
        point_in_hull(None, [0.0, 0.0])
    with pytest.raises(ValueError, match=r"TargetProperties\.volume_m3"):
        TargetProperties(volume_m3=-1.0, area_m2=1.0, characteristic_length_m=1.0)
