"""reliability.compare: exact McNemar and paired differences against hand-computed values."""

from __future__ import annotations

import json

import numpy as np
import pytest

from capture.scenario import DoESampler, Scenario
from reliability import SuccessEstimate, compare, estimate, mcnemar_exact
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
    lo, hi = c.diff_success_ci
    assert lo < 0.3 < hi and -1.0 <= lo and hi <= 1.0
    # The paired bootstrap SD of a mean difference is about sd(d) / sqrt(n): check the width.
    d = np.subtract(sa, sb)
    approx_half = 1.96 * d.std() / np.sqrt(10)
    assert (hi - lo) / 2 == pytest.approx(approx_half, rel=0.35)
    assert c.diff_cqi_ci[0] < c.diff_cqi_mean < c.diff_cqi_ci[1]
    text = str(c)
    assert "McNemar" in text and "p = 0.375" in text and "+0.300" in text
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
    a = estimate(18.0, DoESampler(), 200, 3, simulator=sim)
    b = estimate(16.0, DoESampler(), 200, 3, simulator=sim)
    c = compare(a, b)
    assert c.n_b_only == 0 and c.n_a_only > 20
    assert c.mcnemar_pvalue < 1e-6 and c.diff_success_ci[0] > 0.0
