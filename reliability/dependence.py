"""What a closing rule's close time depends on: the close time against the scenario.

:func:`close_time_dependence` regresses the close times of a rule's runs (e.g. a policy's over
the DoE) on three scenario features by least squares with an intercept:

* ``distance_m``: chaser-to-target distance (m);
* ``tilt_rad``: the angle between the target's axis (body z) and the line of sight (world z),
  ``arccos(R_zz)`` of the scenario's rotation (for the seed Table 4 DoE, which tilts about x
  only, this is the x Euler angle);
* ``spin_rad_s``: the magnitude ``|ω|`` of the initial angular velocity (rad/s).

Its R² says how much of the spread of close times the scenario explains linearly: ≈ 1 for a
rule that sets its close time from the scenario (a linear one exactly), ≈ 0 for one that
ignores it (a random or a fixed close time).  For distance and spin it also gives
partial-dependence data: the fitted linear effect over a grid (the other features at their
observed values, averaged) and, model-free, the mean close time in quantile bins of the
feature with its standard error.  Runs that never closed have no close time and are counted,
not used.  :func:`plot_close_time_dependence` draws both panels with matplotlib.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from capture.scenario import Scenario

__all__ = [
    "DEPENDENCE_FEATURES",
    "CloseTimeDependence",
    "DependenceCurve",
    "close_time_dependence",
    "distance_tilt_spin",
    "plot_close_time_dependence",
]

#: The regressors, in column order.
DEPENDENCE_FEATURES: tuple[str, ...] = ("distance_m", "tilt_rad", "spin_rad_s")
_CURVES = ("distance_m", "spin_rad_s")


def distance_tilt_spin(scenario: Scenario | Mapping[str, Any]) -> tuple[float, float, float]:
    """``(distance_m, tilt_rad, spin_rad_s)`` of a scenario (a :class:`Scenario` or its dict)."""
    s = scenario if isinstance(scenario, Scenario) else Scenario.from_dict(dict(scenario))
    rzz = Rotation.from_euler("xyz", s.orientation_rad).as_matrix()[2, 2]
    tilt = math.acos(max(-1.0, min(1.0, float(rzz))))
    return float(s.distance_m), tilt, float(np.linalg.norm(s.angular_velocity_rad_s))


@dataclass(frozen=True)
class DependenceCurve:
    """Partial-dependence data of the close time on one feature.

    :ivar feature: the feature's name (:data:`DEPENDENCE_FEATURES`).
    :ivar grid: (g,) feature values of the linear partial dependence.
    :ivar linear_pd_s: (g,) the fitted close time at each grid value, averaged over the runs'
        other features (s).
    :ivar bin_centers: (k,) mean feature value of each quantile bin.
    :ivar bin_mean_s: (k,) mean close time in the bin (s).
    :ivar bin_sem_s: (k,) its standard error (s; NaN for a bin of one run).
    :ivar bin_count: (k,) runs in the bin.
    """

    feature: str
    grid: tuple[float, ...]
    linear_pd_s: tuple[float, ...]
    bin_centers: tuple[float, ...]
    bin_mean_s: tuple[float, ...]
    bin_sem_s: tuple[float, ...]
    bin_count: tuple[int, ...]


@dataclass(frozen=True)
class CloseTimeDependence:
    """Result of :func:`close_time_dependence`.

    :ivar n: runs with a close time (used in the fit).
    :ivar n_never_closed: runs without one (not used).
    :ivar features: the regressors' names.
    :ivar intercept_s: fitted intercept (s).
    :ivar coef: fitted slope per feature (s per unit of the feature).
    :ivar r2: coefficient of determination of the linear fit (1 − SS_res/SS_tot; NaN when
        fewer runs than parameters or all close times are equal).
    :ivar close_time_sd_s: standard deviation of the close times (s).
    :ivar curves: partial-dependence data on distance and spin.
    """

    n: int
    n_never_closed: int
    features: tuple[str, ...]
    intercept_s: float
    coef: dict[str, float]
    r2: float
    close_time_sd_s: float
    curves: dict[str, DependenceCurve]

    def to_dict(self) -> dict[str, Any]:
        """Plain, JSON-ready dict (NaN -> None)."""

        def clean(v: Any) -> Any:
            if isinstance(v, float):
                return v if math.isfinite(v) else None
            if isinstance(v, tuple | list):
                return [clean(x) for x in v]
            if isinstance(v, dict):
                return {k: clean(x) for k, x in v.items()}
            return v

        out = {
            "n": self.n,
            "n_never_closed": self.n_never_closed,
            "features": list(self.features),
            "intercept_s": self.intercept_s,
            "coef": self.coef,
            "r2": self.r2,
            "close_time_sd_s": self.close_time_sd_s,
            "curves": {k: c.__dict__ for k, c in self.curves.items()},
        }
        return dict(clean(out))

    def __str__(self) -> str:
        slopes = ", ".join(f"{k} {v:+.3g}" for k, v in self.coef.items())
        return (
            f"close time ~ distance + tilt + |omega| over {self.n} runs "
            f"({self.n_never_closed} never closed): R^2 = {self.r2:.3f}; slopes (s per unit): "
            f"{slopes}"
        )


def _curve(
    name: str,
    x: NDArray[np.float64],
    t: NDArray[np.float64],
    design: NDArray[np.float64],
    beta: NDArray[np.float64],
    j: int,
    n_bins: int,
    n_grid: int,
) -> DependenceCurve:
    grid = np.linspace(x.min(), x.max(), n_grid) if x.size else np.zeros(0)
    pd = []
    for g in grid:
        d = design.copy()
        d[:, j + 1] = g
        pd.append(float((d @ beta).mean()))
    k = max(1, min(n_bins, x.size))
    edges = np.quantile(x, np.linspace(0.0, 1.0, k + 1))
    which = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, k - 1)
    centers, means, sems, counts = [], [], [], []
    for b in range(k):
        sel = which == b
        m = int(sel.sum())
        if m == 0:
            continue
        centers.append(float(x[sel].mean()))
        means.append(float(t[sel].mean()))
        sems.append(float(t[sel].std(ddof=1) / math.sqrt(m)) if m > 1 else math.nan)
        counts.append(m)
    return DependenceCurve(
        name, tuple(map(float, grid)), tuple(pd), tuple(centers), tuple(means), tuple(sems),
        tuple(counts),
    )  # fmt: skip


def close_time_dependence(
    close_times_s: Sequence[float | None] | ArrayLike,
    scenarios: Sequence[Scenario | Mapping[str, Any]],
    *,
    n_bins: int = 5,
    n_grid: int = 25,
) -> CloseTimeDependence:
    """Regress close times on distance, tilt and spin; partial dependence on distance and spin.

    :param close_times_s: (n,) close time of each run (s); None / NaN: never closed.
    :param scenarios: (n,) the runs' scenarios (:class:`Scenario` or its dict, e.g.
        ``[r["scenario"] for r in estimate.records]``).
    :param n_bins: quantile bins of the binned means.
    :param n_grid: grid points of the linear partial dependence.
    :raises ValueError: for different lengths, negative times or fewer than 2 closed runs.
    """
    raw = [math.nan if v is None else float(v) for v in np.asarray(close_times_s, object).ravel()]
    t_all = np.asarray(raw, dtype=np.float64)
    if t_all.size != len(scenarios):
        raise ValueError(
            f"close_times_s has {t_all.size} entries but scenarios {len(scenarios)}: one each"
        )
    if np.any(t_all[~np.isnan(t_all)] < 0.0) or np.any(np.isinf(t_all)):
        raise ValueError("close_times_s must be finite times >= 0 s or None (never closed)")
    if isinstance(n_bins, bool) or not isinstance(n_bins, int) or n_bins < 1:
        raise ValueError(f"n_bins = {n_bins!r} must be an int >= 1")
    if isinstance(n_grid, bool) or not isinstance(n_grid, int) or n_grid < 2:
        raise ValueError(f"n_grid = {n_grid!r} must be an int >= 2")
    closed = ~np.isnan(t_all)
    if closed.sum() < 2:
        raise ValueError(f"close_time_dependence needs >= 2 runs that closed, got {closed.sum()}")
    feats = np.array([distance_tilt_spin(s) for s, c in zip(scenarios, closed, strict=True) if c])
    t = t_all[closed]
    design = np.column_stack([np.ones(t.size), feats])
    beta, *_ = np.linalg.lstsq(design, t, rcond=None)
    resid = t - design @ beta
    ss_tot = float(np.sum((t - t.mean()) ** 2))
    r2 = math.nan
    # A constant close time (a fixed rule) has nothing to explain; its ss_tot is rounding noise
    # (the mean of n equal floats need not equal them), which would give a meaningless R².
    no_spread = ss_tot <= t.size * (1e-12 * max(1.0, float(np.max(np.abs(t))))) ** 2
    if t.size > design.shape[1] and not no_spread:
        r2 = 1.0 - float(np.sum(resid**2)) / ss_tot
    curves = {
        name: _curve(name, feats[:, j], t, design, beta, j, n_bins, n_grid)
        for j, name in enumerate(DEPENDENCE_FEATURES)
        if name in _CURVES
    }
    return CloseTimeDependence(
        n=int(t.size),
        n_never_closed=int((~closed).sum()),
        features=DEPENDENCE_FEATURES,
        intercept_s=float(beta[0]),
        coef={name: float(b) for name, b in zip(DEPENDENCE_FEATURES, beta[1:], strict=True)},
        r2=r2,
        close_time_sd_s=float(t.std(ddof=1)),
        curves=curves,
    )


def plot_close_time_dependence(
    results: Mapping[str, CloseTimeDependence] | CloseTimeDependence, axes: Any = None
) -> Any:
    """Close time against distance and against ``|ω|``: binned means (± 1 SE) and the linear
    partial dependence, one colour per rule.

    :param results: one result, or ``{label: result}`` to compare rules (e.g. the policy and
        the scenario-aware rule).
    :param axes: None (a new figure) or two matplotlib Axes.
    :return: the matplotlib Figure.
    """
    try:
        import matplotlib.pyplot as plt
    except ImportError as err:
        raise ImportError(
            "plot_close_time_dependence needs matplotlib: pip install 'tethernet[report]'"
        ) from err
    if isinstance(results, CloseTimeDependence):
        results = {"rule": results}
    if axes is None:
        fig, axes = plt.subplots(1, 2, figsize=(9, 3.5), sharey=True)
    fig = axes[0].figure
    units = {"distance_m": "distance (m)", "spin_rad_s": "|ω| (rad/s)"}
    for ax, name in zip(axes, _CURVES, strict=True):
        for i, (label, res) in enumerate(results.items()):
            c = res.curves[name]
            color = f"C{i}"
            ax.errorbar(
                c.bin_centers, c.bin_mean_s, yerr=np.nan_to_num(c.bin_sem_s), fmt="o",
                color=color, capsize=3, label=f"{label} (R² = {res.r2:.2f})",
            )  # fmt: skip
            ax.plot(c.grid, c.linear_pd_s, color=color, ls="--", lw=1)
        ax.set_xlabel(units[name])
    axes[0].set_ylabel("close time (s)")
    axes[0].legend(loc="best", fontsize="small")
    fig.tight_layout()
    return fig
