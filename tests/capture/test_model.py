"""Physics against theory: momentum, slack-net energy, thread frequency and damping, locking."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from capture.config import CaptureConfig, ContactConfig, NetConfig, TargetConfig
from capture.model import add_point_mass, add_tension_only_thread, build_model
from capture.scenario import Scenario
from capture.sim import CaptureSim
from capture.uncertainty import UncertaintyModel


def _linear_momentum(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    mujoco.mj_subtreeVel(model, data)
    return model.body_subtreemass[0] * data.subtree_linvel[0]


def test_free_flight_conserves_linear_momentum(small_config: CaptureConfig) -> None:
    """Launch the net (taut threads, tether, no contact): internal forces cancel exactly."""
    sim = CaptureSim(small_config, UncertaintyModel.none())
    sim.reset(Scenario(distance_m=35.0), seed=0)
    model, data = sim._physics.model, sim._physics.data
    mujoco.mj_forward(model, data)
    p0 = _linear_momentum(model, data)
    corner_mass = small_config.net.node_mass_kg + small_config.net.corner_mass_kg
    expected_z = 4 * corner_mass * small_config.net.launch_velocity_m_s[2]
    assert p0[2] == pytest.approx(expected_z, rel=1e-12)
    n_threads = len(sim.index.thread_tendon_ids)
    max_tension = 0.0
    for _ in range(400):  # 4 s: the net opens, the target (35 m away) is not reached
        sim.advance(0.01)
        max_tension = max(max_tension, -float(data.actuator_force[:n_threads].min()))
        assert data.ncon == 0
    assert max_tension > 10.0, "threads should have gone taut during this test"
    p1 = _linear_momentum(model, data)
    assert np.linalg.norm(p1 - p0) / np.linalg.norm(p0) < 1e-9


def test_slack_net_kinetic_energy_is_not_damped(small_config: CaptureConfig) -> None:
    """Stowed net with random small node velocities: every thread stays slack, no loss."""
    model, index = build_model(small_config)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(1)
    dofs = index.node_dof_index()
    data.qvel[dofs] = rng.normal(0.0, 0.05, dofs.shape)
    mujoco.mj_forward(model, data)
    masses = np.repeat(index.node_masses_kg[:, None], 3, axis=1)
    ke0 = 0.5 * float(np.sum(masses * data.qvel[dofs] ** 2))
    mujoco.mj_step(model, data, nstep=2000)  # 2 s: relative drift < 0.5 m << mesh length
    ke1 = 0.5 * float(np.sum(masses * data.qvel[dofs] ** 2))
    assert np.all(data.actuator_force == 0.0)
    assert ke1 == pytest.approx(ke0, rel=1e-12)


def _two_node_model(k: float, c: float, rest_m: float, mass_kg: float, dt: float):
    spec = mujoco.MjSpec()
    spec.option.timestep = dt
    spec.option.gravity = [0, 0, 0]
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_EULER
    add_point_mass(spec, "a", (0.0, 0.0, 0.0), mass_kg, 0.05)
    add_point_mass(spec, "b", (rest_m, 0.0, 0.0), mass_kg, 0.05)
    add_tension_only_thread(spec, "t", "a_site", "b_site", k, c, rest_m)
    model = spec.compile()
    return model, mujoco.MjData(model)


def _oscillation(k: float, zeta: float, duration_s: float = 1.5):
    """Two masses pulled apart by +-F: the thread oscillates about its static stretch F/k."""
    mass, rest, dt, force = 1.0, 1.0, 2e-5, 10.0
    mu = mass / 2.0
    c = 2.0 * zeta * math.sqrt(k * mu)
    model, data = _two_node_model(k, c, rest, mass, dt)
    bid_a, bid_b = model.body("a").id, model.body("b").id
    data.xfrc_applied[bid_a, 0] = -force
    data.xfrc_applied[bid_b, 0] = force
    s_eq = force / k
    # start at 1.5 x the static stretch: amplitude 0.5 s_eq < s_eq, so it never goes slack
    data.qpos[3] = 1.5 * s_eq
    n = round(duration_s / dt)
    stretch = np.empty(n)
    for i in range(n):
        mujoco.mj_step(model, data)
        stretch[i] = data.qpos[3] - data.qpos[0]
    t = dt * np.arange(1, n + 1)
    return t, stretch - s_eq, math.sqrt(k / mu)


def _peaks(t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    i = np.flatnonzero((x[1:-1] > x[:-2]) & (x[1:-1] >= x[2:])) + 1
    return t[i], x[i]


def test_taut_thread_oscillates_at_sqrt_k_over_mu() -> None:
    t, x, omega = _oscillation(k=1000.0, zeta=0.0)
    tp, _ = _peaks(t, x)
    period = float(np.mean(np.diff(tp)))
    assert 2 * math.pi / period == pytest.approx(omega, rel=0.02)


def test_taut_thread_decays_at_the_set_damping_ratio() -> None:
    zeta = 0.05
    t, x, omega = _oscillation(k=1000.0, zeta=zeta)
    tp, xp = _peaks(t, x)
    omega_d = 2 * math.pi / float(np.mean(np.diff(tp)))
    assert omega_d == pytest.approx(omega * math.sqrt(1 - zeta**2), rel=0.02)
    # logarithmic decrement between successive peaks: delta = zeta*omega*T_d
    delta = float(np.mean(np.log(xp[:-1] / xp[1:])))
    zeta_measured = delta / math.sqrt(4 * math.pi**2 + delta**2)
    assert zeta_measured == pytest.approx(zeta, rel=0.02)


def test_slack_thread_exerts_no_force_and_never_pushes() -> None:
    k, mu_mass = 1000.0, 1.0
    model, data = _two_node_model(k, 5.0, 1.0, mu_mass, 1e-4)
    # compressed and closing fast: a two-sided element would push them apart
    data.qpos[3] = -0.3
    data.qvel[3] = -1.0
    v0 = data.qvel.copy()
    mujoco.mj_step(model, data, nstep=100)
    assert data.actuator_force[0] == 0.0
    np.testing.assert_array_equal(data.qvel, v0)
    # stretched but contracting fast: spring + damper would be net compressive -> clamped to 0
    data.qpos[:] = 0.0
    data.qpos[3] = 0.001  # 1 mm stretch -> spring 1 N of tension
    data.qvel[:] = 0.0
    data.qvel[3] = -1.0  # damper: 5 N of compression
    mujoco.mj_forward(model, data)
    assert data.actuator_force[0] == 0.0
    data.qvel[3] = +1.0  # stretching: spring + damper both pull
    mujoco.mj_forward(model, data)
    assert data.actuator_force[0] == pytest.approx(-(k * 0.001 + 5.0), rel=1e-12)


def test_closing_locks_pairs_only_on_contact_and_holds_them(small_config: CaptureConfig) -> None:
    sim = CaptureSim(small_config, UncertaintyModel.none())
    sim.reset(Scenario(distance_m=30.0), seed=0)
    sim.advance(8.0)
    sim.trigger_close()
    run = sim.run
    pairs = sim.index.drawstring_pairs
    lock_distance = small_config.closing.lock_distance_m
    assert not run.locked.any()
    seen_gap: dict[int, np.ndarray] = {}
    max_drift = 0.0
    while not sim.done:
        before = run.locked.copy()
        sim.advance(0.05)
        nodes = run.node_positions_m()
        gaps = nodes[pairs[:, 0]] - nodes[pairs[:, 1]]
        for p in np.flatnonzero(run.locked & ~before):
            # locked at a check where the pair touched, anchored at that gap
            assert np.linalg.norm(run.lock_gap_m[p]) <= lock_distance
            seen_gap[p] = run.lock_gap_m[p].copy()
        for p, g in seen_gap.items():
            max_drift = max(max_drift, float(np.linalg.norm(gaps[p] - g)))
        # unlocked pairs are never held: their equality stays off
        assert np.all(sim._physics.data.eq_active[~run.locked] == 0)
    assert run.locked.sum() >= 1, "the drawstring should lock some pairs in 3 s"
    assert max_drift < 0.02, f"locked pairs drifted {max_drift:.3f} m from their locked gap"


def _mid_span_probe(contact: ContactConfig) -> tuple[float, float, float]:
    """A small cylinder (r 5 cm, 0.4 m, 1 kg) flies at 1 m/s into the middle of one thread of a
    flat, resting 9x9 net (mesh 2.75 m), 1.375 m from the nearest knot (knot spheres 0.1 m).

    Returns (target top-face z at the end, thread mid-span z at the end, least clearance over
    the run of the thread's mid-span above the top face) in m.
    """
    config = CaptureConfig(
        net=NetConfig(nodes_per_side=9),
        target=TargetConfig(radius_m=0.05, length_m=0.4, mass_kg=1.0),
        contact=contact,
    )
    model, index = build_model(config)
    data = mujoco.MjData(model)
    n, mesh = 9, config.net.mesh_length_m
    plane_z = 2.5  # net plane; the tether (coiled at z < 1.5 m) stays slack
    grid = (np.arange(n) - (n - 1) / 2) * mesh
    node_xyz = np.stack(np.meshgrid(grid, grid, indexing="ij"), -1).reshape(-1, 2)
    node_xyz = np.column_stack([node_xyz, np.full(n * n, plane_z)])
    base = model.body_pos[index.node_body_ids]
    data.qpos[index.node_qpos_index()] = node_xyz - base
    a, b = 6 * n + 4, 7 * n + 4  # the thread from knot (6, 4) to (7, 4), along x at y = 0
    mid = 0.5 * (node_xyz[a] + node_xyz[b])
    ta, td = index.target_qpos_adr, index.target_dof_adr
    data.qpos[ta : ta + 3] = [mid[0], mid[1], 1.0]
    data.qpos[ta + 3 : ta + 7] = [1.0, 0.0, 0.0, 0.0]
    data.qvel[td + 2] = 1.0
    half = config.target.length_m / 2
    clearance = math.inf
    qidx = index.node_qpos_index()
    for _ in range(300):  # 3 s: unobstructed, the top face would be 1.3 m past the thread
        mujoco.mj_step(model, data, nstep=10)
        nodes = base + data.qpos[qidx]
        mid_z = 0.5 * (nodes[a, 2] + nodes[b, 2])
        top_z = float(data.qpos[ta + 2]) + half
        clearance = min(clearance, mid_z - top_z)
    return top_z, mid_z, clearance


def test_thread_stops_a_target_at_mid_span_away_from_knots() -> None:
    """Threads collide along their length: the thread's mid-span stays ahead of the target."""
    top_z, mid_z, clearance = _mid_span_probe(ContactConfig())
    assert clearance > -0.02, f"target face went {-clearance:.3f} m through the thread"
    assert top_z < mid_z


def test_knots_only_contact_lets_a_target_through_a_thread() -> None:
    """Without the thread skin (the model before issue 11) the same target flies through."""
    top_z, mid_z, _ = _mid_span_probe(ContactConfig(thread_collision=False))
    assert top_z - 0.4 > mid_z, "the target should have passed the thread entirely"


def _knot_rebound(contact: ContactConfig) -> float:
    """Rebound speed / impact speed of a knot (0.35 kg, 0.1 m sphere) hitting a fixed wall
    at 2 m/s with the model's contact parameters."""
    spec = mujoco.MjSpec()
    spec.option.timestep = 1.0 / 600.0
    spec.option.gravity = [0.0, 0.0, 0.0]
    add_point_mass(
        spec, "knot", (0.0, 0.0, 1.0), 0.35, 0.1, contact.kinetic_friction, contact.solref
    )
    spec.worldbody.add_geom(
        name="wall", type=mujoco.mjtGeom.mjGEOM_BOX, size=[2, 2, 0.1], contype=0, conaffinity=0
    )
    spec.add_pair(geomname1="knot_geom", geomname2="wall", condim=3, solref=list(contact.solref))
    model = spec.compile()
    data = mujoco.MjData(model)
    data.qvel[2] = -2.0
    mujoco.mj_step(model, data, nstep=600)
    return float(data.qvel[2]) / 2.0


def test_contact_restitution_orders_the_rebound() -> None:
    """Restitution sets the rebound: near zero (< 0.2) for the default, about 0.5 for the
    bouncy preset (MuJoCo's discrete contact adds ~0.1), never more than the impact."""
    sticky = _knot_rebound(ContactConfig())
    bouncy = _knot_rebound(ContactConfig(restitution=0.5))
    assert 0.0 <= sticky < 0.2
    assert 0.45 < bouncy < 0.7
    assert _knot_rebound(ContactConfig(restitution=0.9)) < 1.0
