"""Configuration: seed defaults, TOML round trip, and clear errors for bad input."""

from __future__ import annotations

import math

import pytest

from capture.config import (
    CaptureConfig,
    ConfigError,
    NetConfig,
    contact_preset,
    preset,
    restitution_damping_ratio,
)
from capture.model import build_model, drawstring_perimeter_positions


def test_defaults_are_seed_table_1() -> None:
    net = CaptureConfig().net
    assert net.side_length_m == 22.0 and net.nodes_per_side == 17
    assert net.mesh_length_m == pytest.approx(1.375)
    assert net.thread_radius_m == 0.006 and net.net_mass_kg == 100.0
    assert net.corner_mass_kg == 10.0
    assert net.launch_velocity_m_s == (3.30, 3.54, 7.16)


def test_model_mass_and_drawstring_layout() -> None:
    cfg = CaptureConfig()
    model, index = build_model(cfg)
    assert index.n_nodes == 289
    assert index.node_masses_kg.sum() == pytest.approx(100.0 + 4 * 10.0)
    assert len(index.thread_tendon_ids) == 2 * 17 * 16
    ring = drawstring_perimeter_positions(17)
    assert len(ring) == 12 and len(set(ring)) == 12
    corners = {(0, 0), (16, 0), (0, 16), (16, 16)}
    assert corners <= set(ring)
    # gaps along each side: 5, 6, 5 meshes (as even as a 16-mesh side allows)
    assert [ring[k][0] for k in range(3)] == [0, 5, 11]
    assert model.opt.gravity.tolist() == [0.0, 0.0, 0.0]


def test_toml_round_trip(tmp_path) -> None:
    import tomli_w

    cfg = CaptureConfig(net=NetConfig(nodes_per_side=9, thread_stiffness_n_per_m=1e5))
    path = tmp_path / "c.toml"
    path.write_bytes(tomli_w.dumps(cfg.to_dict()).encode())
    assert CaptureConfig.from_toml(path) == cfg


def test_partial_toml_overrides_a_base(tmp_path) -> None:
    path = tmp_path / "c.toml"
    path.write_text("[closing]\nforce_n = 80.0\n")
    cfg = CaptureConfig.from_toml(path, base=preset("small"))
    assert cfg.closing.force_n == 80.0 and cfg.net.nodes_per_side == 9


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("[net]\nnodes = 3\n", r"bad\.toml: unknown key 'nodes' in \[net\]; allowed keys: "),
        ("[nett]\n", r"unknown key 'nett' in the capture config \(top-level sections\)"),
        (
            "[net]\nthread_stiffness_n_per_m = -5.0\n",
            r"net\.thread_stiffness_n_per_m = -5\.0 is outside the allowed range \(0, 1e\+09\] N/m",
        ),
        ("[sim]\ntimestep_s = nan\n", r"sim\.timestep_s = nan is outside"),
        ("[net]\nlaunch_velocity_m_s = [1.0, 2.0]\n", r"net\.launch_velocity_m_s .* list of 3"),
        ("[net]\nnodes_per_side = 9.5\n", r"net\.nodes_per_side = 9\.5 must be an integer"),
        ("[closing]\nforce_n = 'strong'\n", r"closing\.force_n = 'strong' must be a number"),
        ("[uncertainty]\nbogus = 1\n", r"\[uncertainty\].*bogus"),
        ("[net\nx = 1\n", r"malformed TOML"),
        ("[closing]\nlock_distance_m = 2.0\n", r"lock_distance_m = 2\.0 must be below the mesh"),
    ],
)
def test_bad_config_is_a_clear_error(tmp_path, text: str, match: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=match):
        CaptureConfig.from_toml(path)


def test_missing_config_file(tmp_path) -> None:
    with pytest.raises(ConfigError, match="cannot read config file"):
        CaptureConfig.from_toml(tmp_path / "nope.toml")


def test_damping_coefficient_from_ratio() -> None:
    net = NetConfig(thread_damping_ratio=0.2, thread_stiffness_n_per_m=1e4)
    assert net.thread_damping_n_s_per_m == pytest.approx(
        2 * 0.2 * math.sqrt(1e4 * net.node_mass_kg / 2)
    )


def test_example_config_in_docs_is_the_default() -> None:
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "docs" / "example_config.toml"
    assert CaptureConfig.from_toml(path) == CaptureConfig()


def test_contact_presets_and_legacy_friction(tmp_path) -> None:
    """A [contact] preset is a starting set; target.friction still reads as kinetic friction."""
    path = tmp_path / "c.toml"
    path.write_text('[contact]\npreset = "bouncy"\nkinetic_friction = 0.2\n', encoding="utf-8")
    contact = CaptureConfig.from_toml(path).contact
    assert contact.restitution == 0.5 and contact.kinetic_friction == 0.2
    assert contact_preset("mujoco-default").solref == (0.02, 1.0)
    assert not contact_preset("knots-only").thread_collision
    old = CaptureConfig.from_dict({"target": {"friction": 0.4}}).contact
    assert old.kinetic_friction == 0.4 and old.static_friction == pytest.approx(0.5)
    with pytest.raises(ConfigError, match=r"contact\.static_friction = 0\.1 must be >="):
        CaptureConfig.from_dict({"contact": {"static_friction": 0.1}})
    with pytest.raises(ConfigError, match="'sticky' is not a contact preset"):
        CaptureConfig.from_dict({"contact": {"preset": "sticky"}})


@pytest.mark.parametrize("e", [0.2, 0.5, 0.8])
def test_restitution_damping_ratio_is_the_spring_damper_rebound(e: float) -> None:
    """A linear spring-damper impact of damping ratio zeta rebounds with
    e = exp(-zeta pi / sqrt(1 - zeta^2)): the inverse of restitution_damping_ratio."""
    zeta = restitution_damping_ratio(e)
    assert math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2)) == pytest.approx(e, rel=1e-12)
    assert restitution_damping_ratio(0.0) == 1.0


def test_presets_differ_only_in_the_mesh_and_all_but_full_are_reduced() -> None:
    from capture.config import PRESETS, is_reduced_preset, preset

    assert PRESETS[0] == "full" and set(PRESETS) == {"full", "small", "tiny"}
    assert [preset(n).net.nodes_per_side for n in PRESETS] == [17, 9, 7]
    full = preset("full").to_dict()
    for name in PRESETS:
        d = preset(name).to_dict()
        assert {k: v for k, v in d["net"].items() if k != "nodes_per_side"} == {
            k: v for k, v in full["net"].items() if k != "nodes_per_side"
        }
        assert {k: v for k, v in d.items() if k != "net"} == {
            k: v for k, v in full.items() if k != "net"
        }
    assert [is_reduced_preset(n) for n in PRESETS] == [False, True, True]
    with pytest.raises(ConfigError, match="unknown preset 'huge'; choose one of 'full', 'small'"):
        preset("huge")
