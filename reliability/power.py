"""Power of the exact McNemar test of two closing rules on paired runs, and the runs it needs.

Two rules A and B evaluated on the same runs (common random numbers) differ only on the
*discordant* runs: A captures and B does not (probability ``p_a_only`` a run) or the reverse
(``p_b_only``).  The exact McNemar test (:func:`reliability.compare.compare`) conditions on the
number D of discordant runs and tests ``a_only ~ Binomial(D, 1/2)``, two-sided.  Its power over
n runs is exact here, summed over D ~ Binomial(n, p_a_only + p_b_only)::

    power(n) = sum_d P[D = d] * P[two-sided binomial p-value of a_only given d <= alpha]

with ``a_only | d ~ Binomial(d, p_a_only / (p_a_only + p_b_only))``.  Because the test is
discrete its power is not monotone in n (it dips by a few points between neighbours):
:func:`runs_for_power` returns the smallest n from which the power stays at or above the
target over the next ``2 * stride`` values, which is what a protocol needs.

Used to size the pre-registered decisive comparison (``docs/results/decisive/protocol.md``)
from the discordance rates measured so far.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

from capture.validation import InputError

__all__ = ["detectable_difference", "mcnemar_power", "runs_for_power"]


def _check_probability(name: str, value: float, *, open_upper: bool = False) -> float:
    v = float(value)
    if not (math.isfinite(v) and 0.0 <= v <= 1.0) or (open_upper and v >= 1.0):
        allowed = "[0, 1)" if open_upper else "[0, 1]"
        raise InputError(f"{name} = {value!r} is outside the allowed range {allowed}")
    return v


def _rejects(d: int, alpha: float) -> np.ndarray:
    """Which ``a_only`` counts of ``d`` discordant runs the exact two-sided test rejects at
    ``alpha`` (a boolean array over 0..d)."""
    k = np.arange(d + 1)
    lower = stats.binom.cdf(k, d, 0.5)
    upper = stats.binom.sf(k - 1, d, 0.5)
    p_value = np.minimum(1.0, 2.0 * np.minimum(lower, upper))
    # a relative margin: the p-value of a symmetric test sits exactly on alpha for some d
    return np.asarray(p_value <= alpha * (1 + 1e-12))


def mcnemar_power(n: int, p_a_only: float, p_b_only: float, alpha: float = 0.05) -> float:
    """Power of the exact two-sided McNemar test at level ``alpha`` over ``n`` paired runs.

    :param n: paired runs (>= 1).
    :param p_a_only: probability that a run is captured by A only.
    :param p_b_only: probability that a run is captured by B only
        (``p_a_only + p_b_only <= 1``).
    :param alpha: the test's level (for a Holm family of m tests, the first step's
        ``alpha / m`` is the conservative choice).
    :return: P[the test rejects]; at ``p_a_only == p_b_only`` it is the test's size (<= alpha).
    """
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise InputError(f"n = {n!r} is outside the allowed range: an integer >= 1")
    pa = _check_probability("p_a_only", p_a_only)
    pb = _check_probability("p_b_only", p_b_only)
    alpha = _check_probability("alpha", alpha, open_upper=True)
    if pa + pb > 1.0 + 1e-12:
        raise InputError(f"p_a_only + p_b_only = {pa + pb:g} must be at most 1")
    discordance = min(1.0, pa + pb)
    if discordance == 0.0:
        return 0.0
    share = pa / discordance
    d = np.arange(int(n) + 1)
    p_d = stats.binom.pmf(d, int(n), discordance)
    power = 0.0
    for count, weight in zip(d, p_d, strict=True):
        if weight < 1e-15:
            continue
        reject = _rejects(int(count), alpha)
        power += weight * float(stats.binom.pmf(np.arange(count + 1), count, share)[reject].sum())
    return float(power)


def runs_for_power(
    p_a_only: float,
    p_b_only: float,
    *,
    power: float = 0.8,
    alpha: float = 0.05,
    max_n: int = 20_000,
    stride: int = 10,
) -> int | None:
    """The smallest n (a multiple of ``stride``) whose exact McNemar power is at least
    ``power``, and stays so at ``n + stride`` and ``n + 2 * stride``; None if none up to
    ``max_n``.

    :param power: the target power in (0, 1).
    :param stride: the step of the search (runs).
    """
    target = _check_probability("power", power, open_upper=True)
    if isinstance(stride, bool) or not isinstance(stride, int) or stride < 1:
        raise InputError(f"stride = {stride!r} is outside the allowed range: an integer >= 1")
    if isinstance(max_n, bool) or not isinstance(max_n, int) or max_n < stride:
        raise InputError(f"max_n = {max_n!r} must be an integer >= stride ({stride})")

    def ok(m: int) -> bool:
        return mcnemar_power(m, p_a_only, p_b_only, alpha) >= target

    # bisection on a coarse grid, then a walk down to the first n that stays above target
    lo, hi = 1, max_n // stride
    if not ok(hi * stride):
        return None
    while lo < hi:
        mid = (lo + hi) // 2
        if ok(mid * stride):
            hi = mid
        else:
            lo = mid + 1
    m = lo
    while not all(ok(k * stride) for k in (m, m + 1, m + 2)):
        m += 1
    return m * stride


def detectable_difference(
    n: int,
    discordance: float,
    *,
    power: float = 0.8,
    alpha: float = 0.05,
    tolerance: float = 1e-4,
) -> float:
    """The smallest difference ``P[A] - P[B]`` that the exact McNemar test detects with
    ``power`` over ``n`` paired runs whose discordant share is ``discordance``
    (``p_a_only = (discordance + delta) / 2``, ``p_b_only = (discordance - delta) / 2``);
    NaN if even ``delta = discordance`` (B never beats A) is not detected.

    :param discordance: P[the rules' verdicts differ on a run], in (0, 1].
    """
    d = _check_probability("discordance", discordance)
    if d == 0.0:
        raise InputError("discordance = 0: rules that never differ have no detectable difference")
    target = _check_probability("power", power, open_upper=True)

    def power_at(delta: float) -> float:
        return mcnemar_power(n, (d + delta) / 2, max(0.0, (d - delta) / 2), alpha)

    if power_at(d) < target:
        return float("nan")
    lo, hi = 0.0, d
    while hi - lo > tolerance:
        mid = (lo + hi) / 2
        if power_at(mid) >= target:
            hi = mid
        else:
            lo = mid
    return hi
