"""reliability.power: the exact McNemar power against hand-computed cases, its size, and a
simulation of the test itself; the runs and the difference it implies."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from capture.validation import InputError
from reliability.power import detectable_difference, mcnemar_power, runs_for_power


def test_known_answers_when_every_run_is_discordant_for_a() -> None:
    # all n runs are "A only": the exact two-sided p-value is 2 / 2**n
    assert mcnemar_power(5, 1.0, 0.0) == 0.0  # 2/32 = 0.0625 > 0.05
    assert mcnemar_power(6, 1.0, 0.0) == pytest.approx(1.0)  # 2/64 = 0.031 <= 0.05
    assert mcnemar_power(6, 1.0, 0.0, alpha=0.03) == 0.0
    assert mcnemar_power(50, 0.0, 0.0) == 0.0  # rules that never differ


def test_the_size_is_at_most_alpha() -> None:
    for n in (40, 100, 400):
        size = mcnemar_power(n, 0.1, 0.1, alpha=0.05)
        assert 0.0 < size <= 0.05


def test_the_power_is_what_simulating_the_test_gives() -> None:
    n, pa, pb, sims = 120, 0.15, 0.05, 4000
    rng = np.random.default_rng(np.random.SeedSequence(2026))
    counts = rng.multinomial(n, [pa, pb, 1 - pa - pb], size=sims)
    rejected = 0
    for a_only, b_only, _ in counts:
        d = int(a_only + b_only)
        if d and stats.binomtest(int(a_only), d, 0.5).pvalue <= 0.05:
            rejected += 1
    simulated = rejected / sims
    exact = mcnemar_power(n, pa, pb)
    se = np.sqrt(exact * (1 - exact) / sims)
    assert abs(simulated - exact) < 4 * se
    assert 0.5 < exact < 0.95  # a case where power is neither trivial nor saturated


def test_runs_and_detectable_difference_are_consistent() -> None:
    n = runs_for_power(0.125, 0.075, power=0.8, stride=20)
    assert n is not None
    assert mcnemar_power(n, 0.125, 0.075) >= 0.8
    assert mcnemar_power(n - 60, 0.125, 0.075) < 0.8
    delta = detectable_difference(n, 0.2, power=0.8, tolerance=1e-3)
    assert delta <= 0.05 + 1e-3  # the 0.05 difference it was sized for is detected
    assert mcnemar_power(n, (0.2 + delta - 0.01) / 2, (0.2 - delta + 0.01) / 2) < 0.8
    assert runs_for_power(0.101, 0.1, max_n=200) is None


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(InputError, match=r"p_a_only = 1\.5"):
        mcnemar_power(10, 1.5, 0.0)
    with pytest.raises(InputError, match="must be at most 1"):
        mcnemar_power(10, 0.6, 0.6)
    with pytest.raises(InputError, match="n = 0"):
        mcnemar_power(0, 0.1, 0.1)
    with pytest.raises(InputError, match="alpha = 1"):
        mcnemar_power(10, 0.1, 0.1, alpha=1.0)
    with pytest.raises(InputError, match="discordance = 0"):
        detectable_difference(100, 0.0)
