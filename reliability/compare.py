"""Paired comparison of two closing rules evaluated on the same runs (common random numbers).

Two :class:`~reliability.estimate.SuccessEstimate` objects from the same study seed and
scenario source cover the same sample indices with the same scenarios and noise run by run;
their difference is tested on the pairs (common random numbers, :mod:`reliability.estimate`):

- exact McNemar test on the discordant pairs: under H0 (equal success probabilities) the runs
  where only ``a`` succeeds, ``n_a_only``, are Binomial(``n_a_only + n_b_only``, 1/2)
  (``scipy.stats.binomtest``, two-sided);
- the difference in success rate ``ΔP = p_a - p_b`` with Newcombe's (1998) "method 10" interval
  for paired proportions (:func:`paired_difference_ci`; Tango's 1998 score interval is the
  alternative ``method="tango"``);
- a paired percentile-bootstrap interval (runs resampled as pairs) of the difference in mean
  CQI ``mean(cqi_a - cqi_b)`` (pairs where neither diverged);
- :func:`holm`: Holm-adjusted p-values across a family of comparisons.

Why not the bootstrap for ΔP: with 0 against 4 discordant pairs in 100 runs the percentile
bootstrap of ΔP excludes 0 while the exact McNemar test gives p = 0.125 (the bootstrap never
resamples a discordant pair of the other sign).  Newcombe's interval includes 0 there for any
split of the 96 concordant pairs; Tango's does not (upper limit −0.0015): it inverts the
asymptotic score test, which for ΔP = 0 is McNemar's uncorrected z = (b − c)/√(b + c) = 2.0.
Neither interval is built from the exact test, so they can still disagree with it near the
boundary: over every table with n = 100, up to 30 discordant pairs of each kind and the
concordant pairs split in steps of 5 (14,010 tables), Newcombe's excludes 0 while the exact
p >= 0.05 in 540 (3.9%) and Tango's in 650 (4.6%); the reverse never happens.  Reports should
quote the exact p-value as the test and the interval as the size of the effect.

Example::

    a = estimate(16.0, DoESampler(), n=100, seed=0)
    b = estimate(18.0, DoESampler(), n=100, seed=0)
    print(compare(a, b))
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq
from scipy.stats import binomtest, norm

from capture.validation import MAX_RUNS, check_choice, check_int
from reliability.estimate import SuccessEstimate

__all__ = ["Comparison", "compare", "holm", "mcnemar_exact", "paired_difference_ci"]


def mcnemar_exact(n_a_only: int, n_b_only: int) -> float:
    """Two-sided exact McNemar p-value from the discordant pair counts (1.0 if none)."""
    d = int(n_a_only) + int(n_b_only)
    if d == 0:
        return 1.0
    return float(binomtest(int(n_a_only), d, 0.5).pvalue)


def _counts(n_both: int, n_a_only: int, n_b_only: int, n_neither: int) -> tuple[int, ...]:
    counts = (n_both, n_a_only, n_b_only, n_neither)
    names = ("n_both", "n_a_only", "n_b_only", "n_neither")
    for name, v in zip(names, counts, strict=True):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 0:
            raise ValueError(f"{name} = {v!r} must be an int >= 0")
    if sum(counts) == 0:
        raise ValueError("paired_difference_ci needs at least one pair (all counts are 0)")
    return tuple(int(v) for v in counts)


def _wilson(k: int, n: int, level: float) -> tuple[float, float]:
    ci = binomtest(k, n).proportion_ci(level, method="wilson")
    return float(ci.low), float(ci.high)


def _newcombe10(a: int, b: int, c: int, d: int, level: float) -> tuple[float, float]:
    n = a + b + c + d
    p1, p2 = (a + b) / n, (a + c) / n
    l1, u1 = _wilson(a + b, n, level)
    l2, u2 = _wilson(a + c, n, level)
    denom = float(a + b) * (c + d) * (a + c) * (b + d)
    cross = a * d - b * c
    # Newcombe's continuity-corrected phi: 0 for 0 <= ad - bc <= n/2.
    num = cross - n / 2 if cross > n / 2 else (cross if cross < 0 else 0.0)
    phi = num / math.sqrt(denom) if denom > 0 else 0.0
    delta = p1 - p2
    lo = delta - math.sqrt(
        max(0.0, (p1 - l1) ** 2 - 2 * phi * (p1 - l1) * (u2 - p2) + (u2 - p2) ** 2)
    )
    hi = delta + math.sqrt(
        max(0.0, (p2 - l2) ** 2 - 2 * phi * (p2 - l2) * (u1 - p1) + (u1 - p1) ** 2)
    )
    return max(-1.0, lo), min(1.0, hi)


def _tango(b: int, c: int, n: int, level: float) -> tuple[float, float]:
    z = float(norm.ppf(0.5 + level / 2.0))

    def score(delta: float) -> float:
        # Tango (1998) Eq. 3-4: the restricted MLE of p_21 given delta = p_12 - p_21.
        num = b - c - n * delta
        if num == 0:
            return 0.0
        w = -b - c + (2 * n - b + c) * delta
        q = (math.sqrt(max(0.0, w * w + 8.0 * n * c * delta * (1.0 - delta))) - w) / (4.0 * n)
        var = n * (2.0 * q + delta * (1.0 - delta))
        return num / math.sqrt(var) if var > 0 else math.copysign(math.inf, num)

    est, eps = (b - c) / n, 1e-12
    lo = -1.0
    if est > -1.0 + eps and score(-1.0 + eps) > z:
        lo = brentq(lambda x: score(x) - z, -1.0 + eps, est, xtol=1e-12)
    hi = 1.0
    if est < 1.0 - eps and score(1.0 - eps) < -z:
        hi = brentq(lambda x: score(x) + z, est, 1.0 - eps, xtol=1e-12)
    return float(lo), float(hi)


def paired_difference_ci(
    n_both: int,
    n_a_only: int,
    n_b_only: int,
    n_neither: int,
    confidence_level: float = 0.95,
    method: str = "newcombe",
) -> tuple[float, float]:
    """Confidence interval of ``ΔP = p_a − p_b`` from a paired 2×2 table.

    :param n_both: pairs where both rules succeed (Newcombe's ``a``, or ``e``).
    :param n_a_only: pairs where only rule a succeeds (``b``).
    :param n_b_only: pairs where only rule b succeeds (``c``).
    :param n_neither: pairs where neither succeeds (``d``).
    :param confidence_level: in (0, 1).
    :param method: ``"newcombe"``: Newcombe (1998, Stat Med 17:2635) method 10, the Wilson
        score limits of the two marginal proportions combined with his correlation correction
        φ*; ``"tango"``: Tango's (1998, Stat Med 17:891) asymptotic score interval, the ΔP
        values the score test does not reject.
    :return: ``(lower, upper)``, inside [−1, 1].
    :raises ValueError: for negative counts, no pairs, a level outside (0, 1) or an unknown
        method.
    """
    a, b, c, d = _counts(n_both, n_a_only, n_b_only, n_neither)
    level = float(confidence_level)
    if not (math.isfinite(level) and 0.0 < level < 1.0):
        raise ValueError(f"confidence_level = {confidence_level!r} must be in (0, 1)")
    if method == "newcombe":
        return _newcombe10(a, b, c, d, level)
    if method == "tango":
        return _tango(b, c, a + b + c + d, level)
    raise ValueError(f"method = {method!r} must be 'newcombe' or 'tango'")


def holm(pvalues: ArrayLike) -> NDArray[np.float64]:
    """Holm's (1979) step-down adjusted p-values, in the input order.

    The ``i``-th smallest p-value ``p_(i)`` of ``m`` becomes
    ``max_{j <= i} min(1, (m − j + 1)·p_(j))``; rejecting every hypothesis whose adjusted
    p-value is below α controls the family-wise error rate at α.

    :param pvalues: (m,) p-values in [0, 1].
    :raises ValueError: for an empty family or values outside [0, 1].
    """
    p = np.asarray(pvalues, dtype=np.float64).ravel()
    if p.size == 0:
        raise ValueError("holm needs at least one p-value")
    if not np.all((p >= 0.0) & (p <= 1.0)):
        raise ValueError(f"p-values must be in [0, 1], got {p.tolist()}")
    m = p.size
    order = np.argsort(p, kind="stable")
    stepped = np.minimum(1.0, (m - np.arange(m)) * p[order])
    out = np.empty(m)
    out[order] = np.maximum.accumulate(stepped)
    return out


def _paired_bootstrap(
    diff: NDArray[np.float64], n_bootstrap: int, confidence_level: float, seed: int
) -> tuple[float, float]:
    m = diff.size
    if m < 2 or n_bootstrap == 0:
        return (float("nan"), float("nan"))
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2**31 - 2,)))
    chunk = max(1, 2_000_000 // m)
    means = []
    done = 0
    while done < n_bootstrap:
        b = min(chunk, n_bootstrap - done)
        means.append(diff[rng.integers(0, m, size=(b, m))].mean(axis=1))
        done += b
    alpha = (1.0 - confidence_level) / 2.0
    lo, hi = np.quantile(np.concatenate(means), [alpha, 1.0 - alpha])
    return (float(lo), float(hi))


_CI_LABEL = {"newcombe": "Newcombe paired score", "tango": "Tango paired score"}


@dataclass(frozen=True)
class Comparison:
    """Paired difference between closing rules ``a`` and ``b`` over the same runs.

    :ivar rule_a: id of rule a; ``rule_b`` likewise.
    :ivar n: paired runs.
    :ivar n_both: runs where both succeed; ``n_a_only``, ``n_b_only``, ``n_neither`` likewise.
    :ivar p_a: success rate of a; ``p_b`` of b.
    :ivar diff_success: ``p_a - p_b``.
    :ivar diff_success_ci: Newcombe's method-10 interval of ``diff_success``
        (:func:`paired_difference_ci`; it was a paired bootstrap before).
    :ivar mcnemar_pvalue: two-sided exact McNemar p-value.
    :ivar n_cqi_pairs: runs where neither diverged (the CQI difference is over these).
    :ivar diff_cqi_mean: mean of ``cqi_a - cqi_b`` (negative: a captures better).
    :ivar diff_cqi_ci: paired bootstrap interval of ``diff_cqi_mean``.
    :ivar confidence_level: of the intervals.
    :ivar diff_success_ci_method: how ``diff_success_ci`` was computed.
    """

    rule_a: str
    rule_b: str
    n: int
    n_both: int
    n_a_only: int
    n_b_only: int
    n_neither: int
    p_a: float
    p_b: float
    diff_success: float
    diff_success_ci: tuple[float, float]
    mcnemar_pvalue: float
    n_cqi_pairs: int
    diff_cqi_mean: float
    diff_cqi_ci: tuple[float, float]
    confidence_level: float = 0.95
    diff_success_ci_method: str = "newcombe"

    def to_dict(self) -> dict[str, Any]:
        """Plain, JSON-serialisable dict."""
        out = {k: getattr(self, k) for k in self.__dataclass_fields__}
        out["diff_success_ci"] = list(self.diff_success_ci)
        out["diff_cqi_ci"] = list(self.diff_cqi_ci)
        return out

    def __str__(self) -> str:
        pct = f"{100 * self.confidence_level:g}%"
        a, b = self.rule_a, self.rule_b
        w = max(len(a), len(b), 6)
        lines = [
            f"Comparison  a = {a}  vs  b = {b}  over {self.n} paired runs",
            f"  {'':{w}}  {'b success':>10}  {'b failure':>10}",
            f"  {'a success':{w}}  {self.n_both:>10}  {self.n_a_only:>10}",
            f"  {'a failure':{w}}  {self.n_b_only:>10}  {self.n_neither:>10}",
            f"  success rate: a {self.p_a:.3f}, b {self.p_b:.3f}; difference a - b = "
            f"{self.diff_success:+.3f}  {pct} {_CI_LABEL[self.diff_success_ci_method]} "
            f"[{self.diff_success_ci[0]:+.3f}, {self.diff_success_ci[1]:+.3f}]",
            f"  exact McNemar test (discordant {self.n_a_only} vs {self.n_b_only}): "
            f"p = {self.mcnemar_pvalue:.4g}",
            f"  mean CQI difference a - b over {self.n_cqi_pairs} runs: "
            f"{self.diff_cqi_mean:+.3f}  {pct} paired bootstrap [{self.diff_cqi_ci[0]:+.3f}, "
            f"{self.diff_cqi_ci[1]:+.3f}]",
        ]
        if self.interval_disagrees_with_test():
            lines.append(
                f"  (the {pct} interval of the difference and the exact test disagree about 0 at "
                "this level: the exact p-value is the test)"
            )
        return "\n".join(lines)

    def interval_disagrees_with_test(self) -> bool:
        """Whether ``diff_success_ci`` excludes 0 but the exact McNemar p-value is not below
        ``1 − confidence_level``, or the reverse (rare; see the module docstring)."""
        lo, hi = self.diff_success_ci
        if not (math.isfinite(lo) and math.isfinite(hi)):
            return False
        return (lo > 0.0 or hi < 0.0) != (self.mcnemar_pvalue < 1.0 - self.confidence_level)


def compare(
    a: SuccessEstimate,
    b: SuccessEstimate,
    *,
    n_bootstrap: int = 2000,
    seed: int = 0,
    confidence_level: float | None = None,
    ci_method: str = "newcombe",
) -> Comparison:
    """Compare two estimates over the same sample indices (paired).

    :param a: estimate of rule a.
    :param b: estimate of rule b (same sample indices, seeds and scenarios).
    :param n_bootstrap: paired bootstrap resamples of the CQI difference (0: no interval).
    :param seed: seed of the bootstrap's numpy Generator.
    :param confidence_level: of the intervals (default ``a.confidence_level``).
    :param ci_method: interval of ΔP, ``"newcombe"`` (method 10) or ``"tango"``
        (:func:`paired_difference_ci`).
    :raises ValueError: if the estimates cover different sample indices, or a run has a
        different seed or scenario in a and b (then they are not paired).
    """
    if not isinstance(a, SuccessEstimate) or not isinstance(b, SuccessEstimate):
        raise TypeError("compare(a, b) takes two SuccessEstimate objects")
    level = a.confidence_level if confidence_level is None else float(confidence_level)
    if not (math.isfinite(level) and 0.0 < level < 1.0):
        raise ValueError(f"confidence_level = {confidence_level!r} must be in (0, 1)")
    ci_method = check_choice("ci_method", ci_method, sorted(_CI_LABEL))
    n_bootstrap = check_int("n_bootstrap", n_bootstrap, minimum=0, maximum=MAX_RUNS)
    ia, ib = set(a.sample_indices), set(b.sample_indices)
    if ia != ib:
        only_a, only_b = sorted(ia - ib), sorted(ib - ia)
        raise ValueError(
            f"compare needs both estimates over the same sample indices: {len(only_a)} only in "
            f"a ({only_a[:5]}), {len(only_b)} only in b ({only_b[:5]})"
        )
    for ra, rb in zip(a.records, b.records, strict=True):
        if ra["seed"] != rb["seed"] or ra["scenario"] != rb["scenario"]:
            raise ValueError(
                f"run {ra['sample_index']} has seed {ra['seed']} / scenario {ra['scenario']} in "
                f"a but seed {rb['seed']} / scenario {rb['scenario']} in b: the estimates are "
                "not paired (use the same seed and scenario source for both)"
            )
    sa, sb = a.successes(), b.successes()
    n = sa.size
    both = int(np.sum(sa & sb))
    a_only = int(np.sum(sa & ~sb))
    b_only = int(np.sum(~sa & sb))
    neither = n - both - a_only - b_only
    d_succ = sa.astype(float) - sb.astype(float)
    ca, cb = a.cqi_values(), b.cqi_values()
    div_a = np.array([bool(r["diverged"]) for r in a.records])
    div_b = np.array([bool(r["diverged"]) for r in b.records])
    ok = ~div_a & ~div_b & np.isfinite(ca) & np.isfinite(cb)
    d_cqi = (ca - cb)[ok]
    return Comparison(
        rule_a=a.rule_id,
        rule_b=b.rule_id,
        n=n,
        n_both=both,
        n_a_only=a_only,
        n_b_only=b_only,
        n_neither=neither,
        p_a=float(sa.mean()),
        p_b=float(sb.mean()),
        diff_success=float(d_succ.mean()),
        diff_success_ci=paired_difference_ci(both, a_only, b_only, neither, level, ci_method),
        mcnemar_pvalue=mcnemar_exact(a_only, b_only),
        n_cqi_pairs=int(ok.sum()),
        diff_cqi_mean=float(d_cqi.mean()) if d_cqi.size else float("nan"),
        diff_cqi_ci=_paired_bootstrap(d_cqi, n_bootstrap, level, seed + 1),
        confidence_level=level,
        diff_success_ci_method=ci_method,
    )
