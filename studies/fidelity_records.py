"""The JSON shapes of ``python -m studies.fidelity``'s contact summaries
(:mod:`studies.fidelity_contact` writes them, :mod:`studies.fidelity_plots` draws them)."""

from __future__ import annotations

from typing import TypedDict

__all__ = ["FidelityCurvePoint", "FidelityPaired", "FidelityPairedPoint", "FidelityPoint"]


class FidelityPoint(TypedDict):
    """One close time's runs: successes with the 95% Wilson interval, the means of the
    verdict's quantities (None without a finite value), and the successes under the seed's
    CQI-only verdict and the centre-guard verdict (CQI-only and the target's centre held)."""

    n: int
    successes: int
    wilson95: list[float]
    diverged: int
    mean_cqi: float | None
    mean_contained_fraction: float | None
    mean_n_locked: float | None
    cqi_only_successes: int
    centre_guard_successes: int


class FidelityCurvePoint(FidelityPoint):
    """A :class:`FidelityPoint` of a close-time curve."""

    close_time_s: float


class FidelityPaired(TypedDict):
    """``a - b`` over their common runs (:func:`reliability.compare`): success rates, ΔP with
    its 95% interval (method named) and the exact McNemar p, ΔCQI with its paired-bootstrap
    interval over the runs where neither diverged."""

    n_pairs: int
    p_a: float
    p_b: float
    dP: float
    dP_ci95: list[float]
    dP_ci_method: str
    mcnemar_p: float
    n_cqi_pairs: int
    dCQI: float
    dCQI_ci95: list[float]


class FidelityPairedPoint(FidelityPaired):
    """A :class:`FidelityPaired` difference at one close time of a curve."""

    close_time_s: float
