"""Gymnasium environment of the closing decision (seed §III), registered as
``tethernet/Capture-v0``.

One episode is one capture run of :mod:`capture.sim`: the net is launched at t = 0 and every
decision interval Δ (default the control interval ``config.sim.control_interval_s``, 0.1 s:
150–600 decisions per episode, as in the seed's episodes of a few hundred steps) the agent sees
the noisy seed Table 2 observation and decides whether to close now (action 1) or wait
(action 0).  Below, "reward" is that of the seed objective; under the reliability objective
every step reward is 0 and the last step pays the run's ``1[success] − w·min(CQI, c)``
(:mod:`policy.reward`).

Decisions (:class:`policy.decisions.DecisionSchedule`): closing is allowed only inside a
window ``[start, end]``.  If it starts after 0, the first step (from the t = 0 observation)
waits to the window start whatever its action.  If it ends before the deadline, the window's
last decision closes whatever the action.  Both forced steps say so in
``info["forced_action"]``.  Between decisions the step-wise observation noise of the skipped
control instants is drawn and discarded, so the observations are exactly those a
:class:`policy.rule.PolicyClosingRule` sees in :func:`reliability.estimate`.

* **Action 0** at decision time t: reward r(t) (seed Eq. 1b, the state at t), the physics
  runs Δ on.  If the closing deadline (60 s) is reached without a close command the episode
  terminates and the last step also gets r_end = C6.
* **Action 1** at t: closing is commanded now (the drawstring starts after the run's
  actuation delay), the step reward is r(t) or, for a premature closing (Eq. 2), −(t1 − t)²;
  the same env step then runs the physics without further decisions to the end of the run
  (closing start + ``capture_window_s``, 20 s) and adds r_end (Eq. 1c) computed from the
  final state; the episode terminates.  See :mod:`policy.reward` for how the seed's
  ambiguous terms are read.

Scenario and noise
------------------
Each episode is the run ``(study_seed, sample_index)`` of the capture code: its noise is
``uncertainty.draw(study_seed, sample_index)`` (seed Table 5 by default, via
``CaptureSim(config, uncertainty)``) and, unless a scenario is given, its scenario is
``DoESampler("uniform").scenario_for_run(study_seed, sample_index)``: uniform over seed
Table 4, independent of the noise streams.  ``reset(seed=s)`` sets ``study_seed = s`` and
``sample_index = 0``; every later ``reset()`` without a seed takes the next index
(``s, 1``, ``s, 2``, …).  The first reset without any seed draws ``study_seed`` from
gymnasium's entropy-seeded ``np_random``.  So the same reset seed gives the same episode, and
episode ``i`` after ``reset(seed=s)`` is exactly run ``i`` of a reliability study with seed
``s`` over the DoE (common random numbers).  ``options={"sample_index": i}`` jumps to run
``i``; ``options={"scenario": Scenario | dict}`` overrides the scenario of that episode.

Observation (26 float32 values, :meth:`capture.sim.Observation.as_vector` order)
----------------------------------------------------------------------------------
=====  ================================  ======================  ===========================
index  field                             seed Table 2 bounds     Box bounds used here
=====  ================================  ======================  ===========================
0      time (s)                          0 … 120                 same
1–3    target position (m)               [−10,−10,0]…[10,10,50]  same
4–6    target Euler angles (rad)         [0, 2π]³                **widened to [−2π, 2π]³**
7–9    target angular velocity (rad/s)   [−1, 1]³                same
10–21  4 corner positions (m), x,y,z     [−22,−22,0]…[22,22,72]  same, per corner
22     closure flag                      {0, 1}                  [0, 1]
23–25  launch velocity (m/s)             [1,1,1]…[5,5,10]        same
=====  ================================  ======================  ===========================

The Euler angles are scipy's ``"xyz"`` angles of the simulator, in (−π, π] (the middle one in
[−π/2, π/2]) plus step-wise noise; mapping them to the seed's [0, 2π) would put a 2π jump at
the DoE's nominal orientation 0, so the box is widened instead to contain both conventions.
Any other value outside the box (e.g. a corner mass pushed behind the chaser, a target
knocked off beyond 10 m) is clipped to it; ``info["n_clipped"]`` counts clipped entries.
:class:`ScaledObservation` maps the box affinely to [−1, 1] for learning.

Reward stage
------------
The coefficients are those of one stage of seed Table 3 (:data:`policy.reward.SEED_STAGES`).
:meth:`CaptureEnv.set_reward_stage` / :meth:`CaptureEnv.set_global_step` change it (from the
next step on); both can be called in worker processes through ``VecEnv.env_method`` (see
:class:`policy.callbacks.RewardStageCallback`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from capture.config import CaptureConfig, preset
from capture.cqi import TargetProperties, compute_cqi
from capture.scenario import DOE_BOUNDS, DoEBounds, DoESampler, Scenario
from capture.sim import CaptureRun, CaptureSim, Observation
from capture.uncertainty import UncertaintyModel
from policy.decisions import DecisionSchedule
from policy.reward import (
    SEED_STAGES,
    Objective,
    PositionMode,
    RewardStage,
    end_reward,
    episode_mean_reward,
    position_mismatch,
    premature,
    relative_mismatch,
    stage_for_step,
    step_reward,
)

__all__ = [
    "ENV_ID",
    "OBS_HIGH",
    "OBS_LABELS",
    "OBS_LOW",
    "CaptureEnv",
    "EpisodeCore",
    "ScaledObservation",
    "StateMetrics",
    "clip_observation",
    "make_config",
    "scale_observation",
    "state_metrics",
]

#: The Gymnasium id :class:`CaptureEnv` is registered under (``gymnasium.make(ENV_ID)``).
ENV_ID = "tethernet/Capture-v0"

FloatArray = NDArray[np.float64]

_CORNER_LABELS = tuple(f"corner{c}_{ax}_m" for c in range(4) for ax in "xyz")
#: Names of the 26 observation entries.
OBS_LABELS: tuple[str, ...] = (
    "time_s",
    "target_x_m",
    "target_y_m",
    "target_z_m",
    "target_euler_x_rad",
    "target_euler_y_rad",
    "target_euler_z_rad",
    "target_omega_x_rad_s",
    "target_omega_y_rad_s",
    "target_omega_z_rad_s",
    *_CORNER_LABELS,
    "closure_flag",
    "launch_vx_m_s",
    "launch_vy_m_s",
    "launch_vz_m_s",
)
_TWO_PI = 2.0 * math.pi
_CORNER_LOW, _CORNER_HIGH = [-22.0, -22.0, 0.0] * 4, [22.0, 22.0, 72.0] * 4
#: Lower bounds of the observation box (seed Table 2; Euler angles widened), float64.
OBS_LOW: FloatArray = np.array(
    [0.0, -10.0, -10.0, 0.0, *(3 * [-_TWO_PI]), -1.0, -1.0, -1.0, *_CORNER_LOW, 0.0, 1.0, 1.0, 1.0]
)
#: Upper bounds of the observation box.
OBS_HIGH: FloatArray = np.array(
    [120.0, 10.0, 10.0, 50.0, *(3 * [_TWO_PI]), 1.0, 1.0, 1.0, *_CORNER_HIGH, 1.0, 5.0, 5.0, 10.0]
)
assert OBS_LOW.shape == OBS_HIGH.shape == (Observation.SIZE,) == (len(OBS_LABELS),)


def make_config(config: CaptureConfig | str | Mapping[str, Any] | None) -> CaptureConfig:
    """A :class:`CaptureConfig` from a config, a preset name (``"small"``, ``"full"``), a
    nested mapping (as in TOML, over the seed defaults) or None (seed defaults)."""
    if config is None:
        return CaptureConfig()
    if isinstance(config, CaptureConfig):
        return config
    if isinstance(config, str):
        return preset(config)
    if isinstance(config, Mapping):
        return CaptureConfig.from_dict(config)
    raise TypeError(
        f"config must be a CaptureConfig, a preset name, a mapping or None; got {config!r}"
    )


@dataclass(frozen=True)
class StateMetrics:
    """What the reward needs from the true state at one instant.

    :ivar time_s: simulation time (s).
    :ivar volume_mismatch: ``|V_n − V_t|/V_t`` of the net's convex hull.
    :ivar area_mismatch: ``|S_n − S_t|/S_t``.
    :ivar position_term: ρ(q_n, q_t) (see :func:`policy.reward.position_mismatch`).
    :ivar n_locked: locked drawstring pairs.
    :ivar net_volume_m3: V_n.
    :ivar net_area_m2: S_n.
    :ivar net_com_m: (3,) q_n.
    :ivar target_position_m: (3,) q_t.
    :ivar net_target_distance_m: ‖q_n − q_t‖.
    :ivar corner_mean_target_distance_m: ‖mean corner position − q_t‖.
    """

    time_s: float
    volume_mismatch: float
    area_mismatch: float
    position_term: float
    n_locked: int
    net_volume_m3: float
    net_area_m2: float
    net_com_m: tuple[float, float, float]
    target_position_m: tuple[float, float, float]
    net_target_distance_m: float
    corner_mean_target_distance_m: float

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (floats, ints, lists)."""
        out = dataclasses.asdict(self)
        out["net_com_m"] = list(self.net_com_m)
        out["target_position_m"] = list(self.target_position_m)
        return out


def state_metrics(
    run: CaptureRun, target: TargetProperties, position_mode: PositionMode
) -> StateMetrics:
    """The :class:`StateMetrics` of ``run``'s current true state."""
    st = run.true_state()
    q = compute_cqi(st.node_positions_m, run.index.node_masses_kg, st.target_position_m, target)
    qt = st.target_position_m
    return StateMetrics(
        time_s=float(st.time_s),
        volume_mismatch=relative_mismatch(q.net_volume_m3, target.volume_m3, "volume"),
        area_mismatch=relative_mismatch(q.net_area_m2, target.area_m2, "area"),
        position_term=position_mismatch(
            q.net_com_m, qt, target.characteristic_length_m, position_mode
        ),
        n_locked=int(st.n_locked),
        net_volume_m3=q.net_volume_m3,
        net_area_m2=q.net_area_m2,
        net_com_m=q.net_com_m,
        target_position_m=(float(qt[0]), float(qt[1]), float(qt[2])),
        net_target_distance_m=q.net_target_distance_m,
        corner_mean_target_distance_m=float(np.linalg.norm(st.corner_positions_m.mean(0) - qt)),
    )


def _check_stage_index(stage: int, stages: Sequence[RewardStage]) -> int:
    if isinstance(stage, bool) or not isinstance(stage, int | np.integer):
        raise ValueError(f"reward stage must be an int in [0, {len(stages) - 1}], got {stage!r}")
    if not 0 <= int(stage) < len(stages):
        raise ValueError(
            f"reward stage = {stage} is outside the allowed range [0, {len(stages) - 1}]"
        )
    return int(stage)


class EpisodeCore:
    """Reward and termination logic of one episode on a manual :class:`CaptureRun`.

    Independent of how the physics is stepped: a driver calls :meth:`begin_step` with the
    action, advances the run by the returned duration (serially with
    :meth:`CaptureSim.advance` or in a ``mujoco.batch``), calls :meth:`end_step` and takes
    exactly one observation (which draws the step-wise noise).

    :param run: the run, created with ``manual=True`` and already placed.
    :param config: its configuration.
    :param stage: the reward stage in force at the start.
    :param position_mode: how the position term is read (see :mod:`policy.reward`).
    :param premature_overrules: a premature close (Eq. 2) ends the episode with the penalty
        as its only reward (no r_end, no capture window simulated); False: the penalty
        replaces only r(t_close) and the run goes on to r_end (see :mod:`policy.reward`).
        Only for the seed objective.
    :param objective: ``"seed"`` or ``"reliability"`` (:class:`policy.reward.Objective`).
    :param decisions: when decisions fall and closing is allowed (default: every control
        interval from launch, :class:`policy.decisions.DecisionSchedule`).
    """

    def __init__(
        self,
        run: CaptureRun,
        config: CaptureConfig,
        stage: RewardStage,
        position_mode: PositionMode = "distance_over_length",
        premature_overrules: bool = True,
        objective: Objective | str = "seed",
        decisions: DecisionSchedule | None = None,
    ) -> None:
        self.run, self.config, self.stage = run, config, stage
        self.objective = objective if isinstance(objective, Objective) else Objective(objective)
        self.decisions = (decisions or DecisionSchedule()).check(config)
        self.position_mode: PositionMode = position_mode
        self.premature_overrules = bool(premature_overrules)
        self._premature_end = False
        self.target = TargetProperties.cylinder(config.target.radius_m, config.target.length_m)
        self.step_rewards: list[float] = []
        self.terminated = False
        self._closing = False
        self._pending: dict[str, Any] = {}
        self._metrics = state_metrics(run, self.target, position_mode)

    def begin_step(self, action: int) -> float:
        """Take the decision at the current time; returns how long to advance (s)."""
        if self.terminated:
            raise RuntimeError("the episode has ended; call reset() before step()")
        if action not in (0, 1):
            raise ValueError(f"action = {action!r} must be 0 (wait) or 1 (close now)")
        m, c = self._metrics, self.stage.step
        sched = self.decisions
        what = sched.action_at(m.time_s, self.config.closing.close_deadline_s)
        wait_s = sched.interval_s
        if what == "skip":
            if m.time_s >= sched.first_time_s:
                raise RuntimeError(f"t = {m.time_s} s is not a decision time of {sched}")
            action = 0  # before the window: wait, whatever the action
            wait_s = sched.first_time_s - m.time_s
        elif what == "close":
            action = 1  # the window's last decision closes
        seed = self.objective.name == "seed"
        prem = False
        if action == 1 and seed:
            prem = premature(
                True, m.time_s, m.net_target_distance_m, m.corner_mean_target_distance_m, c
            )
        r = 0.0
        if seed:
            r = step_reward(
                m.time_s,
                m.volume_mismatch,
                m.area_mismatch,
                m.position_term,
                m.n_locked,
                c,
                premature_close=prem,
            )
        self.step_rewards.append(r)
        self._pending = {
            "r_t": r,
            "premature": prem,
            "metrics": m.to_dict(),
            "forced": what != "ask",
        }
        if action == 1:
            self.run.command_close()
            self._closing = True
            if prem and self.premature_overrules:
                self._premature_end = True
                return 0.0
            return self.config.sim.max_time_s - self.run.time_s
        # The capture code observes (drawing step-wise noise) at every control interval
        # while a closing rule waits; draw the samples of the instants skipped here, so the
        # next observation is the one a closing rule would see (policy.rule).
        control = self.config.sim.control_interval_s
        for _ in range(round(wait_s / control) - 1):
            self.run.noise.observation_noise()
        return wait_s

    def end_step(self) -> tuple[float, bool, dict[str, Any]]:
        """After advancing: ``(reward, terminated, info)`` of the step.

        ``info["decision_state"]`` is the state the decision was taken in; ``info["state"]``
        the state now (the next decision's; at the end, the final state when valid).
        """
        run = self.run
        reward = self._pending["r_t"]
        info: dict[str, Any] = {
            "time_s": float(run.time_s),
            "reward_stage": self.stage.index,
            "r_t": reward,
            "premature": self._pending["premature"],
            "forced_action": self._pending["forced"],
            "decision_state": self._pending["metrics"],
        }
        if self._premature_end:
            # The penalty overrules the reward: the episode ends here, with no r_end, so the
            # capture window is not simulated (its outcome could not change the reward).
            self.terminated = True
            info["r_end"] = 0.0
            info["n_decisions"] = len(self.step_rewards)
            info["episode_mean_reward"] = episode_mean_reward(self.step_rewards, 0.0)
            info["outcome"] = {
                "close_time_s": float(run.time_s),
                "premature": True,
                "simulated": False,
                "cqi": None,
                "success": False,
            }
            info["state"] = {}
            info["closure_flag"] = True
            return float(reward), True, info
        if run.done:
            self.terminated = True
            outcome = run.outcome()
            closed = self._closing and not outcome.diverged
            if self.objective.name == "reliability":
                r_end = self.objective.terminal_reward(outcome.success, outcome.cqi)
                if not outcome.diverged:
                    info["final_state"] = state_metrics(
                        run, self.target, self.position_mode
                    ).to_dict()
            elif closed:
                fm = state_metrics(run, self.target, self.position_mode)
                r_end = end_reward(
                    True,
                    self.stage.end,
                    fm.volume_mismatch,
                    fm.area_mismatch,
                    fm.position_term,
                    fm.n_locked,
                )
                info["final_state"] = fm.to_dict()
            else:
                r_end = end_reward(False, self.stage.end)
                if not outcome.diverged:
                    info["final_state"] = state_metrics(
                        run, self.target, self.position_mode
                    ).to_dict()
            reward += r_end
            info["r_end"] = r_end
            info["n_decisions"] = len(self.step_rewards)
            info["episode_mean_reward"] = episode_mean_reward(self.step_rewards, r_end)
            info["outcome"] = outcome.physics_fields()
        else:
            self._metrics = state_metrics(run, self.target, self.position_mode)
        if self.terminated:
            info["state"] = info.get("final_state", {})
        else:
            info["state"] = self._metrics.to_dict()
        info["closure_flag"] = bool(run.closure_flag)
        return float(reward), self.terminated, info


def clip_observation(obs: Observation) -> tuple[NDArray[np.float32], int]:
    """The observation vector clipped to the box (float32) and how many entries were clipped."""
    v = obs.as_vector()
    clipped = np.clip(v, OBS_LOW, OBS_HIGH)
    return clipped.astype(np.float32), int(np.count_nonzero(clipped != v))


class CaptureEnv(gym.Env[NDArray[np.float32], np.int64]):
    """The closing-decision environment (see the module docstring for the full definition).

    :param config: capture configuration, a preset name (``"small"``/``"full"``), a nested
        mapping over the seed defaults, or None (seed Table 1 net).
    :param uncertainty: noise model (default ``config.uncertainty``, seed Table 5;
        ``UncertaintyModel.none()`` for exact observations).
    :param scenario: a fixed scenario for every episode (default: sampled from ``doe_bounds``).
    :param doe_bounds: the DoE box to sample scenarios from (default seed Table 4).
    :param reward_stage: initial stage index into ``stages`` (default 0).
    :param stages: the stage table (default seed Table 3).
    :param position_mode: reading of the seed's position term (see :mod:`policy.reward`).
    :param premature_overrules: a premature close ends the episode with the Eq. 2 penalty as
        its only reward (default; see :mod:`policy.reward` for why).  Seed objective only.
    :param objective: ``"seed"`` (default) or ``"reliability"``, or an
        :class:`~policy.reward.Objective` (see :mod:`policy.reward`).
    :param decisions: the decision interval and close window
        (:class:`~policy.decisions.DecisionSchedule`; default every control interval from
        launch to the deadline, the seed's episode).
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012

    def __init__(
        self,
        config: CaptureConfig | str | Mapping[str, Any] | None = None,
        uncertainty: UncertaintyModel | None = None,
        scenario: Scenario | None = None,
        doe_bounds: DoEBounds = DOE_BOUNDS,
        reward_stage: int = 0,
        stages: Sequence[RewardStage] = SEED_STAGES,
        position_mode: PositionMode = "distance_over_length",
        premature_overrules: bool = True,
        objective: Objective | str = "seed",
        decisions: DecisionSchedule | None = None,
    ) -> None:
        super().__init__()
        self.premature_overrules = bool(premature_overrules)
        self.config = make_config(config)
        self.objective = objective if isinstance(objective, Objective) else Objective(objective)
        self.decisions = (decisions or DecisionSchedule()).check(self.config)
        self.uncertainty = uncertainty if uncertainty is not None else self.config.uncertainty
        if scenario is not None and not isinstance(scenario, Scenario):
            raise TypeError(f"scenario must be a Scenario or None, got {scenario!r}")
        self.scenario = scenario
        self.sampler = DoESampler("uniform", 0, doe_bounds)
        self.stages = tuple(stages)
        self._stage = _check_stage_index(reward_stage, self.stages)
        position_mismatch([1.0, 0, 0], [0, 0, 1.0], 1.0, position_mode)  # validates the mode
        self.position_mode: PositionMode = position_mode
        self.observation_space = gym.spaces.Box(
            OBS_LOW.astype(np.float32), OBS_HIGH.astype(np.float32), dtype=np.float32
        )
        self.action_space = gym.spaces.Discrete(2)
        self.sim = CaptureSim(self.config, self.uncertainty)
        self.study_seed: int | None = None
        self.sample_index = -1
        self.core: EpisodeCore | None = None
        self.current_scenario: Scenario | None = None

    # ---- reward stage -------------------------------------------------------------------
    @property
    def reward_stage(self) -> int:
        """Index of the reward stage in force."""
        return self._stage

    def get_reward_stage(self) -> int:
        """The stage index (a method, for ``VecEnv.env_method``)."""
        return self._stage

    def set_reward_stage(self, stage: int) -> int:
        """Use stage ``stage`` of the table from the next step on; returns it."""
        self._stage = _check_stage_index(stage, self.stages)
        if self.core is not None:
            self.core.stage = self.stages[self._stage]
        return self._stage

    def set_global_step(self, global_step: int) -> int:
        """Set the stage from the global step count (see :func:`policy.reward.stage_for_step`);
        returns the stage index."""
        return self.set_reward_stage(stage_for_step(global_step, self.stages))

    # ---- episodes -----------------------------------------------------------------------
    def make_core(self, run: CaptureRun) -> EpisodeCore:
        """The :class:`EpisodeCore` of an episode on ``run`` with this environment's settings
        (reward stage in force, objective, decisions); drivers such as
        :class:`policy.vec_env.BatchVecEnv` use it."""
        return EpisodeCore(
            run,
            self.config,
            self.stages[self._stage],
            self.position_mode,
            self.premature_overrules,
            self.objective,
            self.decisions,
        )

    def get_episode_counter(self) -> tuple[int | None, int]:
        """``(study_seed, sample_index)`` of the current episode (for saving a training run)."""
        return self.study_seed, self.sample_index

    def set_episode_counter(self, study_seed: int | None, sample_index: int) -> None:
        """Make the next ``reset()`` without a seed start run ``(study_seed, sample_index + 1)``
        (for resuming a training run without repeating an episode)."""
        self.study_seed = None if study_seed is None else int(study_seed)
        self.sample_index = int(sample_index)

    def episode_spec(
        self, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[int, int, Scenario]:
        """Advance the episode counter as :meth:`reset` does; returns
        ``(study_seed, sample_index, scenario)`` of the next episode."""
        options = dict(options or {})
        unknown = sorted(set(options) - {"scenario", "sample_index"})
        if unknown:
            raise ValueError(
                f"unknown reset option(s) {unknown}; allowed: 'scenario', 'sample_index'"
            )
        if seed is not None:
            self.study_seed, self.sample_index = int(seed), 0
        elif self.study_seed is None:
            self.study_seed, self.sample_index = int(self.np_random.integers(0, 2**31 - 1)), 0
        else:
            self.sample_index += 1
        if "sample_index" in options:
            idx = options["sample_index"]
            if isinstance(idx, bool) or not isinstance(idx, int | np.integer) or idx < 0:
                raise ValueError(f"options['sample_index'] must be an int >= 0, got {idx!r}")
            self.sample_index = int(idx)
        scen = options.get("scenario", self.scenario)
        if isinstance(scen, Mapping):
            scen = Scenario.from_dict(scen)
        if scen is None:
            scen = self.sampler.scenario_for_run(self.study_seed, self.sample_index)
        if not isinstance(scen, Scenario):
            raise TypeError(f"options['scenario'] must be a Scenario or a dict, got {scen!r}")
        return self.study_seed, self.sample_index, scen

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Start the next episode; ``seed`` fixes it exactly (see the module docstring).

        :return: ``(observation (26,) float32, info)``; info has ``study_seed``,
            ``sample_index``, ``scenario``, ``noise`` (the one-shot draws) and ``state``.
        """
        super().reset(seed=seed)
        study_seed, index, scen = self.episode_spec(seed, options)
        self.current_scenario = scen
        obs = self.sim.reset(scen, seed=study_seed, sample_index=index)
        self.core = self.make_core(self.sim.run)
        vec, n_clipped = clip_observation(obs)
        info = {
            "study_seed": study_seed,
            "sample_index": index,
            "scenario": scen.to_dict(),
            "noise": self.sim.run.noise.one_shot.to_dict(),
            "reward_stage": self._stage,
            "state": self.core._metrics.to_dict(),
            "n_clipped": n_clipped,
        }
        return vec, info

    def step(
        self, action: Any
    ) -> tuple[NDArray[np.float32], SupportsFloat, bool, bool, dict[str, Any]]:
        """One decision: 0 = wait one control interval, 1 = close now (runs to the end).

        :return: ``(observation, reward, terminated, truncated (always False), info)``.  At
            the end ``info`` has ``r_end``, ``n_decisions``, ``episode_mean_reward`` (seed
            R_A) and ``outcome`` (the :class:`~capture.sim.CaptureOutcome` fields without
            wall time).
        """
        if self.core is None:
            raise RuntimeError("call reset() before step()")
        a = int(np.asarray(action).item())
        duration = self.core.begin_step(a)
        obs = self.sim.advance(duration)
        reward, terminated, info = self.core.end_step()
        vec, info["n_clipped"] = clip_observation(obs)
        return vec, reward, terminated, False, info


#: The box bounds as the float32 ``Box`` space holds them (what :class:`ScaledObservation`
#: scales with), so every path to a scaled observation gives the same bits.
_SCALE_LOW: FloatArray = OBS_LOW.astype(np.float32).astype(np.float64)
_SCALE_HIGH: FloatArray = OBS_HIGH.astype(np.float32).astype(np.float64)


def scale_observation(
    vec: NDArray[np.float32], low: FloatArray = _SCALE_LOW, high: FloatArray = _SCALE_HIGH
) -> NDArray[np.float32]:
    """``2·(x − low)/(high − low) − 1``, clipped to [−1, 1], float32."""
    y = 2.0 * (np.asarray(vec, dtype=np.float64) - low) / (high - low) - 1.0
    return np.clip(y, -1.0, 1.0).astype(np.float32)


class ScaledObservation(gym.ObservationWrapper[NDArray[np.float32], np.int64, NDArray[np.float32]]):
    """Maps a bounded ``Box`` observation affinely to [−1, 1] (``low → −1``, ``high → 1``).

    :param env: an environment with a finite ``Box`` observation space.
    """

    def __init__(self, env: gym.Env[NDArray[np.float32], np.int64]) -> None:
        super().__init__(env)
        space = env.observation_space
        if not isinstance(space, gym.spaces.Box) or not (
            np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high))
        ):
            raise ValueError(f"ScaledObservation needs a finite Box space, got {space}")
        self._low = space.low.astype(np.float64)
        self._high = space.high.astype(np.float64)
        if np.any(self._high <= self._low):
            raise ValueError("ScaledObservation needs high > low in every dimension")
        self.observation_space = gym.spaces.Box(-1.0, 1.0, shape=space.shape, dtype=np.float32)

    def observation(self, observation: NDArray[np.float32]) -> NDArray[np.float32]:
        """``2·(x − low)/(high − low) − 1``, clipped to [−1, 1], float32."""
        return scale_observation(observation, self._low, self._high)
