"""Run capture simulations: :class:`CaptureSim` (step by step) and :func:`simulate` (one run).

A run starts with the stowed net at the chaser and the corner masses launched, the target
placed and spinning per its :class:`~capture.scenario.Scenario`, and noise drawn from the
:class:`~capture.uncertainty.UncertaintyModel` for ``(seed, sample_index)``.  Closing is
*commanded* at ``close_time_s`` (by a fixed time or by a closing rule reading observations); the
drawstring starts pulling after the closing delay; the run ends ``capture_window_s`` (20 s)
after closing starts, where the CQI is taken.  A run that has not commanded closing by
``close_deadline_s`` (60 s) ends there as a failure.

Everything between events (decisions, the closing start, lock checks every 10 ms while
closing, trajectory samples, the end) is one ``mj_step(model, data, nstep)`` call: the physics
step never leaves MuJoCo's C code.  Events fall on integer step counts, so the same seed gives
bit-identical results however the steps are chunked: serially here, or many runs at once in
``mujoco.batch`` threads (:mod:`capture.batch`), which drives the same :class:`CaptureRun`.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable
from typing import Any, Protocol

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from capture.config import CaptureConfig
from capture.cqi import (
    CQIResult,
    TargetProperties,
    characteristic_length_m,
    compute_cqi,
    cylinder_interior_points,
    is_premature_closing,
    rescore,
    window_sample,
)
from capture.model import ModelIndex, build_model
from capture.records import (
    CaptureOutcome,
    ClosingRule,
    EpisodicClosingRule,
    Observation,
    Trajectory,
    TrueState,
)
from capture.scenario import Scenario
from capture.uncertainty import RunNoise, UncertaintyModel

__all__ = [
    "CaptureOutcome",
    "CaptureRun",
    "CaptureSim",
    "ClosingRule",
    "EpisodicClosingRule",
    "Observation",
    "Trajectory",
    "TrueState",
    "compiled_model",
    "simulate",
]

FloatArray = NDArray[np.float64]

#: The final window kept in every outcome: the last FINAL_WINDOW_S of a closed run, sampled
#: every WINDOW_SAMPLE_S (51 samples), so a study can be re-scored under any convention.
FINAL_WINDOW_S = 5.0
WINDOW_SAMPLE_S = 0.1


_MODEL_CACHE: dict[str, tuple[mujoco.MjModel, ModelIndex]] = {}


def compiled_model(config: CaptureConfig) -> tuple[mujoco.MjModel, ModelIndex]:
    """The compiled model for ``config`` (cached per process; treat it as read-only)."""
    key = repr(config)
    if key not in _MODEL_CACHE:
        if len(_MODEL_CACHE) > 8:
            _MODEL_CACHE.clear()
        _MODEL_CACHE[key] = build_model(config)
    return _MODEL_CACHE[key]


class PhysicsRow(Protocol):
    """The per-run state a :class:`CaptureRun` reads and writes (MjData or a batch row)."""

    qpos: FloatArray
    qvel: FloatArray
    ctrl: FloatArray
    eq_active: NDArray[Any]
    eq_data: FloatArray

    def unstable(self) -> str:
        """Non-empty reason if MuJoCo flagged the state as bad since the last reset."""
        ...


class _SerialPhysics:
    """One MjData with its own model copy (lock anchors are written to ``eq_data``)."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = copy.copy(model)
        self.data = mujoco.MjData(self.model)
        self.qpos = self.data.qpos
        self.qvel = self.data.qvel
        self.ctrl = self.data.ctrl
        self.eq_active = self.data.eq_active
        self.eq_data = self.model.eq_data
        self._eq_data0 = model.eq_data.copy()

    def reset(self) -> None:
        mujoco.mj_resetData(self.model, self.data)
        self.eq_data[:] = self._eq_data0

    def step(self, nstep: int) -> None:
        mujoco.mj_step(self.model, self.data, nstep=nstep)

    def unstable(self) -> str:
        return _warning_reason(self.data)


#: Divergence message shared by the serial and batch backends (outcomes must be identical).
MUJOCO_RESET_REASON = "MuJoCo reset the simulation (bad accelerations)"


def _warning_reason(data: mujoco.MjData) -> str:
    for name in ("mjWARN_BADQACC", "mjWARN_BADQVEL", "mjWARN_BADQPOS"):
        if data.warning[int(getattr(mujoco.mjtWarning, name))].number > 0:
            return MUJOCO_RESET_REASON
    return ""


def _as_close_time(rule: ClosingRule, deadline_s: float) -> float | None:
    if isinstance(rule, bool):
        raise TypeError("a closing rule cannot be a bool; use a close time in seconds or None")
    if isinstance(rule, int | float):
        t = float(rule)
        if not math.isfinite(t) or t < 0.0 or t > deadline_s:
            raise ValueError(
                f"close_time_s = {rule!r} is outside the allowed range [0, {deadline_s:g}] s "
                "(closing must be commanded by the deadline)"
            )
        return t
    return None


class CaptureRun:
    """The event logic of one run, independent of how its physics is stepped.

    It owns the step counter and schedules events (closing decisions, closing start, lock
    checks, trajectory samples, the end) on integer step counts.  A driver repeatedly asks
    :meth:`steps_to_next_event`, steps the physics that many steps (serially or in a batch) and
    calls :meth:`handle_events`.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        index: ModelIndex,
        config: CaptureConfig,
        physics: PhysicsRow,
        scenario: Scenario,
        seed: int,
        sample_index: int,
        uncertainty: UncertaintyModel,
        closing_rule: ClosingRule = None,
        record_interval_s: float | None = None,
        manual: bool = False,
    ) -> None:
        self.model, self.index, self.config, self.physics = model, index, config, physics
        self.scenario, self.seed, self.sample_index = scenario, seed, sample_index
        self.dt = float(model.opt.timestep)
        closing = config.closing
        self.deadline_step = self._to_step(closing.close_deadline_s)
        self.max_step = self._to_step(config.sim.max_time_s)
        self.check_steps = max(1, self._to_step(closing.check_interval_s))
        self.decision_steps = max(1, self._to_step(config.sim.control_interval_s))
        self.manual = manual
        self.fixed_close_time_s = _as_close_time(closing_rule, closing.close_deadline_s)
        self.rule: Callable[[Observation], bool] | None = None
        if self.fixed_close_time_s is None and closing_rule is not None:
            new_episode = getattr(closing_rule, "new_episode", None)
            if callable(new_episode):
                self.rule = new_episode(seed, sample_index)
            elif callable(closing_rule):
                self.rule = closing_rule
            else:
                raise TypeError(
                    "closing_rule must be a close time (s), a callable, an object with "
                    f"new_episode() or None; got {closing_rule!r}"
                )
        self.record_steps = (
            max(1, self._to_step(record_interval_s)) if record_interval_s is not None else None
        )
        self.trajectory = Trajectory() if self.record_steps is not None else None
        self.noise: RunNoise = uncertainty.draw(seed, sample_index)

        self.step = 0
        self.close_command_step: int | None = None
        self.close_start_step: int | None = None
        self.end_step: int | None = None
        n_pairs = len(index.drawstring_pairs)
        self.locked = np.zeros(n_pairs, dtype=bool)
        #: time each pair locked (s; NaN while unlocked) and its gap vector then (m).
        self.lock_time_s = np.full(n_pairs, np.nan)
        self.lock_gap_m = np.full((n_pairs, 3), np.nan)
        self.done = False
        self.diverged_reason = ""
        self.premature = False
        self.net_target_distance_at_close_m: float | None = None
        self.wall_time_s = 0.0
        self.cpu_time_s = 0.0
        self._node_base = model.body_pos[index.node_body_ids].copy()
        self._qidx = index.node_qpos_index()
        self._pull_ids = index.pair_actuator_ids
        self._target = TargetProperties.cylinder(config.target.radius_m, config.target.length_m)
        self._interior_m = cylinder_interior_points(config.target.radius_m, config.target.length_m)
        self.window_steps = self._to_step(FINAL_WINDOW_S)
        self.window_sample_steps = max(1, self._to_step(WINDOW_SAMPLE_S))
        #: final-window samples (:func:`capture.cqi.window_sample` dicts), in time order.
        self.window: list[dict[str, Any]] = []
        self._launch_nominal = np.asarray(config.net.launch_velocity_m_s, dtype=float)
        self._place()
        if self.fixed_close_time_s is not None:
            self.fixed_close_step = self._to_step(self.fixed_close_time_s)

    # ---- set-up -------------------------------------------------------------------------
    def _to_step(self, t_s: float) -> int:
        return round(t_s / self.dt)

    def _place(self) -> None:
        """Write the initial state: target pose and spin, corner-mass launch velocities."""
        idx, ph = self.index, self.physics
        ta, td = idx.target_qpos_adr, idx.target_dof_adr
        ph.qpos[ta : ta + 3] = self.scenario.target_position_m()
        quat = self.scenario.target_quaternion_wxyz()
        ph.qpos[ta + 3 : ta + 7] = quat
        # Free-joint angular velocity is in the body frame; the scenario gives it in world.
        rot = Rotation.from_quat(quat[[1, 2, 3, 0]])
        ph.qvel[td + 3 : td + 6] = rot.inv().apply(
            np.asarray(self.scenario.angular_velocity_rad_s, dtype=float)
        )
        launch = self._launch_nominal + np.asarray(self.noise.one_shot.launch_velocity_error_m_s)
        for node, signs in zip(idx.corner_nodes, idx.corner_signs, strict=True):
            a = idx.node_dof_adr[node]
            ph.qvel[a : a + 3] = [signs[0] * launch[0], signs[1] * launch[1], launch[2]]

    # ---- state --------------------------------------------------------------------------
    @property
    def time_s(self) -> float:
        return self.step * self.dt

    @property
    def closure_flag(self) -> bool:
        return self.close_command_step is not None

    @property
    def closing_started(self) -> bool:
        return self.close_start_step is not None and self.step >= self.close_start_step

    def node_positions_m(self) -> FloatArray:
        """(N, 3) node positions in the world frame."""
        return self._node_base + self.physics.qpos[self._qidx]

    def target_pose(self) -> tuple[FloatArray, FloatArray]:
        ta = self.index.target_qpos_adr
        return self.physics.qpos[ta : ta + 3].copy(), self.physics.qpos[ta + 3 : ta + 7].copy()

    def true_state(self) -> TrueState:
        nodes = self.node_positions_m()
        masses = self.index.node_masses_kg
        pos, quat = self.target_pose()
        td = self.index.target_dof_adr
        rot = Rotation.from_quat(quat[[1, 2, 3, 0]])
        omega_world = rot.apply(self.physics.qvel[td + 3 : td + 6])
        return TrueState(
            time_s=self.time_s,
            node_positions_m=nodes,
            net_com_m=(masses[:, None] * nodes).sum(0) / masses.sum(),
            target_position_m=pos,
            target_quaternion_wxyz=quat,
            target_angular_velocity_rad_s=omega_world,
            corner_positions_m=nodes[self.index.corner_nodes],
            closure_flag=self.closure_flag,
            closing_started=self.closing_started,
            n_locked=int(self.locked.sum()),
        )

    def observe(self) -> Observation:
        """Sensor observation now; draws the next step-wise noise sample."""
        st = self.true_state()
        step_noise = self.noise.observation_noise()
        euler = Rotation.from_quat(st.target_quaternion_wxyz[[1, 2, 3, 0]]).as_euler("xyz")
        return Observation(
            time_s=st.time_s,
            target_position_m=st.target_position_m
            + np.asarray(self.noise.one_shot.target_position_offset_m),
            target_orientation_rad=euler + step_noise.orientation_rad,
            target_angular_velocity_rad_s=st.target_angular_velocity_rad_s
            + step_noise.angular_velocity_rad_s,
            corner_positions_m=st.corner_positions_m + step_noise.corner_positions_m,
            closure_flag=st.closure_flag,
            launch_velocity_m_s=self._launch_nominal.copy(),
        )

    # ---- closing ------------------------------------------------------------------------
    def command_close(self) -> None:
        """Command closing now; the drawstring starts after the run's closing delay."""
        if self.close_command_step is not None or self.done:
            return
        self.close_command_step = self.step
        delay_steps = self._to_step(self.noise.one_shot.close_delay_s)
        self.close_start_step = self.step + delay_steps
        self.end_step = min(
            self.close_start_step + self._to_step(self.config.closing.capture_window_s),
            self.max_step,
        )
        st = self.true_state()
        self.net_target_distance_at_close_m = float(
            np.linalg.norm(st.net_com_m - st.target_position_m)
        )
        corner_mean = st.corner_positions_m.mean(0)
        self.premature = is_premature_closing(
            True,
            self.time_s,
            self.net_target_distance_at_close_m,
            float(np.linalg.norm(corner_mean - st.target_position_m)),
        )
        if delay_steps == 0:
            self._start_pulling()

    def _start_pulling(self) -> None:
        self.physics.ctrl[self._pull_ids[~self.locked]] = 1.0

    def _check_locks(self) -> None:
        nodes = self.node_positions_m()
        pairs = self.index.drawstring_pairs
        gap = nodes[pairs[:, 0]] - nodes[pairs[:, 1]]
        touching = (np.linalg.norm(gap, axis=1) <= self.config.closing.lock_distance_m) & ~(
            self.locked
        )
        for p in np.flatnonzero(touching):
            eq = self.index.pair_equality_ids[p]
            # connect: anchor at body1's origin, expressed in body2's (non-rotating) frame as
            # the offset it has now -> the pair is locked at its current pose.
            self.physics.eq_data[eq, 0:3] = 0.0
            self.physics.eq_data[eq, 3:6] = gap[p]
            self.physics.eq_active[eq] = 1
            self.physics.ctrl[self._pull_ids[p]] = 0.0
            self.locked[p] = True
            self.lock_time_s[p] = self.time_s
            self.lock_gap_m[p] = gap[p]

    # ---- event loop ---------------------------------------------------------------------
    def _event_steps(self) -> list[int]:
        s = self.step
        events = [self.max_step]
        if self.end_step is not None:
            events.append(self.end_step)
        elif not self.manual:
            events.append(self.deadline_step)
        if self.close_command_step is None and not self.manual:
            if self.fixed_close_time_s is not None:
                if self.fixed_close_step >= s:
                    events.append(self.fixed_close_step)
            elif self.rule is not None:
                events.append((s // self.decision_steps + 1) * self.decision_steps)
        if self.close_start_step is not None:
            if s < self.close_start_step:
                events.append(self.close_start_step)
            else:
                events.append((s // self.check_steps + 1) * self.check_steps)
        if self.record_steps is not None:
            events.append((s // self.record_steps + 1) * self.record_steps)
        if self.end_step is not None:
            start, k = self.end_step - self.window_steps, self.window_sample_steps
            events.append(start if s < start else start + ((s - start) // k + 1) * k)
        return events

    def steps_to_next_event(self, until_step: int | None = None) -> int:
        """Physics steps from now to the next event (0 if one is due now)."""
        events = self._event_steps()
        if until_step is not None:
            events.append(until_step)
        return max(0, min(e for e in events if e >= self.step) - self.step)

    def start(self) -> None:
        """Handle the events due at step 0 (first record, a decision or a close at t = 0)."""
        self._record()
        self._decide()

    def _record(self) -> None:
        if self.trajectory is not None and self.record_steps is not None:
            if self.step % self.record_steps == 0 or self.done:
                pos, quat = self.target_pose()
                tr = self.trajectory
                if tr.time_s and tr.time_s[-1] == self.time_s:
                    return
                tr.time_s.append(self.time_s)
                tr.node_positions_m.append(self.node_positions_m())
                tr.target_position_m.append(pos)
                tr.target_quaternion_wxyz.append(quat)

    def _decide(self) -> None:
        if self.manual or self.close_command_step is not None or self.done:
            return
        if self.fixed_close_time_s is not None:
            if self.step >= self.fixed_close_step:
                self.command_close()
        elif self.rule is not None and self.step % self.decision_steps == 0:
            if self.step < self.deadline_step and bool(self.rule(self.observe())):
                self.command_close()

    def handle_events(self, n_stepped: int) -> None:
        """Account for ``n_stepped`` physics steps just taken and handle events due now."""
        self.step += n_stepped
        reason = self._divergence()
        if reason:
            self.diverged_reason = reason
            self.done = True
            return
        if self.close_start_step is not None and self.step >= self.close_start_step:
            if self.step == self.close_start_step:
                self._start_pulling()
            if self.step % self.check_steps == 0 or self.step == self.close_start_step:
                self._check_locks()
        self._decide()
        if self.end_step is not None:
            since = self.step - (self.end_step - self.window_steps)
            if since >= 0 and since % self.window_sample_steps == 0:
                self.window.append(self._window_sample())
        if (
            (self.end_step is not None and self.step >= self.end_step)
            or (self.end_step is None and not self.manual and self.step >= self.deadline_step)
            or self.step >= self.max_step
        ):
            self.done = True
        self._record()

    def _divergence(self) -> str:
        reason = self.physics.unstable()
        if reason:
            return reason
        qvel = self.physics.qvel
        if not (np.all(np.isfinite(self.physics.qpos)) and np.all(np.isfinite(qvel))):
            return "non-finite state"
        vmax = float(np.max(np.abs(qvel[self.index.node_dof_index()])))
        if vmax > self.config.sim.divergence_speed_m_s:
            return (
                f"node speed {vmax:.3g} m/s exceeded sim.divergence_speed_m_s = "
                f"{self.config.sim.divergence_speed_m_s:g}"
            )
        return ""

    # ---- result -------------------------------------------------------------------------
    def target_points_m(self) -> FloatArray:
        """(P, 3) the target's fixed interior points, in the world frame now."""
        pos, quat = self.target_pose()
        return Rotation.from_quat(quat[[1, 2, 3, 0]]).apply(self._interior_m) + pos

    def _window_sample(self) -> dict[str, Any]:
        pos, _ = self.target_pose()
        return window_sample(
            self.time_s,
            self.node_positions_m(),
            self.index.node_masses_kg,
            pos,
            self.target_points_m(),
            int(self.locked.sum()),
        )

    def window_record(self) -> dict[str, Any]:
        """The final-window series with what re-scoring needs (target size, CQI weights);
        the current state is the last sample."""
        samples = list(self.window)
        if not samples or samples[-1]["time_s"] != self.time_s:
            samples.append(self._window_sample())
        cqi = self.config.cqi
        return {
            "target_radius_m": self.config.target.radius_m,
            "target_length_m": self.config.target.length_m,
            "weights": [cqi.weight_volume, cqi.weight_area, cqi.weight_position],
            "samples": samples,
        }

    def capture_quality(self) -> CQIResult:
        """CQI (``ℓ_t`` of ``config.cqi``'s convention, mass-weighted ``q_n``) and centre
        containment of the current state."""
        pos, _ = self.target_pose()
        cfg = self.config
        ell = characteristic_length_m(cfg.cqi.convention, cfg.target.radius_m, cfg.target.length_m)
        target = TargetProperties(self._target.volume_m3, self._target.area_m2, ell)
        return compute_cqi(
            self.node_positions_m(),
            self.index.node_masses_kg,
            pos,
            target,
            weights=cfg.cqi.weights,
            threshold=cfg.cqi.threshold,
        )

    def thread_penetration_m(self) -> float:
        """Deepest point of any thread (sampled at 1/4, 1/2, 3/4) inside the target (m)."""
        nodes = self.node_positions_m()
        a = nodes[self.index.thread_nodes[:, 0]]
        b = nodes[self.index.thread_nodes[:, 1]]
        fractions = np.array([0.25, 0.5, 0.75])
        points = a[:, None, :] + fractions[None, :, None] * (b - a)[:, None, :]
        pos, quat = self.target_pose()
        local = Rotation.from_quat(quat[[1, 2, 3, 0]]).inv().apply(points.reshape(-1, 3) - pos)
        radial = self.config.target.radius_m - np.hypot(local[:, 0], local[:, 1])
        axial = self.config.target.length_m / 2.0 - np.abs(local[:, 2])
        depth = np.minimum(radial, axial)
        return float(max(0.0, depth.max()))

    def outcome(self) -> CaptureOutcome:
        diverged = bool(self.diverged_reason)
        closed = self.close_command_step is not None
        nan = float("nan")
        window: dict[str, Any] = {}
        if diverged:
            q: CQIResult | None = None
            penetration = nan
            cqi, fraction, success = nan, nan, False
        else:
            q = self.capture_quality()
            penetration = self.thread_penetration_m()
            window = self.window_record()
            fraction = float(window["samples"][-1]["contained_fraction"])
            cqi, success = q.cqi, False
            if closed:
                verdict = rescore(
                    {"close_time_s": 0.0, "diverged": False, "window": window},
                    self.config.cqi.convention,
                )
                cqi, success = verdict.cqi, verdict.success
            if not closed:
                window = {}
        return CaptureOutcome(
            seed=self.seed,
            sample_index=self.sample_index,
            scenario=self.scenario.to_dict(),
            noise=self.noise.one_shot.to_dict(),
            close_time_s=self.close_command_step * self.dt if closed else None,  # type: ignore[operator]
            close_start_time_s=(
                self.close_start_step * self.dt if self.close_start_step is not None else None
            ),
            end_time_s=self.time_s,
            cqi=cqi,
            volume_term=q.volume_term if q else nan,
            area_term=q.area_term if q else nan,
            position_term=q.position_term if q else nan,
            target_contained=bool(q.target_contained) if q else False,
            cqi_only_success=bool(q.cqi_only_success and closed) if q else False,
            success=bool(success),
            n_locked=int(self.locked.sum()),
            premature=self.premature,
            net_target_distance_at_close_m=self.net_target_distance_at_close_m,
            max_thread_penetration_m=penetration,
            diverged=diverged,
            diverged_reason=self.diverged_reason,
            wall_time_s=self.wall_time_s,
            contained_fraction=fraction,
            window=window,
            cpu_time_s=self.cpu_time_s,
        )


class CaptureSim:
    """A capture simulation to step through by hand (for environments and custom drivers).

    :param config: the model configuration (default: seed Table 1 net).
    :param uncertainty: noise model; default ``config.uncertainty`` (seed Table 5).

    Example::

        sim = CaptureSim()
        obs = sim.reset(Scenario(distance_m=30.0), seed=0)
        while not sim.done:
            if obs.time_s >= 18.0:
                sim.trigger_close()
            obs = sim.advance()
        print(sim.outcome().cqi)

    Without a close command, the run ends at the closing deadline (60 s); after one it ends
    ``capture_window_s`` after closing starts.
    """

    def __init__(
        self, config: CaptureConfig | None = None, uncertainty: UncertaintyModel | None = None
    ) -> None:
        self.config = config if config is not None else CaptureConfig()
        self.uncertainty = uncertainty if uncertainty is not None else self.config.uncertainty
        self.model, self.index = compiled_model(self.config)
        self._physics = _SerialPhysics(self.model)
        self._run: CaptureRun | None = None
        self._wall0 = self._cpu0 = 0.0

    @property
    def run(self) -> CaptureRun:
        if self._run is None:
            raise RuntimeError("call reset() before stepping the simulation")
        return self._run

    def reset(
        self, scenario: Scenario | None = None, seed: int = 0, sample_index: int = 0
    ) -> Observation:
        """Start a new run; returns the first observation."""
        self.start(scenario, seed, sample_index)
        return self.run.observe()

    def start(self, scenario: Scenario | None = None, seed: int = 0, sample_index: int = 0) -> None:
        """Start a new run without observing it: no observation noise is drawn yet, so the
        first :meth:`observe` sees what a closing rule's first decision sees in
        :func:`simulate` (:mod:`capture.flights` relies on it)."""
        self._physics.reset()
        self._run = CaptureRun(
            self.model,
            self.index,
            self.config,
            self._physics,
            scenario if scenario is not None else Scenario(),
            seed,
            sample_index,
            self.uncertainty,
            manual=True,
        )
        mujoco.mj_forward(self._physics.model, self._physics.data)
        self._wall0, self._cpu0 = time.perf_counter(), time.thread_time()

    def advance(self, duration_s: float | None = None) -> Observation:
        """Step the physics for ``duration_s`` (default: the control interval) or until the
        run ends; returns the observation after it."""
        run = self.run
        duration = self.config.sim.control_interval_s if duration_s is None else duration_s
        if not math.isfinite(duration) or duration < 0:
            raise ValueError(f"duration_s = {duration_s!r} must be a finite time >= 0 s")
        until = run.step + run._to_step(duration)
        while not run.done and run.step < until:
            n = run.steps_to_next_event(until)
            if n:
                self._physics.step(n)
            run.handle_events(n)
            if run.end_step is None and run.step >= run.deadline_step:
                run.done = True
        run.wall_time_s = time.perf_counter() - self._wall0
        run.cpu_time_s = time.thread_time() - self._cpu0
        return run.observe()

    def trigger_close(self) -> None:
        """Command closing now (ignored once commanded or when the run is over)."""
        self.run.command_close()

    def observe(self) -> Observation:
        return self.run.observe()

    def true_state(self) -> TrueState:
        return self.run.true_state()

    def outcome(self) -> CaptureOutcome:
        return self.run.outcome()

    @property
    def done(self) -> bool:
        return self.run.done

    @property
    def time_s(self) -> float:
        return self.run.time_s


def simulate(
    scenario: Scenario | None,
    closing_rule: ClosingRule,
    seed: int = 0,
    sample_index: int = 0,
    *,
    config: CaptureConfig | None = None,
    uncertainty: UncertaintyModel | None = None,
    record_interval_s: float | None = None,
) -> CaptureOutcome:
    """Run one capture from launch to the end and return its outcome.

    :param scenario: target distance, orientation, spin (None: nominal 30 m, no spin).
    :param closing_rule: close time in seconds (commanded exactly then), a callable of the
        :class:`Observation` asked every ``config.sim.control_interval_s``, or None (never
        close, a failure).
    :param seed: study seed; with ``sample_index`` it fixes every noise draw.
    :param sample_index: index of this run in its study.
    :param config: model configuration (default seed Table 1).
    :param uncertainty: noise model (default ``config.uncertainty``;
        ``UncertaintyModel.none()`` for noise-free runs).
    :param record_interval_s: if given, the outcome's run keeps a :class:`Trajectory` sampled
        this often; use :func:`simulate_recorded` to get it.
    """
    return simulate_recorded(
        scenario,
        closing_rule,
        seed,
        sample_index,
        config=config,
        uncertainty=uncertainty,
        record_interval_s=record_interval_s,
    )[0]


def run_serial(
    scenario: Scenario,
    closing_rule: ClosingRule,
    seed: int,
    sample_index: int,
    *,
    config: CaptureConfig,
    uncertainty: UncertaintyModel,
    record_interval_s: float | None,
    next_stop: Callable[[int], int | None] | None = None,
    on_advance: Callable[[CaptureRun, _SerialPhysics], None] | None = None,
) -> tuple[CaptureRun, mujoco.MjModel, ModelIndex]:
    """The serial event loop of one run (what :func:`simulate_recorded` runs).

    :param next_stop: step count -> the next step to stop at besides the run's own events
        (None: none), e.g. to take snapshots at chosen times.
    :param on_advance: called with the run and its physics after the start and after every
        advance (also at the run's end); it must not change the state.
    :return: the finished run (``run.outcome()``, ``run.trajectory``), the model and index.
    """
    model, index = compiled_model(config)
    physics = _SerialPhysics(model)
    wall0, cpu0 = time.perf_counter(), time.thread_time()
    run = CaptureRun(
        model,
        index,
        config,
        physics,
        scenario,
        seed,
        sample_index,
        uncertainty,
        closing_rule=closing_rule,
        record_interval_s=record_interval_s,
    )
    run.start()
    if on_advance is not None:
        on_advance(run, physics)
    while not run.done:
        n = run.steps_to_next_event(next_stop(run.step) if next_stop is not None else None)
        if n:
            physics.step(n)
        run.handle_events(n)
        if on_advance is not None:
            on_advance(run, physics)
    run.wall_time_s = time.perf_counter() - wall0
    run.cpu_time_s = time.thread_time() - cpu0
    return run, model, index


def simulate_recorded(
    scenario: Scenario | None,
    closing_rule: ClosingRule,
    seed: int = 0,
    sample_index: int = 0,
    *,
    config: CaptureConfig | None = None,
    uncertainty: UncertaintyModel | None = None,
    record_interval_s: float | None = 0.1,
) -> tuple[CaptureOutcome, Trajectory | None, ModelIndex]:
    """As :func:`simulate`, also returning the recorded trajectory and the model index."""
    config = config if config is not None else CaptureConfig()
    run, _, index = run_serial(
        scenario if scenario is not None else Scenario(),
        closing_rule,
        seed,
        sample_index,
        config=config,
        uncertainty=uncertainty if uncertainty is not None else config.uncertainty,
        record_interval_s=record_interval_s,
    )
    return run.outcome(), run.trajectory, index
