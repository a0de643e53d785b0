"""reliability.estimate: SuccessEstimate, interval coverage, sequential stopping, common random
numbers, input validation.  Physics runs use the small net and a 0.5 s capture window."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.stats import binom, binomtest

from capture.config import CaptureConfig
from capture.scenario import DOE_BOUNDS, DoESampler, Scenario
from capture.uncertainty import run_seed_sequence
from reliability import SuccessEstimate, estimate
from reliability.context import MonteCarlo
from reliability.estimate import _worst_case_n, binomial_intervals, wilson_halfwidth
from reliability.synthetic import BernoulliSimulator, synthetic_outcome


# ----------------------------------------------------------------------------- DoE by index
def test_scenario_for_run_is_child_2_of_the_run_seed_sequence() -> None:
    sampler = DoESampler()
    s = sampler.scenario_for_run(7, 3)
    assert s == sampler.scenario_for_run(7, 3)  # deterministic
    assert s == DoESampler(method="uniform", seed=99).scenario_for_run(7, 3)  # study seed decides
    # The same stream as child 2 of run_seed_sequence(7, 3).spawn(3), disjoint from 0 and 1.
    child = run_seed_sequence(7, 3).spawn(3)[2]
    rng = np.random.default_rng(child)
    mask = DOE_BOUNDS.free_mask()
    lo, hi = DOE_BOUNDS.lower_vector(), DOE_BOUNDS.upper_vector()
    expected = lo.copy()
    expected[mask] = rng.uniform(lo[mask], hi[mask])
    np.testing.assert_array_equal(s.as_vector(), expected)
    noise_children = run_seed_sequence(7, 3).spawn(2)
    states = {tuple(c.generate_state(4)) for c in (*noise_children, child)}
    assert len(states) == 3
    # Different runs differ, all lie in seed Table 4, fixed dimensions keep their bound value.
    vectors = np.array([sampler.scenario_for_run(7, i).as_vector() for i in range(50)])
    assert len({tuple(v) for v in vectors}) == 50
    assert all(DOE_BOUNDS.contains(v) for v in vectors)
    np.testing.assert_array_equal(vectors[:, ~mask], np.tile(lo[~mask], (50, 1)))
    with pytest.raises(ValueError, match="sample_index must be a non-negative int"):
        sampler.scenario_for_run(0, -1)


# ----------------------------------------------------------------------------- the result type
def test_success_estimate_counts_intervals_and_cqi_statistics() -> None:
    # 10 runs: 6 successes; run 7 diverged; runs 8, 9 have CQI < 2 but the target outside.
    cqi = [1.1, 1.2, 1.3, 1.4, 1.5, 1.6, 2.5, float("nan"), 1.8, 1.9]
    outs = []
    for i, c in enumerate(cqi):
        outs.append(
            synthetic_outcome(
                3,
                i,
                success=i < 6,
                cqi=c,
                target_contained=i < 6,
                diverged=i == 7,
                n_locked=12 if i < 6 else 5,
                wall_time_s=2.0,
            )
        )
    est = SuccessEstimate.from_outcomes(list(reversed(outs)), "fixed:16.0", bootstrap_seed=1)
    assert (est.n, est.k, est.k_cqi_only, est.n_diverged, est.n_cqi) == (10, 6, 8, 1, 9)
    assert est.p_hat == 0.6 and est.p_cqi_only == 0.8
    cp = binomtest(6, 10).proportion_ci(method="exact")
    wi = binomtest(6, 10).proportion_ci(method="wilson")
    assert est.ci_exact == pytest.approx((cp.low, cp.high))
    assert est.ci_wilson == pytest.approx((wi.low, wi.high))
    finite = np.array([c for c in cqi if math.isfinite(c)])
    assert est.cqi["mean"].value == pytest.approx(finite.mean())
    assert est.cqi["median"].value == pytest.approx(np.median(finite))
    assert est.cqi["q95"].value == pytest.approx(np.quantile(finite, 0.95))
    for s in est.cqi.values():
        assert s.low <= s.value <= s.high
    assert est.n_locked_hist[12] == 6 and est.n_locked_hist[5] == 4 and sum(est.n_locked_hist) == 10
    assert len(est.n_locked_hist) == 13
    assert est.sample_indices == tuple(range(10))  # sorted by sample index
    assert est.wall_time_s == pytest.approx(20.0) and est.sim_time_s == pytest.approx(360.0)
    assert est.cpu_time_s == pytest.approx(20.0)  # synthetic runs declare CPU = wall time
    # A record stored before CPU time was kept has none: the total is unknown, not low.
    old = [o.to_dict() for o in outs]
    del old[4]["cpu_time_s"]
    est_old = SuccessEstimate.from_outcomes(old, "fixed:16.0", n_bootstrap=0)
    assert math.isnan(est_old.cpu_time_s) and est_old.to_dict()["cpu_time_s"] is None
    d = est.to_dict()
    assert json.loads(json.dumps(d, allow_nan=True))["k"] == 6 and len(d["records"]) == 10
    text = str(est)
    for part in ("fixed:16.0", "0.600", "Clopper-Pearson", "Wilson", "6/10", "diverged", "N_L"):
        assert part in text
    # Same bootstrap seed -> same intervals; repeated indices are refused.
    again = SuccessEstimate.from_outcomes(outs, "fixed:16.0", bootstrap_seed=1)
    assert again.cqi == est.cqi
    with pytest.raises(ValueError, match="repeated"):
        SuccessEstimate.from_outcomes([outs[0], outs[0]], "x")


def test_plot_draws_histogram_threshold_and_interval() -> None:
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    est = estimate(
        16.0, Scenario(), 30, n_bootstrap=100, mc=MonteCarlo(simulator=BernoulliSimulator(0.7))
    )
    fig = est.plot()
    hist_ax, p_ax = fig.axes
    assert any(abs(line.get_xdata()[0] - 2.0) < 1e-12 for line in hist_ax.get_lines())
    assert "P[success]" in hist_ax.get_title() and p_ax.get_ylabel() == "P[success]"
    import matplotlib.pyplot as plt

    plt.close(fig)


# ----------------------------------------------------------------------------- coverage
# (p, n) where the exact coverage of *both* 95% intervals is 94-97%: Wilson's coverage
# oscillates with n and dips to ~93% at some (p, n) (e.g. 0.2/40, 0.3/30), and Clopper–Pearson
# is conservative (up to 99% for small n and extreme p), so combos are picked from the exact
# coverage, which the test recomputes: a 2,000-repetition Monte Carlo estimate has a standard
# error of ~0.5 points, so 93-97% then holds with a wide margin.
COVERAGE_CASES = [(0.5, 30), (0.2, 50), (0.3, 200), (0.1, 200), (0.95, 40)]


def _exact_coverage(p: float, n: int) -> tuple[float, float]:
    cover = np.zeros(2)
    for k in range(n + 1):
        cp, wi = binomial_intervals(k, n)
        pmf = binom.pmf(k, n, p)
        cover += pmf * np.array([cp[0] <= p <= cp[1], wi[0] <= p <= wi[1]])
    return float(cover[0]), float(cover[1])


@pytest.mark.parametrize(("p", "n"), COVERAGE_CASES)
def test_interval_coverage_on_bernoulli_draws(p: float, n: int) -> None:
    exact_cp, exact_wilson = _exact_coverage(p, n)
    assert 0.95 <= exact_cp <= 0.99 and 0.94 <= exact_wilson <= 0.97  # why this (p, n)
    # k of 2,000 independent studies of n Bernoulli(p) runs (the estimate machinery is tested
    # below; here only the intervals are).
    reps = 2000
    ks = np.random.default_rng(np.random.SeedSequence(17, spawn_key=(n,))).binomial(n, p, reps)
    table = [binomial_intervals(k, n) for k in range(n + 1)]
    cp_cover = np.mean([table[k][0][0] <= p <= table[k][0][1] for k in ks])
    wilson_cover = np.mean([table[k][1][0] <= p <= table[k][1][1] for k in ks])
    assert 0.93 <= cp_cover <= 0.99, cp_cover
    assert 0.93 <= wilson_cover <= 0.97, wilson_cover
    # The Monte Carlo agrees with the exact coverage within 3.5 standard errors.
    se = math.sqrt(exact_wilson * (1 - exact_wilson) / reps)
    assert abs(wilson_cover - exact_wilson) < 3.5 * se


@pytest.mark.slow  # 2000 estimates
def test_interval_coverage_through_estimate() -> None:
    p, n, reps = 0.5, 30, 2000
    sim = BernoulliSimulator(p)
    cover_cp = cover_wilson = 0
    for seed in range(reps):
        est = estimate(16.0, Scenario(), n, seed, n_bootstrap=0, mc=MonteCarlo(simulator=sim))
        cover_cp += est.ci_exact[0] <= p <= est.ci_exact[1]
        cover_wilson += est.ci_wilson[0] <= p <= est.ci_wilson[1]
    assert 0.93 <= cover_cp / reps <= 0.99
    assert 0.93 <= cover_wilson / reps <= 0.97


# ----------------------------------------------------------------------------- sequential
def _sequential(
    sim: BernoulliSimulator,
    n: int,
    target_halfwidth: float,
    *,
    max_n: int | None = None,
    n_bootstrap: int = 2000,
) -> SuccessEstimate:
    """A sequential estimate of a 16 s close at the nominal scenario (seed 4), checkpoints
    every 10 runs from ``n``."""
    return estimate(
        16.0,
        Scenario(),
        n,
        4,
        target_halfwidth=target_halfwidth,
        max_n=max_n,
        batch_size=10,
        n_bootstrap=n_bootstrap,
        mc=MonteCarlo(simulator=sim),
    )


def test_sequential_stops_at_first_checkpoint_below_target() -> None:
    sim = BernoulliSimulator(0.9)
    est = _sequential(sim, 10, 0.1, n_bootstrap=0)
    assert "half-width" in est.stop_reason and est.wilson_halfwidth <= 0.1
    assert est.n % 10 == 0 and 10 < est.n < _worst_case_n(0.1, 0.95)
    # The checkpoint before did not reach the target.
    prev = estimate(16.0, Scenario(), est.n - 10, 4, n_bootstrap=0, mc=MonteCarlo(simulator=sim))
    assert prev.wilson_halfwidth > 0.1
    # max_n caps it.
    capped = _sequential(sim, 20, 0.01, max_n=45)
    assert capped.n == 45 and "max_n" in capped.stop_reason
    # Default max_n: the worst case (p = 1/2) reaches the target there.
    m = _worst_case_n(0.05, 0.95)
    assert wilson_halfwidth(m // 2, m) <= 0.05 < wilson_halfwidth((m - 2) // 2, m - 2)


# ----------------------------------------------------------------------------- CRN
def test_two_rules_see_the_same_scenarios_and_noise(tiny_config: CaptureConfig) -> None:
    sampler = DoESampler()
    a = estimate(0.3, sampler, 2, seed=5, n_bootstrap=0, mc=MonteCarlo(config=tiny_config))
    b = estimate(0.5, sampler, 3, seed=5, n_bootstrap=0, mc=MonteCarlo(config=tiny_config))
    for i in range(2):
        ra, rb = a.records[i], b.records[i]
        assert ra["sample_index"] == rb["sample_index"] == i
        assert ra["scenario"] == rb["scenario"] == sampler.scenario_for_run(5, i).to_dict()
        assert ra["noise"] == rb["noise"]  # one-shot noise: position, launch velocity, delay
        assert ra["close_time_s"] == pytest.approx(0.3) and rb["close_time_s"] == pytest.approx(0.5)
    assert a.records[0]["scenario"] != a.records[1]["scenario"]
    assert a.records[0]["noise"] != a.records[1]["noise"]
    assert a.records[0]["cqi"] != b.records[0]["cqi"]  # the rules did differ


# ----------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n": 0}, r"n = 0: expected an integer in \[1, 1000000\]"),
        ({"n": -3}, r"n = -3: expected an integer in \[1, 1000000\]"),
        ({"n": 2.5}, r"n = 2.5: expected an integer in \[1, 1000000\]"),
        ({"seed": -1}, r"seed = -1: expected an integer >= 0"),
        ({"target_halfwidth": 0.7}, r"target_halfwidth = 0.7 must be a number in \(0, 0.5\)"),
        (
            {"target_halfwidth": 0.1, "max_n": 5},
            r"max_n = 5: expected an integer in \[10, 1000000\]",
        ),
        ({"max_n": 50}, r"max_n = 50 only applies to a sequential study"),
        ({"batch_size": 0}, r"batch_size = 0: expected an integer in \[1, 1000000\]"),
        ({"closing_rule": 61.0}, r"closing_rule = 61.0 s is outside the allowed range \[0, 60\]"),
        ({"scenarios": [Scenario()]}, r"scenarios must be a Scenario or a DoESampler"),
        ({"n_bootstrap": -1}, r"n_bootstrap = -1: expected an integer in \[0, 1000000\]"),
    ],
)
def test_bad_arguments_are_named(kwargs: dict[str, object], match: str) -> None:
    args: dict[str, object] = {"closing_rule": 16.0, "scenarios": Scenario(), "n": 10}
    args.update(kwargs)
    with pytest.raises((ValueError, TypeError), match=match):
        estimate(mc=MonteCarlo(simulator=BernoulliSimulator(0.5)), **args)  # type: ignore[arg-type]


def test_callable_rule_needs_rule_id_with_a_store(tmp_path) -> None:
    with pytest.raises(ValueError, match="rule_id is required for a callable closing rule"):
        estimate(
            lambda obs: True,
            Scenario(),
            3,
            mc=MonteCarlo(simulator=BernoulliSimulator(0.5), store=tmp_path / "s.sqlite"),
        )
    est = estimate(
        lambda obs: True,
        Scenario(),
        3,
        rule_id="always",
        mc=MonteCarlo(simulator=BernoulliSimulator(0.5), store=tmp_path / "s.sqlite"),
    )
    assert est.rule_id == "always" and est.n == 3
