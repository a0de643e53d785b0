"""The report's figures (matplotlib, Agg): headline, training curve, CQI and closing-time
distributions, success maps, sensitivity indices, the fallback frame strip."""

from __future__ import annotations

import math
import textwrap
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from capture.records import ClosingRule
from studies.compare.analysis import region_edges, scenario_coordinates
from studies.compare.jsontypes import JsonObject
from studies.compare.records import CONTROL_KEYS, RULE_KEYS
from studies.report.format import SECTION_TITLES
from studies.seed_reference import SEED_FIXED_P_SUCCESS, SEED_POLICY_P_SUCCESS

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from sklearn.pipeline import Pipeline

    from capture.config import CaptureConfig
    from capture.scenario import Scenario
    from reliability.dependence import CloseTimeDependence
    from reliability.estimate import SuccessEstimate
    from studies.compare.result import CompareResult, SensitivityResult

__all__ = [
    "Filmstrip",
    "fallback_filmstrip",
    "fig_close_times",
    "fig_cqi",
    "fig_dependence",
    "fig_headline",
    "fig_sensitivity",
    "fig_success_maps",
    "fig_training",
    "success_map_model",
]

_COLOURS = {
    "policy": "C0",
    "fixed": "C3",
    "scenario_aware": "C2",
    "policy_deterministic": "C9",
    "policy_stochastic": "C9",
    "policy_median": "C9",
    "random_close": "C7",
    "median_close": "C5",
}


def _without_controls(ests: Mapping[str, SuccessEstimate]) -> dict[str, SuccessEstimate]:
    """The rules evaluated in both sections (the controls run over the DoE only)."""
    return {k: e for k, e in ests.items() if k not in CONTROL_KEYS}


def _plt() -> ModuleType:
    """:mod:`matplotlib.pyplot` on the Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _tag(reduced: bool) -> str:
    return "REDUCED: " if reduced else ""


def _save(fig: Figure, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _plt().close(fig)


def fig_headline(result: CompareResult, labels: Mapping[str, str], path: Path) -> None:
    plt = _plt()

    widths = [len(result.estimates[s]) for s in ("scenario", "doe")]
    fig, axes = plt.subplots(
        1, 2, figsize=(12, 4.6), sharey=True, gridspec_kw={"width_ratios": widths}
    )
    for ax, section in zip(axes, ("scenario", "doe"), strict=True):
        ests = result.estimates[section]
        for x, (key, est) in enumerate(ests.items()):
            lo, hi = est.ci_exact
            ax.errorbar(
                x,
                est.p_hat,
                yerr=[[est.p_hat - lo], [hi - est.p_hat]],
                fmt="o",
                capsize=5,
                color=_COLOURS.get(key, "k"),
            )
        names = [textwrap.fill(labels[k], 26) for k in ests]
        ax.set_xticks(range(len(ests)), names, rotation=35, ha="right", fontsize="x-small")
        if section == "doe":
            ax.axhline(
                SEED_POLICY_P_SUCCESS,
                color="C0",
                ls=":",
                label=f"seed policy {SEED_POLICY_P_SUCCESS:.0%} (DoE)",
            )
        else:
            ax.axhline(
                SEED_FIXED_P_SUCCESS,
                color="C3",
                ls=":",
                label=f"seed fixed time {SEED_FIXED_P_SUCCESS:.0%}",
            )
        ax.set_ylim(-0.02, 1.05)
        ax.set_title(
            f"{_tag(result.reduced)}{SECTION_TITLES[section]}, n = {next(iter(ests.values())).n}",
            fontsize="medium",
        )
        ax.legend(fontsize="small", loc="lower right")
    axes[0].set_ylabel("P[success], 95% Clopper–Pearson")
    _save(fig, path)


def fig_training(rows: list[dict[str, float]], reduced: bool, path: Path) -> bool:
    xs = [r.get("episode", float(i)) for i, r in enumerate(rows)]
    # mean10 is the running mean of the seed's R_A (episode_mean_reward), so plot R_A beside
    # it; fall back on the undiscounted episode sum for logs without that column.
    column = (
        "episode_mean_reward" if rows and "episode_mean_reward" in rows[0] else "episode_reward"
    )
    reward = [r.get(column, math.nan) for r in rows]
    mean10 = [r.get("mean10", math.nan) for r in rows]
    if not rows or all(math.isnan(v) for v in reward):
        return False
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 3.6))
    what = "episodic reward R_A" if column == "episode_mean_reward" else "episode reward (sum)"
    ax.plot(xs, reward, color="C0", alpha=0.35, lw=0.8, label=what)
    ax.plot(xs, mean10, color="C0", lw=2, label="10-episode mean")
    steps = [r.get("global_step", math.nan) for r in rows]
    last = steps[-1] if steps and math.isfinite(steps[-1]) else None
    ax.set_xlabel("episode")
    ax.set_ylabel("reward")
    ax.set_title(
        f"{_tag(reduced)}training curve ({len(rows)} episodes"
        + (f", {int(last)} steps" if last is not None else "")
        + ")",
        fontsize="medium",
    )
    ax.legend(fontsize="small")
    _save(fig, path)
    return True


def _rule_hist(
    ax: Axes, key: str, values: NDArray[np.float64], bins: NDArray[np.float64], label: str
) -> None:
    """One rule's values as a step histogram in the rule's colour."""
    ax.hist(
        values,
        bins=bins.tolist(),
        histtype="step",
        lw=1.8,
        color=_COLOURS.get(key, "k"),
        label=label,
    )


def fig_cqi(result: CompareResult, labels: Mapping[str, str], threshold: float, path: Path) -> None:
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for ax, section in zip(axes, ("scenario", "doe"), strict=True):
        ests = _without_controls(result.estimates[section])
        vals = [e.cqi_values() for e in ests.values()]
        finite = np.concatenate([v[np.isfinite(v)] for v in vals]) if vals else np.array([])
        hi = max(float(finite.max()) if finite.size else threshold, threshold) * 1.05
        bins = np.linspace(0.0, hi, 25)
        for key, v in zip(ests, vals, strict=True):
            v = v[np.isfinite(v)]
            _rule_hist(ax, key, v, bins, f"{labels[key]} (n = {v.size})")
        ax.axvline(threshold, color="k", ls="--", label=f"CQI = {threshold:g} (success below)")
        ax.set_xlabel("CQI at the end of the capture window")
        ax.set_ylabel("runs")
        ax.set_title(f"{_tag(result.reduced)}{SECTION_TITLES[section]}", fontsize="medium")
        ax.legend(fontsize="x-small")
    _save(fig, path)


def success_map_model(records: Sequence[JsonObject]) -> tuple[Pipeline | None, str]:
    """A scikit-learn classifier of success from (distance m, ``|angular velocity|`` rad/s) fitted
    to run records: standardised quadratic features, L2 logistic regression (C = 1).

    :return: (fitted pipeline or None when all runs share one verdict, a note).
    """
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import PolynomialFeatures, StandardScaler

    X = np.array([scenario_coordinates(r) for r in records], dtype=float)
    y = np.array([bool(r["success"]) for r in records], dtype=int)
    if y.min() == y.max():
        verdict = "succeeded" if y[0] else "failed"
        return None, f"all {y.size} runs {verdict}: no classifier fitted"
    model = make_pipeline(
        StandardScaler(), PolynomialFeatures(degree=2), LogisticRegression(C=1.0, max_iter=2000)
    )
    model.fit(X, y)
    return model, "logistic regression on quadratic features of (distance, |ω|)"


def fig_success_maps(result: CompareResult, labels: Mapping[str, str], path: Path) -> list[str]:
    plt = _plt()
    ests = {k: e for k, e in result.estimates["doe"].items() if k in RULE_KEYS}
    d_edges, w_edges = region_edges(1, 1)
    gd = np.linspace(d_edges[0], d_edges[-1], 80)
    gw = np.linspace(w_edges[0], w_edges[-1], 80)
    GD, GW = np.meshgrid(gd, gw)
    grid = np.column_stack([GD.ravel(), GW.ravel()])
    fig, axes = plt.subplots(1, len(ests), figsize=(4.2 * len(ests) + 1, 3.8), squeeze=False)
    notes = []
    cs = None
    for ax, (key, est) in zip(axes[0], ests.items(), strict=True):
        model, note = success_map_model(est.records)
        notes.append(f"{labels[key]}: {note}")
        if model is None:
            p = np.full(GD.shape, 1.0 if est.k == est.n else 0.0)
        else:
            p = model.predict_proba(grid)[:, 1].reshape(GD.shape)
        cs = ax.contourf(GD, GW, p, levels=np.linspace(0, 1, 11), cmap="RdYlGn", vmin=0, vmax=1)
        xy = np.array([scenario_coordinates(r) for r in est.records])
        ok = est.successes()
        ax.scatter(xy[ok, 0], xy[ok, 1], marker="o", s=18, c="k", label="success")
        ax.scatter(xy[~ok, 0], xy[~ok, 1], marker="x", s=26, c="m", label="failure")
        ax.set_title(f"{_tag(result.reduced)}{labels[key]}: {est.k}/{est.n}", fontsize="medium")
        ax.set_xlabel("target distance (m)")
        ax.set_xlim(d_edges[0], d_edges[-1])
        ax.set_ylim(w_edges[0], w_edges[-1])
    axes[0][0].set_ylabel("|angular velocity| (rad/s)")
    axes[0][0].legend(fontsize="x-small", loc="upper right")
    if cs is not None:
        fig.colorbar(cs, ax=axes[0].tolist(), label="P[success] (classifier)")
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return notes


def fig_close_times(result: CompareResult, labels: Mapping[str, str], path: Path) -> None:
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    fixed = result.fixed_close_time_s
    for ax, section in zip(axes, ("scenario", "doe"), strict=True):
        ests = result.estimates[section]
        series = {
            k: np.array([r["close_time_s"] for r in e.records if r["close_time_s"] is not None])
            for k, e in _without_controls(ests).items()
            if k != "fixed"
        }
        allv = np.concatenate([*series.values(), np.array([fixed])])
        bins = np.linspace(float(allv.min()) - 0.5, float(allv.max()) + 0.5, 25)
        for key, v in series.items():
            _rule_hist(ax, key, v, bins, f"{labels[key]} ({v.size} closed of {ests[key].n})")
        ax.axvline(fixed, color=_COLOURS["fixed"], lw=2, label=f"fixed close time {fixed:.2f} s")
        ax.set_ylim(bottom=0)
        ax.set_xlabel("commanded close time (s after launch)")
        ax.set_ylabel("runs")
        ax.set_title(f"{_tag(result.reduced)}{SECTION_TITLES[section]}", fontsize="medium")
        ax.legend(fontsize="x-small")
    _save(fig, path)


def fig_dependence(results: Mapping[str, CloseTimeDependence], reduced: bool, path: Path) -> bool:
    """Close time against distance and ``|ω|`` per rule (:func:`reliability.dependence.
    plot_close_time_dependence`); ``results``: label -> CloseTimeDependence."""
    from reliability.dependence import plot_close_time_dependence

    if not results:
        return False
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    plot_close_time_dependence(dict(results), axes=axes)
    for ax, what in zip(axes, ("distance", "|ω|"), strict=True):
        ax.set_title(f"{_tag(reduced)}close time against {what} (DoE runs)", fontsize="medium")
    _save(fig, path)
    return True


def fig_sensitivity(sens: SensitivityResult, reduced: bool, path: Path) -> bool:
    idx = sens.indices
    if not idx:
        return False
    names = sens.factor_names
    plt = _plt()
    fig, axes = plt.subplots(1, len(idx), figsize=(5.5 * len(idx), 3.8), squeeze=False)
    x = np.arange(len(names))
    for ax, (output, ind) in zip(axes[0], idx.items(), strict=True):
        if sens.method == "sobol":
            s1 = np.array(ind["S1"], dtype=float)
            st = np.array(ind["ST"], dtype=float)
            ax.bar(x - 0.2, s1, 0.4, yerr=np.array(ind["S1_conf"], dtype=float), label="S1")
            ax.bar(x + 0.2, st, 0.4, yerr=np.array(ind["ST_conf"], dtype=float), label="ST")
            ax.set_ylabel("Sobol index")
            ax.legend(fontsize="small")
        else:
            mu = np.array(ind["mu_star"], dtype=float)
            conf = np.array(ind["mu_star_conf"], dtype=float)
            ax.bar(x, mu, 0.6, yerr=conf, capsize=3)
            ax.set_ylabel("Morris mu*")
        ax.set_xticks(x, names, rotation=35, ha="right", fontsize="small")
        ax.set_title(f"{_tag(reduced)}{sens.method} sensitivity of {output}", fontsize="medium")
    _save(fig, path)
    return True


@dataclass(frozen=True)
class Filmstrip:
    """What :func:`fallback_filmstrip` drew.

    :ivar times_s: the frames' times (s).
    :ivar success: the run's verdict; ``cqi`` its CQI (None: diverged).
    """

    times_s: tuple[float, ...]
    success: bool
    cqi: float | None


def fallback_filmstrip(
    scenario: Scenario,
    closing_rule: ClosingRule,
    seed: int,
    sample_index: int,
    *,
    config: CaptureConfig,
    n_frames: int,
    path: Path,
) -> Filmstrip:
    """FALLBACK until :mod:`capture.render` exists: one recorded run
    (:func:`capture.sim.simulate_recorded`), ``n_frames`` 3-D matplotlib snapshots of the net's
    nodes and the target's axis at evenly spaced times, saved as one PNG strip at ``path``.

    :return: times (s), outcome success and CQI of the run.
    """
    from scipy.spatial.transform import Rotation

    from capture.sim import simulate_recorded

    outcome, traj, _ = simulate_recorded(
        scenario, closing_rule, seed, sample_index, config=config, record_interval_s=0.1
    )
    assert traj is not None
    t = np.asarray(traj.time_s)
    picks = np.unique(np.linspace(0, t.size - 1, n_frames).round().astype(int))
    plt = _plt()
    fig = plt.figure(figsize=(3.0 * picks.size, 3.2))
    nodes = np.asarray(traj.node_positions_m)
    lim_lo, lim_hi = nodes.min(axis=(0, 1)), nodes.max(axis=(0, 1))
    half_len = config.target.length_m / 2.0
    for k, i in enumerate(picks):
        ax = fig.add_subplot(1, picks.size, k + 1, projection="3d")
        p = nodes[i]
        ax.scatter(p[:, 0], p[:, 1], p[:, 2], s=2, c="C0")
        c = np.asarray(traj.target_position_m[i])
        axis = Rotation.from_quat(
            np.asarray(traj.target_quaternion_wxyz[i]), scalar_first=True
        ).apply([0.0, 0.0, half_len])
        seg = np.array([c - axis, c + axis])
        ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], color="C3", lw=6, alpha=0.7)
        ax.set_xlim(lim_lo[0], lim_hi[0])
        ax.set_ylim(lim_lo[1], lim_hi[1])
        ax.set_zlim(lim_lo[2], max(lim_hi[2], float(c[2]) + half_len))
        ax.set_title(f"t = {t[i]:.1f} s", fontsize="small")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_zticks([])
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return Filmstrip(
        times_s=tuple(float(t[i]) for i in picks),
        success=bool(outcome.success),
        cqi=float(outcome.cqi) if math.isfinite(outcome.cqi) else None,
    )
