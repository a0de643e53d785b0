"""studies.decisive: the pre-registered primary family — exact McNemar tests Holm-adjusted
together, "shown better" only with the adjusted p below 0.05 and the ΔP interval above 0, and
no analysis before every held-out run is stored."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import binomtest

from capture import DoESampler
from reliability import MonteCarlo, estimate
from reliability.estimate import SuccessEstimate
from reliability.synthetic import BernoulliSimulator
from studies.decisive import HELD_OUT_SEED, N_HELD_OUT, PRIMARY, primary_family

# rules are close times of a synthetic simulator: one uniform draw a run shared by all rules,
# success when it is below the rule's p (so the rules are paired, and nested)
P_BY_RULE = ((20.0, 0.9), (21.0, 0.6), (22.0, 0.85), (23.0, 0.84))
SIM = BernoulliSimulator(p_by_rule=P_BY_RULE)


def _estimates(
    names: dict[str, float], n: int = N_HELD_OUT, seed: int = HELD_OUT_SEED
) -> dict[str, SuccessEstimate]:
    mc = MonteCarlo(simulator=SIM)
    return {k: estimate(t, DoESampler(), n, seed, mc=mc, n_bootstrap=0) for k, t in names.items()}


RULES = {"L*": 20.0, "F*": 21.0, "PPO_seed": 22.0, "F_BO": 23.0}


def test_the_family_is_exact_mcnemar_holm_adjusted_and_read_as_the_protocol_says() -> None:
    ests = _estimates(RULES)
    tests = primary_family(ests, n_bootstrap=0)
    assert [t.name for t in tests] == [name for name, _, _ in PRIMARY]
    raw = []
    for t, (_, a, b) in zip(tests, PRIMARY, strict=True):
        sa, sb = ests[a].successes(), ests[b].successes()
        a_only, b_only = int(np.sum(sa & ~sb)), int(np.sum(~sa & sb))
        assert (t.comparison.n_a_only, t.comparison.n_b_only) == (a_only, b_only)
        p = binomtest(a_only, a_only + b_only, 0.5).pvalue if a_only + b_only else 1.0
        assert t.comparison.mcnemar_pvalue == pytest.approx(p, rel=1e-12)
        raw.append(p)
    # Holm by hand: sorted p times (m, m-1, ...), running maximum, capped at 1
    order = np.argsort(raw)
    expected = np.empty(3)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (3 - rank) * raw[i]))
        expected[i] = running
    np.testing.assert_allclose([t.holm_pvalue for t in tests], expected, rtol=1e-12)
    # L* (0.9) and PPO_seed (0.85) beat F* (0.6) by ~25-30 points; PPO_seed leads F_BO (0.84)
    # by ~1 point on a handful of discordant runs: not shown, with its interval said
    assert [t.shown_better for t in tests] == [True, True, False]
    assert tests[2].holm_pvalue > 0.05
    assert tests[2].verdict.startswith("not shown (ΔP interval [")
    assert tests[0].verdict == "shown better"


def test_a_significant_loss_is_not_shown_better() -> None:
    # L* (0.6) loses to F* (0.9) with a tiny p: the interval below 0 keeps it "not shown"
    tests = primary_family(_estimates({**RULES, "L*": 21.0, "F*": 20.0}), n_bootstrap=0)
    assert tests[0].holm_pvalue < 1e-6
    assert tests[0].comparison.diff_success_ci[1] < 0
    assert not tests[0].shown_better


def test_no_interim_look_and_only_the_held_out_seed() -> None:
    with pytest.raises(ValueError, match="no interim look"):
        primary_family(_estimates(RULES, n=N_HELD_OUT - 1))
    with pytest.raises(ValueError, match="held-out seed is 34000"):
        primary_family(_estimates(RULES, seed=33000))
    with pytest.raises(ValueError, match=r"needs the rules \['F_BO'\]"):
        primary_family({k: v for k, v in _estimates(RULES, n=5).items() if k != "F_BO"})
