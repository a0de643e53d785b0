"""Render frames of one capture run: MuJoCo offscreen (EGL/OSMesa) or matplotlib (no GL).

:func:`render_frames` runs the capture exactly as :func:`capture.sim.simulate` does (same
seed, same noise draws, same outcome: stepping in different chunks is bit-identical) and keeps
a snapshot of the full ``qpos`` at the frame times, then draws them with one of two backends:

- ``"mujoco"``: :class:`mujoco.MjrContext` on an offscreen OpenGL context.  Threads are the
  model's tendons (drawn thicker than their 6 mm so they show), nodes its small spheres.
- ``"matplotlib"``: the same camera, projected in NumPy and drawn with the Agg canvas: threads,
  nodes, drawstring and corner masses, tether, chaser cube and the target cylinder's outline.
  Needs no GL at all.
- ``"auto"``: mujoco if an offscreen GL context can be made, else matplotlib with a logged
  warning.

**Choosing the GL platform.** MuJoCo picks its OpenGL platform from ``MUJOCO_GL`` when
``mujoco`` is first imported, which :mod:`capture` does long before anyone asks for a frame.
So this module does not rely on ``mujoco.Renderer``'s choice: it makes its own context from
``mujoco.egl`` or ``mujoco.osmesa`` (these only need ``PYOPENGL_PLATFORM`` unset or equal to
their name).  Which one works is probed once per process in a subprocess (a broken driver can
crash or hang; a probe cannot take this process with it): ``MUJOCO_GL`` if the caller set it
(``disable``/``off``/``0``... switch GL rendering off), else ``egl`` then ``osmesa`` on Linux.
See :func:`available_gl_platform`.

Frames are ``(height, width, 3)`` ``uint8`` RGB arrays.  :func:`save_animation` writes
``.gif`` (Pillow) or ``.mp4`` (imageio + imageio-ffmpeg); :func:`save_filmstrip` writes one
``.png`` with the frames side by side under time labels.
"""

from __future__ import annotations

import copy
import itertools
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, NamedTuple

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from capture.config import CaptureConfig
from capture.frame_files import (
    OUTPUT_SUFFIXES,
    Frame,
    check_output_path,
    save_animation,
    save_filmstrip,
)
from capture.gl import RenderError, _gl_context_class, available_gl_platform
from capture.model import ModelIndex
from capture.runspec import RunSpec
from capture.scenario import Scenario
from capture.sim import CaptureOutcome, CaptureRun, Trajectory, run_serial
from capture.uncertainty import UncertaintyModel

__all__ = [
    "OUTPUT_SUFFIXES",
    "Camera",
    "RenderError",
    "RenderResult",
    "available_gl_platform",
    "check_output_path",
    "render_frames",
    "save_animation",
    "save_filmstrip",
    "save_render",
]

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
Backend = Literal["auto", "mujoco", "matplotlib"]
View = Literal["side", "behind"]

#: Default number of frames when neither ``times_s`` nor ``n_frames`` is given.
DEFAULT_N_FRAMES = 8
#: With ``n_frames``, the run's state is kept this often (s); frames take the nearest one.
SNAPSHOT_INTERVAL_S = 0.05
# ---- camera -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Camera:
    """A pinhole camera in the world frame (m).

    :ivar position_m: (3,) eye position.
    :ivar forward: (3,) unit viewing direction.
    :ivar up: (3,) unit screen-up direction, perpendicular to ``forward``.
    :ivar fovy_deg: vertical field of view (degrees).
    """

    position_m: FloatArray
    forward: FloatArray
    up: FloatArray
    fovy_deg: float

    @property
    def right(self) -> FloatArray:
        """(3,) unit screen-right direction."""
        return np.cross(self.forward, self.up)

    @classmethod
    def framing(
        cls, view: View, scenario: Scenario, config: CaptureConfig, aspect: float, fovy_deg: float
    ) -> Camera:
        """A fixed camera that frames the chaser, the flight, the opened net and the target.

        ``"side"``: a three-quarter view from beside and above the launch axis, +z (the
        flight) running left to right, so the net's opening is seen obliquely rather than
        edge-on.  ``"behind"``: from behind the chaser, looking along +z at the target,
        slightly off axis.
        """
        target_z = float(scenario.target_position_m()[2])
        r_target = math.hypot(config.target.radius_m, config.target.length_m / 2.0)
        lateral = max(config.net.side_length_m / 2.0, r_target) + 1.0
        tan_half = math.tan(math.radians(fovy_deg) / 2.0)
        if view == "side":
            forward = np.array([0.4, 1.0, 0.5])
            forward /= np.linalg.norm(forward)
            up_hint = np.array([-1.0, 0.0, 0.0])
            right = np.cross(forward, up_hint)
            right /= np.linalg.norm(right)
            up = np.cross(right, forward)
            # What must stay in view: chaser, the net's envelope over the last part of its
            # flight (fully open only near the target), the target's bounding sphere.
            hc = config.chaser.side_m
            z_far = target_z + r_target + 2.0
            box = [
                (x, y, z)
                for x in (-lateral, lateral)
                for y in (-lateral, lateral)
                for z in (0.45 * target_z, z_far)
            ]
            box += [(x, y, z) for x in (-hc, hc) for y in (-hc, hc) for z in (-hc, hc)]
            pts = np.array(box, dtype=float)
            lookat = 0.5 * (pts.min(0) + pts.max(0))
            for _ in range(2):  # fit the distance, then re-centre the projected box once
                dist = _fit_distance(pts, lookat, forward, up, tan_half, aspect)
                cam = cls(lookat - dist * forward, forward, up, fovy_deg)
                ndc = cam._ndc(pts, aspect)
                cx, cy = 0.5 * (ndc.min(0) + ndc.max(0))
                lookat = lookat + dist * tan_half * (cx * aspect * right + cy * up)
            dist = _fit_distance(pts, lookat, forward, up, tan_half, aspect)
            return cls(lookat - dist * forward, forward, up, fovy_deg)
        if view == "behind":
            s = max(16.0, lateral / (0.9 * tan_half) - target_z)
            eye = np.array([-0.2 * s, -0.3 * s, -s])
            forward = np.array([0.0, 0.0, target_z]) - eye
            forward /= np.linalg.norm(forward)
            right = np.cross(forward, [0.0, 1.0, 0.0])
            right /= np.linalg.norm(right)
            up = np.cross(right, forward)
            return cls(eye, forward, up / np.linalg.norm(up), fovy_deg)
        raise ValueError(f"view = {view!r} must be 'side' or 'behind'")

    def _ndc(self, points_m: FloatArray, aspect: float) -> FloatArray:
        """(..., 3) world points -> (..., 2) normalised device coordinates in [-1, 1] when in
        view (x right, y up); NaN behind the camera."""
        v = np.asarray(points_m, dtype=float) - self.position_m
        xc, yc, zc = v @ self.right, v @ self.up, v @ self.forward
        tan_half = math.tan(math.radians(self.fovy_deg) / 2.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            ok = zc > 1e-3
            px = np.where(ok, xc / zc, np.nan) / (tan_half * aspect)
            py = np.where(ok, yc / zc, np.nan) / tan_half
        return np.stack([px, py], axis=-1)

    def project(self, points_m: FloatArray, width: int, height: int) -> FloatArray:
        """(..., 3) world points -> (..., 2) pixel coordinates (x right, y down); points
        behind the camera or non-finite give NaN."""
        ndc = self._ndc(points_m, width / height)
        return np.stack(
            [(ndc[..., 0] + 1.0) * 0.5 * width, (1.0 - ndc[..., 1]) * 0.5 * height], axis=-1
        )


def _fit_distance(
    points_m: FloatArray,
    lookat: FloatArray,
    forward: FloatArray,
    up: FloatArray,
    tan_half: float,
    aspect: float,
    margin: float = 0.92,
) -> float:
    """Smallest eye distance (m) from ``lookat`` along ``-forward`` at which every point lies
    within ``margin`` of the frame's edges (bisection)."""
    right = np.cross(forward, up)
    v0 = points_m - lookat
    xs, ys, zs = v0 @ right, v0 @ up, v0 @ forward

    def fits(d: float) -> bool:
        zc = zs + d
        if np.any(zc <= 1e-3):
            return False
        return bool(
            np.all(np.abs(xs / zc) <= margin * tan_half * aspect)
            and np.all(np.abs(ys / zc) <= margin * tan_half)
        )

    lo, hi = 0.0, 1.0
    while not fits(hi):
        lo, hi = hi, 2.0 * hi
        if hi > 1e7:
            return hi
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if fits(mid) else (mid, hi)
    return hi


# ---- the run, with snapshots ------------------------------------------------------------


@dataclass(frozen=True)
class _Snapshot:
    step: int
    time_s: float
    qpos: FloatArray
    closure_flag: bool
    closing_started: bool
    n_locked: int
    n_pairs: int

    def label(self) -> tuple[str, str]:
        """(time label, closing state) drawn on the frame."""
        if not self.closure_flag:
            state = "net in flight"
        elif not self.closing_started:
            state = "closing commanded"
        else:
            state = f"closing, {self.n_locked}/{self.n_pairs} locked"
        return f"t = {self.time_s:.2f} s", state


def _run_with_snapshots(
    spec: RunSpec,
    config: CaptureConfig,
    uncertainty: UncertaintyModel,
    wanted_steps: Sequence[int] | None,
    every_steps: int | None,
    record_interval_s: float | None,
) -> tuple[CaptureOutcome, Trajectory | None, mujoco.MjModel, ModelIndex, list[_Snapshot]]:
    """:func:`capture.sim.run_serial` (the loop of ``simulate_recorded``) of ``spec`` with its
    resolved ``config`` and ``uncertainty``, also stopping at snapshot steps."""
    wanted = sorted(set(wanted_steps or ()))
    wanted_set = set(wanted)
    snaps: list[_Snapshot] = []

    def due(step: int) -> bool:
        return (every_steps is not None and step % every_steps == 0) or step in wanted_set

    def next_due(step: int) -> int | None:
        cands = [w for w in wanted if w > step]
        if every_steps is not None:
            cands.append((step // every_steps + 1) * every_steps)
        return min(cands) if cands else None

    def snap(run: CaptureRun, physics: Any) -> None:
        if not (due(run.step) or run.done) or (snaps and snaps[-1].step == run.step):
            return
        snaps.append(
            _Snapshot(
                run.step,
                run.time_s,
                physics.qpos.copy(),
                run.closure_flag,
                run.closing_started,
                int(run.locked.sum()),
                len(run.locked),
            )
        )

    run, model, index = run_serial(
        spec.scenario,
        spec.closing_rule,
        spec.seed,
        spec.sample_index,
        config=config,
        uncertainty=uncertainty,
        record_interval_s=record_interval_s,
        next_stop=next_due,
        on_advance=snap,
    )
    return run.outcome(), run.trajectory, model, index, snaps


# ---- scene geometry shared by the backends ----------------------------------------------


@dataclass(frozen=True)
class _Geometry:
    nodes_m: FloatArray  # (N, 3)
    tether_m: FloatArray  # (K, 3): chaser port, tether points, centre node
    chaser_corners_m: FloatArray  # (8, 3)
    target_rims_m: FloatArray  # (2, M, 3): the cylinder's two end circles


def _geometry(
    model: mujoco.MjModel, index: ModelIndex, config: CaptureConfig, qpos: FloatArray
) -> _Geometry:
    nodes = model.body_pos[index.node_body_ids] + qpos[index.node_qpos_index()]
    tq = index.tether_qpos_adr[:, None] + np.arange(3)[None, :]
    tether_pts = model.body_pos[index.tether_body_ids] + qpos[tq]
    ca = index.chaser_qpos_adr
    c_pos, c_quat = qpos[ca : ca + 3], qpos[ca + 3 : ca + 7]
    half = config.chaser.side_m / 2.0
    c_rot = _rotation(c_quat)
    cube = np.array(
        [[x, y, z] for x in (-half, half) for y in (-half, half) for z in (-half, half)]
    )
    port = c_pos + c_rot.apply([0.0, 0.0, half])
    ta = index.target_qpos_adr
    t_pos, t_rot = qpos[ta : ta + 3], _rotation(qpos[ta + 3 : ta + 7])
    angle = np.linspace(0.0, 2.0 * math.pi, 49)
    r, hl = config.target.radius_m, config.target.length_m / 2.0
    rims = np.stack(
        [
            np.stack([r * np.cos(angle), r * np.sin(angle), np.full_like(angle, s * hl)], axis=1)
            for s in (-1.0, 1.0)
        ]
    )
    return _Geometry(
        nodes_m=nodes,
        tether_m=np.vstack([port, tether_pts, nodes[index.centre_node]]),
        chaser_corners_m=c_pos + c_rot.apply(cube),
        target_rims_m=t_pos + t_rot.apply(rims.reshape(-1, 3)).reshape(rims.shape),
    )


def _rotation(quat_wxyz: FloatArray) -> Rotation:
    q = np.asarray(quat_wxyz, dtype=float)
    if not np.all(np.isfinite(q)) or np.linalg.norm(q) < 1e-9:
        return Rotation.identity()
    return Rotation.from_quat(q[[1, 2, 3, 0]])


_CUBE_EDGES = [(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1]


class _Shots(NamedTuple):
    """What a backend draws: the snapshots through ``camera``, ``width`` x ``height`` px, with
    or without the time / closing-state label."""

    snaps: Sequence[_Snapshot]
    camera: Camera
    width: int
    height: int
    labels: bool


# ---- matplotlib backend -----------------------------------------------------------------


def _render_matplotlib(
    model: mujoco.MjModel, index: ModelIndex, config: CaptureConfig, shots: _Shots
) -> list[Frame]:
    snaps, camera, width, height, labels = shots
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.collections import LineCollection
        from matplotlib.figure import Figure
    except ImportError as err:
        raise RenderError(
            "the matplotlib backend needs matplotlib: pip install 'tethernet[report]'"
        ) from err
    from scipy.spatial import ConvexHull, QhullError

    dpi = 100.0
    threads = index.thread_nodes
    drawstring = index.drawstring_nodes
    frames: list[Frame] = []
    for s in snaps:
        g = _geometry(model, index, config, s.qpos)
        fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi, facecolor="black")
        canvas = FigureCanvasAgg(fig)
        ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
        ax.set_facecolor("black")
        ax.set_xlim(0, width)
        ax.set_ylim(height, 0)
        ax.set_axis_off()
        lw = max(0.5, width / 640.0)
        # Target: filled silhouette (convex hull of both rims) plus the rim outlines.
        rims = camera.project(g.target_rims_m, width, height)
        pts = rims.reshape(-1, 2)
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        if len(pts) >= 3:
            try:
                hull = ConvexHull(pts)
                ax.fill(*pts[hull.vertices].T, color=(0.8, 0.5, 0.2), alpha=0.55, lw=0)
            except QhullError:
                pass
        for rim in rims:
            ax.plot(rim[:, 0], rim[:, 1], color=(1.0, 0.65, 0.3), lw=1.2 * lw)
        # Chaser cube.
        cc = camera.project(g.chaser_corners_m, width, height)
        ax.add_collection(
            LineCollection([cc[[a, b]] for a, b in _CUBE_EDGES], colors="0.75", linewidths=lw)
        )
        # Tether, threads, nodes.
        teth = camera.project(g.tether_m, width, height)
        ax.plot(teth[:, 0], teth[:, 1], color=(0.95, 0.95, 0.6), lw=0.8 * lw)
        nodes = camera.project(g.nodes_m, width, height)
        ax.add_collection(
            LineCollection(
                list(nodes[threads]), colors=[(0.45, 0.75, 1.0, 0.9)], linewidths=0.8 * lw
            )
        )
        ring = nodes[np.append(drawstring, drawstring[0])]
        ax.plot(ring[:, 0], ring[:, 1], color=(1.0, 0.9, 0.2), lw=0.8 * lw, alpha=0.7)
        ax.scatter(nodes[:, 0], nodes[:, 1], s=2.0 * lw, color=(0.75, 0.9, 1.0), lw=0)
        corners = nodes[index.corner_nodes]
        ax.scatter(corners[:, 0], corners[:, 1], s=14.0 * lw, color=(1.0, 0.3, 0.3), lw=0)
        if labels:
            t_label, state = s.label()
            fs = max(6.0, height / 32.0)
            ax.text(
                0.02 * width, 0.04 * height, f"{t_label}\n{state}", color="white",
                fontsize=fs, va="top", ha="left", family="monospace",
            )  # fmt: skip
        canvas.draw()
        rgba = np.asarray(canvas.buffer_rgba())
        frames.append(_fit(rgba[..., :3], height, width))
    return frames


def _fit(img: NDArray[np.uint8], height: int, width: int) -> Frame:
    """Crop or pad (black) to exactly (height, width, 3)."""
    out = np.zeros((height, width, 3), dtype=np.uint8)
    h, w = min(height, img.shape[0]), min(width, img.shape[1])
    out[:h, :w] = img[:h, :w]
    return out


# ---- mujoco backend ---------------------------------------------------------------------


def _render_mujoco(
    gl_name: str, model: mujoco.MjModel, index: ModelIndex, shots: _Shots
) -> list[Frame]:
    snaps, camera, width, height, labels = shots
    m = copy.copy(model)  # render-only copy: bigger visuals, offscreen buffer size
    m.vis.global_.offwidth = max(int(m.vis.global_.offwidth), width)
    m.vis.global_.offheight = max(int(m.vis.global_.offheight), height)
    m.vis.global_.fovy = camera.fovy_deg
    m.vis.headlight.ambient[:] = 0.45
    m.vis.headlight.diffuse[:] = 0.6
    m.tendon_width[:] = 0.05
    m.tendon_rgba[:] = [0.95, 0.95, 0.6, 1.0]  # tether (and anything unlisted)
    m.tendon_rgba[index.thread_tendon_ids] = [0.45, 0.75, 1.0, 1.0]
    m.tendon_width[index.thread_tendon_ids] = 0.06
    draw_ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TENDON, f"draw_{p}") for p in range(12)]
    m.tendon_rgba[draw_ids] = [1.0, 0.9, 0.2, 0.6]
    node_geoms = m.body_geomadr[index.node_body_ids]
    m.geom_size[node_geoms, 0] = np.maximum(m.geom_size[node_geoms, 0], 0.15)
    m.geom_rgba[node_geoms] = [0.75, 0.9, 1.0, 1.0]
    corner_geoms = node_geoms[index.corner_nodes]
    m.geom_size[corner_geoms, 0] = 0.4
    m.geom_rgba[corner_geoms] = [1.0, 0.3, 0.3, 1.0]
    d = mujoco.MjData(m)

    try:
        ctx = _gl_context_class(gl_name)(width, height)
    except Exception as err:
        raise RenderError(f"cannot create a {gl_name or 'default'} GL context: {err}") from err
    con: Any = None
    try:
        ctx.make_current()
        font_scale = (
            mujoco.mjtFontScale.mjFONTSCALE_100
            if height < 400
            else mujoco.mjtFontScale.mjFONTSCALE_150
            if height < 800
            else mujoco.mjtFontScale.mjFONTSCALE_200
        )
        con = mujoco.MjrContext(m, font_scale)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, con)
        opt = mujoco.MjvOption()
        opt.flags[mujoco.mjtVisFlag.mjVIS_TENDON] = 1
        scn = mujoco.MjvScene(m, maxgeom=int(m.ngeom + 2 * m.ntendon + 200))
        free = mujoco.MjvCamera()
        free.type = mujoco.mjtCamera.mjCAMERA_FREE
        f = camera.forward
        free.azimuth = math.degrees(math.atan2(f[1], f[0]))
        free.elevation = math.degrees(math.asin(max(-1.0, min(1.0, f[2]))))
        free.distance = 1.0
        free.lookat[:] = camera.position_m + f  # headlight at the eye, along forward
        viewport = mujoco.MjrRect(0, 0, width, height)
        rgb = np.zeros((height, width, 3), dtype=np.uint8)
        frames: list[Frame] = []
        for s in snaps:
            qpos = np.where(np.isfinite(s.qpos), s.qpos, 0.0)
            d.qpos[:] = qpos
            mujoco.mj_forward(m, d)
            mujoco.mjv_updateScene(m, d, opt, None, free, mujoco.mjtCatBit.mjCAT_ALL, scn)
            for c in scn.camera:
                c.pos[:] = camera.position_m
                c.forward[:] = camera.forward
                c.up[:] = camera.up
            mujoco.mjr_render(viewport, scn, con)
            if labels:
                t_label, state = s.label()
                mujoco.mjr_overlay(
                    mujoco.mjtFont.mjFONT_NORMAL,
                    mujoco.mjtGridPos.mjGRID_TOPLEFT,
                    viewport,
                    f"{t_label}\n{state}",
                    "",
                    con,
                )
            mujoco.mjr_readPixels(rgb, None, viewport, con)
            frames.append(np.flipud(rgb).copy())
        return frames
    finally:
        if con is not None:
            con.free()
        ctx.free()


# ---- public API -------------------------------------------------------------------------


@dataclass(frozen=True)
class RenderResult:
    """Frames of one run.

    :ivar frames: list of (height, width, 3) uint8 RGB images, in time order.
    :ivar times_s: simulation time of each frame (s).
    :ivar backend: ``"mujoco"`` or ``"matplotlib"``, the one that drew them.
    :ivar outcome: the run's outcome, identical (but wall time) to :func:`simulate`'s.
    :ivar trajectory: the run's :class:`Trajectory` if ``record_interval_s`` was given.
    :ivar gl_platform: the GL platform used by the mujoco backend (None for matplotlib).
    :ivar view: the camera view.
    """

    frames: list[Frame]
    times_s: list[float]
    backend: str
    outcome: CaptureOutcome
    trajectory: Trajectory | None = None
    gl_platform: str | None = None
    view: str = "side"


def render_frames(
    run: RunSpec,
    *,
    times_s: Sequence[float] | None = None,
    n_frames: int | None = None,
    size_px: tuple[int, int] = (640, 480),
    backend: Backend = "auto",
    view: View = "side",
    labels: bool = True,
    record_interval_s: float | None = None,
) -> RenderResult:
    """Run one capture (as :func:`capture.sim.simulate`) and render frames of it.

    :param run: the run (:class:`~capture.runspec.RunSpec`: scenario, closing rule, seed,
        sample index, config, uncertainty); it and its outcome are those of
        :func:`~capture.sim.simulate` with the same arguments.
    :param times_s: frame times (s, >= 0), rounded to whole physics steps; a time after the
        run has ended shows its final state (the frame's time says so).  Mutually exclusive
        with ``n_frames``.
    :param n_frames: this many frames evenly spaced from launch to the end of the run, each
        the nearest of the states kept every ``SNAPSHOT_INTERVAL_S`` (and the final one).
        Default ``DEFAULT_N_FRAMES`` when neither is given.
    :param size_px: frame ``(width, height)`` in pixels.
    :param backend: ``"mujoco"`` (offscreen GL; :class:`RenderError` if none), ``"matplotlib"``
        (no GL) or ``"auto"`` (mujoco, else matplotlib with a logged warning).
    :param view: ``"side"`` (across the launch axis, flight left to right) or ``"behind"``
        (from behind the chaser along +z).
    :param labels: draw the time and closing state on each frame.
    :param record_interval_s: if given, also record a :class:`Trajectory` this often.
    :raises TypeError: if ``run`` is not a :class:`~capture.runspec.RunSpec`.
    :raises ValueError: bad times, counts or sizes.
    :raises RenderError: the requested backend cannot draw here.
    """
    if not isinstance(run, RunSpec):
        raise TypeError(f"render_frames(run): run must be a RunSpec, got {type(run).__name__}")
    config, uncertainty = run.resolved()
    width, height = size_px
    if backend not in ("auto", "mujoco", "matplotlib"):
        raise ValueError(f"backend = {backend!r} must be 'auto', 'mujoco' or 'matplotlib'")
    if view not in ("side", "behind"):
        raise ValueError(f"view = {view!r} must be 'side' or 'behind'")
    if not (isinstance(width, int) and isinstance(height, int) and width >= 8 and height >= 8):
        raise ValueError(f"width, height = {width!r}, {height!r} must be integers >= 8 px")
    if width > 8192 or height > 8192:
        raise ValueError(f"width, height = {width}, {height} must be <= 8192 px")
    if times_s is not None and n_frames is not None:
        raise ValueError("give times_s or n_frames, not both")
    dt = float(config.sim.timestep_s)

    wanted: list[int] | None = None
    every: int | None = None
    if times_s is not None:
        ts = [float(t) for t in times_s]
        if not ts:
            raise ValueError("times_s is empty")
        if not all(math.isfinite(t) and t >= 0.0 for t in ts):
            raise ValueError(f"times_s = {ts} must be finite times >= 0 s")
        if any(b < a for a, b in itertools.pairwise(ts)):
            raise ValueError("times_s must be in increasing order")
        wanted = [round(t / dt) for t in ts]
    else:
        n = DEFAULT_N_FRAMES if n_frames is None else n_frames
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ValueError(f"n_frames = {n_frames!r} must be an integer >= 1")
        every = max(1, round(SNAPSHOT_INTERVAL_S / dt))

    outcome, trajectory, model, index, snaps = _run_with_snapshots(
        run, config, uncertainty, wanted, every, record_interval_s
    )
    by_step = {s.step: s for s in snaps}
    last = snaps[-1]
    if wanted is not None:
        chosen = [by_step.get(w, last) if w <= last.step else last for w in wanted]
    else:
        steps = np.array([s.step for s in snaps])
        goal = np.linspace(0, last.step, n)
        chosen = [snaps[int(np.argmin(np.abs(steps - g)))] for g in goal]

    camera = Camera.framing(
        view, run.scenario, config, width / height, float(model.vis.global_.fovy)
    )
    shots = _Shots(chosen, camera, width, height, labels)
    used, gl_name = backend, None
    frames: list[Frame] | None = None
    if backend in ("auto", "mujoco"):
        gl_name, reason = available_gl_platform()
        if gl_name is None:
            if backend == "mujoco":
                raise RenderError(f"mujoco backend unavailable: {reason}")
            log.warning("mujoco rendering unavailable, using matplotlib instead: %s", reason)
        else:
            try:
                frames = _render_mujoco(gl_name, model, index, shots)
                used = "mujoco"
            except Exception as err:
                if backend == "mujoco":
                    if isinstance(err, RenderError):
                        raise
                    raise RenderError(f"mujoco rendering failed ({gl_name}): {err}") from err
                log.warning(
                    "mujoco rendering failed (%s: %s), using matplotlib instead", gl_name, err
                )
                gl_name = None
    if frames is None:
        frames = _render_matplotlib(model, index, config, shots)
        used = "matplotlib"
    return RenderResult(
        frames=frames,
        times_s=[s.time_s for s in chosen],
        backend=used,
        outcome=outcome,
        trajectory=trajectory,
        gl_platform=gl_name if used == "mujoco" else None,
        view=view,
    )


# ---- writing ----------------------------------------------------------------------------


def save_render(result: RenderResult, path: str | Path, fps: float = 10.0) -> Path:
    """Write ``result`` by the path's suffix: ``.gif``/``.mp4`` animation or ``.png``
    filmstrip."""
    suffix = check_output_path(path)
    if suffix == ".png":
        return save_filmstrip(result.frames, result.times_s, path)
    return save_animation(result.frames, path, fps)
