"""Figures of ``tethernet baseline``: ``gp.png`` and ``scenario_aware.png`` (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Protocol

from studies.plots import ReportSettings, save_figure, use_agg

if TYPE_CHECKING:
    from surrogates.grid import GridResult
    from surrogates.optimise import OptimisationResult
    from surrogates.scenario_aware import LeaveOneOutError, ScenarioAwareFit

__all__ = ["BaselinePlotSettings", "plot_gp", "plot_scenario_aware"]


class BaselinePlotSettings(ReportSettings, Protocol):
    """What the figures read of the study's settings
    (:class:`studies.baseline.BaselineSettings`)."""

    @property
    def preset(self) -> str: ...
    @property
    def bounds_s(self) -> tuple[float, float]: ...
    @property
    def runs_per_point(self) -> int: ...
    @property
    def grid_n(self) -> int: ...


def plot_gp(
    result: OptimisationResult, grid: GridResult, settings: BaselinePlotSettings, path: Path
) -> None:
    """GP mean and 95% interval of P[success] vs close time, the evaluated points and the grid;
    the incumbent per iteration (``gp.png``)."""
    use_agg()
    import matplotlib.pyplot as plt
    import numpy as np

    lo, hi = settings.bounds_s
    xs = np.linspace(lo, hi, 301)
    mean, lower, upper = result.model.predict(xs)
    fig, (ax, ax_it) = plt.subplots(1, 2, figsize=(11, 4), width_ratios=(3, 2))
    ax.fill_between(xs, lower, upper, color="C0", alpha=0.2, label="GP 95% interval")
    ax.plot(xs, mean, color="C0", label="GP mean")
    if grid is not None:
        ax.plot(
            grid.close_times_s,
            [e.p_hat for e in grid.estimates],
            "s",
            color="0.5",
            ms=4,
            label=f"grid p-hat (n = {settings.grid_n})",
        )
    pts = result.points
    ax.scatter(
        [p.close_time_s for p in pts],
        [p.p_hat for p in pts],
        c=[p.iteration for p in pts],
        cmap="viridis",
        zorder=3,
        label=f"BO points (n = {settings.runs_per_point}; colour = iteration)",
    )
    ax.axvline(result.best_close_time_s, color="C3", ls="--", label="best close time")
    ax.set_xlabel("close time (s)")
    ax.set_ylabel("P[success]")
    ax.set_ylim(-0.02, 1.02)
    ax.legend(fontsize="small", loc="lower right")
    tag = "REDUCED (--quick or small net) " if settings.reduced else ""
    ax.set_title(f"{tag}P[success] vs close time, {settings.preset} net", fontsize="medium")
    its = result.iterations
    ax_it.errorbar(
        [it.runs_used for it in its],
        [it.incumbent_mean for it in its],
        yerr=[
            [it.incumbent_mean - it.incumbent_lower for it in its],
            [it.incumbent_upper - it.incumbent_mean for it in its],
        ],
        fmt="o-",
        capsize=3,
    )
    for it in its:
        ax_it.annotate(
            f"{it.incumbent_close_time_s:.2f} s",
            (it.runs_used, it.incumbent_mean),
            fontsize="x-small",
            xytext=(3, 3),
            textcoords="offset points",
        )
    ax_it.set_xlabel("runs used")
    ax_it.set_ylabel("incumbent posterior P[success]")
    ax_it.set_title("incumbent per iteration", fontsize="medium")
    save_figure(fig, path)


def plot_scenario_aware(
    fit: ScenarioAwareFit, loo: LeaveOneOutError, settings: BaselinePlotSettings, path: Path
) -> None:
    """Predicted (LOO and in-sample) vs optimised close time; optimum vs distance."""
    use_agg()
    import matplotlib.pyplot as plt
    import numpy as np

    from capture.scenario import DOE_BOUNDS
    from surrogates.scenario_aware import scenario_features

    rule = fit.rule
    lo, hi = rule.bounds_s
    target = np.asarray(fit.best_close_times_s)
    loo_pred = np.asarray(loo.predictions_s)
    feats = np.array([scenario_features(sc, rule.feature_labels) for sc in fit.scenarios])
    fitted = np.asarray(rule.predict_close_time_s(feats))
    bound = np.asarray(fit.on_bound())
    fig, (ax, ax_d) = plt.subplots(1, 2, figsize=(11, 5.0))
    ax.plot([lo, hi], [lo, hi], color="0.5", lw=1, label="predicted = optimised")
    ax.scatter(target, fitted, marker="x", color="0.4", label="in-sample fit")
    ax.scatter(
        target[~bound], loo_pred[~bound], color="C0", zorder=3, label="leave-one-out prediction"
    )
    if bound.any():
        ax.scatter(
            target[bound],
            loo_pred[bound],
            facecolors="none",
            edgecolors="C3",
            zorder=3,
            label="LOO, optimum on a search bound",
        )
    ax.set_xlim(lo - 0.5, hi + 0.5)
    # A leave-one-out prediction can fall outside the search bounds: keep it in view.
    ax.set_ylim(min(lo, float(loo_pred.min())) - 0.5, max(hi, float(loo_pred.max())) + 0.5)
    ax.set_xlabel("BO-optimised close time of the training scenario (s)")
    ax.set_ylabel("predicted close time (s)")
    tag = "REDUCED (--quick or small net) " if settings.reduced else ""
    ax.set_title(
        f"{tag}LOO RMSE {loo.rmse_s:.2f} s (predict-the-mean {loo.mean_predictor_rmse_s:.2f} s), "
        f"m = {loo.n}",
        fontsize="medium",
    )
    # Legends below the axes: inside, any corner can hide a training scenario's point.
    ax.legend(fontsize="small", loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2)
    # Optimum vs distance, with the rule's prediction at the DoE centre of the other features.
    labels = list(rule.feature_labels)
    if "distance_m" in labels:
        j = labels.index("distance_m")
        centre = (DOE_BOUNDS.lower_vector() + DOE_BOUNDS.upper_vector()) / 2.0
        from capture.scenario import SCENARIO_VECTOR_LABELS

        base = np.array([centre[SCENARIO_VECTOR_LABELS.index(lab)] for lab in labels])
        d = np.linspace(DOE_BOUNDS.distance_m[0], DOE_BOUNDS.distance_m[1], 101)
        grid = np.tile(base, (d.size, 1))
        grid[:, j] = d
        mean, std = rule.predict_close_time_s(grid, return_std=True)
        ax_d.fill_between(d, mean - 2 * std, mean + 2 * std, color="C0", alpha=0.2, label="GP ±2σ")
        ax_d.plot(d, mean, color="C0", label="rule, other features at DoE centre")
        ax_d.scatter(feats[:, j], target, color="k", zorder=3, label="BO optimum")
        ax_d.set_xlabel("distance (m)")
    else:
        ax_d.scatter(range(len(target)), target, color="k", label="BO optimum")
        ax_d.set_xlabel("training scenario")
    ax_d.axhline(lo, color="0.6", ls=":")
    ax_d.axhline(hi, color="0.6", ls=":", label="search bounds")
    ax_d.set_ylabel("close time (s)")
    ax_d.set_title(f"{tag}optimised close time over the DoE", fontsize="medium")
    ax_d.legend(fontsize="small", loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2)
    save_figure(fig, path)
