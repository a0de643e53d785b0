"""Learning curves of the rules learned from flights, on held-out flights (issue 33, item 5).

:func:`learning_curve` trains each rule kind (:data:`surrogates.learned_rules.KINDS`) on the
first k flights of a training table, for each k of ``sizes``, and evaluates it on a held-out
table (another seed) by lookups, with no simulation:

- P[success] over the held-out flights with its Clopper–Pearson interval;
- paired against a reference fixed close time on the same held-out flights: exact McNemar
  p-value on the discordant flights and Newcombe's interval of ΔP
  (:func:`reliability.compare.mcnemar_exact`, :func:`reliability.compare.paired_difference_ci`);
- the fraction of the gap between that fixed time and the held-out hindsight bound it closes;
- the training cost: captures (k flights × T grid times) and their simulated seconds
  (each capture is one close-time outcome; a flight's simulated time to the last grid time is
  shared by its captures).

Also in the result: the fixed time the same k training flights choose (the honest state-blind
competitor), the held-out success curve's best fixed time (optimistic: chosen on the held-out
flights) and the hindsight bound, as the figure's horizontal lines.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from reliability.compare import mcnemar_exact, paired_difference_ci
from reliability.estimate import binomial_intervals
from surrogates.flight_data import TrainingFlights
from surrogates.learned_rules import (
    KINDS,
    LearnedClosingRule,
    LearnedRuleError,
    fit_contextual_rule,
    fit_lsm_rule,
    fit_scenario_aware_rule,
    fit_threshold_rule,
)

__all__ = ["PROTOCOL_ORDER", "CurvePoint", "LearningCurve", "choose_best_rule", "learning_curve"]

#: Default fitters by kind (each called as ``fit(flights, seed=seed)``).
FITTERS: dict[str, Callable[..., LearnedClosingRule]] = {
    "threshold": fit_threshold_rule,
    "lsm": fit_lsm_rule,
    "contextual": fit_contextual_rule,
    "scenario-aware": fit_scenario_aware_rule,
}


#: The order in which ``docs/results/decisive/protocol.md`` §4 lists the learned rules (SA, C,
#: L_thr, L_bi): the last tie-break of :func:`choose_best_rule`.
PROTOCOL_ORDER: tuple[str, ...] = ("scenario-aware", "contextual", "threshold", "lsm")


def choose_best_rule(
    rules: Sequence[LearnedClosingRule], flights: TrainingFlights
) -> tuple[LearnedClosingRule, list[dict[str, Any]]]:
    """L* of the decisive protocol (§4): the rule with the highest P[success] on the
    selection ``flights`` (lookups), ties broken by the lower mean CQI of its closes (a diverged
    outcome counts as CQI 10), then by :data:`PROTOCOL_ORDER`.

    :return: the chosen rule and every rule's ``{"kind", "rule_id", "successes", "n",
        "mean_cqi"}`` in the order given.
    :raises LearnedRuleError: for no rules.
    """
    if not rules:
        raise LearnedRuleError("choose_best_rule needs at least one rule")
    rows = np.arange(flights.n_flights)
    scores: list[dict[str, Any]] = []
    for rule in rules:
        idx = rule.close_indices(flights)
        cqi = flights.table.cqi[rows, idx]
        scores.append(
            {
                "kind": rule.kind,
                "rule_id": rule.rule_id,
                "successes": int(flights.table.success[rows, idx].sum()),
                "n": flights.n_flights,
                "mean_cqi": float(np.mean(np.where(np.isfinite(cqi), cqi, 10.0))),
            }
        )
    order = {k: i for i, k in enumerate(PROTOCOL_ORDER)}
    best = min(
        range(len(rules)),
        key=lambda i: (
            -scores[i]["successes"],
            scores[i]["mean_cqi"],
            order.get(rules[i].kind, 99),
            i,
        ),
    )
    return rules[best], scores


@dataclass(frozen=True)
class CurvePoint:
    """One rule trained on k flights, judged on the held-out flights.

    :ivar kind, k, rule_id: the rule and its training size.
    :ivar successes, n, p, ci: held-out captures, flights, P and Clopper–Pearson interval.
    :ivar train_fixed_time_s: the best fixed time of the same k training flights.
    :ivar vs_reference: the paired comparison with the reference fixed time (counts, ΔP,
        Newcombe interval, exact McNemar p, gap fraction).
    :ivar training_captures, training_simulated_s: what the k flights cost (captures, and
        simulated seconds: flights to the last grid time plus a capture window a capture).
    :ivar fit_s: wall time of the fit (s, this machine).
    """

    kind: str
    k: int
    rule_id: str
    successes: int
    n: int
    p: float
    ci: tuple[float, float]
    train_fixed_time_s: float
    vs_reference: dict[str, Any]
    training_captures: int
    training_simulated_s: float
    fit_s: float


@dataclass(frozen=True)
class LearningCurve:
    """Every :class:`CurvePoint` plus the reference lines (JSON: :meth:`to_dict`)."""

    points: tuple[CurvePoint, ...]
    reference_time_s: float
    reference: dict[str, Any]
    held_out_best_fixed: dict[str, Any]
    hindsight_bound: dict[str, Any]
    training: dict[str, Any]
    held_out: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        return {
            "points": [asdict(p) for p in self.points],
            "reference_time_s": self.reference_time_s,
            "reference": self.reference,
            "held_out_best_fixed": self.held_out_best_fixed,
            "hindsight_bound": self.hindsight_bound,
            "training": self.training,
            "held_out": self.held_out,
        }


def paired_vs_fixed(
    rule_success: np.ndarray, fixed_success: np.ndarray, bound_p: float, confidence_level: float
) -> dict[str, Any]:
    """Paired comparison of a rule with a fixed time on the same flights (booleans (N,))."""
    a, b = np.asarray(rule_success, bool), np.asarray(fixed_success, bool)
    both, a_only = int(np.sum(a & b)), int(np.sum(a & ~b))
    b_only, neither = int(np.sum(~a & b)), int(np.sum(~a & ~b))
    n = a.size
    dp = (a_only - b_only) / n
    lo, hi = paired_difference_ci(both, a_only, b_only, neither, confidence_level)
    p_fixed = float(b.mean())
    gap = bound_p - p_fixed
    return {
        "n_both": both,
        "n_rule_only": a_only,
        "n_fixed_only": b_only,
        "n_neither": neither,
        "delta_p": dp,
        "delta_p_ci_newcombe": (lo, hi),
        "mcnemar_exact_p": mcnemar_exact(a_only, b_only),
        "gap_fraction": dp / gap if gap > 0 else math.nan,
    }


def learning_curve(
    train: TrainingFlights,
    held_out: TrainingFlights,
    *,
    sizes: Sequence[int] = (25, 50, 100, 200),
    kinds: Sequence[str] = KINDS,
    reference_time_s: float | None = None,
    capture_window_s: float = 20.0,
    confidence_level: float = 0.95,
    fitters: dict[str, Callable[..., LearnedClosingRule]] | None = None,
    seed: int = 0,
    on_rule: Callable[[LearnedClosingRule, int], None] | None = None,
) -> LearningCurve:
    """Train every kind on the first k training flights for each k of ``sizes`` (those
    larger than the table are left out) and evaluate on ``held_out`` by lookups.

    :param reference_time_s: the fixed close time the rules are paired with (default: the best
        fixed time of the whole training table, the DoE-optimal fixed time it estimates).
    :param capture_window_s: simulated seconds of one capture after the close (s).
    :param fitters: kind -> fit function (default :data:`FITTERS`).
    :param on_rule: called with each trained rule and its k (e.g. to save it).
    :raises LearnedRuleError: for an unknown kind, no usable size or tables on other grids.
    """
    fitters = dict(FITTERS if fitters is None else fitters)
    bad = [k for k in kinds if k not in fitters]
    if bad:
        raise LearnedRuleError(f"kind {bad[0]!r} has no fitter; allowed: {', '.join(fitters)}")
    g, h = train.close_times_s, held_out.close_times_s
    if g.shape != h.shape or np.any(np.abs(g - h) > 1e-6):
        raise LearnedRuleError(
            f"the held-out grid {h.tolist()} s is not the training grid {g.tolist()} s"
        )
    ks = sorted({int(k) for k in sizes if 1 <= int(k) <= train.n_flights})
    if not ks:
        raise LearnedRuleError(
            f"sizes = {list(sizes)!r}: none is in [1, {train.n_flights}] (training flights)"
        )
    ref_t = (
        train.table.best_fixed_time(n_bootstrap=0).close_time_s
        if reference_time_s is None
        else float(reference_time_s)
    )
    j_ref = int(np.argmin(np.abs(g - ref_t)))
    if abs(g[j_ref] - ref_t) > 1e-6:
        raise LearnedRuleError(f"reference_time_s = {ref_t!r} is not on the grid {g.tolist()} s")
    ref_success = held_out.table.success[:, j_ref]
    bound = held_out.table.hindsight_bound(confidence_level)
    best_ho = held_out.table.best_fixed_time(confidence_level, n_bootstrap=0)
    n = held_out.n_flights
    points = []
    for k in ks:
        sub = train.first(k)
        fixed_k = sub.table.best_fixed_time(n_bootstrap=0).close_time_s
        sim_s = float(k * g[-1] + k * g.size * capture_window_s)
        for kind in kinds:
            t0 = time.perf_counter()
            rule = fitters[kind](sub, seed=seed)
            fit_s = time.perf_counter() - t0
            if on_rule is not None:
                on_rule(rule, k)
            s = rule.successes_on(held_out)
            ci, _ = binomial_intervals(int(s.sum()), n, confidence_level)
            points.append(
                CurvePoint(
                    kind,
                    k,
                    rule.rule_id,
                    int(s.sum()),
                    n,
                    float(s.mean()),
                    ci,
                    float(fixed_k),
                    paired_vs_fixed(s, ref_success, bound.p, confidence_level),
                    k * g.size,
                    sim_s,
                    fit_s,
                )
            )
    ref_k = int(ref_success.sum())
    ref_ci, _ = binomial_intervals(ref_k, n, confidence_level)
    return LearningCurve(
        tuple(points),
        float(g[j_ref]),
        {"successes": ref_k, "n": n, "p": ref_k / n, "ci": ref_ci},
        {
            "close_time_s": best_ho.close_time_s,
            "successes": best_ho.successes,
            "p": best_ho.p,
            "ci": best_ho.ci,
            "note": "chosen on the held-out flights: optimistic",
        },
        {"successes": bound.successes, "p": bound.p, "ci": bound.ci},
        dict(train.provenance),
        dict(held_out.provenance),
    )
