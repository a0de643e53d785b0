"""The settings of one design optimisation (:func:`surrogates.optimise_design`; issue 15).

:class:`DesignBOSettings` plays the part :class:`surrogates.BOSettings` plays for the close
time: the problem form, the budget and its split, seeds, confirmation and the acquisition
optimiser's options, in one validated frozen record instead of twenty keywords::

    settings = DesignBOSettings(problem="rbdo", target=0.9, budget_runs=600)
    res = optimise_design(space, settings=settings, high=high, low=low, mc=MonteCarlo(...))
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Literal

from capture.validation import MAX_RUNS, InputError, check_choice, check_float, check_int

__all__ = ["DesignBOSettings", "Method", "Problem"]

Problem = Literal["max_reliability", "rbdo"]
Method = Literal["multi_fidelity", "single_fidelity"]

#: Largest seed (numpy's SeedSequence takes any non-negative int; this keeps it in int64).
_MAX_SEED = 2**63 - 1


def _open_unit(name: str, value: object) -> float:
    """A probability strictly between 0 and 1."""
    v = check_float(name, value, minimum=0.0, maximum=1.0, exclusive_minimum=True)
    if v >= 1.0:
        raise InputError(f"{name} = {v!r}: expected a finite number in (0, 1)")
    return v


@dataclass(frozen=True)
class DesignBOSettings:
    """The settings of one design optimisation (module docstring of
    :mod:`surrogates.multifidelity` for the algorithm).

    :param problem: ``"max_reliability"`` (maximise P[success]) or ``"rbdo"`` (minimise the
        launch energy subject to P[success] >= ``target``).
    :param target: RBDO: required P[success], in (0, 1).
    :param method: ``"multi_fidelity"`` (needs a low fidelity) or ``"single_fidelity"``.
    :param budget_runs: search budget in target-fidelity-equivalent runs (confirmation
        excluded); at least the initial design's.
    :param runs_per_point: runs per evaluation (common random numbers: indices 0..n-1).
    :param batch_size: proposals per iteration (q; one per worker).
    :param n_initial_low: cheap-fidelity points of the initial Sobol design (multi-fidelity;
        default ``max(4, 2 dim + 2)``).
    :param n_initial_high: target-fidelity points of the initial design (default:
        multi-fidelity 2, single-fidelity ``max(4, dim + 2)``).
    :param seed: study seed of the search runs.
    :param confirm_n: fresh target-fidelity runs confirming the result (0: none).
    :param confirm_seed: their seed (default ``seed + 1``).
    :param rng_seed: seeds the Sobol designs, the acquisition optimiser and torch.
    :param feasibility_level: RBDO: the recommendation needs ``P[P(x) >= target] >=`` this.
    :param resolution: unit-cube rounding of proposals (an evaluated (design, fidelity) is
        never rerun: with common random numbers it would repeat the same runs).
    :param num_restarts: ``optimize_acqf`` restarts.
    :param raw_samples: raw samples for its initial conditions.
    :param num_fantasies: fantasies of qMFKG / multi-fidelity MES.
    :param mc_samples: QMC samples of qLogNEI.
    :param max_low_fraction: multi-fidelity: at most this fraction of the budget on the cheap
        fidelity; past it the acquisition is asked at the target fidelity only.
    :param high_reserve: multi-fidelity: this fraction of the budget, in [0, 1), rounded up
        to whole target-fidelity points, is kept for target-fidelity evaluations *after* the
        initial design: the cheap fidelity is refused whenever it would eat into what is
        still owed, so a search that ends on its budget has spent at least that much on the
        target fidelity after its initial design (:class:`surrogates.loop.Budget`).  0: no
        reserve (every search before issue 31 item 4; the committed design study).
    :param acquisition: the multi-fidelity max-reliability acquisition: ``"mes"`` (cost-weighted
        multi-fidelity max-value entropy search) or ``"kg"`` (qMFKG); RBDO always uses qMFKG.
    :param torch_num_threads: torch threads during the search (default 1; None: unchanged).
    """

    problem: Problem = "max_reliability"
    target: float = 0.9
    method: Method = "multi_fidelity"
    budget_runs: float = 600.0
    runs_per_point: int = 20
    batch_size: int = 2
    n_initial_low: int | None = None
    n_initial_high: int | None = None
    seed: int = 0
    confirm_n: int = 100
    confirm_seed: int | None = None
    rng_seed: int = 0
    feasibility_level: float = 0.9
    resolution: float = 1e-3
    num_restarts: int = 4
    raw_samples: int = 64
    num_fantasies: int = 8
    mc_samples: int = 128
    max_low_fraction: float = 0.9
    high_reserve: float = 0.2
    acquisition: Literal["mes", "kg"] = "mes"
    torch_num_threads: int | None = 1

    def replace(self, **changes: Any) -> DesignBOSettings:
        """A copy with fields replaced."""
        return dataclasses.replace(self, **changes)

    @property
    def multi_fidelity(self) -> bool:
        return self.method == "multi_fidelity"

    def checked(self, dim: int) -> DesignBOSettings:
        """These settings validated for a design space of ``dim`` searched variables, with
        ``n_initial_low``, ``n_initial_high`` and ``confirm_seed`` filled in.

        :raises InputError: naming the field, its value and the allowed range.
        """
        check_choice("problem", self.problem, ("max_reliability", "rbdo"))
        check_choice("method", self.method, ("multi_fidelity", "single_fidelity"))
        check_choice("acquisition", self.acquisition, ("mes", "kg"))
        mf = self.multi_fidelity
        count = {"minimum": 1, "maximum": MAX_RUNS}
        seed = check_int("seed", self.seed, minimum=0, maximum=_MAX_SEED)
        n_low = (
            (max(4, 2 * dim + 2) if self.n_initial_low is None else self.n_initial_low) if mf else 0
        )
        n_high = (
            (2 if mf else max(4, dim + 2)) if self.n_initial_high is None else self.n_initial_high
        )
        for name in ("num_restarts", "raw_samples", "num_fantasies", "mc_samples"):
            check_int(name, getattr(self, name), minimum=1, maximum=100_000)
        if self.torch_num_threads is not None:
            check_int("torch_num_threads", self.torch_num_threads, minimum=1, maximum=1024)
        reserve = check_float("high_reserve", self.high_reserve, minimum=0.0, maximum=1.0)
        if reserve >= 1.0:
            raise InputError(f"high_reserve = {reserve!r}: expected a finite number in [0, 1)")
        out = self.replace(
            high_reserve=reserve,
            target=_open_unit("target", self.target),
            budget_runs=check_float(
                "budget_runs",
                self.budget_runs,
                minimum=0.0,
                maximum=MAX_RUNS,
                exclusive_minimum=True,
            ),
            runs_per_point=check_int("runs_per_point", self.runs_per_point, **count),
            batch_size=check_int("batch_size", self.batch_size, minimum=1, maximum=1024),
            n_initial_low=check_int("n_initial_low", n_low, **count) if mf else 0,
            n_initial_high=check_int("n_initial_high", n_high, **count),
            seed=seed,
            confirm_n=check_int("confirm_n", self.confirm_n, minimum=0, maximum=MAX_RUNS),
            confirm_seed=(
                seed + 1
                if self.confirm_seed is None
                else check_int("confirm_seed", self.confirm_seed, minimum=0, maximum=_MAX_SEED)
            ),
            rng_seed=check_int("rng_seed", self.rng_seed, minimum=0, maximum=_MAX_SEED),
            feasibility_level=_open_unit("feasibility_level", self.feasibility_level),
            resolution=_open_unit("resolution", self.resolution),
            max_low_fraction=_open_unit("max_low_fraction", self.max_low_fraction),
        )
        if mf and reserve > 0.0:
            # the initial design's target-fidelity runs and the reserve must fit the budget
            # (the cheap fidelity's share of the initial design is priced from its runs)
            rpp, budget = out.runs_per_point, out.budget_runs
            kept = math.ceil(reserve * budget / rpp - 1e-9) * rpp
            first = n_high * rpp
            if first + kept > budget + 1e-9:
                raise InputError(
                    f"high_reserve = {reserve!r} keeps {kept} target-fidelity runs, which with "
                    f"the initial design's {n_high} x {rpp} = {first} exceed budget_runs = "
                    f"{budget:g}: lower high_reserve or raise budget_runs"
                )
        return out
