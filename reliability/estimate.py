"""Monte Carlo success probability of a closing rule: :class:`SuccessEstimate` and :func:`estimate`.

Success = CQI < threshold (2) at the end of the capture window *and* at least 90% of the
target's volume inside the net's convex hull (docs/cqi.md, "The success rule"); the CQI-only
verdict is reported beside it.
A diverged run counts as a failure and is reported separately.  Every proportion comes with a
95% Clopper–Pearson (exact) and a Wilson interval (``scipy.stats.binomtest(k, n)
.proportion_ci``), never bare.

Run ``i`` of a study uses sample index ``i``: its noise is fixed by ``(seed, i)``
(:func:`capture.uncertainty.run_seed_sequence`) and, over the DoE, its scenario by
:meth:`capture.scenario.DoESampler.scenario_for_run` ``(seed, i)``.  So two closing rules
evaluated with the same seed see the same scenarios and noise run by run (common random
numbers), whatever the runner, the batch size or the number of runs, and
:func:`reliability.compare.compare` can pair them.

Example::

    from capture import DoESampler
    from reliability import MonteCarlo, estimate, make_runner

    with make_runner("batch", workers=2) as runner:
        mc = MonteCarlo(runner=runner, store="results.sqlite")
        est = estimate(16.0, DoESampler(), n=100, seed=0, mc=mc)
    print(est)               # p-hat with both intervals, CQI statistics, N_L histogram
    est.plot()               # CQI histogram with the threshold, success with its interval
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, TypedDict

import numpy as np
from numpy.typing import NDArray
from scipy.stats import binomtest

from capture.config import CaptureConfig
from capture.scenario import DoESampler, Scenario
from capture.sim import CaptureOutcome, ClosingRule
from capture.uncertainty import UncertaintyModel
from capture.validation import MAX_RUNS, InputError, check_int
from reliability._progress import progress_bar
from reliability.context import MonteCarlo, monte_carlo_or_default
from reliability.rules import Rule
from reliability.runners import RunSpec, simulator_id

__all__ = [
    "CQI_STATISTICS",
    "DEFAULT_BATCH_SIZE",
    "Statistic",
    "StudyArguments",
    "SuccessEstimate",
    "binomial_intervals",
    "estimate",
    "rule_id_for",
    "scenario_source",
    "study_arguments",
    "wilson_halfwidth",
]

#: Runs per batch (the step between sequential checkpoints) unless told otherwise.  It does not
#: depend on the number of workers, so a sequential estimate stops at the same n on any runner.
#: With a store, runs are saved as they finish (per set of runs in flight), not per batch.
DEFAULT_BATCH_SIZE = 20

#: CQI statistics reported, with the quantile each is (None: the mean).
CQI_STATISTICS: tuple[tuple[str, float | None], ...] = (
    ("mean", None),
    ("median", 0.5),
    ("q05", 0.05),
    ("q25", 0.25),
    ("q75", 0.75),
    ("q95", 0.95),
)

N_PAIRS = 12


@dataclass(frozen=True)
class Statistic:
    """A point estimate with a (bootstrap) confidence interval; NaN where undefined."""

    value: float
    low: float
    high: float

    def to_dict(self) -> dict[str, float]:
        return {"value": self.value, "low": self.low, "high": self.high}


def _check_level(confidence_level: float) -> float:
    c = float(confidence_level)
    if not (math.isfinite(c) and 0.0 < c < 1.0):
        raise ValueError(f"confidence_level = {confidence_level!r} must be in (0, 1)")
    return c


@functools.lru_cache(maxsize=8192)
def binomial_intervals(
    k: int, n: int, confidence_level: float = 0.95
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Clopper–Pearson (exact) and Wilson intervals of ``k`` successes in ``n`` trials
    (``scipy.stats.binomtest(k, n).proportion_ci``; cached)."""
    if n == 0:
        nan = float("nan")
        return (nan, nan), (nan, nan)
    test = binomtest(int(k), int(n))
    cp = test.proportion_ci(confidence_level=confidence_level, method="exact")
    wi = test.proportion_ci(confidence_level=confidence_level, method="wilson")
    return (float(cp.low), float(cp.high)), (float(wi.low), float(wi.high))


def wilson_halfwidth(k: int, n: int, confidence_level: float = 0.95) -> float:
    """Half the width of the Wilson interval of ``k`` in ``n`` (inf for n = 0)."""
    if n == 0:
        return math.inf
    (_, _), (lo, hi) = binomial_intervals(k, n, confidence_level)
    return (hi - lo) / 2.0


def _worst_case_n(halfwidth: float, confidence_level: float) -> int:
    """Smallest n whose Wilson half-width is <= ``halfwidth`` for every k (max at p = 1/2).

    The Wilson half-width at k = n/2 is z / (2 sqrt(n + z^2)).
    """
    from scipy.stats import norm

    z = float(norm.ppf(0.5 + confidence_level / 2.0))
    return max(1, math.ceil((z / (2.0 * halfwidth)) ** 2 - z * z))


def _bootstrap_cqi(
    cqi: NDArray[np.float64], n_bootstrap: int, confidence_level: float, seed: int
) -> dict[str, Statistic]:
    """Percentile-bootstrap intervals of the mean and quantiles of ``cqi`` (shape (m,))."""
    nan = float("nan")
    m = cqi.size
    out: dict[str, Statistic] = {}
    if m == 0:
        return {name: Statistic(nan, nan, nan) for name, _ in CQI_STATISTICS}
    values = {
        name: float(np.mean(cqi)) if q is None else float(np.quantile(cqi, q))
        for name, q in CQI_STATISTICS
    }
    if m < 2 or n_bootstrap == 0:
        return {name: Statistic(v, nan, nan) for name, v in values.items()}
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(2**31 - 1,)))
    alpha = (1.0 - confidence_level) / 2.0
    # Chunk the (B, m) resample so memory stays bounded for big studies.
    chunk = max(1, 2_000_000 // m)
    stats: dict[str, list[NDArray[np.float64]]] = {name: [] for name, _ in CQI_STATISTICS}
    done = 0
    while done < n_bootstrap:
        b = min(chunk, n_bootstrap - done)
        res = cqi[rng.integers(0, m, size=(b, m))]
        for name, q in CQI_STATISTICS:
            stats[name].append(res.mean(axis=1) if q is None else np.quantile(res, q, axis=1))
        done += b
    for name, v in values.items():
        dist = np.concatenate(stats[name])
        lo, hi = np.quantile(dist, [alpha, 1.0 - alpha])
        out[name] = Statistic(v, float(lo), float(hi))
    return out


def _normalise(record: CaptureOutcome | Mapping[str, Any]) -> dict[str, Any]:
    """An outcome as the plain dict a store returns: a :class:`CaptureOutcome` goes through a
    JSON round trip (as in the store), a mapping is copied as it is."""
    if isinstance(record, CaptureOutcome):
        out: dict[str, Any] = json.loads(json.dumps(record.to_dict(), allow_nan=True))
        return out
    if isinstance(record, Mapping):
        return dict(record)
    raise TypeError(f"expected a CaptureOutcome or a dict, got {type(record).__name__}")


def _total_cpu_time_s(records: Sequence[Mapping[str, Any]]) -> float:
    """Summed ``cpu_time_s`` of the records (s); NaN if any lacks it (stored before it was
    kept, or None there)."""
    total = 0.0
    for r in records:
        value = r.get("cpu_time_s")
        if value is None:
            return math.nan
        total += float(value)
    return total


@dataclass(frozen=True, eq=False)
class SuccessEstimate:
    """Monte Carlo estimate of a closing rule's capture success probability.

    The one result type the fixed-close-time baseline and the learned policy both produce.
    Build it with :func:`estimate` or :meth:`from_outcomes`.

    :ivar rule_id: closing-rule id (``"fixed:16.0"``, ``"never"``, or the caller's).
    :ivar n: runs.
    :ivar k: successes (CQI < threshold and target enclosed); diverged runs are failures.
    :ivar p_hat: k / n.
    :ivar ci_exact: 95% Clopper–Pearson interval (low, high) of the success probability.
    :ivar ci_wilson: 95% Wilson interval.
    :ivar k_cqi_only: runs with CQI < threshold regardless of containment (seed's verdict).
    :ivar p_cqi_only: k_cqi_only / n, with ``ci_cqi_only_exact`` and ``ci_cqi_only_wilson``.
    :ivar n_diverged: diverged runs (in n, counted as failures).
    :ivar n_cqi: runs with a finite CQI (not diverged): the CQI statistics are over these.
    :ivar cqi: ``{"mean", "median", "q05", "q25", "q75", "q95"}`` -> :class:`Statistic` with a
        percentile-bootstrap interval.
    :ivar n_locked_hist: (13,) counts of runs with N_L = 0..12 locked drawstring pairs.
    :ivar wall_time_s: total wall time of the runs (s; sum over runs, not elapsed).
    :ivar cpu_time_s: total CPU time of the runs (s; what they cost the cores, whatever the
        parallelism); NaN when a record lacks it (stored before it was kept).
    :ivar sim_time_s: total simulated time (s).
    :ivar sample_indices: sample index of each record, ascending.
    :ivar records: the outcome records (``CaptureOutcome.to_dict()`` form), by sample index.
    :ivar confidence_level: of every interval (0.95).
    :ivar cqi_threshold: success threshold on the CQI (for the plot).
    :ivar stop_reason: why a study stopped (``"fixed budget"``, ``"target half-width"``,
        ``"max_n"``) or empty.
    """

    rule_id: str
    n: int
    k: int
    p_hat: float
    ci_exact: tuple[float, float]
    ci_wilson: tuple[float, float]
    k_cqi_only: int
    p_cqi_only: float
    ci_cqi_only_exact: tuple[float, float]
    ci_cqi_only_wilson: tuple[float, float]
    n_diverged: int
    n_cqi: int
    cqi: dict[str, Statistic]
    n_locked_hist: tuple[int, ...]
    wall_time_s: float
    cpu_time_s: float
    sim_time_s: float
    sample_indices: tuple[int, ...]
    records: tuple[dict[str, Any], ...] = field(repr=False)
    confidence_level: float = 0.95
    cqi_threshold: float = 2.0
    stop_reason: str = ""

    # ---- construction -------------------------------------------------------------------
    @classmethod
    def from_outcomes(
        cls,
        outcomes: Sequence[CaptureOutcome | Mapping[str, Any]],
        rule_id: str,
        *,
        confidence_level: float = 0.95,
        cqi_threshold: float = 2.0,
        n_bootstrap: int = 2000,
        bootstrap_seed: int = 0,
        stop_reason: str = "",
    ) -> SuccessEstimate:
        """Summarise outcome records (any order; one per sample index).

        :param outcomes: :class:`~capture.sim.CaptureOutcome` objects or their ``to_dict()``.
        :param rule_id: the closing rule's id.
        :param confidence_level: of every interval.
        :param cqi_threshold: the success threshold (only drawn by :meth:`plot`).
        :param n_bootstrap: bootstrap resamples for the CQI intervals (0: no intervals).
        :param bootstrap_seed: seed of the bootstrap's numpy Generator.
        :raises ValueError: on no outcomes or a repeated sample index.
        """
        confidence_level = _check_level(confidence_level)
        n_bootstrap = check_int("n_bootstrap", n_bootstrap, minimum=0, maximum=MAX_RUNS)
        if not isinstance(rule_id, str) or not rule_id:
            raise ValueError(f"rule_id = {rule_id!r} must be a non-empty string")
        records = sorted((_normalise(o) for o in outcomes), key=lambda r: int(r["sample_index"]))
        if not records:
            raise ValueError("from_outcomes needs at least one outcome, got none")
        indices = tuple(int(r["sample_index"]) for r in records)
        if len(set(indices)) != len(indices):
            dup = sorted({i for i in indices if indices.count(i) > 1})
            raise ValueError(f"sample indices must be unique; repeated: {dup[:10]}")
        n = len(records)
        success = np.array([bool(r["success"]) for r in records])
        cqi_only = np.array([bool(r["cqi_only_success"]) for r in records])
        diverged = np.array([bool(r["diverged"]) for r in records])
        cqi_all = np.array(
            [float("nan") if r["cqi"] is None else float(r["cqi"]) for r in records], dtype=float
        )
        finite = ~diverged & np.isfinite(cqi_all)
        k, k_cqi = int(success.sum()), int(cqi_only.sum())
        ci_exact, ci_wilson = binomial_intervals(k, n, confidence_level)
        cq_exact, cq_wilson = binomial_intervals(k_cqi, n, confidence_level)
        n_locked = [int(r["n_locked"]) for r in records]
        hist = np.bincount(np.asarray(n_locked, dtype=int), minlength=N_PAIRS + 1)
        return cls(
            rule_id=rule_id,
            n=n,
            k=k,
            p_hat=k / n,
            ci_exact=ci_exact,
            ci_wilson=ci_wilson,
            k_cqi_only=k_cqi,
            p_cqi_only=k_cqi / n,
            ci_cqi_only_exact=cq_exact,
            ci_cqi_only_wilson=cq_wilson,
            n_diverged=int(diverged.sum()),
            n_cqi=int(finite.sum()),
            cqi=_bootstrap_cqi(cqi_all[finite], n_bootstrap, confidence_level, bootstrap_seed),
            n_locked_hist=tuple(int(c) for c in hist),
            wall_time_s=float(sum(float(r["wall_time_s"]) for r in records)),
            cpu_time_s=_total_cpu_time_s(records),
            sim_time_s=float(sum(float(r["end_time_s"]) for r in records)),
            sample_indices=indices,
            records=tuple(records),
            confidence_level=confidence_level,
            cqi_threshold=float(cqi_threshold),
            stop_reason=stop_reason,
        )

    # ---- views --------------------------------------------------------------------------
    @property
    def wilson_halfwidth(self) -> float:
        """Half the width of the Wilson interval of the success probability."""
        return (self.ci_wilson[1] - self.ci_wilson[0]) / 2.0

    def successes(self) -> NDArray[np.bool_]:
        """(n,) success flags by sample index."""
        return np.array([bool(r["success"]) for r in self.records])

    def cqi_values(self) -> NDArray[np.float64]:
        """(n,) CQI by sample index (NaN for diverged runs)."""
        return np.array(
            [float("nan") if r["cqi"] is None else float(r["cqi"]) for r in self.records]
        )

    def to_dict(self, include_records: bool = True) -> dict[str, Any]:
        """Plain, JSON-serialisable dict (records optional)."""
        out: dict[str, Any] = {
            "rule_id": self.rule_id,
            "n": self.n,
            "k": self.k,
            "p_hat": self.p_hat,
            "ci_exact": list(self.ci_exact),
            "ci_wilson": list(self.ci_wilson),
            "k_cqi_only": self.k_cqi_only,
            "p_cqi_only": self.p_cqi_only,
            "ci_cqi_only_exact": list(self.ci_cqi_only_exact),
            "ci_cqi_only_wilson": list(self.ci_cqi_only_wilson),
            "n_diverged": self.n_diverged,
            "n_cqi": self.n_cqi,
            "cqi": {name: s.to_dict() for name, s in self.cqi.items()},
            "n_locked_hist": list(self.n_locked_hist),
            "wall_time_s": self.wall_time_s,
            "cpu_time_s": self.cpu_time_s if math.isfinite(self.cpu_time_s) else None,
            "sim_time_s": self.sim_time_s,
            "confidence_level": self.confidence_level,
            "cqi_threshold": self.cqi_threshold,
            "stop_reason": self.stop_reason,
            "sample_indices": list(self.sample_indices),
        }
        if include_records:
            out["records"] = [dict(r) for r in self.records]
        return out

    def __str__(self) -> str:
        pct = f"{100 * self.confidence_level:g}%"

        def iv(ci: tuple[float, float]) -> str:
            return f"[{ci[0]:.3f}, {ci[1]:.3f}]"

        thr = f"{self.cqi_threshold:g}"
        lines = [
            f"SuccessEstimate  rule {self.rule_id}  n = {self.n} runs"
            + (f"  ({self.stop_reason})" if self.stop_reason else ""),
            f"  {'':34}{'p-hat':>7}  {pct + ' Clopper-Pearson':>24}  {pct + ' Wilson':>17}",
            f"  {'success (CQI < ' + thr + ', target enclosed)':34}{self.p_hat:7.3f}  "
            f"{iv(self.ci_exact):>24}  {iv(self.ci_wilson):>17}   {self.k}/{self.n}",
            f"  {'CQI-only success (CQI < ' + thr + ')':34}{self.p_cqi_only:7.3f}  "
            f"{iv(self.ci_cqi_only_exact):>24}  {iv(self.ci_cqi_only_wilson):>17}   "
            f"{self.k_cqi_only}/{self.n}",
            f"  diverged runs (counted as failures): {self.n_diverged}",
            f"  CQI over {self.n_cqi} non-diverged runs ({pct} bootstrap interval):",
        ]
        for name, s in self.cqi.items():
            lines.append(f"    {name:>6}  {s.value:7.3f}  [{s.low:.3f}, {s.high:.3f}]")
        hist = "  ".join(f"{i}:{c}" for i, c in enumerate(self.n_locked_hist) if c)
        lines.append(f"  locked pairs N_L (value:runs): {hist}")
        rtf = (
            f" ({self.sim_time_s / self.wall_time_s:.2f}x real time)"
            if self.wall_time_s > 0
            else ""
        )
        lines.append(
            f"  time: {self.sim_time_s:.1f} s simulated in {self.wall_time_s:.1f} s of run wall "
            f"time{rtf}"
        )
        return "\n".join(lines)

    def plot(self, ax: Any = None) -> Any:
        """CQI histogram with the threshold line, and the success rate with its intervals.

        :param ax: None (a new figure with two panels), a pair of matplotlib Axes (histogram,
            success), or one Axes (histogram only; p-hat and interval in its title).
        :return: the matplotlib Figure.
        """
        try:
            import matplotlib.pyplot as plt
        except ImportError as err:
            raise ImportError(
                "SuccessEstimate.plot needs matplotlib: pip install 'tethernet[report]'"
            ) from err
        if ax is None:
            fig, (ax_hist, ax_p) = plt.subplots(1, 2, figsize=(9, 3.5), width_ratios=(3, 1))
        elif isinstance(ax, list | tuple):
            ax_hist, ax_p = ax
            fig = ax_hist.figure
        else:
            ax_hist, ax_p, fig = ax, None, ax.figure
        cqi = self.cqi_values()
        cqi = cqi[np.isfinite(cqi)]
        if cqi.size:
            ax_hist.hist(cqi, bins=min(30, max(5, cqi.size // 3)), color="0.6", edgecolor="0.3")
        ax_hist.axvline(
            self.cqi_threshold, color="C3", ls="--", label=f"threshold {self.cqi_threshold:g}"
        )
        ax_hist.set_xlabel("CQI")
        ax_hist.set_ylabel("runs")
        ax_hist.legend(loc="upper right")
        title = (
            f"{self.rule_id}: P[success] = {self.p_hat:.3f} "
            f"[{self.ci_exact[0]:.3f}, {self.ci_exact[1]:.3f}] (n = {self.n})"
        )
        ax_hist.set_title(title, fontsize="medium")
        if ax_p is not None:
            for x, p, ci, label in (
                (0, self.p_hat, self.ci_exact, "Clopper-Pearson"),
                (1, self.p_hat, self.ci_wilson, "Wilson"),
                (2, self.p_cqi_only, self.ci_cqi_only_exact, "CQI only (CP)"),
            ):
                ax_p.errorbar(
                    x, p, yerr=[[p - ci[0]], [ci[1] - p]], fmt="o", capsize=4, label=label
                )
            ax_p.set_xticks([0, 1, 2], ["CP", "Wilson", "CQI-only"])
            ax_p.set_ylim(-0.02, 1.02)
            ax_p.set_ylabel("P[success]")
        return fig


# ---------------------------------------------------------------------------- estimate
def rule_id_for(closing_rule: ClosingRule, rule_id: str | None, *, required: bool) -> str:
    """The id under which a closing rule's runs are stored and reported.

    ``"fixed:16.0"`` for a close time, ``"never"`` for None, the rule's own ``rule_id``
    attribute when it has one (a trained policy, the scenario-aware baseline); any other
    callable needs an explicit ``rule_id`` when ``required`` (a result store is used), else
    ``"callable:<qualname>"``.
    """
    if rule_id is None:
        own = getattr(closing_rule, "rule_id", None)
        rule_id = own if isinstance(own, str) and own.strip() else None
    if rule_id is not None:
        if not isinstance(rule_id, str) or not rule_id.strip():
            raise ValueError(f"rule_id = {rule_id!r} must be a non-empty string")
        return rule_id
    if closing_rule is None:
        return "never"
    if isinstance(closing_rule, int | float) and not isinstance(closing_rule, bool):
        return f"fixed:{float(closing_rule)!r}"
    if required:
        raise ValueError(
            "rule_id is required for a callable closing rule when a store is used (it keys the "
            "stored runs, and a callable has no stable name); pass e.g. rule_id='policy-v1'"
        )
    return f"callable:{getattr(closing_rule, '__qualname__', type(closing_rule).__qualname__)}"


def scenario_source(scenarios: Scenario | DoESampler) -> dict[str, Any]:
    """JSON description of where run ``i``'s scenario comes from (part of the study id)."""
    if isinstance(scenarios, Scenario):
        return {"kind": "scenario", **scenarios.to_dict()}
    if isinstance(scenarios, DoESampler):
        b = scenarios.bounds
        return {
            "kind": "doe",
            "draw": "uniform, SeedSequence(seed, spawn_key=(sample_index, 2))",
            "lower": b.lower_vector().tolist(),
            "upper": b.upper_vector().tolist(),
        }
    raise TypeError(f"scenarios must be a Scenario or a DoESampler, got {type(scenarios).__name__}")


class StudyArguments(TypedDict):
    """The keyword arguments that key a study in a result store
    (:meth:`reliability.store.ResultStore.open_study` and ``find_study``)."""

    config: CaptureConfig
    uncertainty: UncertaintyModel
    seed: int
    scenario_source: dict[str, Any]
    simulator: str
    name: str


def study_arguments(
    scenarios: Scenario | DoESampler, seed: int, mc: MonteCarlo, default_name: str = "default"
) -> StudyArguments:
    """What a study of ``scenarios`` under ``seed`` is registered and found by in a store:
    ``db.open_study(**study_arguments(...))`` or ``db.find_study(**study_arguments(...))``.

    :param scenarios: the one scenario of every run, or the DoE (:func:`scenario_source`).
    :param seed: study seed (>= 0).
    :param mc: the runs' context: its capture config, noise model, simulator
        (:func:`reliability.runners.simulator_id`) and study name are part of the key.
    :param default_name: the study name when ``mc`` names none (the calling function's).
    :raises TypeError: if ``scenarios`` is neither a Scenario nor a DoESampler.
    """
    return {
        "config": mc.capture_config,
        "uncertainty": mc.noise,
        "seed": seed,
        "scenario_source": scenario_source(scenarios),
        "simulator": simulator_id(mc.sim),
        "name": mc.study_name(default_name),
    }


def _check_rule(closing_rule: ClosingRule, config: CaptureConfig) -> None:
    if isinstance(closing_rule, bool):
        raise TypeError("closing_rule cannot be a bool; give a close time in s, a callable or None")
    if isinstance(closing_rule, int | float):
        deadline = config.closing.close_deadline_s
        t = float(closing_rule)
        if not (math.isfinite(t) and 0.0 <= t <= deadline):
            raise ValueError(
                f"closing_rule = {closing_rule!r} s is outside the allowed range "
                f"[0, {deadline:g}] s (closing.close_deadline_s)"
            )
    elif (
        closing_rule is not None
        and not callable(closing_rule)
        and not callable(getattr(closing_rule, "new_episode", None))
    ):
        raise TypeError(
            "closing_rule must be a close time (s), a callable, an object with new_episode() "
            f"or None, got {closing_rule!r}"
        )


def _sequential_budget(
    n: int, target_halfwidth: float | None, max_n: int | None, confidence_level: float
) -> tuple[float | None, int]:
    """The checked stopping target (None: a fixed budget) and the largest number of runs."""
    if target_halfwidth is None:
        if max_n is not None:
            raise InputError(
                f"max_n = {max_n!r} only applies to a sequential study (with target_halfwidth); "
                "for a fixed budget give n alone"
            )
        return None, n
    h = target_halfwidth
    if isinstance(h, bool) or not isinstance(h, int | float) or not (0.0 < float(h) < 0.5):
        raise InputError(f"target_halfwidth = {h!r} must be a number in (0, 0.5)")
    limit = (
        max(n, _worst_case_n(float(h), confidence_level))
        if max_n is None
        else check_int("max_n", max_n, minimum=n, maximum=MAX_RUNS)
    )
    return float(h), limit


def estimate(
    closing_rule: ClosingRule | Rule,
    scenarios: Scenario | DoESampler,
    n: int,
    seed: int = 0,
    *,
    mc: MonteCarlo | None = None,
    rule_id: str | None = None,
    target_halfwidth: float | None = None,
    max_n: int | None = None,
    batch_size: int | None = None,
    n_bootstrap: int = 2000,
    confidence_level: float = 0.95,
    progress: bool = False,
) -> SuccessEstimate:
    """Estimate P[success] of a closing rule by Monte Carlo.

    Runs sample indices ``0 .. n-1`` (fixed budget) or, with ``target_halfwidth``, keeps adding
    batches of ``batch_size`` runs until the Wilson interval's half-width is at most the target
    or ``max_n`` runs are done (sequential).  Run ``i`` has scenario and noise fixed by
    ``(seed, i)`` (common random numbers; see the module docstring).

    :param closing_rule: close time in s (in [0, close deadline]), a callable
        ``Observation -> bool`` asked every control interval, None (never close), or a
        :class:`~reliability.rules.Rule` (its runnable rule, stored under its ``rule_id``).
    :param scenarios: one :class:`~capture.scenario.Scenario` for every run, or a
        :class:`~capture.scenario.DoESampler` (run ``i`` uses ``scenario_for_run(seed, i)``).
    :param n: runs of a fixed-budget study, or the first checkpoint of a sequential one (>= 1).
    :param seed: study seed (>= 0).
    :param mc: where the runs go (:class:`~reliability.context.MonteCarlo`: config,
        uncertainty, runner, store, study name (default ``"default"``), simulator).  With a
        store, completed runs of this (study, rule) are loaded instead of rerun, and runs are
        saved as they finish (one transaction per set of runs in flight: one run serially,
        ``n_workers`` runs in parallel), so a killed study loses at most its runs in flight; a
        study name stored with another configuration is refused.  A store that cannot be
        written serves the runs it holds; needing new ones there raises
        :class:`~reliability.store.ReadOnlyStoreError` before any simulation.
    :param rule_id: id of the closing rule (default from the rule: ``"fixed:16.0"``; required
        for a callable rule when a store is used).
    :param target_halfwidth: stop once the Wilson half-width is <= this (in (0, 0.5)).
    :param max_n: most runs of a sequential study (>= n; default: the n at which the half-width
        is reached for any p, so the study always stops at the target).
    :param batch_size: the step between sequential checkpoints, and runs per runner call
        without a store (default :data:`DEFAULT_BATCH_SIZE`).
    :param n_bootstrap: bootstrap resamples for the CQI intervals (0 skips them).
    :param confidence_level: of every interval (default 0.95).
    :param progress: draw a progress bar with ETA on stderr.
    :return: the :class:`SuccessEstimate` over sample indices ``0 .. N-1``.

    Sequential stopping makes the reported interval's coverage slightly lower than nominal (the
    usual optional-stopping effect); use a fixed ``n`` for confirmatory numbers.
    """
    mc = monte_carlo_or_default(mc)
    n = check_int("n", n, minimum=1, maximum=MAX_RUNS)
    seed = check_int("seed", seed, minimum=0)
    confidence_level = _check_level(confidence_level)
    n_bootstrap = check_int("n_bootstrap", n_bootstrap, minimum=0, maximum=MAX_RUNS)
    batch = (
        DEFAULT_BATCH_SIZE
        if batch_size is None
        else check_int("batch_size", batch_size, minimum=1, maximum=MAX_RUNS)
    )
    target, limit = _sequential_budget(n, target_halfwidth, max_n, confidence_level)
    config, uncertainty = mc.capture_config, mc.noise
    sim, run_with = mc.sim, mc.run_with
    key = study_arguments(scenarios, seed, mc)
    if isinstance(closing_rule, Rule):  # a rule as data: its stored id and its runnable rule
        rule_id = closing_rule.rule_id if rule_id is None else rule_id
        closing_rule = closing_rule.closing
    _check_rule(closing_rule, config)
    rid = rule_id_for(closing_rule, rule_id, required=mc.store is not None)
    with mc.opened() as ctx:
        db = ctx.result_store
        study_id = ""
        results: dict[int, dict[str, Any]] = {}
        if db is not None:
            study_id = db.open_study(**key)
            results = {int(r["sample_index"]): r for r in db.load(study_id, rid)}

        def scenario_of(i: int) -> Scenario:
            if isinstance(scenarios, DoESampler):
                return scenarios.scenario_for_run(seed, i)
            return scenarios

        with progress_bar(n, f"estimate {rid}", progress) as bar:
            bar.advance(sum(1 for i in results if i < n))

            # Stored as soon as they finish: one runner call per set of runs in flight, so a
            # kill loses at most those (a store transaction each).
            save_every = max(1, run_with.n_workers) if db is not None else batch

            def run_up_to(m: int) -> None:
                missing = [i for i in range(m) if i not in results]
                if missing and db is not None:
                    db.require_runnable(study_id, f"{len(missing)} runs of {rid!r} are not in it")
                for start in range(0, len(missing), save_every):
                    chunk = missing[start : start + save_every]
                    tasks = [
                        RunSpec(scenario_of(i), closing_rule, seed, i, config, uncertainty)
                        for i in chunk
                    ]
                    outs = run_with.run(tasks, simulator=sim, progress=False, on_done=bar.advance)
                    if db is not None:
                        db.add(study_id, rid, outs)
                    for out in outs:
                        results[out.sample_index] = _normalise(out)

            m = n
            run_up_to(m)
            reason = "fixed budget"
            if target is not None:
                while True:
                    k = sum(bool(results[i]["success"]) for i in range(m))
                    if wilson_halfwidth(k, m, confidence_level) <= target:
                        reason = f"Wilson half-width <= {target:g}"
                        break
                    if m >= limit:
                        reason = f"max_n = {limit} reached"
                        break
                    previous, m = m, min(m + batch, limit)
                    bar.set_total(m)
                    bar.advance(sum(1 for i in results if previous <= i < m))
                    run_up_to(m)
        return SuccessEstimate.from_outcomes(
            [results[i] for i in range(m)],
            rid,
            confidence_level=confidence_level,
            cqi_threshold=config.cqi.threshold,
            n_bootstrap=n_bootstrap,
            bootstrap_seed=seed,
            stop_reason=reason,
        )
