"""The one BO loop (surrogates.loop): its budget and reserve arithmetic, a synthetic 1-D problem
whose optimum is known, and the target-fidelity reserve on the synthetic two-fidelity problem."""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

import surrogates.multifidelity as multifidelity
import surrogates.optimise as optimise
from capture import Scenario
from capture.config import preset
from capture.validation import InputError
from reliability import MonteCarlo
from surrogates.design import DesignSpace
from surrogates.loop import TARGET, Budget, Candidate, LoopState, run_loop
from surrogates.mf_acquisition import ProposalContext, Proposals
from surrogates.mf_model import LOW_S, TARGET_S
from surrogates.models import SuccessGP
from surrogates.multifidelity import DesignBOSettings, Fidelity, optimise_design
from surrogates.optimise import (
    BOSettings,
    CloseTimeSpace,
    _incumbent,
    _propose,
    log_noisy_expected_improvement,
    optimise_close_time,
)
from surrogates.synthetic import BumpSimulator
from surrogates.synthetic_design import DesignBumpSimulator


@dataclass(frozen=True)
class _Pt:
    """A minimal evaluated point (what the loop reads of one)."""

    iteration: int
    fidelity: str
    n: int
    x: float = 0.0
    k: int = 0


# ------------------------------------------------------------------------------ the budget
def test_reserve_is_rounded_up_to_whole_target_points_and_needs_a_cheap_fidelity() -> None:
    b = Budget(100.0, 10, cheap="low", cost_per_run_s={"low": 0.25}, target_reserve=0.25)
    assert b.reserve_runs == 30.0  # 25 runs -> 3 points of 10
    assert Budget(100.0, 10, target_reserve=0.25).reserve_runs == 0.0  # one fidelity
    assert b.point_cost("low") == 2.5 and b.point_cost(TARGET) == 10.0


def test_the_cheap_fidelity_is_refused_while_the_reserve_is_owed() -> None:
    b = Budget(100.0, 10, cheap="low", cost_per_run_s={"low": 0.5}, target_reserve=0.2)
    initial = [_Pt(0, "low", 10)] * 4 + [_Pt(0, TARGET, 10)] * 2  # 20 + 20 = 40 spent
    assert b.spent(initial) == 40.0 and b.reserve_owed(initial) == 20.0
    assert b.allowed(initial) == (TARGET, "low")
    # 35 spent on low after the initial design: 25 left, 20 owed -> one more cheap point (5)
    pts = initial + [_Pt(1, "low", 10)] * 7
    assert b.allowed(pts) == (TARGET, "low")
    pts = [*pts, _Pt(2, "low", 10)]  # 20 left, 20 owed: the cheap one would eat into it
    assert b.allowed(pts) == (TARGET,)
    pts = pts + [_Pt(3, TARGET, 10)] * 2  # the reserve is spent: the cheap one may go on
    assert b.reserve_owed(pts) == 0.0 and b.allowed(pts) == ()  # ... but nothing is left


def test_a_batch_keeps_the_reserve_point_by_point() -> None:
    b = Budget(
        50.0, 10, batch_size=4, cheap="low", cost_per_run_s={"low": 0.75}, target_reserve=0.3
    )
    pts = [_Pt(0, TARGET, 10)] * 2  # 30 left, 20 owed: one cheap point (7.5) fits, two do not
    props: list[Candidate] = [("low", (0.1,)), ("low", (0.2,)), (TARGET, (0.3,)), ("low", (0.1,))]
    assert b.select(props, pts, {}) == [("low", (0.1,)), (TARGET, (0.3,))]
    # an evaluated candidate or a repeat is never proposed again
    assert b.select([(TARGET, (0.5,)), (TARGET, (0.5,))], pts, {(TARGET, (0.5,)): None}) == []


def test_a_single_fidelity_batch_is_cut_to_what_the_budget_affords() -> None:
    b = Budget(100.0, 20, batch_size=4)
    pts = [_Pt(0, TARGET, 20)] * 3
    assert b.allowed(pts) == (TARGET,) and b.batch_q(pts, b.allowed(pts)) == 2
    assert b.replace(fit_batch=False).batch_q(pts, (TARGET,)) == 4
    assert b.allowed([*pts, *[_Pt(1, TARGET, 20)] * 2]) == ()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"total_runs": 0}, r"total_runs = 0: expected a finite number in \(0, "),
        ({"runs_per_point": 0}, r"runs_per_point = 0: expected an integer in \[1, "),
        ({"target_reserve": 1.0}, r"target_reserve = 1.0: expected a finite number in \[0, 1\)"),
        ({"max_cheap_fraction": 0.0}, r"max_cheap_fraction = 0.0: expected a finite number"),
        ({"cheap": "low"}, "cost_per_run_s has no cost for the cheap fidelity 'low'"),
        ({"cheap": TARGET}, "cheap = 'target': expected a fidelity other than the target"),
    ],
)
def test_bad_budget_names_field_value_and_range(kwargs: dict[str, Any], message: str) -> None:
    args: dict[str, Any] = {"total_runs": 100.0, "runs_per_point": 10, **kwargs}
    with pytest.raises(InputError, match=message):
        Budget(**args)


def test_a_reserve_is_cut_to_what_the_budget_affords_after_the_initial_design() -> None:
    """A reserve never leaves budget unusable: with 10 runs left after the initial design and
    target points of 20, the reserve is 0 and the cheap fidelity may use the 10."""
    b = Budget(80.0, 20, cheap="low", cost_per_run_s={"low": 0.25}, target_reserve=0.2)
    initial = [_Pt(0, "low", 20)] * 6 + [_Pt(0, TARGET, 20)] * 2  # 30 + 40 = 70 spent
    assert b.reserve_runs == 20.0 and b.reserve_kept(initial) == 0.0
    assert b.allowed(initial) == ("low",)
    wide = b.replace(total_runs=100.0)  # 30 left: one target point (20) of the 20 kept
    assert wide.reserve_kept(initial) == 20.0 and wide.allowed(initial) == (TARGET, "low")


def test_an_initial_design_over_the_budget_is_refused() -> None:
    b = Budget(30.0, 20)
    with pytest.raises(InputError, match=r"budget_runs = 30 is smaller than the initial design"):
        b.check_initial([_Pt(0, TARGET, 20)] * 2)


# ------------------------------------------------------------------------------ 1-D problem
#: A known 1-D success curve: P(t) = 0.05 + 0.9 exp(-((t - 17.3) / 2)^2 / 2), t in [5, 30] s.
PEAK_S, WIDTH_S, P_MIN, P_MAX = 17.3, 2.0, 0.05, 0.95


def _p(t: float) -> float:
    return P_MIN + (P_MAX - P_MIN) * math.exp(-0.5 * ((t - PEAK_S) / WIDTH_S) ** 2)


@dataclass(frozen=True)
class _Estimate:
    """A binomial estimate of one close time (what the close-time GP is fitted to)."""

    iteration: int
    close_time_s: float
    k: int
    n: int
    fidelity: str = TARGET


def _one_d_search(seed: int) -> Any:
    """The loop wired by hand from the close-time parts on a known curve: 1-D Latin hypercube,
    SuccessGP, qLogNEI, a 200-run budget, seeded binomial draws (no simulator, no store)."""
    bounds = (5.0, 30.0)
    space = CloseTimeSpace(bounds, 0.01)
    bo = BOSettings(num_restarts=4, raw_samples=64, mc_samples=128)
    rng = np.random.default_rng(seed)
    grid = np.linspace(*bounds, 201)

    def evaluate(cand: Candidate, iteration: int) -> _Estimate:
        (t,) = cand[1]
        return _Estimate(iteration, t, int(rng.binomial(20, _p(t))), 20)

    def fit(points: Sequence[_Estimate]) -> SuccessGP:
        return SuccessGP(bounds).fit(
            [p.close_time_s for p in points], [p.k for p in points], [p.n for p in points]
        )

    def propose(state: LoopState[SuccessGP, Any]) -> list[Candidate]:
        ts = _propose(state.model, bounds, state.q, state.seed, bo, log_noisy_expected_improvement)
        return [(TARGET, (t,)) for t in ts]

    return run_loop(
        space.initial_design(4, seed),
        evaluate,
        fit,
        lambda gp, points, _evaluated: _incumbent(gp, points, grid),  # type: ignore[arg-type]
        propose,
        Budget(total_runs=200, runs_per_point=20, batch_size=2),
        snap=space.snap,
        rng_seed=seed,
    )


@pytest.mark.slow  # Bayesian optimisation (GP fits)
def test_the_loop_finds_the_known_optimum_of_a_1d_problem() -> None:
    for seed in range(3):
        res = _one_d_search(seed)
        best_t = res.recommendation[0]
        assert res.stop_reason == "budget" and res.spent == 200.0
        # measured: 17.57, 17.33, 17.63 s (true P 0.94-0.95) from 10 points of 20 runs
        assert abs(best_t - PEAK_S) < 1.0, (seed, best_t)
        assert _p(best_t) >= P_MAX - 0.05, (seed, best_t)


def test_both_optimisers_are_the_one_loop(monkeypatch: pytest.MonkeyPatch) -> None:
    """optimise_close_time and optimise_design run surrogates.loop.run_loop (one engine)."""
    calls: list[str] = []

    def spy(module: Any, name: str) -> None:
        inner = module.run_loop

        def wrapped(*args: Any, **kwargs: Any) -> Any:
            calls.append(name)
            return inner(*args, **kwargs)

        monkeypatch.setattr(module, "run_loop", wrapped)

    spy(optimise, "close time")
    spy(multifidelity, "design")
    bo = BOSettings(
        bounds_s=(10.0, 20.0), budget_runs=40, runs_per_point=10, n_initial=4, confirm_n=0
    )
    res = optimise_close_time(Scenario(), bo, mc=MonteCarlo(simulator=BumpSimulator()))
    assert res.stop_reason == "budget" and res.runs_used == 40
    space = DesignSpace(
        speed_scale=(0.6, 1.4),
        launch_angle_deg=(34.06, 34.06),
        close_force_n=(50.0, 50.0),
        close_time_s=(8.0, 25.0),
    )
    high = Fidelity("high", preset("full"), simulator=DesignBumpSimulator(), cost_per_run_s=4.0)
    settings = DesignBOSettings(method="single_fidelity", budget_runs=40.0, runs_per_point=10)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        optimise_design(space, settings=settings.replace(confirm_n=0), high=high)
    assert calls == ["close time", "design"]


# ------------------------------------------------------------------------------ the reserve
SPACE_2D = DesignSpace(
    speed_scale=(0.6, 1.4),
    launch_angle_deg=(34.06, 34.06),
    close_force_n=(50.0, 50.0),
    close_time_s=(8.0, 25.0),
)
HIGH_SIM = DesignBumpSimulator()
HIGH = Fidelity("high", preset("full"), simulator=HIGH_SIM, cost_per_run_s=4.0)
LOW = Fidelity("low", preset("full"), simulator=HIGH_SIM.low_fidelity(), cost_per_run_s=1.0)


def _mf(seed: int, reserve: float, budget: float = 300.0, acquisition: Any = None) -> Any:
    settings = DesignBOSettings(
        budget_runs=budget,
        runs_per_point=20,
        seed=seed,
        rng_seed=seed,
        confirm_n=0,
        high_reserve=reserve,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return optimise_design(
            SPACE_2D, settings=settings, high=HIGH, low=LOW, acquisition=acquisition
        )


def _high_after_initial(res: Any) -> int:
    return sum(p.n for p in res.points if p.iteration > 0 and p.fidelity == "high")


def _cheap_first(ctx: ProposalContext) -> Proposals:
    """An acquisition that always prefers the cheap model (the committed design study's
    failure: it never returned to the full net): random designs at ``s = 0`` whenever the
    budget allows it, at the target fidelity only when it does not."""
    rng = np.random.default_rng(ctx.seed)
    s = LOW_S if LOW_S in ctx.fidelities_s else TARGET_S
    return [(rng.random(ctx.space.dim), s) for _ in range(ctx.q)]


@pytest.mark.slow  # four multi-fidelity searches (~25 s of CPU)
def test_the_reserve_holds_against_an_acquisition_that_wants_only_the_cheap_model() -> None:
    """Whatever the acquisition proposes, a search that ends on its budget spent at least
    ``high_reserve`` of it (0.3 of 300 target-equivalent runs, rounded up to whole points:
    100) on the target fidelity after its initial design; without the reserve, nothing."""
    for seed in range(2):
        base = _mf(seed, 0.0, acquisition=_cheap_first)
        assert base.stop_reason == "budget" and _high_after_initial(base) == 0
        assert "high_reserve" not in base.settings  # as recorded before the reserve existed
        res = _mf(seed, 0.3, acquisition=_cheap_first)
        assert res.stop_reason == "budget", seed
        assert res.spent_equivalent_runs <= 300.0 + 1e-9
        assert _high_after_initial(res) >= 0.3 * 300.0, (seed, res.runs)
        assert _high_after_initial(res) == 100  # 5 points of 20: the reserve, no more
        assert res.settings["high_reserve"] == 0.3
        # the cheap model got the rest of the budget, less than one cheap point left over
        assert 300.0 - res.spent_equivalent_runs < 20 * 0.25


@pytest.mark.slow  # four multi-fidelity searches (MES)
def test_the_reserve_holds_with_the_default_acquisition() -> None:
    for seed in range(2):
        res = _mf(seed, 0.3)
        assert res.stop_reason == "budget", seed
        assert _high_after_initial(res) >= 0.3 * 300.0, (seed, res.runs)


def test_a_reserve_the_budget_cannot_hold_is_refused_before_any_run() -> None:
    with pytest.raises(InputError, match=r"high_reserve = 0.5 keeps 60 target-fidelity runs"):
        DesignBOSettings(budget_runs=90.0, runs_per_point=20, high_reserve=0.5).checked(2)
    with pytest.raises(InputError, match=r"high_reserve = 1.0: expected a finite number in"):
        DesignBOSettings(high_reserve=1.0).checked(2)
    # single-fidelity: every evaluation is at the target fidelity, nothing to reserve
    DesignBOSettings(
        method="single_fidelity", budget_runs=90.0, runs_per_point=20, high_reserve=0.5
    ).checked(2)
