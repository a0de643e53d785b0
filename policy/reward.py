"""The closing policy's objectives: the seed paper's staged capture reward (seed §III, Eq. 1,
Eq. 2, Table 3) and the reliability objective.

Objectives (:class:`Objective`, ``[env] objective`` of :mod:`policy.config`)
------------------------------------------------------------------------------
``"seed"`` (default, to reproduce the seed): the step reward r(t) at every decision and r_end
(Eq. 1–2, Table 3 stages) below, discounted by PPO with γ = 0.999 (seed Table 6).

``"reliability"``: no step reward; the terminal reward is the quantity the policy is evaluated
on, the success of the run, with a small tie-break on its CQI::

    R = 1[success] − w·min(CQI, c)          (w = 0.01, c = 5 by default; w·c < 1)

paid once, on the last step of the episode, and γ = 1 over the decision sequence, so the return
of every step of an episode is R.  A run that diverged (no CQI) counts as CQI = c.

Why: under the seed's reward time dominates the return.  r(t) pays about +3 to +7 per 0.1 s
decision until about 41 s, so closing at 40 s instead of 20 s is worth about +1,000, while a
good and a poor capture differ by about 24 in stage 3's r_end; PPO maximises the discounted sum
and learns to wait.  The reliability objective's expected return is P[success] −
w·E[min(CQI, c)]: maximising it is maximising P[success] (the report's measure), and among
rules with the same P[success] preferring the lower (better) CQI.  The clip keeps one diverged
or wild run from dominating, and ``w·c < 1`` keeps any success above any failure.  γ = 1
because the objective has no time preference: a discount would favour closing early for no
physical reason.  No premature-closing penalty: a premature close is simply a likely failure.

Everything here is a pure function of documented physical inputs; :mod:`policy.env` gathers
the inputs from the simulator.  Notation follows the seed:

``V_n, S_n, q_n``
    volume (m³) and surface area (m²) of the convex hull of the net's nodes, and the net's
    centre of mass (m), at the decision time ``t`` (primed: at the end of the run,
    ``t_close + 20 s``).
``V_t, S_t, q_t``
    volume, surface area and centre of mass of the target (a cylinder, see
    :class:`capture.cqi.TargetProperties`).
``N_L``
    number of locked drawstring node pairs (12 in the seed's net; always 0 before closing).
``t, t_close``
    decision time and the time closing is *commanded* (the agent's action), s.

Step reward (Eq. 1b, "no premature closing" branch)::

    r(t) = w1·(C1 − |V_n − V_t|/V_t) + w2·(C2 − |S_n − S_t|/S_t)
         + w3·(C3 − ρ(q_n, q_t)) + w4·(N_L − C4)
         + 0.4·(min(t, t1) − 4.6) − (0.12·(max(t, t2) − t2))² + C5

and at the closing step of a premature closing (Eq. 2) the whole step reward is replaced by
``−(t1 − t_close)²``.

End-of-episode reward (Eq. 1c)::

    r_end = w1'·(C1' − |V_n' − V_t|/V_t) + w2'·(C2' − |S_n' − S_t|/S_t)
          + w3'·(C3' − ρ(q_n', q_t)) + w4'·(N_L' − C4') + C5'     (closing commanded < 60 s)
    r_end = C6                                                     (not closing by 60 s)

How we read the ambiguous parts of the seed
-------------------------------------------
* **Position term ρ = "|q_n/q_t|".**  A ratio of two position vectors is undefined, and the
  ratio of their magnitudes ``‖q_n‖/‖q_t‖`` (distances from the chaser) would *fall* as the
  net flies towards the target and is meaningless once the target moves off-axis, which
  contradicts the seed's stated intent (the reward measures "the distances between the net
  and the target in terms of position, surface area, and volume", "inspired by the CQI").
  We therefore read it as the CQI's position term, the centre-of-mass distance normalised by
  the target's characteristic length (the cylinder length, 10.4 m by default, the same
  ``ℓ_t`` as :func:`capture.cqi.compute_cqi`): ``ρ = ‖q_n − q_t‖ / ℓ_t``.  It is 0 for a net
  centred on the target, ≈ 2.9 at launch for a 30 m target.  The literal magnitude ratio is
  available as ``position_mode="magnitude_ratio"`` for comparison.
* **Premature closing (Eq. 2)** is :func:`capture.cqi.is_premature_closing` with
  ``t1`` from the coefficients: closing commanded before ``t1`` (15 s) while the net's
  centre of mass is more than 12 m from the target's, or the mean corner-mass position is
  more than 10 m from the target (true positions, not the noisy observations).  The seed
  says the penalty "overrules the reward ... to avoid possible exploitation of the CQI
  formulation", so by default (``premature_overrules=True`` in :mod:`policy.env`) a
  premature close *ends the episode* with ``−(t1 − t_close)²`` replacing ``r(t_close)`` and
  no ``r_end`` (the earlier steps keep their ``r(t)``: a step reward cannot be revised after
  it was handed out).  The capture window is then not simulated, since its outcome could
  not change the reward.  We first read it the other way (penalty on the closing step only,
  ``r_end`` still paid, since Eq. 1c conditions it only on "closing started before 60 s");
  a short training run (small net, stage 3 from step 256, learning rate 1e-3, 6,144 steps)
  then learned exactly the exploit the seed warns about: it closed at 1.5–7.3 s in all of
  its last 20 episodes, because stage 3's C5' = 100 bonus outweighs the penalty
  (−(15 − t)² ≥ −100 for t ≥ 5 s).  Those early closes have low CQIs (the "close at 2 s"
  rule's mean CQI is 1.38 over 4 held-out DoE runs) but never enclose the target.  The
  first reading stays available as ``premature_overrules=False``.
* **Which r(t) are summed.**  ``Σ_{t0}^{t_close} r(t)`` runs over the decision times
  ``t_k = k·Δ`` (Δ = control interval) up to and including ``t_close``; step ``k``'s reward
  is ``r(t_k)``, evaluated in the state in which the decision was taken.  After closing is
  commanded the run continues without decisions to ``t_close + 20 s`` and contributes only
  ``r_end`` (no ``r(t)`` after closing).  Without closing, the last decision is at
  ``60 s − Δ`` and the run terminates at 60 s with ``r_end = C6``.
* **"Closing started before 60 s"** is read as *commanded* before the deadline
  (``config.closing.close_deadline_s``, 60 s in the seed): the actuation delay is the
  simulator's, not the agent's.
* **R_A = (Σ r(t) + r_end)/n_steps** is the seed's *reported* episodic mean reward with
  ``n_steps`` the number of decisions in the episode (including the closing decision).  PPO
  maximises the discounted sum of the per-step rewards ``r(t_k)`` (+ ``r_end`` on the last
  step), as SB2's PPO2 did; :func:`episode_mean_reward` gives R_A for logging.
* **A run that diverged** (simulator failure) has no meaningful CQI; its ``r_end`` is ``C6``,
  the same as a run that never closed.
* **Stages** (seed Table 3) switch on the global number of environment steps *already
  taken* (stable-baselines3's ``num_timesteps``): the table's "0 to 66,000 steps" are steps
  1…66,000, so after 66,000 steps the next step (number 66,001) uses stage 1.  Past 1.5M
  steps the last stage stays in force.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from capture.cqi import is_premature_closing

__all__ = [
    "OBJECTIVES",
    "SEED_STAGES",
    "STAGE_BOUNDARIES",
    "EndCoefficients",
    "Objective",
    "PositionMode",
    "RewardStage",
    "StepCoefficients",
    "end_reward",
    "episode_mean_reward",
    "position_mismatch",
    "premature",
    "premature_penalty",
    "relative_mismatch",
    "reliability_reward",
    "stage_for_step",
    "step_reward",
    "time_shaping",
]

PositionMode = Literal["distance_over_length", "magnitude_ratio"]


def _finite(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ValueError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v!r}")
    return v


def _positive(name: str, value: float) -> float:
    v = _finite(name, value)
    if v <= 0.0:
        raise ValueError(f"{name} = {v!r} must be > 0 (allowed range (0, inf))")
    return v


def _vec3(name: str, value: ArrayLike) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be a finite (3,) vector in m, got {value!r}")
    return arr


# ---------------------------------------------------------------------------- coefficients
@dataclass(frozen=True)
class StepCoefficients:
    """Coefficients of the step reward r(t) ("unchanged" row of seed Table 3).

    :param w1: weight of the volume term.
    :param w2: weight of the surface-area term.
    :param w3: weight of the position term.
    :param w4: weight of the locked-pairs term.
    :param c1: offset C1 of the volume term.
    :param c2: offset C2 of the area term.
    :param c3: offset C3 of the position term.
    :param c4: offset C4 of the locked-pairs term.
    :param c5: constant C5.
    :param t1_s: time trigger t1 (s): the time bonus saturates here; closing earlier can be
        premature (Eq. 2).
    :param t2_s: time trigger t2 (s): the lateness penalty starts here.
    """

    w1: float = 0.025
    w2: float = 0.025
    w3: float = 0.2
    w4: float = 0.125
    c1: float = 3.0
    c2: float = 3.0
    c3: float = 5.0
    c4: float = 2.0
    c5: float = 2.0
    t1_s: float = 15.0
    t2_s: float = 20.0

    def __post_init__(self) -> None:
        for f in fields(self):
            _finite(f"StepCoefficients.{f.name}", getattr(self, f.name))
        _positive("StepCoefficients.t1_s", self.t1_s)
        _positive("StepCoefficients.t2_s", self.t2_s)


@dataclass(frozen=True)
class EndCoefficients:
    """Coefficients of the end-of-episode reward r_end (primed symbols of seed Table 3).

    :param w1: w1', weight of the final volume term.
    :param w2: w2', weight of the final area term.
    :param w3: w3', weight of the final position term.
    :param w4: w4', weight of the final locked-pairs term.
    :param c1: C1'.
    :param c2: C2'.
    :param c3: C3'.
    :param c4: C4'.
    :param c5: C5', the bonus for closing before the deadline.
    :param c6: C6, the reward for not closing by the deadline (<= 0 in the seed).
    """

    w1: float
    w2: float
    w3: float
    w4: float
    c1: float
    c2: float
    c3: float
    c4: float
    c5: float
    c6: float

    def __post_init__(self) -> None:
        for f in fields(self):
            _finite(f"EndCoefficients.{f.name}", getattr(self, f.name))


@dataclass(frozen=True)
class RewardStage:
    """One training stage of seed Table 3.

    :param index: stage number (0-based).
    :param first_step: first global step number of the stage (1-based, as in the table).
    :param last_step: last global step number (inclusive; ``None``: open-ended).
    :param step: r(t) coefficients (the same in every seed stage).
    :param end: r_end coefficients of this stage.
    """

    index: int
    first_step: int
    last_step: int | None
    step: StepCoefficients
    end: EndCoefficients


_STEP = StepCoefficients()

#: Seed Table 3, one :class:`RewardStage` per row (the last row is open-ended past 1.5M).
SEED_STAGES: tuple[RewardStage, ...] = (
    RewardStage(0, 1, 66_000, _STEP, EndCoefficients(0.05, 0.05, 0.4, 0.125, 3, 4, 6, 0, 50, 0)),
    RewardStage(1, 66_001, 300_000, _STEP, EndCoefficients(0.1, 0.1, 0.8, 0.25, 3, 3, 6, 0, 50, 0)),
    RewardStage(2, 300_001, 800_000, _STEP, EndCoefficients(1, 1, 8, 2.5, 3, 3, 6, 0, 50, -50)),
    RewardStage(3, 800_001, None, _STEP, EndCoefficients(2, 2, 16, 5, 3, 3, 3, 2, 100, -50)),
)

#: Global step counts (steps already taken) at which stages 1, 2, 3 begin.
STAGE_BOUNDARIES: tuple[int, ...] = tuple(s.first_step - 1 for s in SEED_STAGES[1:])


def stage_for_step(global_step: int, stages: Sequence[RewardStage] = SEED_STAGES) -> int:
    """Index of the stage that applies to the next step after ``global_step`` steps.

    :param global_step: environment steps already taken over all environments (SB3's
        ``num_timesteps``), an int >= 0.
    :param stages: the stage table (default seed Table 3), ordered, contiguous.
    :return: the stage index: 0 for ``global_step < 66,000``, 1 from 66,000, 2 from 300,000,
        3 from 800,000 (and beyond 1.5M).
    :raises ValueError: for a negative or non-integer step count.
    """
    if isinstance(global_step, bool) or not isinstance(global_step, int | np.integer):
        raise ValueError(f"global_step must be an int >= 0, got {global_step!r}")
    if global_step < 0:
        raise ValueError(f"global_step = {global_step} must be >= 0 (steps already taken)")
    next_step = int(global_step) + 1
    for stage in stages:
        if stage.last_step is None or next_step <= stage.last_step:
            return stage.index
    return stages[-1].index


# ---------------------------------------------------------------------------- terms
def relative_mismatch(net_value: float, target_value: float, name: str = "value") -> float:
    """``|x_n − x_t| / x_t`` (dimensionless), for volumes (m³) or areas (m²).

    :raises ValueError: if ``net_value`` is negative/non-finite or ``target_value`` <= 0.
    """
    xn = _finite(f"net {name}", net_value)
    if xn < 0.0:
        raise ValueError(f"net {name} = {xn!r} must be >= 0")
    xt = _positive(f"target {name}", target_value)
    return abs(xn - xt) / xt


def position_mismatch(
    net_com_m: ArrayLike,
    target_com_m: ArrayLike,
    target_length_m: float,
    mode: PositionMode = "distance_over_length",
) -> float:
    """The seed's position term ρ = ``|q_n/q_t|`` (dimensionless), see the module docstring.

    :param net_com_m: (3,) net centre of mass q_n (m, world frame, chaser at the origin).
    :param target_com_m: (3,) target centre of mass q_t (m).
    :param target_length_m: the target's characteristic length ℓ_t (m, > 0).
    :param mode: ``"distance_over_length"`` (default): ``‖q_n − q_t‖/ℓ_t``;
        ``"magnitude_ratio"``: the literal ``‖q_n‖/‖q_t‖``.
    """
    qn, qt = _vec3("net_com_m", net_com_m), _vec3("target_com_m", target_com_m)
    length = _positive("target_length_m", target_length_m)
    if mode == "distance_over_length":
        return float(np.linalg.norm(qn - qt)) / length
    if mode == "magnitude_ratio":
        return float(np.linalg.norm(qn)) / _positive("‖target_com_m‖", float(np.linalg.norm(qt)))
    raise ValueError(
        f"position mode {mode!r} is unknown; choose 'distance_over_length' or 'magnitude_ratio'"
    )


def time_shaping(t_s: float, c: StepCoefficients = _STEP) -> float:
    """``0.4·(min(t, t1) − 4.6) − (0.12·(max(t, t2) − t2))² + C5`` at time ``t_s`` (s)."""
    t = _finite("t_s", t_s)
    return 0.4 * (min(t, c.t1_s) - 4.6) - (0.12 * (max(t, c.t2_s) - c.t2_s)) ** 2 + c.c5


def premature(
    closure_flag: bool,
    close_time_s: float,
    net_target_distance_m: float,
    corner_mean_target_distance_m: float,
    c: StepCoefficients = _STEP,
) -> bool:
    """Seed Eq. (2), via :func:`capture.cqi.is_premature_closing` with ``t1 = c.t1_s``.

    :param closure_flag: f_C, whether closing was commanded.
    :param close_time_s: t_close (s).
    :param net_target_distance_m: ‖q_n − q_t‖ at t_close (m).
    :param corner_mean_target_distance_m: ‖mean corner position − p_target‖ at t_close (m).
    """
    return is_premature_closing(
        closure_flag,
        close_time_s,
        net_target_distance_m,
        corner_mean_target_distance_m,
        t1_s=c.t1_s,
    )


def premature_penalty(close_time_s: float, c: StepCoefficients = _STEP) -> float:
    """``−(t1 − t_close)²``, the step reward of a premature closing (t_close in s)."""
    return -((c.t1_s - _finite("close_time_s", close_time_s)) ** 2)


def _cqi_like(
    c: StepCoefficients | EndCoefficients,
    volume_mismatch: float,
    area_mismatch: float,
    position_term: float,
    n_locked: int,
) -> float:
    """The CQI-like sum shared by r(t) and r_end: ``Σ w_i (c_i − term_i)`` (the lock count's
    sign flipped), with ``c``'s weights w1..w4 and offsets c1..c4; the terms are checked."""
    volume = _finite("volume_mismatch", volume_mismatch)
    area = _finite("area_mismatch", area_mismatch)
    position = _finite("position_term", position_term)
    if isinstance(n_locked, bool) or not isinstance(n_locked, int | np.integer) or n_locked < 0:
        raise ValueError(f"n_locked must be an int >= 0, got {n_locked!r}")
    return (
        c.w1 * (c.c1 - volume)
        + c.w2 * (c.c2 - area)
        + c.w3 * (c.c3 - position)
        + c.w4 * (int(n_locked) - c.c4)
    )


def step_reward(
    t_s: float,
    volume_mismatch: float,
    area_mismatch: float,
    position_term: float,
    n_locked: int,
    c: StepCoefficients = _STEP,
    *,
    premature_close: bool = False,
    close_time_s: float | None = None,
) -> float:
    """r(t) of seed Eq. (1b).

    :param t_s: decision time t (s).
    :param volume_mismatch: ``|V_n − V_t|/V_t`` at t (see :func:`relative_mismatch`).
    :param area_mismatch: ``|S_n − S_t|/S_t`` at t.
    :param position_term: ρ(q_n, q_t) at t (see :func:`position_mismatch`).
    :param n_locked: N_L, locked drawstring pairs at t.
    :param c: the r(t) coefficients.
    :param premature_close: True at the closing step of a premature closing (Eq. 2): the
        reward is then ``−(t1 − t_close)²`` instead.
    :param close_time_s: t_close (s), required with ``premature_close`` (default: ``t_s``).
    """
    if premature_close:
        return premature_penalty(t_s if close_time_s is None else close_time_s, c)
    cqi_like = _cqi_like(c, volume_mismatch, area_mismatch, position_term, n_locked)
    return cqi_like + time_shaping(t_s, c)


def end_reward(
    closed_before_deadline: bool,
    c: EndCoefficients,
    volume_mismatch: float | None = None,
    area_mismatch: float | None = None,
    position_term: float | None = None,
    n_locked: int | None = None,
) -> float:
    """r_end of seed Eq. (1c).

    :param closed_before_deadline: whether closing was commanded before the deadline (60 s)
        and the run produced a valid final state; False gives ``C6``.
    :param c: the stage's r_end coefficients.
    :param volume_mismatch: ``|V_n' − V_t|/V_t`` at the end (t_close + 20 s).
    :param area_mismatch: ``|S_n' − S_t|/S_t`` at the end.
    :param position_term: ρ(q_n', q_t) at the end.
    :param n_locked: N_L' at the end.
    :raises ValueError: if the run closed but a final-state term is missing.
    """
    if not closed_before_deadline:
        return float(c.c6)
    missing = [
        n
        for n, v in (
            ("volume_mismatch", volume_mismatch),
            ("area_mismatch", area_mismatch),
            ("position_term", position_term),
            ("n_locked", n_locked),
        )
        if v is None
    ]
    if missing:
        raise ValueError(f"end_reward of a closed run needs {', '.join(missing)}")
    assert volume_mismatch is not None and area_mismatch is not None
    assert position_term is not None and n_locked is not None
    return _cqi_like(c, volume_mismatch, area_mismatch, position_term, n_locked) + c.c5


def episode_mean_reward(step_rewards: Sequence[float], r_end: float) -> float:
    """The seed's R_A = (Σ r(t) + r_end) / n_steps, n_steps = ``len(step_rewards)``.

    ``step_rewards`` are the r(t_k) of every decision of the episode (the premature penalty in
    place of the closing step's r(t) when it applies), without ``r_end``.
    """
    if len(step_rewards) == 0:
        raise ValueError("episode_mean_reward needs at least one step reward (n_steps >= 1)")
    return (float(np.sum(step_rewards)) + _finite("r_end", r_end)) / len(step_rewards)


def stages_with_boundaries(
    boundaries: Sequence[int], stages: Sequence[RewardStage] = SEED_STAGES
) -> tuple[RewardStage, ...]:
    """The stage table with its coefficients unchanged and stage ``k+1`` starting after
    ``boundaries[k]`` global steps (seed Table 3: 66,000 / 300,000 / 800,000).

    :param boundaries: ``len(stages) - 1`` strictly increasing step counts >= 1.
    :raises ValueError: for the wrong number of boundaries or non-increasing ones.
    """
    b = [int(x) for x in boundaries]
    if len(b) != len(stages) - 1:
        raise ValueError(f"boundaries = {b} must have {len(stages) - 1} entries, one per switch")
    if b[0] < 1 or any(x >= y for x, y in itertools.pairwise(b)):
        raise ValueError(f"boundaries = {b} must be strictly increasing step counts >= 1")
    firsts = [1, *(x + 1 for x in b)]
    lasts: list[int | None] = [*b, None]
    return tuple(
        RewardStage(s.index, first, last, s.step, s.end)
        for s, first, last in zip(stages, firsts, lasts, strict=True)
    )


# ---------------------------------------------------------------------------- objectives
#: The objective names and the PPO discount each implies (see the module docstring).
OBJECTIVES: dict[str, float] = {"seed": 0.999, "reliability": 1.0}


def reliability_reward(
    success: bool, cqi: float | None, cqi_weight: float = 0.01, cqi_clip: float = 5.0
) -> float:
    """The reliability objective's terminal reward ``1[success] − w·min(CQI, c)``.

    :param success: whether the run succeeded (:attr:`capture.sim.CaptureOutcome.success`).
    :param cqi: its CQI (None or NaN: a diverged run, counted as ``c``).
    :param cqi_weight: w (>= 0, ``w·c < 1``).
    :param cqi_clip: c (> 0).
    """
    c = float(cqi) if cqi is not None and math.isfinite(float(cqi)) else cqi_clip
    return float(bool(success)) - cqi_weight * min(c, cqi_clip)


@dataclass(frozen=True)
class Objective:
    """What the closing policy is trained to maximise (see the module docstring).

    :param name: ``"seed"`` (Eq. 1–2, Table 3) or ``"reliability"``.
    :param cqi_weight: w of the reliability objective's CQI tie-break (>= 0).
    :param cqi_clip: c, the CQI is clipped to ``min(CQI, c)`` (> 0); ``w·c < 1``.
    """

    name: str = "seed"
    cqi_weight: float = 0.01
    cqi_clip: float = 5.0

    def __post_init__(self) -> None:
        if self.name not in OBJECTIVES:
            raise ValueError(f"objective = {self.name!r} must be one of {list(OBJECTIVES)}")
        w = _finite("Objective.cqi_weight", self.cqi_weight)
        c = _positive("Objective.cqi_clip", self.cqi_clip)
        if w < 0.0 or w * c >= 1.0:
            raise ValueError(
                f"cqi_weight = {w!r} must be in [0, 1/cqi_clip) = [0, {1.0 / c:g}) so that any "
                "success outranks any failure"
            )

    @property
    def gamma(self) -> float:
        """The PPO discount the objective implies (seed 0.999, reliability 1)."""
        return OBJECTIVES[self.name]

    def terminal_reward(self, success: bool, cqi: float | None) -> float:
        """:func:`reliability_reward` with this objective's weight and clip."""
        return reliability_reward(success, cqi, self.cqi_weight, self.cqi_clip)
