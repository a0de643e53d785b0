"""Design space of issue 15: validation, the mapping onto a capture config, the cost."""

from __future__ import annotations

import math

import numpy as np
import pytest

from capture.config import CaptureConfig, preset
from surrogates.design import SEED_LAUNCH_VELOCITY_M_S, Design, DesignSpace, seed_design
from surrogates.synthetic_design import DesignBumpSimulator, design_from_run


def test_seed_design_reproduces_the_seed_launch_and_force() -> None:
    d = seed_design()
    assert d.launch_velocity_m_s() == pytest.approx(SEED_LAUNCH_VELOCITY_M_S, abs=1e-12)
    assert d.launch_angle_deg == pytest.approx(34.06, abs=0.01)
    cfg = d.to_config()
    assert cfg == CaptureConfig().replace(net=cfg.net, closing=cfg.closing)
    assert cfg.net.launch_velocity_m_s == pytest.approx(SEED_LAUNCH_VELOCITY_M_S)
    assert cfg.closing.force_n == 50.0


def test_scale_and_angle_preserve_speed_and_azimuth() -> None:
    d = Design(speed_scale=1.3, launch_angle_deg=20.0, close_force_n=80.0, close_time_s=12.0)
    v = np.array(d.launch_velocity_m_s())
    v0 = np.array(SEED_LAUNCH_VELOCITY_M_S)
    assert np.linalg.norm(v) == pytest.approx(1.3 * np.linalg.norm(v0))
    assert math.degrees(math.atan2(math.hypot(v[0], v[1]), v[2])) == pytest.approx(20.0)
    assert v[1] / v[0] == pytest.approx(v0[1] / v0[0])  # radial azimuth kept
    cfg = d.to_config(preset("small"))
    assert cfg.net.nodes_per_side == 9 and cfg.closing.force_n == 80.0
    assert d.closing_rule == 12.0
    # The synthetic simulator reads the same design back from the run.
    back = design_from_run(d.closing_rule, cfg)
    assert back.to_vector() == pytest.approx(d.to_vector())


def test_cost_is_launch_kinetic_energy_of_four_corner_masses() -> None:
    # 4 * 1/2 * 10 kg * |V_eb|^2 with |V_eb|^2 = 3.30^2 + 3.54^2 + 7.16^2 = 74.6872 m^2/s^2.
    assert seed_design().cost_j() == pytest.approx(2 * 10.0 * 74.6872)
    assert Design(speed_scale=0.5).cost_j() == pytest.approx(0.25 * seed_design().cost_j())
    assert Design(launch_angle_deg=10.0).cost_j() == pytest.approx(seed_design().cost_j())


def test_space_from_toml_table_and_unit_mapping() -> None:
    space = DesignSpace.from_dict({"speed_scale": [0.8, 1.2], "close_force_n": 60.0})
    assert space.active_names == ("speed_scale", "launch_angle_deg", "close_time_s")
    (d,) = space.from_unit([[0.5, 0.0, 1.0]])
    assert (d.speed_scale, d.launch_angle_deg, d.close_force_n, d.close_time_s) == (
        pytest.approx(1.0),
        20.0,
        60.0,
        25.0,
    )
    assert space.to_unit([d]) == pytest.approx(np.array([[0.5, 0.0, 1.0]]))
    assert space.contains(d)


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"speed_scale": [1.4, 0.6]}, "design.speed_scale = [1.4, 0.6] must satisfy"),
        ({"close_time_s": [8.0, 70.0]}, "<= 60 s"),
        ({"launch_angle_deg": "wide"}, "must be [lower, upper] deg"),
        ({"speed": [1, 2]}, "unknown key design.speed"),
    ],
)
def test_bad_design_space_names_field_value_and_range(table: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("]", r"\]")):
        DesignSpace.from_dict(table)


def test_bad_design_value_and_all_fixed_space() -> None:
    with pytest.raises(ValueError, match=r"design.close_force_n = -1.0 is outside"):
        Design(close_force_n=-1.0)
    fixed = {k: 1.0 for k in ("speed_scale", "launch_angle_deg", "close_force_n")}
    with pytest.raises(ValueError, match="every variable is fixed"):
        DesignSpace.from_dict({**fixed, "close_time_s": 10.0})


def test_bump_simulator_success_rate_matches_its_probability() -> None:
    sim = DesignBumpSimulator()
    d = Design(speed_scale=1.0, close_time_s=16.0)
    cfg = d.to_config()
    p = sim.p(d)
    hits = [
        sim(None, d.closing_rule, seed=3, sample_index=i, config=cfg).success for i in range(4000)
    ]
    # Binomial: 4 standard deviations.
    assert abs(np.mean(hits) - p) < 4 * math.sqrt(p * (1 - p) / 4000)
