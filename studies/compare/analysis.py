"""The DoE regions and per-rule figures of the comparison (no new runs: the DoE runs split by
scenario).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

from reliability.compare import Comparison
from reliability.estimate import SuccessEstimate
from reliability.rules import RulePair
from studies.compare.jsontypes import JsonObject, as_float, as_list, as_object
from studies.compare.records import CellEstimate, DependenceRow, RegionCell
from studies.compare.result import CloseTimeStats, ConventionScore

if TYPE_CHECKING:
    from studies.compare.settings import CompareSettings

__all__ = [
    "close_time_stats",
    "conventions",
    "holm_family",
    "region_edges",
    "regions",
    "scenario_coordinates",
    "state_dependence",
]


def region_edges(distance_bins: int, omega_bins: int) -> tuple[list[float], list[float]]:
    """Bin edges of the DoE regions: target distance (m) over seed Table 4's range, and
    ``|angular velocity|`` (rad/s) from 0 to the largest ``|omega|`` the DoE box allows."""
    import numpy as np

    from capture.scenario import DOE_BOUNDS

    d_lo, d_hi = DOE_BOUNDS.distance_m
    lo = np.asarray(DOE_BOUNDS.angular_velocity_rad_s[0], dtype=float)
    hi = np.asarray(DOE_BOUNDS.angular_velocity_rad_s[1], dtype=float)
    w_max = float(np.linalg.norm(np.maximum(np.abs(lo), np.abs(hi))))
    return (
        [float(x) for x in np.linspace(d_lo, d_hi, distance_bins + 1)],
        [float(x) for x in np.linspace(0.0, w_max, omega_bins + 1)],
    )


def scenario_coordinates(record: JsonObject) -> tuple[float, float]:
    """(distance m, ``|angular velocity|`` rad/s) of a run record's scenario."""
    s = as_object(record["scenario"], "a run record's scenario")
    w = as_list(s["angular_velocity_rad_s"], "its angular_velocity_rad_s")
    distance = as_float(s["distance_m"], "its distance_m")
    return float(distance), float(math.sqrt(sum(float(as_float(x, "ω") ** 2) for x in w)))


def _bin(x: float, edges: list[float]) -> int:
    for i in range(len(edges) - 1):
        if x < edges[i + 1]:
            return i
    return len(edges) - 2


def close_time_stats(est: SuccessEstimate) -> CloseTimeStats:
    """Closing-time and N_L figures of a SuccessEstimate, read from its records and its N_L
    histogram (:meth:`CloseTimeStats.of`): mean commanded close time (s) over the runs that
    closed, runs that never closed, mean locked pairs N_L."""
    return CloseTimeStats.of(est)


def regions(
    doe: Mapping[str, SuccessEstimate],
    settings: CompareSettings,
    cqi_threshold: float,
    pairs: Sequence[RulePair],
) -> list[RegionCell]:
    """Per-region results from the DoE runs (same records, split by scenario): each rule's
    :class:`~reliability.SuccessEstimate` of the cell's runs, and in each cell the paired
    comparison of every pair in ``pairs`` whose rules are both in ``doe`` (rule key ->
    SuccessEstimate)."""
    from reliability import compare

    d_edges, w_edges = region_edges(settings.distance_bins, settings.omega_bins)
    any_est = next(iter(doe.values()))
    cell_of: dict[int, tuple[int, int]] = {}
    for r in any_est.records:
        d, w = scenario_coordinates(r)
        cell_of[int(r["sample_index"])] = (_bin(d, d_edges), _bin(w, w_edges))
    cells: list[RegionCell] = []
    for i in range(settings.distance_bins):
        for j in range(settings.omega_bins):
            idx = {k for k, c in cell_of.items() if c == (i, j)}
            estimates: dict[str, SuccessEstimate] = {}
            comparisons: dict[str, Comparison] = {}
            if idx:
                for key, est in doe.items():
                    estimates[key] = SuccessEstimate.from_outcomes(
                        [r for r in est.records if int(r["sample_index"]) in idx],
                        est.rule_id,
                        cqi_threshold=cqi_threshold,
                        n_bootstrap=settings.n_bootstrap,
                        bootstrap_seed=settings.seed,
                    )
                for pair in pairs:
                    a, b = pair.a.key, pair.b.key
                    if a in estimates and b in estimates:
                        comparisons[pair.name] = compare(
                            estimates[a],
                            estimates[b],
                            n_bootstrap=settings.n_bootstrap,
                            seed=settings.seed,
                        )
            cells.append(
                RegionCell(
                    (d_edges[i], d_edges[i + 1]),
                    (w_edges[j], w_edges[j + 1]),
                    len(idx),
                    {k: CellEstimate.of(e) for k, e in estimates.items()},
                    comparisons,
                )
            )
    return cells


def holm_family(
    comparisons: Mapping[str, Mapping[str, Comparison]],
) -> dict[str, dict[str, float]]:
    """Holm-adjusted exact McNemar p-values across every comparison of every section (the
    report's family): section -> comparison name -> adjusted p."""
    from reliability.compare import holm

    names = [(section, name) for section, cs in comparisons.items() for name in cs]
    out: dict[str, dict[str, float]] = {section: {} for section in comparisons}
    if not names:
        return out
    adjusted = holm([comparisons[s][n].mcnemar_pvalue for s, n in names])
    for (section, name), p in zip(names, adjusted, strict=True):
        out[section][name] = float(p)
    return out


def state_dependence(
    doe: Mapping[str, SuccessEstimate], keys: tuple[str, ...]
) -> dict[str, DependenceRow]:
    """Close time against the scenario (:func:`reliability.close_time_dependence`) of each rule
    in ``keys`` that was evaluated over the DoE, from its runs (no new runs)."""
    from reliability.dependence import close_time_dependence

    out: dict[str, DependenceRow] = {}
    for key in keys:
        est = doe.get(key)
        if est is None:
            continue
        times = [r.get("close_time_s") for r in est.records]
        scenarios = [r["scenario"] for r in est.records]
        try:
            out[key] = DependenceRow(key, close_time_dependence(times, scenarios))
        except ValueError as err:
            out[key] = DependenceRow(key, None, str(err))
    return out


def conventions(
    estimates: Mapping[str, Mapping[str, SuccessEstimate]],
) -> dict[str, dict[str, dict[str, ConventionScore]]]:
    """The headline P[success] of every rule under each named success convention
    (:data:`capture.cqi.CONVENTIONS`), re-scored from the runs' stored final-window series by
    :func:`capture.cqi.rescore`: nothing is simulated.

    :return: section -> convention name -> rule key -> :class:`ConventionScore` (skipped,
        saying why, for a rule whose runs cannot be re-scored: no series, i.e. synthetic runs,
        or runs stored before outcome schema 2).
    """
    from capture.cqi import CONVENTIONS, NotRescorableError, rescore

    out: dict[str, dict[str, dict[str, ConventionScore]]] = {}
    for section, ests in estimates.items():
        table: dict[str, dict[str, ConventionScore]] = {name: {} for name in CONVENTIONS}
        for key, est in ests.items():
            for name, conv in CONVENTIONS.items():
                try:
                    k = sum(rescore(r, conv).success for r in est.records)
                except NotRescorableError as err:
                    table[name][key] = ConventionScore(None, None, None, str(err))
                    continue
                table[name][key] = ConventionScore(int(k), est.n, k / est.n)
        out[section] = table
    return out
