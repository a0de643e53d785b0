"""Runs: determinism, noise, serial vs batch threads, closing rules, divergence, outcomes."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from capture.batch import simulate_batch
from capture.config import CaptureConfig, NetConfig, SimConfig
from capture.runspec import RunSpec
from capture.scenario import Scenario
from capture.sim import CaptureSim, Observation, simulate, simulate_recorded
from capture.uncertainty import UncertaintyModel

SPIN = Scenario(
    distance_m=27.0, orientation_rad=(0.6, 0.0, 0.0), angular_velocity_rad_s=(0.0, 0.1, -0.1)
)


def test_same_seed_gives_bit_identical_outcome(small_config: CaptureConfig) -> None:
    a = simulate(SPIN, 1.0, seed=7, sample_index=3, config=small_config)
    b = simulate(SPIN, 1.0, seed=7, sample_index=3, config=small_config)
    assert a.physics_fields() == b.physics_fields()
    assert not a.diverged and math.isfinite(a.cqi)


def test_different_seeds_give_different_noise(small_config: CaptureConfig) -> None:
    a = simulate(SPIN, 1.0, seed=0, config=small_config)
    b = simulate(SPIN, 1.0, seed=1, config=small_config)
    c = simulate(SPIN, 1.0, seed=0, sample_index=1, config=small_config)
    assert a.noise != b.noise and a.noise != c.noise
    assert a.cqi != b.cqi  # the launch-velocity error changes the physics


def test_noise_off_is_exact_and_launch_error_changes_physics(small_config: CaptureConfig) -> None:
    quiet = UncertaintyModel.none()
    sim = CaptureSim(small_config, quiet)
    obs = sim.reset(SPIN, seed=0)
    true = sim.true_state()
    np.testing.assert_array_equal(obs.target_position_m, true.target_position_m)
    np.testing.assert_array_equal(obs.corner_positions_m, true.corner_positions_m)
    np.testing.assert_allclose(obs.target_orientation_rad, SPIN.orientation_rad, atol=1e-12)
    np.testing.assert_allclose(
        obs.target_angular_velocity_rad_s, SPIN.angular_velocity_rad_s, atol=1e-12
    )
    # the launch velocity of the corner masses = commanded V_eb (+ actuation error if noisy)
    corner = sim.index.corner_nodes[3]  # (+x, +y) corner
    dof = sim.index.node_dof_adr[corner]
    np.testing.assert_allclose(
        sim._physics.qvel[dof : dof + 3], small_config.net.launch_velocity_m_s, atol=0
    )
    noisy = CaptureSim(small_config)
    noisy.reset(SPIN, seed=0)
    err = noisy.run.noise.one_shot.launch_velocity_error_m_s
    np.testing.assert_allclose(
        noisy._physics.qvel[dof : dof + 3],
        np.add(small_config.net.launch_velocity_m_s, err),
        rtol=1e-15,
    )


def test_one_shot_noise_constant_and_step_noise_changes(small_config: CaptureConfig) -> None:
    sim = CaptureSim(small_config)
    sim.reset(SPIN, seed=2)
    observations, truths = [], []
    for _ in range(3):
        observations.append(sim.advance(0.1))
        truths.append(sim.true_state())
    offsets = [
        o.target_position_m - t.target_position_m for o, t in zip(observations, truths, strict=True)
    ]
    np.testing.assert_allclose(offsets[0], offsets[1], atol=1e-12)
    np.testing.assert_allclose(offsets[0], offsets[2], atol=1e-12)
    corner_noise = [
        o.corner_positions_m - t.corner_positions_m
        for o, t in zip(observations, truths, strict=True)
    ]
    assert not np.allclose(corner_noise[0], corner_noise[1])


@pytest.mark.slow  # physics runs serially and in batches of 1 and 2 threads
def test_serial_and_batch_threads_give_identical_outcomes(small_config: CaptureConfig) -> None:
    scenarios = [SPIN, Scenario(distance_m=25.0), Scenario(distance_m=33.0)]
    specs = [
        RunSpec(scenarios[0], 1.0, seed=5, sample_index=0),
        RunSpec(scenarios[1], 0.5, seed=5, sample_index=1),
        RunSpec(scenarios[2], lambda obs: obs.time_s >= 0.8, seed=5, sample_index=2),
    ]
    serial = [
        simulate(s.scenario, s.closing_rule, s.seed, s.sample_index, config=small_config)
        for s in specs
    ]
    for nthread in (1, 2):
        batched = simulate_batch(specs, config=small_config, nthread=nthread)
        for a, b in zip(serial, batched, strict=True):
            assert a.physics_fields() == b.physics_fields()
    assert serial[2].close_time_s == pytest.approx(0.8)


def test_callable_rule_sees_observations_and_closes_on_a_decision(
    small_config: CaptureConfig,
) -> None:
    seen: list[Observation] = []

    def rule(obs: Observation) -> bool:
        seen.append(obs)
        assert obs.as_vector().shape == (Observation.SIZE,)
        return obs.time_s >= 1.0

    out = simulate(SPIN, rule, seed=0, config=small_config)
    interval = small_config.sim.control_interval_s
    assert [o.time_s for o in seen] == pytest.approx([k * interval for k in range(11)])
    assert out.close_time_s == pytest.approx(1.0)
    assert out.close_start_time_s >= out.close_time_s
    assert out.end_time_s == pytest.approx(out.close_start_time_s + 3.0)


def test_never_closing_fails_at_the_deadline(small_config: CaptureConfig) -> None:
    cfg = dataclasses.replace(
        small_config, closing=dataclasses.replace(small_config.closing, close_deadline_s=2.0)
    )
    out = simulate(SPIN, None, seed=0, config=cfg)
    assert out.close_time_s is None and not out.success and not out.cqi_only_success
    assert out.end_time_s == pytest.approx(2.0)


def test_early_close_is_premature_and_not_contained(small_config: CaptureConfig) -> None:
    out = simulate(Scenario(distance_m=30.0), 0.5, seed=0, config=small_config)
    assert out.premature
    assert not out.target_contained and not out.success


@pytest.mark.parametrize("bad", [float("nan"), -1.0, 60.5, float("inf")])
def test_bad_close_times_are_rejected(bad: float, small_config: CaptureConfig) -> None:
    with pytest.raises(ValueError, match=r"close_time_s .* allowed range \[0, 60\] s"):
        simulate(SPIN, bad, config=small_config)


def test_a_diverging_run_is_recorded_not_raised() -> None:
    # 100x the stable stiffness at the default step: the explicit spring blows up
    cfg = CaptureConfig(
        net=NetConfig(nodes_per_side=9, thread_stiffness_n_per_m=5e7),
        sim=SimConfig(timestep_s=2e-3),
    )
    out = simulate(Scenario(), 5.0, seed=0, config=cfg)
    assert out.diverged and out.diverged_reason
    assert not out.success and math.isnan(out.cqi)
    batched = simulate_batch([RunSpec(Scenario(), 5.0, 0, 0)], config=cfg, nthread=1)[0]
    # NaN != NaN, so compare the JSON text (NaN written as NaN on both sides)
    assert json.dumps(batched.physics_fields()) == json.dumps(out.physics_fields())


def test_outcome_is_json_serialisable_and_trajectory_recomputes_cqi(
    small_config: CaptureConfig, tmp_path
) -> None:
    from capture.cqi import TargetProperties, compute_cqi

    out, traj, index = simulate_recorded(
        SPIN, 1.0, seed=0, config=small_config, record_interval_s=0.5
    )
    json.loads(json.dumps(out.to_dict()))
    path = tmp_path / "traj.npz"
    traj.save_npz(path, index.node_masses_kg, small_config)
    data = np.load(path)
    n = small_config.net.n_nodes
    assert data["node_positions_m"].shape == (len(data["time_s"]), n, 3)
    assert data["time_s"][-1] == pytest.approx(out.end_time_s)
    q = compute_cqi(
        data["node_positions_m"][-1],
        data["node_masses_kg"],
        data["target_position_m"][-1],
        TargetProperties.cylinder(float(data["target_radius_m"]), float(data["target_length_m"])),
    )
    assert q.cqi == pytest.approx(out.cqi, rel=1e-12)
    assert q.target_contained == out.target_contained


class _CloseAfterFirstSeen:
    """Episodic rule: closes 1 s after the first observation's time plus an offset that is
    its episode number, so mixed states across runs would change the close times."""

    def __init__(self) -> None:
        self.episodes = 0

    def new_episode(self, seed, sample_index):  # type: ignore[no-untyped-def]
        offset_s = 0.5 * self.episodes
        self.episodes += 1
        first: list[float] = []

        def decide(obs: Observation) -> bool:
            if not first:
                first.append(obs.time_s)
            return obs.time_s >= first[0] + 1.0 + offset_s

        return decide


def test_episodic_rule_gets_a_fresh_state_per_run_also_in_a_batch(
    small_config: CaptureConfig,
) -> None:
    rule = _CloseAfterFirstSeen()
    specs = [RunSpec(SPIN, rule, seed=0, sample_index=i) for i in range(3)]
    rows = simulate_batch(specs, config=small_config, nthread=2)
    close_times = sorted(o.close_time_s for o in rows)
    assert rule.episodes == 3
    assert close_times == pytest.approx([1.0, 1.5, 2.0])
