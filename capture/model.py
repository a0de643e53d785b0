"""Build the MuJoCo model of the tether-net system from a :class:`CaptureConfig`.

The model is assembled programmatically with :class:`mujoco.MjSpec` and uses only plain MJCF
elements (bodies with slide joints, spatial tendons, actuators, equality constraints), so the
whole physics step runs in MuJoCo's C code and stays portable to MuJoCo Warp.

Elements (world frame: chaser at the origin, launch along +z, zero gravity):

- **Net nodes**: ``n x n`` bodies, each a point mass on three slide joints (3 DoF) with a
  collision sphere of ``node_contact_radius_m`` that collides with the target only.
- **Threads**: a spatial tendon between each pair of adjacent nodes, driven by a ``general``
  actuator with zero gain and affine bias ``k L0 - k L - c dL/dt`` clamped to
  ``forcerange = [-1e9, 0]``: spring *and* damper pull only (tension-only Kelvin-Voigt).  A
  slack thread exerts exactly zero force, so a slack net flies undamped.  (Tendon ``damping``
  would damp slack threads; ``springlength="0 L0"`` would give a tension-only spring but a
  two-sided damper.)
- **Chaser**: a free rigid cube at the origin (no contacts).
- **Main tether**: ``n_segments`` tension-only spring-damper tendons through
  ``n_segments - 1`` point masses, from the chaser's front face to the net's centre node,
  stowed in a small coil at the chaser.
- **Target**: a free rigid cylinder (contacts with the net's knots and threads).
- **Thread skin**: with ``contact.thread_collision`` (default) a ``dim=1`` flex over the thread
  elements, vertices at the node bodies, radius ``net.thread_radius_m``, edge stiffness and
  damping 0 and no self-collision: a collision skin only, so the threads stop the target
  along their length while the tension-only actuators stay the thread force model.  Its
  ``contype`` matches the target's ``conaffinity`` (bit 2) and nothing else.  Net self-contact
  is not modelled (see docs/model.md).
- **Drawstring**: 12 perimeter nodes; for each adjacent pair a tendon with a ``general``
  actuator (force ``-force_n * ctrl``; ctrl 1 = pulling) and a ``connect`` equality declared
  inactive, switched on at runtime with its anchors set to the pair's pose at that moment.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from capture.config import CaptureConfig

__all__ = [
    "LEGACY_PHYSICS",
    "MODEL_SCHEMA",
    "ModelIndex",
    "add_point_mass",
    "add_tension_only_thread",
    "build_model",
    "describe_physics",
    "drawstring_perimeter_positions",
    "physics_version",
]

#: Version of what :func:`build_model` builds from a config.  Bump it with any change to the
#: model that can move a run's outcome for the same config (elements, solver options, contact
#: treatment), so stores never mix runs of two models (``reliability.store``).
MODEL_SCHEMA = 1

#: The physics taken for every store written before the physics version entered the study
#: key (fbf2274 and earlier): MuJoCo 4.0.1, the exact pin in ``pyproject.toml`` under which the
#: published stores were made (a published run recomputes bit for bit under it:
#: ``tests/capture/test_model_identity.py``), and model schema 1.
LEGACY_PHYSICS: dict[str, str | int] = {"mujoco": "4.0.1", "model_schema": 1}


def physics_version() -> dict[str, str | int]:
    """The physics a run is simulated with: ``{"mujoco": <version>, "model_schema": <int>}``.

    Two runs of the same config, seed and sample index are bit-identical when their physics
    versions are equal; a store's study key includes it (:func:`reliability.store.study_key`).
    """
    return {"mujoco": str(mujoco.__version__), "model_schema": MODEL_SCHEMA}


def describe_physics(physics: dict[str, str | int]) -> str:
    """``"MuJoCo 4.0.1, model schema 1"``: a physics version in words, for messages."""
    return f"MuJoCo {physics.get('mujoco', '?')}, model schema {physics.get('model_schema', '?')}"


@dataclass(frozen=True)
class ModelIndex:
    """Addresses into ``MjModel`` / ``MjData`` of the parts a simulation needs.

    Node arrays are in row-major grid order: node ``(i, j)`` has index ``i * n + j``, where
    ``i`` runs along x and ``j`` along y.
    """

    nodes_per_side: int
    node_body_ids: NDArray[np.int64]  # (N,)
    node_qpos_adr: NDArray[np.int64]  # (N,) first of the 3 consecutive slide-joint qpos
    node_dof_adr: NDArray[np.int64]  # (N,) first of the 3 consecutive dofs
    node_masses_kg: NDArray[np.float64]  # (N,)
    corner_nodes: NDArray[np.int64]  # (4,) node indices of the corner masses
    corner_signs: NDArray[np.float64]  # (4, 2) outward x/y signs of each corner
    centre_node: int
    drawstring_nodes: NDArray[np.int64]  # (12,) node indices round the perimeter
    drawstring_pairs: NDArray[np.int64]  # (12, 2) node indices of adjacent pairs
    pair_equality_ids: NDArray[np.int64]  # (12,)
    pair_actuator_ids: NDArray[np.int64]  # (12,)
    thread_tendon_ids: NDArray[np.int64]  # (n_threads,)
    thread_nodes: NDArray[np.int64]  # (n_threads, 2)
    thread_rest_length_m: float
    tether_body_ids: NDArray[np.int64]  # (n_segments - 1,)
    tether_qpos_adr: NDArray[np.int64]
    tether_dof_adr: NDArray[np.int64]
    chaser_body_id: int
    chaser_qpos_adr: int
    chaser_dof_adr: int
    target_body_id: int
    target_geom_id: int
    target_qpos_adr: int  # 7 qpos: position (3), quaternion wxyz (4)
    target_dof_adr: int  # 6 dofs: linear velocity (world), angular velocity (body frame)

    @property
    def n_nodes(self) -> int:
        return int(self.node_body_ids.size)

    def node_qpos_index(self) -> NDArray[np.int64]:
        """(N, 3) qpos indices of every node's x, y, z."""
        return self.node_qpos_adr[:, None] + np.arange(3)[None, :]

    def node_dof_index(self) -> NDArray[np.int64]:
        """(N, 3) dof (qvel) indices of every node's x, y, z."""
        return self.node_dof_adr[:, None] + np.arange(3)[None, :]


def drawstring_perimeter_positions(nodes_per_side: int) -> list[tuple[int, int]]:
    """Grid coordinates (i, j) of the 12 drawstring nodes, in order round the perimeter.

    Four corners plus two nodes per side, placed as evenly as the grid allows: at mesh
    ``round(M/3)`` and ``M - round(M/3)`` of each side of M meshes (for the seed's 16 meshes:
    nodes 0, 5, 11, 16 on every side, gaps of 5, 6, 5 meshes).
    """
    m = nodes_per_side - 1
    third = max(1, round(m / 3))
    if m - third <= third:
        raise ValueError(f"nodes_per_side = {nodes_per_side} is too small for 12 drawstring nodes")
    stops = [0, third, m - third]
    # Walk the perimeter counter-clockwise starting at corner (0, 0).
    path: list[tuple[int, int]] = []
    path += [(s, 0) for s in stops]  # bottom side, +x
    path += [(m, s) for s in stops]  # right side, +y
    path += [(m - s, m) for s in stops]  # top side, -x
    path += [(0, m - s) for s in stops]  # left side, -y
    return path


def add_point_mass(
    spec: mujoco.MjSpec,
    name: str,
    pos_m: tuple[float, float, float],
    mass_kg: float,
    radius_m: float,
    friction: float = 0.3,
    solref: tuple[float, float] = (0.02, 1.0),
) -> None:
    """A point mass on three slide joints (3 DoF), a sphere geom and a site ``{name}_site``.

    The geom has contype = conaffinity = 0: contacts come only from explicit pairs.
    """
    body = spec.worldbody.add_body(name=name, pos=list(pos_m))
    for axis, label in zip(np.eye(3), "xyz", strict=True):
        body.add_joint(name=f"{name}_{label}", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=axis)
    # Point mass: explicit mass with a tiny isotropic inertia (no rotational dofs anyway).
    body.explicitinertial = True
    body.mass = mass_kg
    inertia = max(0.4 * mass_kg * radius_m**2, 1e-9)
    body.inertia = [inertia, inertia, inertia]
    body.add_geom(
        name=f"{name}_geom",
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[radius_m, 0, 0],
        contype=0,
        conaffinity=0,
        friction=[friction, 0.005, 0.0001],
        solref=list(solref),
        mass=0.0,
        density=0.0,
    )
    body.add_site(name=f"{name}_site")


def add_tension_only_thread(
    spec: mujoco.MjSpec,
    name: str,
    site_a: str,
    site_b: str,
    stiffness_n_per_m: float,
    damping_n_s_per_m: float,
    rest_length_m: float,
) -> None:
    """A tension-only Kelvin-Voigt element between two sites.

    A spatial tendon with a zero-gain ``general`` actuator whose affine bias is
    ``k L0 - k L - c dL/dt`` (N, positive = pushing apart) clamped to ``[-1e9, 0]``: the
    element only ever pulls, and both spring and damper are inactive while it is slack.
    """
    tendon = spec.add_tendon(name=name)
    tendon.wrap_site(site_a)
    tendon.wrap_site(site_b)
    k, c = stiffness_n_per_m, damping_n_s_per_m
    spec.add_actuator(
        name=f"{name}_kv",
        trntype=mujoco.mjtTrn.mjTRN_TENDON,
        target=name,
        gaintype=mujoco.mjtGain.mjGAIN_FIXED,
        gainprm=[0.0] * 10,
        biastype=mujoco.mjtBias.mjBIAS_AFFINE,
        biasprm=[k * rest_length_m, -k, -c] + [0.0] * 7,
        forcelimited=True,
        forcerange=[-1e9, 0.0],
        ctrllimited=False,
    )


#: Collision bit shared by the thread skin (contype) and the target (conaffinity) only.
_THREAD_SKIN_BIT = 2


def add_thread_skin(
    spec: mujoco.MjSpec,
    nodes_per_side: int,
    thread_nodes: list[tuple[int, int]],
    radius_m: float,
    friction: float,
    solref: tuple[float, float],
) -> None:
    """A ``dim=1`` flex over the threads as a collision skin only.

    Vertices are the node bodies' origins (``vertbody``), one capsule-like element of radius
    ``radius_m`` per thread; edge stiffness and damping are 0 and the flex is not passive, so it
    adds no force of its own: only contact with the target (bit :data:`_THREAD_SKIN_BIT`).
    Self-collision is off.
    """
    n = nodes_per_side
    flex = spec.add_flex(name="thread_skin")
    flex.dim = 1
    flex.vertbody = [f"node_{k // n}_{k % n}" for k in range(n * n)]
    flex.elem = [v for pair in thread_nodes for v in pair]
    flex.radius = radius_m
    flex.edgestiffness = 0.0
    flex.edgedamping = 0.0
    flex.selfcollide = mujoco.mjtFlexSelf.mjFLEXSELF_NONE
    flex.contype = _THREAD_SKIN_BIT
    flex.conaffinity = 0
    flex.condim = 3
    flex.friction = [friction, 0.005, 0.0001]
    flex.solref = list(solref)
    flex.rgba = [0.2, 0.6, 0.9, 1.0]


def _add_net_nodes(spec: mujoco.MjSpec, config: CaptureConfig) -> NDArray[np.float64]:
    """The stowed net's knots: a compact square in front of the chaser, beyond the tether's
    coil; returns their masses (kg, corner masses included), node ``i * n + j``."""
    net, contact = config.net, config.contact
    n = net.nodes_per_side
    fold = net.folded_spacing_fraction * net.mesh_length_m
    net_z0 = config.chaser.side_m / 2.0 + 0.6
    centre = (n - 1) / 2.0
    corners = {(0, 0), (n - 1, 0), (0, n - 1), (n - 1, n - 1)}
    masses = np.empty(n * n)
    for i in range(n):
        for j in range(n):
            mass = net.node_mass_kg + (net.corner_mass_kg if (i, j) in corners else 0.0)
            masses[i * n + j] = mass
            pos = ((i - centre) * fold, (j - centre) * fold, net_z0)
            add_point_mass(
                spec,
                f"node_{i}_{j}",
                pos,
                mass,
                net.node_contact_radius_m,
                contact.kinetic_friction,
                contact.solref,
            )
    return masses


def _add_chaser_and_tether_points(spec: mujoco.MjSpec, config: CaptureConfig) -> tuple[int, float]:
    """The chaser (a free cube at the origin, no contacts) and the main tether's interior point
    masses, coiled (radius 0.2 m) between chaser and net; returns (points, mass of one, kg)."""
    chaser, teth = config.chaser, config.tether
    half_chaser = chaser.side_m / 2.0
    chaser_body = spec.worldbody.add_body(name="chaser", pos=[0, 0, 0])
    chaser_body.add_freejoint(name="chaser_free")
    chaser_body.add_geom(
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[half_chaser] * 3,
        mass=chaser.mass_kg,
        contype=0,
        conaffinity=0,
        rgba=[0.7, 0.7, 0.75, 1],
    )
    chaser_body.add_site(name="chaser_port", pos=[0, 0, half_chaser])
    n_tether_points = teth.n_segments - 1
    m_tether_point = teth.mass_kg / max(n_tether_points, 1)
    for k in range(n_tether_points):
        angle = 2.0 * math.pi * k / max(n_tether_points, 1) * 3.0
        z = half_chaser + 0.1 + 0.4 * (k + 1) / (n_tether_points + 1)
        add_point_mass(
            spec,
            f"tether_{k}",
            (0.2 * math.cos(angle), 0.2 * math.sin(angle), z),
            m_tether_point,
            0.02,
        )
    return n_tether_points, m_tether_point


def _add_target(spec: mujoco.MjSpec, config: CaptureConfig) -> None:
    """The target (a free cylinder, axis along its local z) and its contact pairs with the nodes
    (knots); with ``contact.thread_collision`` its ``conaffinity`` also meets the thread skin
    (:func:`_add_thread_skin`).  Friction and ``solref`` come from ``config.contact``.

    Its default pose (qpos0) is the nominal scenario, clear of the stowed net; it is placed per
    scenario at reset.  Contact goes through explicit pairs: with every geom's
    contype/conaffinity at 0 the broad phase has nothing to sort (it cost ~115 us a step for
    290 geoms), and each pair costs one bounding-sphere test until the node is near the target.
    """
    target, n = config.target, config.net.nodes_per_side
    contact = config.contact
    mu = contact.kinetic_friction
    target_body = spec.worldbody.add_body(name="target", pos=[0, 0, 30.0])
    target_body.add_freejoint(name="target_free")
    target_body.add_geom(
        name="target_geom",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[target.radius_m, target.length_m / 2.0, 0],
        mass=target.mass_kg,
        contype=0,
        conaffinity=_THREAD_SKIN_BIT if contact.thread_collision else 0,
        friction=[mu, 0.005, 0.0001],
        solref=list(contact.solref),
        rgba=[0.8, 0.5, 0.2, 1],
    )
    for i in range(n):
        for j in range(n):
            spec.add_pair(
                name=f"contact_{i}_{j}",
                geomname1=f"node_{i}_{j}_geom",
                geomname2="target_geom",
                condim=3,
                friction=[mu, mu, 0.005, 0.0001, 0.0001],
                solref=list(contact.solref),
            )


def _add_threads(
    spec: mujoco.MjSpec, config: CaptureConfig, n_tether_points: int, m_tether_point: float
) -> list[tuple[int, int]]:
    """The net's threads along both mesh directions, then the tether's segments (chaser port,
    tether points, net centre); returns the node pairs of the threads."""
    net, teth = config.net, config.tether
    n, mesh = net.nodes_per_side, net.mesh_length_m
    thread_nodes: list[tuple[int, int]] = []
    for i in range(n):
        for j in range(n):
            for di, dj in ((1, 0), (0, 1)):
                ii, jj = i + di, j + dj
                if ii < n and jj < n:
                    add_tension_only_thread(
                        spec,
                        f"thread_{i}_{j}_{ii}_{jj}",
                        f"node_{i}_{j}_site",
                        f"node_{ii}_{jj}_site",
                        net.thread_stiffness_n_per_m,
                        net.thread_damping_n_s_per_m,
                        mesh,
                    )
                    thread_nodes.append((i * n + j, ii * n + jj))
    seg_len = teth.length_m / teth.n_segments
    k_seg = teth.segment_stiffness_n_per_m
    c_seg = 2.0 * teth.damping_ratio * math.sqrt(k_seg * max(m_tether_point, 1e-6) / 2.0)
    centre_i = n // 2
    chain = [
        "chaser_port",
        *[f"tether_{k}_site" for k in range(n_tether_points)],
        f"node_{centre_i}_{centre_i}_site",
    ]
    for k in range(teth.n_segments):
        add_tension_only_thread(
            spec, f"tether_seg_{k}", chain[k], chain[k + 1], k_seg, c_seg, seg_len
        )
    return thread_nodes


def _add_thread_skin(
    spec: mujoco.MjSpec, config: CaptureConfig, thread_nodes: list[tuple[int, int]]
) -> None:
    """With ``contact.thread_collision``, the threads' collision skin (:func:`add_thread_skin`)
    over ``thread_nodes``; without it only the knots collide with the target."""
    contact = config.contact
    if contact.thread_collision:
        add_thread_skin(
            spec,
            config.net.nodes_per_side,
            thread_nodes,
            config.net.thread_radius_m,
            contact.kinetic_friction,
            contact.solref,
        )


def _add_drawstring(
    spec: mujoco.MjSpec, config: CaptureConfig
) -> tuple[list[tuple[int, int]], list[tuple[tuple[int, int], tuple[int, int]]]]:
    """Pulling actuators and lock constraints for the 12 adjacent drawstring pairs; returns the
    perimeter nodes ``(i, j)`` and the pairs."""
    ring = drawstring_perimeter_positions(config.net.nodes_per_side)
    pairs = [(ring[p], ring[(p + 1) % len(ring)]) for p in range(len(ring))]
    for p, ((ia, ja), (ib, jb)) in enumerate(pairs):
        name = f"draw_{p}"
        tendon = spec.add_tendon(name=name)
        tendon.wrap_site(f"node_{ia}_{ja}_site")
        tendon.wrap_site(f"node_{ib}_{jb}_site")
        spec.add_actuator(
            name=f"{name}_pull",
            trntype=mujoco.mjtTrn.mjTRN_TENDON,
            target=name,
            gaintype=mujoco.mjtGain.mjGAIN_FIXED,
            gainprm=[-config.closing.force_n] + [0.0] * 9,
            biastype=mujoco.mjtBias.mjBIAS_NONE,
            ctrllimited=True,
            ctrlrange=[0.0, 1.0],
        )
        spec.add_equality(
            name=f"lock_{p}",
            type=mujoco.mjtEq.mjEQ_CONNECT,
            objtype=mujoco.mjtObj.mjOBJ_BODY,
            name1=f"node_{ia}_{ja}",
            name2=f"node_{ib}_{jb}",
            active=False,
            data=[0.0] * 12,
            # Stiffer than MuJoCo's default 0.02 s time constant so a locked pair holds
            # under the net's tension (at least 3 timesteps: MuJoCo needs >= 2).
            solref=[max(0.005, 3 * config.sim.timestep_s), 1.0],
        )
    return ring, pairs


def build_model(config: CaptureConfig) -> tuple[mujoco.MjModel, ModelIndex]:
    """Compile the tether-net model for ``config``; returns the model and its index.

    The initial state (``qpos0``/``qvel`` zero) is the stowed net with all bodies at rest and
    the target at the nominal 30 m; :class:`capture.sim.CaptureSim` places the target and launches
    the corner masses per scenario.
    """
    sim = config.sim
    spec = mujoco.MjSpec()
    spec.modelname = "tethernet"
    opt = spec.option
    opt.timestep = sim.timestep_s
    opt.gravity = [0.0, 0.0, 0.0]
    opt.integrator = {
        "euler": mujoco.mjtIntegrator.mjINT_EULER,
        "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
        "rk4": mujoco.mjtIntegrator.mjINT_RK4,
    }[sim.integrator]
    masses = _add_net_nodes(spec, config)
    n_tether_points, m_tether_point = _add_chaser_and_tether_points(spec, config)
    _add_target(spec, config)
    thread_nodes = _add_threads(spec, config, n_tether_points, m_tether_point)
    _add_thread_skin(spec, config, thread_nodes)
    ring, pairs = _add_drawstring(spec, config)
    with warnings.catch_warnings():
        # MuJoCo warns that a flex with no passive forces or equalities is not "rigid": the
        # thread skin is meant to have none (the actuators carry the thread forces).
        warnings.filterwarnings("ignore", message="flex 'thread_skin' is not rigid")
        model = spec.compile()

    def body(name: str) -> int:
        return int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name))

    def jnt_qpos(name: str) -> int:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        return int(model.jnt_qposadr[jid])

    def jnt_dof(name: str) -> int:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        return int(model.jnt_dofadr[jid])

    n = config.net.nodes_per_side
    centre, centre_i, mesh = (n - 1) / 2.0, n // 2, config.net.mesh_length_m
    node_names = [f"node_{i}_{j}" for i in range(n) for j in range(n)]
    tether_names = [f"tether_{k}" for k in range(n_tether_points)]
    corner_grid = [(0, 0), (n - 1, 0), (0, n - 1), (n - 1, n - 1)]
    index = ModelIndex(
        nodes_per_side=n,
        node_body_ids=np.array([body(s) for s in node_names], dtype=np.int64),
        node_qpos_adr=np.array([jnt_qpos(f"{s}_x") for s in node_names], dtype=np.int64),
        node_dof_adr=np.array([jnt_dof(f"{s}_x") for s in node_names], dtype=np.int64),
        node_masses_kg=masses,
        corner_nodes=np.array([i * n + j for i, j in corner_grid], dtype=np.int64),
        corner_signs=np.array(
            [[1.0 if i > centre else -1.0, 1.0 if j > centre else -1.0] for i, j in corner_grid]
        ),
        centre_node=centre_i * n + centre_i,
        drawstring_nodes=np.array([i * n + j for i, j in ring], dtype=np.int64),
        drawstring_pairs=np.array(
            [[ia * n + ja, ib * n + jb] for (ia, ja), (ib, jb) in pairs], dtype=np.int64
        ),
        pair_equality_ids=np.array(
            [
                mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_EQUALITY, f"lock_{p}")
                for p in range(len(pairs))
            ],
            dtype=np.int64,
        ),
        pair_actuator_ids=np.array(
            [
                mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"draw_{p}_pull")
                for p in range(len(pairs))
            ],
            dtype=np.int64,
        ),
        thread_tendon_ids=np.array(
            [
                mujoco.mj_name2id(
                    model, mujoco.mjtObj.mjOBJ_TENDON, f"thread_{a // n}_{a % n}_{b // n}_{b % n}"
                )
                for a, b in thread_nodes
            ],
            dtype=np.int64,
        ),
        thread_nodes=np.array(thread_nodes, dtype=np.int64),
        thread_rest_length_m=mesh,
        tether_body_ids=np.array([body(s) for s in tether_names], dtype=np.int64),
        tether_qpos_adr=np.array([jnt_qpos(f"{s}_x") for s in tether_names], dtype=np.int64),
        tether_dof_adr=np.array([jnt_dof(f"{s}_x") for s in tether_names], dtype=np.int64),
        chaser_body_id=body("chaser"),
        chaser_qpos_adr=jnt_qpos("chaser_free"),
        chaser_dof_adr=jnt_dof("chaser_free"),
        target_body_id=body("target"),
        target_geom_id=int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "target_geom")),
        target_qpos_adr=jnt_qpos("target_free"),
        target_dof_adr=jnt_dof("target_free"),
    )
    return model, index
