"""reliability.compare: exact McNemar and paired differences against hand-computed values."""

from __future__ import annotations

import json

import numpy as np
import pytest

from capture.scenario import DoESampler, Scenario
from reliability import (
    SuccessEstimate,
    compare,
    estimate,
    holm,
    mcnemar_exact,
    paired_difference_ci,
)
from reliability.context import MonteCarlo
from reliability.synthetic import BernoulliSimulator, synthetic_outcome


def _estimate(successes: list[int], cqi: list[float], rule: str, **kw: object) -> SuccessEstimate:
    outs = [
        synthetic_outcome(0, i, success=bool(s), cqi=c, **kw)  # type: ignore[arg-type]
        for i, (s, c) in enumerate(zip(successes, cqi, strict=True))
    ]
    return SuccessEstimate.from_outcomes(outs, rule, n_bootstrap=0)


def test_mcnemar_exact_by_hand() -> None:
    # Two-sided exact test of b01 = 1 vs b10 = 4: 2 * P[X <= 1], X ~ Bin(5, 1/2) = 2 * 6/32.
    assert mcnemar_exact(4, 1) == pytest.approx(0.375)
    assert mcnemar_exact(1, 4) == pytest.approx(0.375)
    assert mcnemar_exact(5, 0) == pytest.approx(2 / 32)
    assert mcnemar_exact(0, 0) == 1.0
    assert mcnemar_exact(3, 3) == pytest.approx(1.0)


def test_compare_counts_pvalue_and_differences() -> None:
    sa = [1, 1, 1, 1, 1, 1, 1, 0, 0, 0]
    sb = [1, 1, 0, 0, 0, 0, 1, 1, 0, 0]
    # both: 0, 1, 6 -> 3; a only: 2, 3, 4, 5 -> 4; b only: 7 -> 1; neither: 8, 9 -> 2.
    ca = [1.0, 1.2, 1.4, 1.1, 1.3, 1.5, 1.6, 2.2, 2.5, 3.0]
    cb = [1.1, 1.2, 2.4, 2.1, 2.3, 2.5, 1.4, 1.9, 2.6, 3.2]
    a, b = _estimate(sa, ca, "fixed:16.0"), _estimate(sb, cb, "fixed:20.0")
    c = compare(a, b, n_bootstrap=4000, seed=1)
    assert (c.n, c.n_both, c.n_a_only, c.n_b_only, c.n_neither) == (10, 3, 4, 1, 2)
    assert c.p_a == 0.7 and c.p_b == 0.4 and c.diff_success == pytest.approx(0.3)
    assert c.mcnemar_pvalue == pytest.approx(0.375)
    assert c.diff_cqi_mean == pytest.approx(np.mean(np.subtract(ca, cb)))
    assert c.n_cqi_pairs == 10
    # ΔP's interval is Newcombe's method 10 on the table (3, 4, 1, 2)
    assert c.diff_success_ci == paired_difference_ci(3, 4, 1, 2) and c.diff_success_ci_method
    lo, hi = c.diff_success_ci
    assert lo < 0.3 < hi and -1.0 <= lo and hi <= 1.0
    assert c.diff_cqi_ci[0] < c.diff_cqi_mean < c.diff_cqi_ci[1]
    text = str(c)
    assert "McNemar" in text and "p = 0.375" in text and "+0.300" in text
    assert "Newcombe paired score" in text
    assert json.loads(json.dumps(c.to_dict()))["n_a_only"] == 4


def test_compare_refuses_unpaired_estimates() -> None:
    a = _estimate([1, 0, 1], [1.0, 2.5, 1.2], "a")
    short = _estimate([1, 0], [1.0, 2.5], "b")
    with pytest.raises(ValueError, match=r"same sample indices: 1 only in a \(\[2\]\)"):
        compare(a, short)
    moved = _estimate([1, 0, 1], [1.0, 2.5, 1.2], "c", scenario=Scenario(distance_m=26.0))
    with pytest.raises(ValueError, match="not paired"):
        compare(a, moved)


def test_compare_two_rules_of_one_study_is_paired() -> None:
    # The same uniform draw decides both rules (BernoulliSimulator), so success under the
    # weaker rule implies success under the stronger: all discordant pairs favour 18 s.
    sim = BernoulliSimulator(0.5, ((16.0, 0.6), (18.0, 0.8)))
    a = estimate(18.0, DoESampler(), 200, 3, mc=MonteCarlo(simulator=sim))
    b = estimate(16.0, DoESampler(), 200, 3, mc=MonteCarlo(simulator=sim))
    c = compare(a, b)
    assert c.n_b_only == 0 and c.n_a_only > 20
    assert c.mcnemar_pvalue < 1e-6 and c.diff_success_ci[0] > 0.0


# Published worked examples, cells (a, b, c, d) = (both, a only, b only, neither), 95%:
#  - Newcombe (1998, Stat Med 17:2635), example (20, 12, 2, 16), method 10: 0.0562 to 0.3292
#    (as reproduced by the R package ratesci's tests, "against Newcombe's method 10 result");
#  - Fagerland, Lydersen & Laake (2014, Stat Methods Med Res; and their 2017 book, ch. 8):
#    Bentur et al. (1, 1, 7, 12): Tango -0.517 to -0.026, Newcombe method 10 -0.507 to -0.026;
#    Cavo et al. (59, 6, 16, 80): Tango -0.1240 to -0.0054, Newcombe -0.1186 to -0.0046 (the R
#    package contingencytables' chapter 8 tests print these);
#  - Tango's score interval, (4, 9, 3, 16): -0.027 to 0.390, and at 90% (43, 0, 1, 0):
#    -0.096 to 0.037 (ratesci's tests of Tango's method);
#  - Agresti & Min (2005), (53, 16, 8, 9), Tango: -0.020 to 0.207.
PUBLISHED = [
    ("newcombe", (20, 12, 2, 16), 0.95, 4, (0.0562, 0.3292)),
    ("newcombe", (1, 1, 7, 12), 0.95, 3, (-0.507, -0.026)),
    ("newcombe", (59, 6, 16, 80), 0.95, 4, (-0.1186, -0.0046)),
    ("tango", (1, 1, 7, 12), 0.95, 3, (-0.517, -0.026)),
    ("tango", (59, 6, 16, 80), 0.95, 4, (-0.1240, -0.0054)),
    ("tango", (4, 9, 3, 16), 0.95, 3, (-0.027, 0.390)),
    ("tango", (43, 0, 1, 0), 0.90, 3, (-0.096, 0.037)),
    ("tango", (53, 16, 8, 9), 0.95, 3, (-0.020, 0.207)),
]


@pytest.mark.parametrize(("method", "table", "level", "digits", "published"), PUBLISHED)
def test_paired_interval_reproduces_published_examples(
    method: str,
    table: tuple[int, int, int, int],
    level: float,
    digits: int,
    published: tuple[float, float],
) -> None:
    lo, hi = paired_difference_ci(*table, confidence_level=level, method=method)
    assert (round(lo, digits), round(hi, digits)) == published


def test_paired_interval_agrees_with_exact_mcnemar_on_zero_vs_four() -> None:
    # The case: 0 against 4 discordant pairs in 100 runs, exact McNemar p = 0.125.
    assert mcnemar_exact(0, 4) == pytest.approx(0.125)
    for both in range(97):
        lo, hi = paired_difference_ci(both, 0, 4, 96 - both)
        assert lo < 0.0 < hi
    # Tango's interval inverts the asymptotic score test: here McNemar's uncorrected
    # z = (0 - 4) / sqrt(4) = -2 < -1.96, so it excludes 0 (documented in reliability.compare).
    assert paired_difference_ci(50, 0, 4, 46, method="tango")[1] < 0.0


def test_paired_interval_edges_and_bad_input() -> None:
    # no discordant pair: an interval around 0; all pairs one-sided: the limit is 1
    lo, hi = paired_difference_ci(10, 0, 0, 10)
    assert lo < 0.0 < hi and lo == pytest.approx(-hi)
    assert paired_difference_ci(0, 20, 0, 0, method="tango")[1] == 1.0
    assert paired_difference_ci(0, 0, 20, 0, method="tango")[0] == -1.0
    with pytest.raises(ValueError, match="n_a_only = -1"):
        paired_difference_ci(1, -1, 0, 0)
    with pytest.raises(ValueError, match="method = 'wald'"):
        paired_difference_ci(1, 1, 0, 0, method="wald")
    with pytest.raises(ValueError, match="confidence_level"):
        paired_difference_ci(1, 1, 0, 0, confidence_level=1.0)


def test_holm_by_hand() -> None:
    # sorted: 0.005*4 = 0.02, 0.01*3 = 0.03, 0.03*2 = 0.06, 0.04*1 = 0.04 -> max so far 0.06
    np.testing.assert_allclose(holm([0.01, 0.04, 0.03, 0.005]), [0.03, 0.06, 0.06, 0.02])
    np.testing.assert_allclose(holm([0.5, 0.9]), [1.0, 1.0])
    assert holm([0.2]).tolist() == [0.2]
    with pytest.raises(ValueError, match="p-values must be in"):
        holm([0.1, 1.5])


def test_comparison_says_when_interval_and_exact_test_disagree() -> None:
    # (8, 0, 4, 8): Newcombe's interval is [-0.3695, -0.0004] (excludes 0) while the exact
    # McNemar p = 0.125: the text says the exact test is the test.
    sa = [1] * 8 + [0] * 4 + [0] * 8
    sb = [1] * 8 + [1] * 4 + [0] * 8
    c = compare(_estimate(sa, [1.0] * 20, "a"), _estimate(sb, [1.0] * 20, "b"), n_bootstrap=0)
    assert c.diff_success_ci[1] < 0.0 and c.mcnemar_pvalue == pytest.approx(0.125)
    assert c.interval_disagrees_with_test() and "exact p-value is the test" in str(c)
    sa2, sb2 = [1, 1, 1, 1, 1, 1, 1, 0, 0, 0], [1, 1, 0, 0, 0, 0, 1, 1, 0, 0]
    agree = compare(_estimate(sa2, [1.0] * 10, "a"), _estimate(sb2, [1.0] * 10, "b"))
    assert not agree.interval_disagrees_with_test() and "exact p-value" not in str(agree)
