"""Ground truth for the optimiser: every close time of a grid on the same runs.

:func:`grid_search` estimates P[success] at each close time of a grid with sample indices
``0 .. n-1`` of one seed (common random numbers, as :func:`~surrogates.optimise.optimise_close_time`
uses), so the two can be compared run for run: where BO lands relative to the grid optimum
and at what cost.

With capture's own simulator (``simulator=None``) and ``branching=True`` each sample flies
once and branches into every close time (:func:`capture.branching.simulate_close_times`,
bit-identical outcomes); those runs are serial in this process (the runner is not used).
Otherwise each close time is one :func:`reliability.estimate` on the runner.  Either way the
runs go to the store under the same (study, rule id ``fixed:<t>``) keys ``estimate`` uses, so
a grid and an optimisation with the same study name and seed share runs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from capture.branching import simulate_close_times
from capture.scenario import Scenario
from capture.validation import MAX_RUNS, check_int
from reliability.context import MonteCarlo, monte_carlo_or_default
from reliability.estimate import SuccessEstimate, estimate, rule_id_for, study_arguments

__all__ = ["GridResult", "grid_search"]


@dataclass(frozen=True, eq=False)
class GridResult:
    """Estimates at every grid close time (same runs, by sample index).

    :ivar close_times_s: the grid (s), ascending.
    :ivar estimates: one :class:`SuccessEstimate` per close time.
    :ivar best_close_time_s: close time of the largest p-hat (the earliest on ties).
    :ivar runs: total runs (``len(grid) * n``).
    :ivar branching: whether shared flight was reused.
    """

    close_times_s: tuple[float, ...]
    estimates: tuple[SuccessEstimate, ...] = field(repr=False)
    best_close_time_s: float
    runs: int
    branching: bool

    @property
    def best(self) -> SuccessEstimate:
        return self.estimates[self.close_times_s.index(self.best_close_time_s)]

    def to_dict(self) -> dict[str, Any]:
        def nan_none(v: float) -> float | None:
            return v if math.isfinite(v) else None

        return {
            "close_times_s": list(self.close_times_s),
            "best_close_time_s": self.best_close_time_s,
            "runs": self.runs,
            "branching": self.branching,
            "points": [
                {
                    "close_time_s": t,
                    "k": e.k,
                    "n": e.n,
                    "p_hat": e.p_hat,
                    "ci_exact": list(e.ci_exact),
                    "mean_cqi": nan_none(e.cqi["mean"].value),
                }
                for t, e in zip(self.close_times_s, self.estimates, strict=True)
            ],
        }


def grid_search(
    scenario: Scenario | None,
    close_times_s: Sequence[float],
    n: int,
    seed: int = 0,
    *,
    mc: MonteCarlo | None = None,
    branching: bool = True,
) -> GridResult:
    """Estimate P[success] at each close time with runs ``0 .. n-1`` of ``seed``.

    :param scenario: the scenario of every run (None: nominal).
    :param close_times_s: grid of close times (s), each in [0, close deadline]; sorted and
        de-duplicated.
    :param n: runs per close time (>= 1).
    :param seed: study seed.
    :param mc: where the runs go (:class:`reliability.MonteCarlo`; its runner serves the
        non-branching path, its store is shared with :func:`reliability.estimate`, study name
        default ``"bo"``; no simulator: capture's own, which allows branching).
    :param branching: reuse shared flight when the simulator is capture's own.
    :raises ValueError: on an empty grid or a close time out of range.
    """
    mc = monte_carlo_or_default(mc)
    config = mc.capture_config
    study = mc.study_name("bo")
    scenario = scenario if scenario is not None else Scenario()
    times = sorted({float(t) for t in close_times_s})
    if not times:
        raise ValueError("close_times_s is empty: give at least one close time (s)")
    deadline = config.closing.close_deadline_s
    for t in times:
        if not (math.isfinite(t) and 0.0 <= t <= deadline):
            raise ValueError(
                f"close_times_s entry {t!r} is outside the allowed range [0, {deadline:g}] s"
            )
    n = check_int("n", n, minimum=1, maximum=MAX_RUNS)
    use_branching = branching and mc.simulator is None
    with mc.opened() as ctx:
        branched: dict[float, SuccessEstimate] = {}
        if use_branching:
            branched = _branch_runs(scenario, times, n, seed, ctx.replace(study=study))
        ests = []
        for t in times:
            if t in branched:
                ests.append(branched[t])
                continue
            ests.append(estimate(t, scenario, n=n, seed=seed, mc=ctx.replace(study=study)))
        p = np.array([e.p_hat for e in ests])
        best = times[int(np.argmax(p))]
        return GridResult(tuple(times), tuple(ests), best, len(times) * n, use_branching)


def _branch_runs(
    scenario: Scenario,
    times: list[float],
    n: int,
    seed: int,
    mc: MonteCarlo,
) -> dict[float, SuccessEstimate]:
    """Run the missing samples by branching and store them; without a store, return the
    estimates directly (with one, return {} and let :func:`estimate` load them).

    ``mc`` is the opened context, with the grid's study name and no simulator (capture's own
    physics, which branching flies)."""
    config, uncertainty, db = mc.capture_config, mc.noise, mc.result_store
    rids = [rule_id_for(t, None, required=True) for t in times]
    done: dict[str, set[int]] = {rid: set() for rid in rids}
    study_id = ""
    if db is not None:
        study_id = db.open_study(**study_arguments(scenario, seed, mc))
        done = {rid: db.completed(study_id, rid) for rid in rids}
        missing = sum(n - len(done[rid] & set(range(n))) for rid in rids)
        if missing:  # refused before any simulation on a store that cannot be written
            db.require_runnable(study_id, f"{missing} grid runs are not in it")
    outcomes: dict[str, list[Any]] = {rid: [] for rid in rids}
    for i in range(n):
        todo = [j for j, rid in enumerate(rids) if i not in done[rid]]
        if not todo:
            continue
        outs = simulate_close_times(
            scenario, [times[j] for j in todo], seed, i, config=config, uncertainty=uncertainty
        )
        for j, out in zip(todo, outs, strict=True):
            if db is not None:
                db.add(study_id, rids[j], [out])
            else:
                outcomes[rids[j]].append(out)
    if db is not None:
        return {}
    return {
        t: SuccessEstimate.from_outcomes(
            outcomes[rid],
            rid,
            cqi_threshold=config.cqi.threshold,
            bootstrap_seed=seed,
            stop_reason="fixed budget",
        )
        for t, rid in zip(times, rids, strict=True)
    }
