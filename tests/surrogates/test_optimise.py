"""Bayesian optimisation of the close time (surrogates.optimise) on a synthetic closing model."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from capture import Scenario
from capture.runspec import RunSpec
from capture.sim import CaptureOutcome
from reliability import MonteCarlo, ResultStore
from reliability.synthetic import RunSimulator
from surrogates.optimise import BOSettings, optimise_close_time
from surrogates.synthetic import BumpSimulator

BUMP = BumpSimulator(peak_s=16.0, width_s=2.5, p_max=0.95, p_min=0.05)
BOUNDS = (5.0, 30.0)
RUNS_PER_POINT = 20
N_POINTS = 8
#: Fast acquisition settings for tests.
FAST: dict[str, Any] = {"num_restarts": 4, "raw_samples": 64, "mc_samples": 128}
#: "Found the optimum": true P[success] within this of the true maximum.
WITHIN = 0.05


def _bo(seed: int, **kw: Any) -> Any:
    args: dict[str, Any] = {
        "bounds_s": BOUNDS,
        "budget_runs": N_POINTS * RUNS_PER_POINT,
        "runs_per_point": RUNS_PER_POINT,
        "batch_size": 2,
        "seed": seed,
        "rng_seed": seed,
        "simulator": BUMP,
        "n_initial": 4,
        "confirm_n": 0,
        **FAST,
    }
    args.update(kw)
    # the search's settings and where its runs go, as optimise_close_time takes them
    mc_fields = {f.name for f in dataclasses.fields(MonteCarlo)}
    mc = MonteCarlo(**{k: v for k, v in args.items() if k in mc_fields})
    settings = BOSettings(**{k: v for k, v in args.items() if k not in mc_fields})
    return optimise_close_time(Scenario(), settings, mc=mc)


def _random_search(seed: int) -> float:
    """Same budget: N_POINTS uniform close times, same runs each, pick the best p-hat."""
    rng = np.random.default_rng(10_000 + seed)
    times = rng.uniform(*BOUNDS, N_POINTS)
    best_t, best_k = times[0], -1
    for t in times:
        k = sum(BUMP(Scenario(), float(t), seed, i).success for i in range(RUNS_PER_POINT))
        if k > best_k:
            best_t, best_k = t, k
    return float(best_t)


@pytest.mark.slow  # Bayesian optimisation (GP fits)
def test_bo_beats_random_search_on_known_bump() -> None:
    seeds = range(10)
    bo_hits = rs_hits = 0
    for s in seeds:
        res = _bo(s)
        assert res.runs_used <= N_POINTS * RUNS_PER_POINT
        assert res.stop_reason in ("budget", "converged", "no new candidates")
        bo_hits += BUMP.p(res.best_close_time_s) >= BUMP.p_max - WITHIN
        rs_hits += BUMP.p(_random_search(s)) >= BUMP.p_max - WITHIN
    print(f"BO hits {bo_hits}/10, random search {rs_hits}/10")
    assert bo_hits >= 7, (bo_hits, rs_hits)
    assert bo_hits > rs_hits, (bo_hits, rs_hits)


def test_history_and_confirmation_on_fresh_runs() -> None:
    res = _bo(3, confirm_n=40)
    first = res.iterations[0]
    assert first.iteration == 0 and first.n_points == 4
    assert [p.iteration for p in res.points[:4]] == [0, 0, 0, 0]
    assert res.iterations[-1].incumbent_close_time_s == res.best_close_time_s
    for p in res.points:
        assert p.rule_id == f"fixed:{p.close_time_s!r}"
        assert p.p_hat == p.k / p.n
    conf = res.confirmation
    assert conf is not None and conf.n == 40
    assert conf.rule_id == f"fixed:{res.best_close_time_s!r}"
    # Fresh draws: the confirmation's runs use seed + 1, not the search's seed.
    assert {r["seed"] for r in conf.records} == {4}
    json.dumps(res.to_dict())  # JSON-able


class _Interrupting(RunSimulator):
    """Delegates to BUMP, counts calls and raises after ``fail_after`` (same study id)."""

    def __init__(self, fail_after: int | None = None) -> None:
        self.calls = 0
        self.fail_after = fail_after
        self.simulator_id = BUMP.simulator_id

    def simulate_run(self, run: RunSpec) -> CaptureOutcome:
        if self.fail_after is not None and self.calls >= self.fail_after:
            raise KeyboardInterrupt("simulated interruption")
        self.calls += 1
        return BUMP.simulate_run(run)


@pytest.mark.slow  # Bayesian optimisation (GP fits)
def test_resume_after_interruption_gives_same_answer(tmp_path: Path) -> None:
    reference = _bo(5, confirm_n=20)
    db = tmp_path / "bo.sqlite"
    first = _Interrupting(fail_after=110)  # mid-way through the BO iterations
    with pytest.raises(KeyboardInterrupt):
        _bo(5, confirm_n=20, store=db, simulator=first)
    with ResultStore(db) as store:
        stored = store.count()
    assert 0 < stored <= 110
    second = _Interrupting()
    resumed = _bo(5, confirm_n=20, store=db, simulator=second)
    assert second.calls == reference.runs_used + 20 - stored  # nothing redone
    assert resumed.best_close_time_s == reference.best_close_time_s
    assert [dataclasses.astuple(p) for p in resumed.points] == [
        dataclasses.astuple(p) for p in reference.points
    ]
    assert resumed.confirmation is not None and reference.confirmation is not None
    assert resumed.confirmation.k == reference.confirmation.k
    # A third run finds everything stored and simulates nothing.
    third = _Interrupting()
    again = _bo(5, confirm_n=20, store=db, simulator=third)
    assert third.calls == 0 and again.best_close_time_s == reference.best_close_time_s


def test_converged_stop_before_budget() -> None:
    flat = BumpSimulator(peak_s=16.0, width_s=2.5, p_max=0.0, p_min=0.0)
    res = _bo(0, simulator=flat, budget_runs=40 * RUNS_PER_POINT, tolerance=0.2)
    assert res.stop_reason == "converged"
    assert res.runs_used < 40 * RUNS_PER_POINT
    assert res.iterations[-1].max_gain < 0.2


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"bounds_s": (20.0, 20.0)}, r"bounds_s = \(20, 20\) is empty or inverted"),
        ({"bounds_s": (25.0, 10.0)}, r"bounds_s = \(25, 10\) is empty or inverted"),
        ({"bounds_s": (10.0, 61.0)}, r"bounds_s = \(10, 61\) must lie within \[0, 60\] s"),
        ({"bounds_s": (-1.0, 20.0)}, r"bounds_s = \(-1, 20\) must lie within \[0, 60\] s"),
        ({"bounds_s": (10.0,)}, r"bounds_s = \(10.0,\) must be two numbers"),
        (
            {"budget_runs": 79},
            r"budget_runs = 79 is smaller than the initial design: n_initial \* "
            r"runs_per_point = 4 \* 20 = 80",
        ),
        ({"runs_per_point": 0}, r"runs_per_point = 0: expected an integer in \[1, 1000000\]"),
        ({"tolerance": 0.0}, r"tolerance = 0.0 must be in \(0, 1\)"),
    ],
)
def test_bad_input(kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        _bo(0, **kwargs)
