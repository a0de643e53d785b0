"""Reliability-based Bayesian optimisation of a fixed closing time (BoTorch).

:func:`optimise_close_time` maximises P[success] of a fixed close time for one scenario:

1. an initial space-filling design of ``n_initial`` close times (1-D Latin hypercube,
   ``scipy.stats.qmc.LatinHypercube``: one point per equal-width stratum of the bounds);
2. batches of ``batch_size`` candidates maximising ``qLogNoisyExpectedImprovement`` on a
   :class:`~surrogates.models.SuccessGP` (``optimize_acqf`` over the bounds; the GP's
   ``Normalize`` maps them to [0, 1]) — a batch is evaluated by the runner, so a
   multi-worker runner uses every core;
3. every candidate is evaluated by :func:`reliability.estimate` with ``n = runs_per_point``
   runs and the *same seed*, so every close time sees the same scenarios and noise draws,
   run by run (common random numbers): differences between candidates are not blurred by
   different noise;
4. it stops when the budget of runs is spent or when the posterior says no close time can
   beat the incumbent by more than ``tolerance``: ``max_t upper(t) - mean(t*) < tolerance``
   over a dense grid, with ``t*`` the incumbent (largest posterior mean among the evaluated
   close times) and ``upper`` the GP's upper 95% bound;
5. the incumbent is confirmed by a *fresh* estimate of ``confirm_n`` runs (default 100) with
   seed ``confirm_seed`` (default ``seed + 1``): new noise draws, none of the runs used to
   select it, so the confirmation is not biased upwards by the selection (winner's curse).

The pieces compose as in BoTorch: the model (:class:`~surrogates.models.SuccessGP`), the
acquisition (``acquisition=``, any BoTorch acquisition class or factory taking ``(model,
X_baseline=, sampler=)``; default ``qLogNoisyExpectedImprovement``) and the search settings
(:class:`BOSettings`); where the runs go is a :class:`reliability.MonteCarlo`.

**Persistence and resumption.**  With a store in ``mc``, each candidate's runs go to the reliability
:class:`~reliability.store.ResultStore` in study ``study`` under rule id ``fixed:<t>``
(confirmation runs in study ``<study>:confirm``).  The optimisation is deterministic given its
data (torch seeded per iteration from ``rng_seed``, seeded QMC sampler and restarts), so
rerunning an interrupted optimisation with the same arguments replays the same candidates,
finds their runs in the store instead of simulating them, and ends with the same answer.

Close times are rounded to ``resolution_s`` (default 10 ms) so rule ids are readable and a
candidate already evaluated is never rerun (with common random numbers it would repeat the
same runs); if the acquisition proposes only evaluated close times the search stops.

Example::

    from capture import Scenario
    from reliability import MonteCarlo
    from surrogates import BOSettings, optimise_close_time

    bo = BOSettings(bounds_s=(10.0, 25.0), budget_runs=400, runs_per_point=40)
    res = optimise_close_time(Scenario(distance_m=30.0), bo, mc=MonteCarlo(store="bo.sqlite"))
    print(res.best_close_time_s, res.confirmation)
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from capture.scenario import Scenario
from capture.validation import MAX_RUNS, check_int
from reliability.context import MonteCarlo, monte_carlo_or_default, settings_or_default
from reliability.estimate import SuccessEstimate, estimate
from surrogates.loop import TARGET, Budget, Candidate, LoopIteration, LoopState, run_loop
from surrogates.models import CQIGP, DTYPE, SuccessGP, torch_threads

__all__ = [
    "BOSettings",
    "CloseTimeSpace",
    "EvaluatedPoint",
    "IterationRecord",
    "OptimisationResult",
    "close_time_budget",
    "evaluate_point",
    "log_noisy_expected_improvement",
    "optimise_close_time",
    "validate_bounds",
]

log = logging.getLogger(__name__)

#: Points of the dense grid on which the stopping rule and reports evaluate the posterior.
GRID_POINTS = 201


@dataclass(frozen=True)
class EvaluatedPoint:
    """One evaluated close time.

    :ivar iteration: 0 for the initial design, then the BO iteration that proposed it.
    :ivar close_time_s: the close time (s).
    :ivar k: successes in ``n`` runs.
    :ivar n: runs (sample indices ``0 .. n-1`` of the study seed).
    :ivar p_hat: ``k / n``.
    :ivar mean_cqi: mean CQI over the non-diverged runs (NaN if fewer than 2).
    :ivar var_mean_cqi: variance of that mean, ``s^2 / n_cqi`` (NaN if fewer than 2).
    :ivar rule_id: the rule id its runs are stored under.
    """

    iteration: int
    close_time_s: float
    k: int
    n: int
    p_hat: float
    mean_cqi: float
    var_mean_cqi: float
    rule_id: str

    @property
    def fidelity(self) -> str:
        """The one fidelity of a close-time search (:data:`surrogates.loop.TARGET`)."""
        return TARGET

    def to_dict(self) -> dict[str, Any]:
        return {
            k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in self.__dict__.items()
        }


@dataclass(frozen=True)
class IterationRecord:
    """The state of the search after fitting the GP to the points of one iteration.

    :ivar iteration: 0 after the initial design, then 1, 2, ...
    :ivar n_points: close times evaluated so far.
    :ivar runs_used: Monte Carlo runs so far (confirmation excluded).
    :ivar incumbent_close_time_s: evaluated close time of largest posterior mean (s).
    :ivar incumbent_mean: its posterior mean P[success].
    :ivar incumbent_lower: lower end of its 95% posterior interval.
    :ivar incumbent_upper: upper end.
    :ivar max_gain: ``max_t upper(t) - incumbent_mean`` over a dense grid: the most any close
        time could plausibly improve on the incumbent (the stopping statistic).
    :ivar proposed_s: close times proposed by the acquisition after this fit (empty at the
        end).
    """

    iteration: int
    n_points: int
    runs_used: int
    incumbent_close_time_s: float
    incumbent_mean: float
    incumbent_lower: float
    incumbent_upper: float
    max_gain: float
    proposed_s: tuple[float, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        out = dict(self.__dict__)
        out["proposed_s"] = list(self.proposed_s)
        return out


@dataclass(frozen=True, eq=False)
class OptimisationResult:
    """What :func:`optimise_close_time` found.

    :ivar best_close_time_s: the incumbent at the end (s).
    :ivar best_posterior: its ``(mean, lower, upper)`` posterior P[success].
    :ivar confirmation: fresh estimate of ``confirm_n`` runs at the best close time, seed
        ``confirm_seed`` (None when ``confirm_n = 0``).
    :ivar points: every evaluated close time, in evaluation order.
    :ivar iterations: the search state after each fit (incumbent per iteration).
    :ivar runs_used: Monte Carlo runs used for the search (confirmation excluded).
    :ivar stop_reason: ``"budget"``, ``"converged"`` or ``"no new candidates"``.
    :ivar settings: the arguments that fix the search (JSON-able).
    :ivar model: the :class:`SuccessGP` fitted to every point.
    :ivar cqi_model: a :class:`CQIGP` of the mean CQI (None if it could not be fitted).
    """

    best_close_time_s: float
    best_posterior: tuple[float, float, float]
    confirmation: SuccessEstimate | None
    points: tuple[EvaluatedPoint, ...]
    iterations: tuple[IterationRecord, ...]
    runs_used: int
    stop_reason: str
    settings: dict[str, Any]
    model: SuccessGP = field(repr=False)
    cqi_model: CQIGP | None = field(default=None, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able summary (models excluded; the confirmation without its records)."""
        return {
            "best_close_time_s": self.best_close_time_s,
            "best_posterior": {
                "mean": self.best_posterior[0],
                "lower": self.best_posterior[1],
                "upper": self.best_posterior[2],
            },
            "confirmation": (
                self.confirmation.to_dict(include_records=False)
                if self.confirmation is not None
                else None
            ),
            "points": [p.to_dict() for p in self.points],
            "iterations": [it.to_dict() for it in self.iterations],
            "runs_used": self.runs_used,
            "stop_reason": self.stop_reason,
            "settings": self.settings,
        }


@dataclass(frozen=True)
class BOSettings:
    """The settings of one Bayesian optimisation of the close time (:func:`optimise_close_time`).

    :param bounds_s: ``(t_lo, t_hi)`` close-time search bounds (s), ``0 <= t_lo < t_hi <=
        config.closing.close_deadline_s`` (60 s).
    :param budget_runs: most Monte Carlo runs for the search, confirmation excluded; at least
        the initial design's ``n_initial * runs_per_point``.
    :param runs_per_point: runs per evaluated close time (sample indices ``0 ..
        runs_per_point - 1`` of ``seed``: common random numbers).
    :param batch_size: candidates proposed per BO iteration (q of the acquisition).
    :param seed: study seed of the search runs.
    :param n_initial: close times of the initial design (default ``max(4, 2 * batch_size)``).
    :param tolerance: stop when no close time's upper 95% bound beats the incumbent's
        posterior mean by this much (probability, in (0, 1)).
    :param confirm_n: runs of the confirmation estimate (0: none).
    :param confirm_seed: its seed (default ``seed + 1``: runs disjoint from the search's).
    :param rng_seed: seeds the design, the QMC sampler, the restarts and torch.
    :param resolution_s: close times are rounded to this (s).
    :param num_restarts: ``optimize_acqf`` restarts.
    :param raw_samples: ``optimize_acqf`` raw samples for the initial conditions.
    :param mc_samples: QMC samples of the acquisition.
    :param torch_num_threads: torch intra-op threads during the search (default 1: the GP is
        tiny and extra threads only compete with the simulation workers; None: unchanged).

    Values are checked by :func:`optimise_close_time` (the bounds need the model's deadline).
    """

    bounds_s: tuple[float, float] = (10.0, 25.0)
    budget_runs: int = 1000
    runs_per_point: int = 50
    batch_size: int = 2
    seed: int = 0
    n_initial: int | None = None
    tolerance: float = 0.01
    confirm_n: int = 100
    confirm_seed: int | None = None
    rng_seed: int = 0
    resolution_s: float = 0.01
    num_restarts: int = 8
    raw_samples: int = 128
    mc_samples: int = 256
    torch_num_threads: int | None = 1

    def replace(self, **changes: Any) -> BOSettings:
        """A copy with fields replaced."""
        return dataclasses.replace(self, **changes)

    def checked(self, deadline_s: float) -> BOSettings:
        """These settings validated for a model whose closing deadline is ``deadline_s`` (s),
        with ``n_initial`` and ``confirm_seed`` filled in and numbers normalised.

        :raises ValueError: on empty/inverted bounds, bounds outside [0, deadline], a budget
            below the initial design, or other invalid values (the message names them).
        """
        bounds = validate_bounds(self.bounds_s, deadline_s)
        runs_per_point = check_int(
            "runs_per_point", self.runs_per_point, minimum=1, maximum=MAX_RUNS
        )
        batch_size = check_int("batch_size", self.batch_size, minimum=1, maximum=MAX_RUNS)
        seed = check_int("seed", self.seed, minimum=0)
        rng_seed = check_int("rng_seed", self.rng_seed, minimum=0)
        confirm_n = check_int("confirm_n", self.confirm_n, minimum=0, maximum=MAX_RUNS)
        c_seed = (
            seed + 1
            if self.confirm_seed is None
            else check_int("confirm_seed", self.confirm_seed, minimum=0)
        )
        n_init = (
            max(4, 2 * batch_size)
            if self.n_initial is None
            else check_int("n_initial", self.n_initial, minimum=2, maximum=MAX_RUNS)
        )
        budget_runs = check_int("budget_runs", self.budget_runs, minimum=1, maximum=MAX_RUNS)
        if budget_runs < n_init * runs_per_point:
            raise ValueError(
                f"budget_runs = {budget_runs} is smaller than the initial design: n_initial * "
                f"runs_per_point = {n_init} * {runs_per_point} = {n_init * runs_per_point}"
            )
        tolerance = _check_positive("tolerance", self.tolerance, 1.0)
        resolution_s = _check_positive("resolution_s", self.resolution_s, bounds[1] - bounds[0])
        for name in ("num_restarts", "raw_samples", "mc_samples"):
            check_int(name, getattr(self, name), minimum=1)
        return self.replace(
            bounds_s=bounds,
            budget_runs=budget_runs,
            runs_per_point=runs_per_point,
            batch_size=batch_size,
            seed=seed,
            n_initial=n_init,
            tolerance=tolerance,
            confirm_n=confirm_n,
            confirm_seed=c_seed,
            rng_seed=rng_seed,
            resolution_s=resolution_s,
        )


# ------------------------------------------------------------------------------ validation
def validate_bounds(bounds_s: Any, deadline_s: float) -> tuple[float, float]:
    """``(t_lo, t_hi)`` as floats, with ``0 <= t_lo < t_hi <= deadline_s``.

    :raises ValueError: naming the bounds and the allowed range.
    """
    try:
        lo, hi = (float(b) for b in bounds_s)
    except (TypeError, ValueError) as err:
        raise ValueError(f"bounds_s = {bounds_s!r} must be two numbers (t_lo, t_hi) in s") from err
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ValueError(f"bounds_s = {bounds_s!r} must be finite")
    if not lo < hi:
        raise ValueError(f"bounds_s = ({lo:g}, {hi:g}) is empty or inverted: need t_lo < t_hi (s)")
    if lo < 0.0 or hi > deadline_s:
        raise ValueError(
            f"bounds_s = ({lo:g}, {hi:g}) must lie within [0, {deadline_s:g}] s "
            "(closing must be commanded by closing.close_deadline_s)"
        )
    return lo, hi


def _check_positive(name: str, value: Any, upper: float = math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{name} = {value!r} must be a number in (0, {upper:g})")
    v = float(value)
    if not (math.isfinite(v) and 0.0 < v < upper):
        raise ValueError(f"{name} = {value!r} must be in (0, {upper:g})")
    return v


# ------------------------------------------------------------------------------ evaluation
def evaluate_point(
    close_time_s: float,
    scenario: Scenario,
    n: int,
    seed: int,
    *,
    iteration: int = 0,
    mc: MonteCarlo | None = None,
) -> EvaluatedPoint:
    """Estimate P[success] and mean CQI of one fixed close time (sample indices 0..n-1).

    :param mc: where the runs go (:class:`reliability.MonteCarlo`; study name default ``"bo"``).
    """
    mc = monte_carlo_or_default(mc)
    est = estimate(
        float(close_time_s),
        scenario,
        n=n,
        seed=seed,
        mc=mc.replace(study=mc.study_name("bo")),
        n_bootstrap=0,
    )
    mean, var = CQIGP.mean_and_variance(est.cqi_values())
    return EvaluatedPoint(
        iteration=iteration,
        close_time_s=float(close_time_s),
        k=est.k,
        n=est.n,
        p_hat=est.p_hat,
        mean_cqi=mean,
        var_mean_cqi=var,
        rule_id=est.rule_id,
    )


def _fit(points: Sequence[EvaluatedPoint], bounds: tuple[float, float]) -> SuccessGP:
    return SuccessGP(bounds).fit(
        [p.close_time_s for p in points], [p.k for p in points], [p.n for p in points]
    )


def _fit_cqi(points: Sequence[EvaluatedPoint], bounds: tuple[float, float]) -> CQIGP | None:
    ok = [p for p in points if math.isfinite(p.mean_cqi) and math.isfinite(p.var_mean_cqi)]
    if len(ok) < 2:
        return None
    return CQIGP(bounds).fit(
        [p.close_time_s for p in ok], [p.mean_cqi for p in ok], [p.var_mean_cqi for p in ok]
    )


#: The close-time search's recommendation: (incumbent close time (s), its (mean, lower,
#: upper) posterior P[success], max gain over the grid).
_Incumbent = tuple[float, tuple[float, float, float], float]


def _incumbent(gp: SuccessGP, points: Sequence[EvaluatedPoint], grid: np.ndarray) -> _Incumbent:
    """(incumbent close time, its (mean, lower, upper), max gain over the grid)."""
    xs = np.array([p.close_time_s for p in points])
    mean, lower, upper = gp.predict(xs)
    i = int(np.argmax(mean))
    _, _, grid_upper = gp.predict(grid)
    gain = float(np.max(grid_upper) - mean[i])
    return float(xs[i]), (float(mean[i]), float(lower[i]), float(upper[i])), gain


def log_noisy_expected_improvement(model: Any, X_baseline: Any, sampler: Any) -> Any:
    """The default acquisition: BoTorch's ``qLogNoisyExpectedImprovement`` (baseline pruned)."""
    from botorch.acquisition.logei import qLogNoisyExpectedImprovement

    return qLogNoisyExpectedImprovement(
        model, X_baseline=X_baseline, sampler=sampler, prune_baseline=True
    )


#: What the default acquisition is recorded as in :attr:`OptimisationResult.settings`.
log_noisy_expected_improvement.__name__ = "qLogNoisyExpectedImprovement"

#: An acquisition: a BoTorch acquisition class or a factory ``(model, X_baseline=, sampler=)``.
Acquisition = Callable[..., Any]


def _propose(
    gp: SuccessGP,
    bounds: tuple[float, float],
    q: int,
    seed: int,
    settings: BOSettings,
    acquisition: Acquisition,
) -> list[float]:
    """``q`` candidates maximising the acquisition (``q x 1`` tensor from ``optimize_acqf``)."""
    from botorch.optim import optimize_acqf
    from botorch.sampling.normal import SobolQMCNormalSampler

    x_base = torch.tensor(gp.train_x_, dtype=DTYPE).unsqueeze(-1)  # m x 1
    sampler = SobolQMCNormalSampler(sample_shape=torch.Size([settings.mc_samples]), seed=seed)
    acqf = acquisition(gp.model_, X_baseline=x_base, sampler=sampler)
    cand, _ = optimize_acqf(
        acqf,
        bounds=torch.tensor([[bounds[0]], [bounds[1]]], dtype=DTYPE),  # 2 x d
        q=q,
        num_restarts=settings.num_restarts,
        raw_samples=settings.raw_samples,
        options={"seed": seed},
    )
    return [float(c) for c in cand.detach().reshape(-1).tolist()]  # q x 1 -> (q,)


def _settings_record(
    scenario: Scenario, bo: BOSettings, acquisition: Acquisition, study: str
) -> dict[str, Any]:
    """What fixes a search, JSON-able (:attr:`OptimisationResult.settings`); ``bo`` checked."""
    return {
        "scenario": scenario.to_dict(),
        "bounds_s": list(bo.bounds_s),
        "budget_runs": bo.budget_runs,
        "runs_per_point": bo.runs_per_point,
        "batch_size": bo.batch_size,
        "seed": bo.seed,
        "n_initial": bo.n_initial,
        "tolerance": bo.tolerance,
        "confirm_n": bo.confirm_n,
        "confirm_seed": bo.confirm_seed,
        "rng_seed": bo.rng_seed,
        "resolution_s": bo.resolution_s,
        "acquisition": getattr(acquisition, "__name__", type(acquisition).__name__),
        "num_restarts": bo.num_restarts,
        "raw_samples": bo.raw_samples,
        "mc_samples": bo.mc_samples,
        "study": study,
    }


# ------------------------------------------------------------------------------ optimiser
@dataclass(frozen=True)
class CloseTimeSpace:
    """The close time as a one-dimensional design space of :func:`surrogates.loop.run_loop`.

    A candidate is ``(TARGET, (t,))`` with ``t`` the close time in s (one fidelity).

    :param bounds_s: ``(t_lo, t_hi)`` (s), already validated (:func:`validate_bounds`).
    :param resolution_s: close times are rounded to ``t_lo + k * resolution_s`` (s), > 0.
    """

    bounds_s: tuple[float, float]
    resolution_s: float = 0.01

    dim = 1

    def snap_time(self, t: float) -> float:
        """``t`` rounded to the resolution and clipped to the bounds (s)."""
        lo, hi = self.bounds_s
        steps = round((t - lo) / self.resolution_s)
        return float(min(hi, max(lo, round(lo + steps * self.resolution_s, 9))))

    def snap(self, candidate: Candidate) -> Candidate:
        """A candidate with its close time snapped (:meth:`snap_time`)."""
        fidelity, (t,) = candidate
        return fidelity, (self.snap_time(t),)

    def initial_design(self, n: int, seed: int) -> list[Candidate]:
        """``n`` close times of a 1-D Latin hypercube (one per equal-width stratum of the
        bounds, ``scipy.stats.qmc.LatinHypercube(d=1, seed=seed)``), snapped, sorted,
        repeats dropped."""
        from scipy.stats import qmc

        lo, hi = self.bounds_s
        unit = qmc.LatinHypercube(d=1, seed=seed).random(n)[:, 0]
        design: list[float] = []
        for u in sorted(unit):
            t = self.snap_time(lo + float(u) * (hi - lo))
            if t not in design:
                design.append(t)
        return [(TARGET, (t,)) for t in design]


def close_time_budget(bo: BOSettings) -> Budget:
    """The :class:`~surrogates.loop.Budget` of a close-time search (``bo`` checked): one
    fidelity, ``budget_runs`` runs, the last batch cut to what the budget affords."""
    return Budget(
        total_runs=bo.budget_runs, runs_per_point=bo.runs_per_point, batch_size=bo.batch_size
    )


def optimise_close_time(
    scenario: Scenario | None,
    settings: BOSettings | None = None,
    *,
    mc: MonteCarlo | None = None,
    acquisition: Acquisition | None = None,
    on_iteration: Callable[[IterationRecord], None] | None = None,
) -> OptimisationResult:
    """Maximise P[success] of a fixed close time for one scenario by Bayesian optimisation.

    See the module docstring for the algorithm, the stopping rule and resumption.  The search
    is :func:`surrogates.loop.run_loop` over a :class:`CloseTimeSpace` with a
    :class:`~surrogates.models.SuccessGP`, the acquisition below, the budget of
    :func:`close_time_budget` and the max-gain stopping rule.

    :param scenario: the scenario every run uses (None: nominal).
    :param settings: the search (:class:`BOSettings`: bounds, budget, runs per point, batch
        size, seeds, tolerance, confirmation, optimiser options; default ``BOSettings()``).
    :param mc: where the runs go (:class:`reliability.MonteCarlo`: config, uncertainty, runner
        (a 2-worker runner uses both cores), store (runs persist there and a rerun resumes),
        study name (default ``"bo"``; confirmation: ``"<study>:confirm"``), simulator).
    :param acquisition: a BoTorch acquisition class or factory called as ``acquisition(model,
        X_baseline=..., sampler=...)`` (default :func:`log_noisy_expected_improvement`, i.e.
        ``qLogNoisyExpectedImprovement``).
    :param on_iteration: called with each :class:`IterationRecord` (progress reporting).
    :raises ValueError: on empty/inverted bounds, bounds outside [0, deadline], a budget below
        the initial design, or other invalid values (the message names them).
    """
    bo = settings_or_default(BOSettings, settings, caller="optimise_close_time")
    mc = monte_carlo_or_default(mc)
    acquisition = acquisition if acquisition is not None else log_noisy_expected_improvement
    config = mc.capture_config
    study = mc.study_name("bo")
    scenario = scenario if scenario is not None else Scenario()
    bo = bo.checked(config.closing.close_deadline_s)
    assert bo.n_initial is not None and bo.confirm_seed is not None
    bounds, runs_per_point, seed = bo.bounds_s, bo.runs_per_point, bo.seed
    settings_record = _settings_record(scenario, bo, acquisition, study)
    space = CloseTimeSpace(bounds, bo.resolution_s)
    grid = np.linspace(bounds[0], bounds[1], GRID_POINTS)
    iterations: list[IterationRecord] = []
    chosen = acquisition

    with mc.replace(config=config, study=study).opened() as ctx:

        def evaluate(candidate: Candidate, iteration: int) -> EvaluatedPoint:
            (t,) = candidate[1]
            pt = evaluate_point(t, scenario, runs_per_point, seed, iteration=iteration, mc=ctx)
            log.info("bo/eval iteration=%d close_time_s=%g k=%d n=%d", iteration, t, pt.k, pt.n)
            return pt

        def propose(state: LoopState[SuccessGP, _Incumbent]) -> list[Candidate]:
            raw = _propose(state.model, bounds, state.q, state.seed, bo, chosen)
            return [(TARGET, (t,)) for t in raw]

        def report(it: LoopIteration[_Incumbent]) -> None:
            inc_t, inc_post, gain = it.recommendation
            record = IterationRecord(
                iteration=it.iteration,
                n_points=it.n_points,
                runs_used=it.runs[TARGET],
                incumbent_close_time_s=inc_t,
                incumbent_mean=inc_post[0],
                incumbent_lower=inc_post[1],
                incumbent_upper=inc_post[2],
                max_gain=gain,
                proposed_s=tuple(c[1][0] for c in it.proposed),
            )
            iterations.append(record)
            log.info(
                "bo/iteration=%d incumbent_s=%g mean=%.4f max_gain=%.4f runs_used=%d",
                it.iteration,
                inc_t,
                inc_post[0],
                gain,
                record.runs_used,
            )
            if on_iteration is not None:
                on_iteration(record)

        with torch.random.fork_rng(), torch_threads(bo.torch_num_threads):
            loop = run_loop(
                space.initial_design(bo.n_initial, bo.rng_seed),
                evaluate,
                lambda points: _fit(points, bounds),
                lambda gp, points, _evaluated: _incumbent(gp, points, grid),
                propose,
                close_time_budget(bo),
                snap=space.snap,
                converged=lambda rec: rec[2] < bo.tolerance,
                rng_seed=bo.rng_seed,
                on_iteration=report,
            )
        points = loop.points
        inc_t, inc_post, _ = loop.recommendation
        cqi_gp = _fit_cqi(points, bounds)
        confirmation = None
        if bo.confirm_n > 0:
            confirmation = estimate(
                inc_t,
                scenario,
                n=bo.confirm_n,
                seed=bo.confirm_seed,
                mc=ctx.replace(study=f"{study}:confirm"),
            )
        return OptimisationResult(
            best_close_time_s=inc_t,
            best_posterior=inc_post,
            confirmation=confirmation,
            points=tuple(points),
            iterations=tuple(iterations),
            runs_used=sum(p.n for p in points),
            stop_reason=loop.stop_reason,
            settings=settings_record,
            model=loop.model,
            cqi_model=cqi_gp,
        )
