"""Figure of ``python -m studies.fidelity window|corners --plot``: P[success] against close
time per contact preset, one panel per scenario (matplotlib, Agg)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = ["curve_panels", "plot_curves"]

#: Panel titles of the scenarios the curves are measured at (studies.fidelity_contact).
SCENARIO_TITLES = {
    "window": "nominal (30 m, no spin)",
    "25m-spin": "DoE corner: 25 m, spin (0, π/18, π/18) rad/s",
    "35m-spin": "DoE corner: 35 m, spin (0, π/18, π/18) rad/s",
}


def curve_panels(summary: dict[str, Any]) -> dict[str, dict[str, list[dict[str, Any]]]]:
    """Scenario -> contact preset -> points, from a ``window`` / ``corners`` summary whose
    curve keys read ``fid-<scenario>-<preset>`` (other keys, such as the paired differences,
    are skipped)."""
    panels: dict[str, dict[str, list[dict[str, Any]]]] = {}
    for key, points in summary.items():
        if not (key.startswith("fid-") and isinstance(points, list)):
            continue
        rest = key[len("fid-") :]
        scenario = next((s for s in SCENARIO_TITLES if rest.startswith(s + "-")), None)
        if scenario is None:
            continue
        panels.setdefault(scenario, {})[rest[len(scenario) + 1 :]] = points
    return panels


def plot_curves(summary: dict[str, Any], path: Path) -> None:
    """P[success] (dots, 95% Wilson bars) against close time (s) for each contact preset,
    one panel per scenario of ``summary``; the seed's t1 = 15 s and t2 = 20 s marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = curve_panels(summary)
    if not panels:
        raise ValueError("the summary has no close-time curves to plot")
    fig, axes = plt.subplots(
        1, len(panels), figsize=(5.2 * len(panels), 4), sharey=True, squeeze=False
    )
    for ax, (scenario, curves) in zip(axes[0], panels.items(), strict=True):
        for i, (preset, points) in enumerate(sorted(curves.items())):
            ts = [p["close_time_s"] + 0.25 * (i - 1) for p in points]  # offset: bars apart
            ps = [p["successes"] / p["n"] for p in points]
            lo = [ph - p["wilson95"][0] for ph, p in zip(ps, points, strict=True)]
            hi = [p["wilson95"][1] - ph for ph, p in zip(ps, points, strict=True)]
            n = sorted({p["n"] for p in points})
            n_text = f"n = {n[0]}" if len(n) == 1 else f"n = {n[0]}–{n[-1]}"
            ax.errorbar(
                ts, ps, yerr=[lo, hi], fmt="o-", ms=4, capsize=2, label=f"{preset} ({n_text})"
            )
        for t, name in ((15.0, "t1"), (20.0, "t2")):
            ax.axvline(t, color="0.6", ls=":", lw=1)
            ax.text(t, 1.03, name, ha="center", fontsize="x-small", color="0.4")
        ax.set_title(SCENARIO_TITLES[scenario], fontsize="small")
        ax.set_xlabel("close time (s)")
        ax.set_ylim(-0.03, 1.08)
        ax.legend(fontsize="x-small", loc="lower center")
    axes[0][0].set_ylabel("P[success] (CQI < 2, ≥ 90% of the volume held)")
    fig.suptitle("Full net: success against close time per contact model", fontsize="medium")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
