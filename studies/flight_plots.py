"""Figures of a dense close-time table (issue 32): what a reader would rather see than read.

- :func:`plot_success_curve`: P[success] against the close time over the table's flights, with
  Clopper–Pearson intervals, the best fixed time and where the optimum lies (its bootstrap
  interval), the hindsight bound, and any close times to mark (the nominal BO's 24.15 s);
- :func:`plot_windows`: each flight's success window (its first to last successful grid time,
  a gap where it is broken) against each scenario feature (distance, tilt, spin), so how the
  window moves with the scenario is seen beside the R² the summary states.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from reliability.flight_tables import CloseTimeTable

__all__ = ["FEATURE_LABELS", "plot_success_curve", "plot_windows"]

#: Axis labels of the DoE's free scenario features (``DoESampler().bounds.free_labels()``).
FEATURE_LABELS: dict[str, str] = {
    "distance_m": "distance to the target (m)",
    "orientation_rad[0]": "tilt, orientation x (rad)",
    "angular_velocity_rad_s[1]": "spin, angular velocity y (rad/s)",
    "angular_velocity_rad_s[2]": "spin, angular velocity z (rad/s)",
}


def plot_success_curve(
    table: CloseTimeTable,
    path: Path,
    *,
    marks_s: Sequence[tuple[float, str]] = (),
    seed: int = 0,
) -> None:
    """P[success] against the close time (PNG or SVG by ``path``'s suffix).

    :param marks_s: (close time in s, label) to draw as vertical lines.
    :param seed: the seed of the best fixed time's bootstrap (as the summary's).
    """
    from studies.plots import save_figure, use_agg

    use_agg()
    import matplotlib.pyplot as plt

    curve = table.success_curve()
    t = np.array([p.close_time_s for p in curve])
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    ax.fill_between(t, [p.ci[0] for p in curve], [p.ci[1] for p in curve], alpha=0.2)
    ax.plot(t, [p.p for p in curve], marker="o", ms=3, label="P[success] (95% Clopper–Pearson)")
    best = table.best_fixed_time(seed=seed)
    lo, hi = best.time_interval_s
    where = f"where the optimum lies ({lo:g}–{hi:g} s)"
    ax.axvspan(lo, hi, color="tab:green", alpha=0.1, label=where)
    chosen = f"best fixed time {best.close_time_s:g} s: {best.successes}/{best.n}"
    ax.plot([best.close_time_s], [best.p], "*", ms=12, color="tab:green", label=chosen)
    bound = table.hindsight_bound()
    hind = f"hindsight bound {bound.successes}/{bound.n}"
    ax.axhline(bound.p, color="0.3", ls=":", label=hind)
    for time_s, label in marks_s:
        ax.axvline(time_s, color="tab:red", ls="--", lw=1, label=label)
    ax.set_xlabel("close time (s)")
    ax.set_ylabel(f"P[success] over {table.n_flights} DoE flights")
    ax.set_ylim(0, 1.02)
    ax.legend(fontsize=8, loc="lower center")
    save_figure(fig, path)


def plot_windows(table: CloseTimeTable, path: Path, feature_names: Sequence[str]) -> None:
    """Each flight's successful close times (dots) and its window's centre (black: midway
    between its first and last successful time) against each scenario feature that varies,
    one panel a feature; ``feature_names`` names those features in column order.

    :raises ValueError: for a table without scenarios.
    """
    from studies.plots import save_figure, use_agg

    if table.scenarios is None:
        raise ValueError("this table has no scenarios to plot the windows against")
    use_agg()
    import matplotlib.pyplot as plt

    windows = table.success_windows()
    columns = [c for c in range(table.scenarios.shape[1]) if np.ptp(table.scenarios[:, c]) > 0]
    names = list(feature_names) if len(feature_names) == len(columns) else []
    fig, axes = plt.subplots(1, len(columns), figsize=(3.2 * len(columns), 3.8), sharey=True)
    axes = np.atleast_1d(axes)
    for i, (ax, c) in enumerate(zip(axes, columns, strict=True)):
        x = table.scenarios[:, c]
        rows, cols = np.nonzero(table.success)
        ax.plot(x[rows], table.close_times_s[cols], ".", color="tab:blue", ms=2, alpha=0.35)
        centre = np.array([w.centre_s for w in windows])
        ax.plot(x, centre, "o", color="k", ms=3, label="window centre")
        none = ~np.isfinite(centre)
        ax.plot(x[none], np.full(int(none.sum()), table.close_times_s[0]), "x", color="tab:red")
        name = names[i] if names else f"scenario column {c}"
        ax.set_xlabel(FEATURE_LABELS.get(name, name))
    axes[0].set_ylabel("close time (s)")
    axes[0].legend(fontsize=7, loc="upper left")
    r2 = table.window_centre_r2() if table.n_flights > len(columns) + 2 else float("nan")
    fig.suptitle(
        f"Successful close times of each of {table.n_flights} flights (blue) and the window "
        f"centre (black; R² on the scenario {r2:.2f}; red x: no window)",
        fontsize=9,
    )
    save_figure(fig, path)
