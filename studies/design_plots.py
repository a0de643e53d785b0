"""The figures of ``tethernet design`` (:mod:`studies.design`): the convergence of both
searches and a slice of the multi-fidelity GP's P[success]."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

from studies.plots import ReportSettings, save_figure, use_agg

if TYPE_CHECKING:
    from surrogates.design_results import DesignResult

__all__ = ["DesignPlotSettings", "plot_convergence", "plot_slice"]


class DesignPlotSettings(ReportSettings, Protocol):
    """What the figures read of the study's settings (:class:`studies.design.DesignStudySettings`):
    the problem's form (``rbdo`` or ``max_reliability``), its target P[success] and the target
    fidelity's name."""

    @property
    def form(self) -> str: ...
    @property
    def target(self) -> float: ...
    @property
    def high(self) -> str: ...


def plot_convergence(
    results: Mapping[str, DesignResult], settings: DesignPlotSettings, path: Path
) -> None:
    """``convergence.png``: per method the recommendation's posterior P[success] (95% band)
    and its launch energy against target-fidelity-equivalent runs (full-net runs unless the
    target is a reduced net), with the final confirmations."""
    use_agg()
    import matplotlib.pyplot as plt

    fig, (ax, ax_c) = plt.subplots(1, 2, figsize=(11, 4))
    for i, (label, res) in enumerate(results.items()):
        its = res.iterations
        x = [it.spent_equivalent_runs for it in its]
        colour = f"C{i}"
        ax.fill_between(
            x, [it.lower for it in its], [it.upper for it in its], color=colour, alpha=0.15
        )
        ax.plot(
            x, [it.mean for it in its], "o-", color=colour, ms=3, label=f"{label}: GP posterior"
        )
        conf = res.confirmation
        if conf is not None:
            ax.errorbar(
                [x[-1]],
                [conf.p_hat],
                yerr=[[conf.p_hat - conf.ci_exact[0]], [conf.ci_exact[1] - conf.p_hat]],
                fmt="s",
                color=colour,
                capsize=4,
                label=f"{label}: confirmed (n = {conf.n}, exact 95%)",
            )
        ax_c.plot(x, [it.design.cost_j() for it in its], "o-", color=colour, ms=3, label=label)
    if settings.form == "rbdo":
        ax.axhline(settings.target, color="C3", ls="--", label=f"target {settings.target:g}")
    tag = "REDUCED " if settings.reduced else ""
    runs_label = f"equivalent runs of the target fidelity ({settings.high!r} net)"
    ax.set_xlabel(runs_label)
    ax.set_ylabel("recommended design's P[success] over the DoE")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(f"{tag}{settings.form}: best design per iteration", fontsize="medium")
    ax.legend(fontsize="x-small", loc="lower right")
    ax_c.set_xlabel(runs_label)
    ax_c.set_ylabel("launch kinetic energy of the recommended design (J)")
    ax_c.set_title(f"{tag}cost of the recommendation", fontsize="medium")
    ax_c.legend(fontsize="small")
    save_figure(fig, path)


def plot_slice(res: DesignResult, settings: DesignPlotSettings, path: Path) -> None:
    """``slice.png``: the GP's P[success] at the target fidelity over the first two searched
    variables (the others at the chosen design's values), with the evaluated points."""
    use_agg()
    import matplotlib.pyplot as plt
    import numpy as np

    space = res.space
    names = space.active_names
    fig, ax = plt.subplots(figsize=(6.5, 5))
    tag = "REDUCED " if settings.reduced else ""
    base = space.to_unit([res.design])[0]
    g = np.linspace(0.0, 1.0, 61)
    if len(names) >= 2:
        gx, gy = np.meshgrid(g, g)
        u = np.tile(base, (gx.size, 1))
        u[:, 0], u[:, 1] = gx.ravel(), gy.ravel()
        mean, _, _ = res.model.predict(u)
        b = space.bounds[:, list(space.active)]
        xs, ys = b[0, 0] + g * (b[1, 0] - b[0, 0]), b[0, 1] + g * (b[1, 1] - b[0, 1])
        cs = ax.contourf(
            xs, ys, mean.reshape(gx.shape), levels=np.linspace(0, 1, 11), cmap="viridis"
        )
        fig.colorbar(cs, ax=ax, label=f"GP P[success], {settings.high!r}-net fidelity")
        if settings.form == "rbdo":
            ax.contour(xs, ys, mean.reshape(gx.shape), levels=[settings.target], colors="C3")
        pts = np.array([p.design.to_vector()[list(space.active)][:2] for p in res.points])
        is_high = np.array([p.s == 1.0 for p in res.points])
        ax.scatter(*pts[~is_high].T, marker=".", color="w", label="cheap-fidelity points")
        ax.scatter(
            *pts[is_high].T,
            marker="o",
            facecolors="none",
            edgecolors="k",
            label=f"{settings.high!r}-net points",
        )
        d = res.design.to_vector()[list(space.active)]
        ax.plot(d[0], d[1], "*", color="C3", ms=14, label="chosen design")
        ax.set_xlabel(names[0])
        ax.set_ylabel(names[1])
        others = ", ".join(f"{n} = {getattr(res.design, n):.3g}" for n in space.active_names[2:])
        ax.set_title(f"{tag}GP slice" + (f" at {others}" if others else ""), fontsize="small")
        ax.legend(fontsize="x-small", loc="lower left")
    else:
        mean, lower, upper = res.model.predict(g[:, None])
        ax.fill_between(g, lower, upper, alpha=0.2)
        ax.plot(g, mean)
        ax.set_xlabel(f"{names[0]} (unit scale)")
        ax.set_ylabel("GP P[success]")
        ax.set_title(f"{tag}GP over {names[0]}", fontsize="small")
    save_figure(fig, path)
