"""The decisive comparison's analyses of the held-out flights, read from their stores (protocol
§5–§7): nothing here simulates.

- :func:`read_flights` reads rules' outcomes on a table's flights (runs ``0 .. n-1`` of its
  seed, all of them or it refuses) from its block stores and, for the held-out flights, the
  dense grid's outcomes (the hindsight bound); the selection step reads its candidates so too;
- :func:`threshold_successes` re-reads each run's verdict at other success thresholds (the
  target held and CQI < c: the stored CQI and containment, no re-simulation);
- :func:`difference_band` is the paired difference of two rules' P[CQI < c] over a range of
  thresholds with a simultaneous band (bootstrap over flights, ``max |t|``);
- :func:`analyse` assembles the primary family (:func:`studies.decisive.primary.
  primary_family`), the secondary tests, the threshold curves, the CQI terms, the hindsight
  bound and each rule's share of the gap between F* and it, into a :class:`DecisiveResult`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from reliability.compare import Comparison, compare
from reliability.controls import median_close_time
from reliability.estimate import SuccessEstimate, binomial_intervals
from studies.decisive.primary import PrimaryTest, primary_family

if TYPE_CHECKING:
    from capture.config import CaptureConfig
    from capture.uncertainty import UncertaintyModel
    from reliability.flight_tables import CloseTimeTable, CurvePoint
    from studies.compare.result import ConventionScore

__all__ = [
    "THRESHOLDS",
    "DecisiveResult",
    "DifferenceBand",
    "FlightOutcomes",
    "RuleSummary",
    "SecondaryTest",
    "ThresholdCurve",
    "analyse",
    "difference_band",
    "read_flights",
    "threshold_successes",
]

#: Success thresholds of the threshold-free comparison (protocol §7): c = 1.00, 1.05, ..., 3.00.
THRESHOLDS: tuple[float, ...] = tuple(round(1.0 + 0.05 * i, 2) for i in range(41))
#: Secondary tests (protocol §7) beyond "every rule against F*": (rule a, rule b); the
#: state-blind controls are PPO_seed's (does it read the state, or only close at good times?).
EXTRA_SECONDARY: tuple[tuple[str, str], ...] = (
    ("PPO_rel", "F_BO"),
    ("PPO_seed", "random_control"),
    ("PPO_seed", "median_control"),
)


@dataclass(frozen=True)
class FlightOutcomes:
    """What a table's stores hold for some rules (the frozen rules on the held-out flights, the
    PPO candidates on the selection flights).

    :ivar seed: the table's study seed.
    :ivar n: flights (runs ``0 .. n-1``).
    :ivar estimates: protocol name -> the rule's estimate over the n flights.
    :ivar table: the dense grid's outcomes on the same flights (None: not read).
    :ivar created_utc: when the table's study was registered in each store (ISO 8601, UTC).
    """

    seed: int
    n: int
    estimates: dict[str, SuccessEstimate]
    table: CloseTimeTable | None
    created_utc: tuple[str, ...]


def read_flights(
    stores: Sequence[str | Path],
    rule_ids: Mapping[str, str],
    *,
    seed: int,
    n: int,
    grid_s: Sequence[float] | None = None,
    config: CaptureConfig | None = None,
    uncertainty: UncertaintyModel | None = None,
    study: str = "default",
    n_bootstrap: int = 2000,
) -> FlightOutcomes:
    """Every rule's outcomes on flights ``0 .. n-1`` of ``seed`` from the block stores.

    :param stores: the table's block stores (``runs-AAA-BBB.sqlite``), read only.
    :param rule_ids: name -> the id its outcomes are stored under (for the held-out flights:
        :meth:`studies.decisive.frozen.FrozenRules.rule_ids`).
    :param grid_s: the dense grid's close times (s) to read as a table (None: no table).
    :param config: the capture model the flights were flown with (default ``CaptureConfig()``;
        another contact preset for the contact-robustness flights).
    :param uncertainty: their noise model (default ``config.uncertainty``).
    :raises InputError: when a rule lacks any of the n flights (every analysis of the protocol
        reads all of them: no interim look), or no store holds the study.
    """
    from capture.config import CaptureConfig
    from reliability.flights import build_table, rule_estimates
    from reliability.store import ResultStore

    config = config if config is not None else CaptureConfig()
    uncertainty = uncertainty if uncertainty is not None else config.uncertainty
    opened = [ResultStore(p) for p in stores]
    try:
        estimates, created = rule_estimates(
            opened,
            rule_ids,
            seed=seed,
            n=n,
            config=config,
            uncertainty=uncertainty,
            study=study,
            n_bootstrap=n_bootstrap,
        )
        table = None
        if grid_s is not None:
            table = build_table(
                grid_s,
                n,
                seed,
                config=config,
                uncertainty=uncertainty,
                read_stores=opened,
                study=study,
            )
    finally:
        for db in opened:
            db.close()
    return FlightOutcomes(seed, n, estimates, table, tuple(sorted(created)))


def threshold_successes(
    records: Sequence[Mapping[str, object]],
    thresholds: Sequence[float],
    config: CaptureConfig | None = None,
) -> NDArray[np.bool_]:
    """(n, T) whether each run succeeds at each threshold c: closed, not diverged, the target
    held (the config's containment) and CQI < c, from the stored CQI and containment.

    :raises ValueError: for a convention whose verdict is not the end state's (a final-window
        snapshot), or when the records' own verdicts are not this rule at the config's
        threshold (scored under another convention).
    """
    from capture.config import CaptureConfig

    conv = (config if config is not None else CaptureConfig()).cqi
    if conv.snapshot != "end":
        raise ValueError(
            f"cqi.snapshot = {conv.snapshot!r}: threshold curves read the end state's CQI; "
            "re-score the runs under the 'end' snapshot"
        )
    n = len(records)
    cqi = np.full(n, np.inf)
    held = np.zeros(n, dtype=bool)
    for i, r in enumerate(records):
        if r.get("diverged") or r.get("close_time_s") is None or r.get("cqi") is None:
            continue
        cqi[i] = float(r["cqi"])  # type: ignore[arg-type]
        if conv.containment == "volume":
            frac = r.get("contained_fraction")
            held[i] = frac is not None and float(frac) >= conv.min_contained_fraction  # type: ignore[arg-type]
        else:
            held[i] = bool(r.get("target_contained"))
    stored = np.array([bool(r["success"]) for r in records], dtype=bool)
    if not np.array_equal(held & (cqi < conv.threshold), stored):
        bad = int(np.flatnonzero((held & (cqi < conv.threshold)) != stored)[0])
        raise ValueError(
            f"run {records[bad].get('sample_index')!r}: its stored verdict is not 'held and CQI < "
            f"{conv.threshold}' (scored under another convention?)"
        )
    c = np.asarray(thresholds, dtype=float)
    return held[:, None] & (cqi[:, None] < c[None, :])


@dataclass(frozen=True)
class ThresholdCurve:
    """One rule's P[success at threshold c] with pointwise Clopper–Pearson intervals.

    :ivar thresholds: (T,) thresholds c.
    :ivar successes: (T,) runs succeeding at each.
    :ivar n: runs.
    :ivar low: (T,) interval lows; ``high`` likewise.
    """

    thresholds: tuple[float, ...]
    successes: tuple[int, ...]
    n: int
    low: tuple[float, ...]
    high: tuple[float, ...]

    @classmethod
    def of(
        cls, success: NDArray[np.bool_], thresholds: Sequence[float], level: float = 0.95
    ) -> ThresholdCurve:
        """From an (n, T) success matrix (:func:`threshold_successes`)."""
        k = success.sum(axis=0)
        cis = [binomial_intervals(int(x), success.shape[0], level)[0] for x in k]
        return cls(
            tuple(float(c) for c in thresholds),
            tuple(int(x) for x in k),
            int(success.shape[0]),
            tuple(ci[0] for ci in cis),
            tuple(ci[1] for ci in cis),
        )

    @property
    def p(self) -> tuple[float, ...]:
        """(T,) success shares."""
        return tuple(k / self.n for k in self.successes)

    def to_json(self) -> dict[str, object]:
        return {
            "thresholds": list(self.thresholds),
            "successes": list(self.successes),
            "n": self.n,
            "p": list(self.p),
            "ci_low": list(self.low),
            "ci_high": list(self.high),
        }


@dataclass(frozen=True)
class DifferenceBand:
    """The paired difference D(c) = P_a(c) − P_b(c) over thresholds, with a simultaneous band.

    The band is D(c) ± q·s(c), s(c) the bootstrap standard deviation of D*(c) and q the
    ``level`` quantile of ``max_c |D*(c) − D(c)| / s(c)`` (flights resampled with
    replacement, the same flights for a and b; thresholds where s(c) = 0 are left out of the
    maximum and get a band of width 0).  It covers the whole curve with probability ``level``
    (asymptotically), so "a ahead at every threshold" is read off it without multiplicity.

    :ivar rule_a: rule a's name; ``rule_b`` likewise.
    :ivar thresholds: (T,) thresholds.
    :ivar diff: (T,) D(c).
    :ivar low: (T,) band lows; ``high`` likewise.
    :ivar critical_value: q.
    :ivar n_bootstrap: resamples.
    :ivar level: the band's simultaneous level.
    """

    rule_a: str
    rule_b: str
    thresholds: tuple[float, ...]
    diff: tuple[float, ...]
    low: tuple[float, ...]
    high: tuple[float, ...]
    critical_value: float
    n_bootstrap: int
    level: float

    def to_json(self) -> dict[str, object]:
        return {
            "rule_a": self.rule_a,
            "rule_b": self.rule_b,
            "thresholds": list(self.thresholds),
            "diff": list(self.diff),
            "band_low": list(self.low),
            "band_high": list(self.high),
            "critical_value": self.critical_value,
            "n_bootstrap": self.n_bootstrap,
            "level": self.level,
        }

    def above_zero(self) -> tuple[bool, ...]:
        """Thresholds where the whole band lies above 0 (a ahead there)."""
        return tuple(lo > 0.0 for lo in self.low)


def difference_band(
    a: NDArray[np.bool_],
    b: NDArray[np.bool_],
    thresholds: Sequence[float],
    *,
    names: tuple[str, str] = ("a", "b"),
    n_bootstrap: int = 2000,
    seed: int = 0,
    level: float = 0.95,
) -> DifferenceBand:
    """The simultaneous band of P_a(c) − P_b(c) from paired (n, T) success matrices.

    :param seed: seed of the bootstrap's generator (``numpy.random.SeedSequence``).
    :raises ValueError: on matrices of different shapes, or fewer than 2 resamples.
    """
    if a.shape != b.shape or a.ndim != 2 or a.shape[1] != len(thresholds):
        raise ValueError(f"success matrices of shapes {a.shape} and {b.shape} are not paired")
    if n_bootstrap < 2:
        raise ValueError(f"n_bootstrap = {n_bootstrap!r} must be at least 2")
    d = a.astype(float) - b.astype(float)  # (n, T) per-flight differences
    n = d.shape[0]
    diff = d.mean(axis=0)
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    boot = np.empty((n_bootstrap, d.shape[1]))
    for i in range(n_bootstrap):
        boot[i] = d[rng.integers(0, n, n)].mean(axis=0)
    sd = boot.std(axis=0, ddof=1)
    live = sd > 0.0
    if live.any():
        t_max = np.max(np.abs(boot[:, live] - diff[live]) / sd[live], axis=1)
        q = float(np.quantile(t_max, level))
    else:
        q = 0.0
    half = q * sd
    return DifferenceBand(
        names[0],
        names[1],
        tuple(float(c) for c in thresholds),
        tuple(float(x) for x in diff),
        tuple(float(x) for x in diff - half),
        tuple(float(x) for x in diff + half),
        q,
        int(n_bootstrap),
        float(level),
    )


@dataclass(frozen=True)
class RuleSummary:
    """One rule on the held-out flights.

    :ivar name: its protocol name; ``rule_id`` the id its outcomes are stored under.
    :ivar successes: runs that succeed; ``n`` runs; ``p`` their share with its Clopper–Pearson
        interval ``ci``.
    :ivar mean_cqi: mean CQI over the runs with one, with its bootstrap interval ``cqi_ci``.
    :ivar n_diverged: diverged runs (failures); ``n_never_closed`` runs it never closed;
        ``n_not_contained`` runs that closed without diverging and ended with the target
        outside the net's hull (failures at every threshold c).
    :ivar median_close_time_s: median close instant (s; the smallest instant by which half the
        closing flights closed, as the median control uses; NaN: none closed).
    :ivar terms: mean of each CQI term over the runs with one (``position``, ``area``,
        ``volume``).
    :ivar gap_share: (P − P_F*) / (hindsight bound − P_F*) (NaN without a table or a gap).
    """

    name: str
    rule_id: str
    successes: int
    n: int
    p: float
    ci: tuple[float, float]
    mean_cqi: float
    cqi_ci: tuple[float, float]
    n_diverged: int
    n_never_closed: int
    n_not_contained: int
    median_close_time_s: float
    terms: dict[str, float]
    gap_share: float = math.nan

    def to_json(self) -> dict[str, object]:
        """Its fields (NaN stays NaN: ``studies.outputs.dumps`` writes it as null)."""
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def _summary(name: str, est: SuccessEstimate) -> RuleSummary:
    times = [r.get("close_time_s") for r in est.records]
    closed = [float(t) for t in times if t is not None]
    terms = {}
    for term in ("position", "area", "volume"):
        values = [r.get(f"{term}_term") for r in est.records]
        finite = [float(v) for v in values if v is not None and math.isfinite(float(v))]
        terms[term] = float(np.mean(finite)) if finite else math.nan
    mean = est.cqi["mean"]
    return RuleSummary(
        name,
        est.rule_id,
        est.k,
        est.n,
        est.p_hat,
        est.ci_exact,
        mean.value,
        (mean.low, mean.high),
        est.n_diverged,
        len(times) - len(closed),
        sum(not r.get("diverged") and r.get("target_contained") is False for r in est.records),
        median_close_time(closed) if closed else math.nan,
        terms,
    )


@dataclass(frozen=True)
class SecondaryTest:
    """A secondary paired test (protocol §7: unadjusted, labelled secondary)."""

    name: str
    comparison: Comparison

    def to_json(self) -> dict[str, object]:
        return {"name": self.name, **self.comparison.to_dict()}


def _primary_json(t: PrimaryTest) -> dict[str, object]:
    return {
        "name": t.name,
        "holm_pvalue": t.holm_pvalue,
        "shown_better": t.shown_better,
        "verdict": t.verdict,
        **t.comparison.to_dict(),
    }


@dataclass(frozen=True)
class DecisiveResult:
    """Everything the decisive report says, from the held-out stores alone.

    :ivar seed: held-out seed; ``n`` flights.
    :ivar rules: protocol name -> :class:`RuleSummary`.
    :ivar primary: the primary family (protocol §5).
    :ivar secondary: every other rule against F*, and PPO_rel against F_BO (unadjusted).
    :ivar hindsight: the share of flights some grid time captures (None without a table).
    :ivar curves: protocol name -> P[success at threshold c].
    :ivar bands: rule name -> its difference band against F*.
    :ivar contact: contact preset -> its primary family on its own flights.
    :ivar created_utc: when the held-out study was registered in each store.
    :ivar conventions: convention name -> rule name -> its runs re-scored under that success
        convention (:data:`capture.cqi.CONVENTIONS`; nothing simulated).
    """

    seed: int
    n: int
    rules: dict[str, RuleSummary]
    primary: tuple[PrimaryTest, ...]
    secondary: tuple[SecondaryTest, ...]
    hindsight: CurvePoint | None
    curves: dict[str, ThresholdCurve]
    bands: dict[str, DifferenceBand]
    contact: dict[str, tuple[PrimaryTest, ...]] = field(default_factory=dict)
    created_utc: tuple[str, ...] = ()
    conventions: dict[str, dict[str, ConventionScore]] = field(default_factory=dict)

    def to_json(self) -> dict[str, object]:
        """The result as JSON (``summary.json``)."""
        hind = self.hindsight
        return {
            "held_out": {
                "seed": self.seed,
                "n": self.n,
                "study_created_utc": list(self.created_utc),
            },
            "rules": {k: v.to_json() for k, v in self.rules.items()},
            "primary": [_primary_json(t) for t in self.primary],
            "secondary": [t.to_json() for t in self.secondary],
            "hindsight_bound": None
            if hind is None
            else {"successes": hind.successes, "n": hind.n, "p": hind.p, "ci": list(hind.ci)},
            "threshold_curves": {k: v.to_json() for k, v in self.curves.items()},
            "difference_bands": {k: v.to_json() for k, v in self.bands.items()},
            "contact": {k: [_primary_json(t) for t in v] for k, v in self.contact.items()},
            "conventions": {
                conv: {rule: score.to_json() for rule, score in by_rule.items()}
                for conv, by_rule in self.conventions.items()
            },
        }


def analyse(
    data: FlightOutcomes,
    *,
    contact: Mapping[str, FlightOutcomes] | None = None,
    thresholds: Sequence[float] = THRESHOLDS,
    config: CaptureConfig | None = None,
    n_bootstrap: int = 2000,
) -> DecisiveResult:
    """The protocol's analyses of the held-out flights (nothing simulated).

    :param data: :func:`read_flights` of the main flights (with the dense table for the
        hindsight bound).
    :param contact: contact preset -> :func:`read_flights` of its own flights (the primary
        family again, Holm within each).
    :param thresholds: the thresholds of the threshold-free comparison.
    :param config: the capture model of ``data`` (its convention reads the thresholds).
    :param n_bootstrap: resamples of every bootstrap (CQI intervals, difference bands).
    """
    ests = data.estimates
    primary = primary_family(ests, n=data.n, seed=data.seed, n_bootstrap=n_bootstrap)
    secondary = []
    pairs = [(k, "F*") for k in ests if k not in ("F*", "L*")]
    pairs += [p for p in EXTRA_SECONDARY if p[0] in ests and p[1] in ests]
    primary_pairs = {(t.comparison.rule_a, t.comparison.rule_b) for t in primary}
    for a, b in pairs:
        if (ests[a].rule_id, ests[b].rule_id) in primary_pairs:
            continue
        secondary.append(
            SecondaryTest(f"{a} vs {b}", compare(ests[a], ests[b], n_bootstrap=n_bootstrap))
        )
    hindsight = data.table.hindsight_bound() if data.table is not None else None
    rules = {}
    for name, est in ests.items():
        s = _summary(name, est)
        if hindsight is not None and "F*" in ests:
            gap = hindsight.p - ests["F*"].p_hat
            share = (est.p_hat - ests["F*"].p_hat) / gap if gap > 0 else math.nan
            s = RuleSummary(**{**s.__dict__, "gap_share": share})
        rules[name] = s
    succ = {
        name: threshold_successes(est.records, thresholds, config) for name, est in ests.items()
    }
    curves = {name: ThresholdCurve.of(m, thresholds) for name, m in succ.items()}
    bands = {
        name: difference_band(
            m,
            succ["F*"],
            thresholds,
            names=(name, "F*"),
            n_bootstrap=max(2, n_bootstrap),
            seed=data.seed,
        )
        for name, m in succ.items()
        if name != "F*"
    }
    from studies.compare.analysis import conventions

    rescored = conventions({"held_out": ests})["held_out"]
    contact_tests = {
        preset: primary_family(d.estimates, n=d.n, seed=d.seed, n_bootstrap=n_bootstrap)
        for preset, d in (contact or {}).items()
    }
    return DecisiveResult(
        data.seed,
        data.n,
        rules,
        primary,
        tuple(secondary),
        hindsight,
        curves,
        bands,
        contact_tests,
        data.created_utc,
        rescored,
    )
