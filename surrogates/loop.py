"""One Bayesian-optimisation loop for every search of the toolkit (issue 31 item 4).

The close-time optimiser (:func:`surrogates.optimise_close_time`, a one-dimensional space of
close times at one fidelity) and the design optimiser (:func:`surrogates.optimise_design`,
the launch-and-closing design space at one or two fidelities) are the same loop,
:func:`run_loop`, wired from the same kinds of parts, as in BoTorch (model, acquisition and
optimiser are separate pieces that the caller composes):

- **the candidates**: a :data:`Candidate` is ``(fidelity name, coordinates)``; the
  coordinates are the space's own (close time in s for the close time, the unit cube of the
  searched variables for a design); ``snap`` rounds them to the space's resolution so that an
  evaluated candidate is never proposed again (with common random numbers it would repeat the
  same runs);
- **the objective**: ``evaluate(candidate, iteration) -> point``, a Monte Carlo estimate (its
  point has ``iteration``, ``fidelity`` and ``n``: see :class:`Evaluation`);
- **the model**: ``fit(points) -> model``, a GP of P[success] fitted to every point;
- **the recommendation**: ``recommend(model, points, evaluated) -> recommendation``, the
  incumbent the search would return now;
- **the acquisition**: ``acquisition(state: LoopState) -> candidates``, one batch of
  proposals (any number; only new, affordable ones are kept, in order);
- **the budget**: a :class:`Budget`, in target-fidelity-equivalent runs, with the share the
  cheap fidelity may take and the *reserve* the target fidelity keeps after the initial design;
- **the stopping rule**: ``converged(recommendation) -> bool`` (optional; the close time
  stops when no close time can beat the incumbent by more than a tolerance).

The loop: evaluate the initial design; price the budget (a :class:`Budget`, or a function of
the initial points that returns one, e.g. with costs measured from their CPU time); then
repeat: seed torch with ``rng_seed * 100_003 + iteration``, fit, recommend, stop if converged
or if no fidelity is affordable, propose, keep the new affordable proposals (stop if none),
evaluate them.  Every step is deterministic given the points, so a rerun over a store replays
the same proposals from it and simulates nothing.

**The reserve** (:attr:`Budget.target_reserve`).  With two fidelities the cheap one is
refused whenever evaluating it would leave less budget than the target fidelity's reserve
still owed: ``target_reserve x total_runs`` target-equivalent runs, rounded up to whole
target-fidelity points, spent at the target fidelity *after* the initial design (cut, with a
logged warning, to the whole target points the budget affords after the initial design, so a
reserve never leaves budget unusable).  So a search that stops on its budget has spent at
least that reserve at the target fidelity after its initial design (a search that stops
earlier, on convergence or for want of new candidates, may not have).  Without it a
cost-aware acquisition can spend the whole budget on the cheap model: the committed design
study's search (run without it) spent 176 of its 196 equivalent runs on the 9x9 net and never
returned to the full net after its two initial points.

Example (a 1-D toy: the parts are plain functions)::

    from surrogates.loop import Budget, run_loop

    result = run_loop(
        initial=[("target", (t,)) for t in (5.0, 15.0, 25.0)],
        evaluate=my_estimate,            # (candidate, iteration) -> point with .n etc.
        fit=my_gp_fit,                   # points -> model
        recommend=my_incumbent,          # (model, points, evaluated) -> recommendation
        acquisition=my_proposals,        # LoopState -> [(fidelity, coordinates), ...]
        budget=Budget(total_runs=200, runs_per_point=20, batch_size=2),
        snap=lambda c: (c[0], (round(c[1][0], 2),)),
    )
    print(result.recommendation, result.stop_reason)
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Generic, Protocol, TypeVar

import torch

from capture.validation import MAX_RUNS, InputError, check_float, check_int

__all__ = [
    "TARGET",
    "Budget",
    "Candidate",
    "Evaluation",
    "LoopIteration",
    "LoopResult",
    "LoopState",
    "run_loop",
]

log = logging.getLogger(__name__)

#: Name of the only fidelity of a single-fidelity search (the close-time optimiser's).
TARGET = "target"

#: ``(fidelity name, coordinates in the space's own units)``.
Candidate = tuple[str, tuple[float, ...]]

#: Slack of the budget comparisons (target-equivalent runs): costs are ratios of floats.
_EPS = 1e-9


class Evaluation(Protocol):
    """What the loop reads of an evaluated point.

    :ivar iteration: 0 for the initial design, then the iteration that proposed it.
    :ivar fidelity: the fidelity's name.
    :ivar n: Monte Carlo runs of the evaluation.
    """

    @property
    def iteration(self) -> int: ...

    @property
    def fidelity(self) -> str: ...

    @property
    def n(self) -> int: ...


P = TypeVar("P", bound=Evaluation)
M = TypeVar("M")
R = TypeVar("R")


@dataclass(frozen=True)
class Budget:
    """The runs a search may spend and how it may split them between fidelities.

    Spend is counted in *target-fidelity-equivalent runs*: a run at fidelity ``f`` counts
    ``cost_per_run_s[f] / cost_per_run_s[target]``.

    :param total_runs: the search's budget in target-equivalent runs (confirmation excluded),
        > 0.
    :param runs_per_point: runs per evaluation, >= 1.
    :param batch_size: proposals asked of the acquisition per iteration (q), >= 1.
    :param target: name of the target fidelity (default :data:`TARGET`).
    :param cheap: name of the cheap fidelity (None: single fidelity).
    :param cost_per_run_s: seconds per run of each fidelity (default: 1 s for the target;
        a cheap fidelity needs its own).
    :param max_cheap_fraction: the cheap fidelity's spend may not pass this fraction of
        ``total_runs`` (checked once per iteration, before the batch), in (0, 1].
    :param target_reserve: fraction of ``total_runs``, in [0, 1), kept for target-fidelity
        evaluations after the initial design (rounded up to whole target points; module
        docstring); ignored without a cheap fidelity.
    :param fit_batch: True: ask for ``min(batch_size, what the budget still affords)``
        proposals; False: always ``batch_size``, keeping the affordable ones in order.
    :raises InputError: naming the field, its value and the allowed range.
    """

    total_runs: float
    runs_per_point: int
    batch_size: int = 1
    target: str = TARGET
    cheap: str | None = None
    cost_per_run_s: Mapping[str, float] = field(default_factory=dict)
    max_cheap_fraction: float = 1.0
    target_reserve: float = 0.0
    fit_batch: bool = True

    def __post_init__(self) -> None:
        total = check_float(
            "total_runs", self.total_runs, minimum=0.0, maximum=MAX_RUNS, exclusive_minimum=True
        )
        object.__setattr__(self, "total_runs", total)
        check_int("runs_per_point", self.runs_per_point, minimum=1, maximum=MAX_RUNS)
        check_int("batch_size", self.batch_size, minimum=1, maximum=MAX_RUNS)
        frac = check_float(
            "max_cheap_fraction",
            self.max_cheap_fraction,
            minimum=0.0,
            maximum=1.0,
            exclusive_minimum=True,
        )
        object.__setattr__(self, "max_cheap_fraction", frac)
        reserve = check_float("target_reserve", self.target_reserve, minimum=0.0, maximum=1.0)
        if reserve >= 1.0:
            raise InputError(f"target_reserve = {reserve!r}: expected a finite number in [0, 1)")
        object.__setattr__(self, "target_reserve", reserve)
        if self.cheap is not None and self.cheap == self.target:
            raise InputError(f"cheap = {self.cheap!r}: expected a fidelity other than the target")
        costs = {self.target: 1.0, **dict(self.cost_per_run_s)}
        for name, c in costs.items():
            check_float(f"cost_per_run_s[{name!r}]", c, minimum=0.0, exclusive_minimum=True)
        if self.cheap is not None and self.cheap not in costs:
            raise InputError(f"cost_per_run_s has no cost for the cheap fidelity {self.cheap!r}")
        object.__setattr__(self, "cost_per_run_s", costs)

    def replace(self, **changes: Any) -> Budget:
        """A copy with fields replaced (validated again)."""
        return dataclasses.replace(self, **changes)

    @property
    def fidelities(self) -> tuple[str, ...]:
        """The target fidelity, then the cheap one if any."""
        return (self.target,) if self.cheap is None else (self.target, self.cheap)

    @property
    def reserve_runs(self) -> float:
        """Target-equivalent runs kept for the target fidelity after the initial design:
        ``target_reserve x total_runs`` rounded up to whole target points (0 without a cheap
        fidelity)."""
        if self.cheap is None or self.target_reserve <= 0.0:
            return 0.0
        points = math.ceil(self.target_reserve * self.total_runs / self.runs_per_point - _EPS)
        return float(points * self.runs_per_point)

    # ---- arithmetic --------------------------------------------------------------------
    def run_cost(self, fidelity: str) -> float:
        """One run at ``fidelity`` in target-equivalent runs."""
        c = self.cost_per_run_s
        return c[fidelity] / c[self.target]

    def point_cost(self, fidelity: str) -> float:
        """One evaluation (``runs_per_point`` runs) at ``fidelity`` in target-equivalent runs."""
        c = self.cost_per_run_s
        return self.runs_per_point * c[fidelity] / c[self.target]

    def spent(self, points: Sequence[Evaluation]) -> float:
        """Target-equivalent runs of ``points``."""
        c = self.cost_per_run_s
        return sum(p.n * c[p.fidelity] / c[self.target] for p in points)

    def runs_by_fidelity(self, points: Sequence[Evaluation]) -> dict[str, int]:
        """Runs of ``points`` per fidelity name."""
        return {f: sum(p.n for p in points if p.fidelity == f) for f in self.fidelities}

    def reserve_kept(self, points: Sequence[Evaluation]) -> float:
        """The reserve this search can keep: :attr:`reserve_runs`, cut to the whole target
        points the budget affords after the initial design (iteration-0 ``points``), so that
        a reserve never leaves budget unusable."""
        if self.reserve_runs <= 0.0:
            return 0.0
        left = self.total_runs - self.spent([p for p in points if p.iteration == 0])
        affordable = math.floor(left / self.runs_per_point + _EPS) * self.runs_per_point
        return float(min(self.reserve_runs, max(0, affordable)))

    def reserve_owed(self, points: Sequence[Evaluation]) -> float:
        """The part of :meth:`reserve_kept` not yet spent at the target fidelity after the
        initial design (target-equivalent runs)."""
        kept = self.reserve_kept(points)
        if kept <= 0.0:
            return 0.0
        after = sum(p.n for p in points if p.iteration > 0 and p.fidelity == self.target)
        return max(0.0, kept - after)

    def check_initial(self, points: Sequence[Evaluation]) -> None:
        """Check that the initial design ``points`` fit the budget.

        :raises InputError: when they cost more than ``total_runs``.
        """
        spent = self.spent(points)
        if spent > self.total_runs + _EPS:
            raise InputError(
                f"budget_runs = {self.total_runs:g} is smaller than the initial design's "
                f"{spent:.1f} target-equivalent runs"
            )
        kept = self.reserve_kept(points)
        if kept < self.reserve_runs:
            log.warning(
                "bo/budget: %.1f target-equivalent runs left after the initial design afford "
                "%.0f of the target-fidelity reserve of %.0f runs; the reserve is cut to that",
                self.total_runs - spent,
                kept,
                self.reserve_runs,
            )

    def _admits(self, fidelity: str, remaining: float, owed: float) -> bool:
        """One more evaluation at ``fidelity`` fits ``remaining`` runs with ``owed`` kept."""
        cost = self.point_cost(fidelity)
        if fidelity == self.target:
            return cost <= remaining + _EPS
        return cost <= remaining - owed + _EPS

    def allowed(self, points: Sequence[Evaluation]) -> tuple[str, ...]:
        """The fidelities one more evaluation may use: affordable, the cheap one within its
        share (``max_cheap_fraction``) and leaving the target's reserve still owed."""
        remaining, owed = self.total_runs - self.spent(points), self.reserve_owed(points)
        allowed = [f for f in self.fidelities if self._admits(f, remaining, owed)]
        if self.cheap is not None and self.cheap in allowed:
            cheap_spent = self.runs_by_fidelity(points)[self.cheap] * self.run_cost(self.cheap)
            limit = self.max_cheap_fraction * self.total_runs
            if cheap_spent + self.point_cost(self.cheap) > limit:
                allowed.remove(self.cheap)
        return tuple(allowed)

    def batch_q(self, points: Sequence[Evaluation], allowed: Sequence[str]) -> int:
        """Proposals to ask for (``fit_batch``: no more than the budget affords at the
        cheapest allowed fidelity)."""
        if not self.fit_batch or not allowed:
            return self.batch_size
        remaining = self.total_runs - self.spent(points)
        cheapest = min(self.point_cost(f) for f in allowed)
        return max(0, min(self.batch_size, math.floor(remaining / cheapest + _EPS)))

    def select(
        self,
        proposals: Sequence[Candidate],
        points: Sequence[Evaluation],
        evaluated: Mapping[Candidate, Any],
    ) -> list[Candidate]:
        """The proposals to evaluate: new (not in ``evaluated``, not repeated), of an allowed
        fidelity and affordable with the reserve kept, taken in order."""
        allowed = set(self.allowed(points))
        remaining = self.total_runs - self.spent(points)
        owed = self.reserve_owed(points)
        out: list[Candidate] = []
        for cand in proposals:
            fid = cand[0]
            if fid not in allowed or cand in evaluated or cand in out:
                continue
            if not self._admits(fid, remaining, owed):
                continue
            out.append(cand)
            cost = self.point_cost(fid)
            remaining -= cost
            if fid == self.target:
                owed = max(0.0, owed - cost)
        return out


@dataclass(frozen=True)
class LoopState(Generic[M, R]):
    """What an acquisition sees when it proposes one batch.

    :ivar iteration: 0 after the initial design, then 1, 2, ...
    :ivar model: the model fitted to every point.
    :ivar recommendation: the current recommendation.
    :ivar points: every evaluated point, in order.
    :ivar evaluated: every evaluated candidate, in order.
    :ivar fidelities: the fidelities a proposal may use now (budget, cheap share, reserve).
    :ivar q: proposals wanted.
    :ivar seed: seed of this iteration's QMC samples and optimiser restarts.
    :ivar budget: the priced budget.
    """

    iteration: int
    model: M
    recommendation: R
    points: tuple[Any, ...]
    evaluated: tuple[Candidate, ...]
    fidelities: tuple[str, ...]
    q: int
    seed: int
    budget: Budget


@dataclass(frozen=True)
class LoopIteration(Generic[R]):
    """The search state after one fit.

    :ivar iteration: 0 after the initial design, then 1, 2, ...
    :ivar n_points: points evaluated so far.
    :ivar spent: target-equivalent runs so far.
    :ivar runs: runs so far per fidelity.
    :ivar recommendation: the recommendation of this fit.
    :ivar proposed: the candidates to evaluate next (empty at the end).
    :ivar stop_reason: why the search stops here (``""``: it goes on).
    """

    iteration: int
    n_points: int
    spent: float
    runs: dict[str, int]
    recommendation: R
    proposed: tuple[Candidate, ...]
    stop_reason: str = ""


@dataclass(frozen=True, eq=False)
class LoopResult(Generic[P, M, R]):
    """What :func:`run_loop` returns.

    :ivar points: every evaluated point, in order.
    :ivar evaluated: their candidates.
    :ivar iterations: the search state after each fit.
    :ivar model: the last model (fitted to every point).
    :ivar recommendation: its recommendation.
    :ivar stop_reason: ``"converged"``, ``"budget"`` or ``"no new candidates"``.
    :ivar budget: the priced budget.
    """

    points: tuple[P, ...]
    evaluated: tuple[Candidate, ...]
    iterations: tuple[LoopIteration[R], ...]
    model: M
    recommendation: R
    stop_reason: str
    budget: Budget

    @property
    def spent(self) -> float:
        """Target-equivalent runs spent."""
        return self.budget.spent(self.points)

    @property
    def runs(self) -> dict[str, int]:
        """Runs spent per fidelity."""
        return self.budget.runs_by_fidelity(self.points)


def run_loop(
    initial: Sequence[Candidate],
    evaluate: Callable[[Candidate, int], P],
    fit: Callable[[Sequence[P]], M],
    recommend: Callable[[M, Sequence[P], Sequence[Candidate]], R],
    acquisition: Callable[[LoopState[M, R]], Sequence[Candidate]],
    budget: Budget | Callable[[Sequence[P]], Budget],
    *,
    snap: Callable[[Candidate], Candidate] = lambda c: c,
    converged: Callable[[R], bool] | None = None,
    rng_seed: int = 0,
    on_iteration: Callable[[LoopIteration[R]], None] | None = None,
) -> LoopResult[P, M, R]:
    """Run one Bayesian optimisation (module docstring for the parts and the steps).

    :param initial: the initial design's candidates, evaluated in order at iteration 0
        (already snapped; a repeated one is evaluated once).
    :param evaluate: ``(candidate, iteration) -> point`` (a Monte Carlo estimate).
    :param fit: ``points -> model``.
    :param recommend: ``(model, points, evaluated candidates) -> recommendation``.
    :param acquisition: ``LoopState -> candidates`` (one batch; snapped and filtered here).
    :param budget: a :class:`Budget`, or a function of the initial design's points that
        returns one (costs measured from them).
    :param snap: rounds a proposal to the space's resolution.
    :param converged: stop when this is true of a recommendation (default: never).
    :param rng_seed: seeds torch and the acquisition per iteration.
    :param on_iteration: called with each :class:`LoopIteration`.
    :raises InputError: when the initial design costs more than the budget.
    """
    points: list[P] = []
    evaluated: dict[Candidate, None] = {}  # insertion-ordered: order never depends on hashing

    def run(cands: Sequence[Candidate], iteration: int) -> None:
        for cand in cands:
            if cand in evaluated:
                continue
            points.append(evaluate(cand, iteration))
            evaluated[cand] = None

    run(initial, 0)
    priced = budget(points) if callable(budget) and not isinstance(budget, Budget) else budget
    assert isinstance(priced, Budget)
    priced.check_initial(points)
    iterations: list[LoopIteration[R]] = []
    iteration = 0
    while True:
        seed = rng_seed * 100_003 + iteration
        torch.manual_seed(seed)
        model = fit(points)
        rec = recommend(model, points, tuple(evaluated))
        allowed = priced.allowed(points)
        proposed: list[Candidate] = []
        stop_reason = ""
        if converged is not None and converged(rec):
            stop_reason = "converged"
        elif not allowed:
            stop_reason = "budget"
        else:
            state = LoopState(
                iteration=iteration,
                model=model,
                recommendation=rec,
                points=tuple(points),
                evaluated=tuple(evaluated),
                fidelities=allowed,
                q=priced.batch_q(points, allowed),
                seed=seed,
                budget=priced,
            )
            raw = [snap(c) for c in acquisition(state)]
            proposed = priced.select(raw, points, evaluated)
            if not proposed:
                stop_reason = "no new candidates"
        record = LoopIteration(
            iteration=iteration,
            n_points=len(points),
            spent=priced.spent(points),
            runs=priced.runs_by_fidelity(points),
            recommendation=rec,
            proposed=tuple(proposed),
            stop_reason=stop_reason,
        )
        iterations.append(record)
        if on_iteration is not None:
            on_iteration(record)
        if stop_reason:
            return LoopResult(
                points=tuple(points),
                evaluated=tuple(evaluated),
                iterations=tuple(iterations),
                model=model,
                recommendation=rec,
                stop_reason=stop_reason,
                budget=priced,
            )
        iteration += 1
        run(proposed, iteration)
