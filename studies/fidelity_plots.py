"""Figure and tables of ``python -m studies.fidelity window|corners``: P[success] against
close time per contact preset, one panel (``--plot``, matplotlib, Agg) or one Markdown table
(``--markdown``) per scenario, drawn from the command's summary alone."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

from studies.plots import save_figure, use_agg
from studies.report.format import ci_text, number, signed

if TYPE_CHECKING:
    from studies.fidelity_records import FidelityCurvePoint, FidelityPaired, FidelityPoint

__all__ = ["curve_panels", "curve_tables_markdown", "plot_curves"]

#: Panel titles of the scenarios the curves are measured at (studies.fidelity_contact).
SCENARIO_TITLES = {
    "window": "nominal (30 m, no spin)",
    "25m-spin": "DoE corner: 25 m, spin (0, π/18, π/18) rad/s",
    "35m-spin": "DoE corner: 35 m, spin (0, π/18, π/18) rad/s",
}


def curve_panels(summary: Mapping[str, object]) -> dict[str, dict[str, list[FidelityCurvePoint]]]:
    """Scenario -> contact preset -> points, from a ``window`` / ``corners`` summary whose
    curve keys read ``fid-<scenario>-<preset>`` (other keys, such as the paired differences,
    are skipped)."""
    panels: dict[str, dict[str, list[FidelityCurvePoint]]] = {}
    for key, points in summary.items():
        if not (key.startswith("fid-") and isinstance(points, list)):
            continue
        rest = key[len("fid-") :]
        scenario = next((s for s in SCENARIO_TITLES if rest.startswith(s + "-")), None)
        if scenario is None:
            continue
        panels.setdefault(scenario, {})[rest[len(scenario) + 1 :]] = points
    return panels


#: Short labels of the contact presets in the tables' combined columns.
_INITIAL = {"default": "d", "mujoco-default": "m", "bouncy": "b"}


def _rate(point: FidelityPoint) -> str:
    return f"{point['successes']}/{point['n']} {ci_text(point['wilson95'], 2)}"


def _pvalue(p: float | None) -> str:
    if p is None:
        return "n/a"
    return "1" if p >= 0.995 else f"{p:.2g}"


def _diff(pair: FidelityPaired) -> str:
    interval = ci_text(pair["dP_ci95"], 2, signed=True)
    return f"{signed(pair['dP'], 2)} {interval}, p = {_pvalue(pair['mcnemar_p'])}"


def curve_tables_markdown(summary: Mapping[str, object]) -> str:
    """One Markdown table per scenario of a ``window`` / ``corners`` summary: per close time,
    each preset's successes with the 95% Wilson interval, every other preset's paired ΔP
    against ``default`` (Newcombe interval, exact McNemar p; where the summary has them),
    and the mean contained fraction and mean CQI of every preset.

    :raises ValueError: if the summary has no curves.
    """
    panels = curve_panels(summary)
    if not panels:
        raise ValueError("the summary has no close-time curves to tabulate")
    paired = summary.get("paired_minus_default")
    if not isinstance(paired, dict):  # a summary without default among the presets
        paired = {}
    out: list[str] = []
    for scenario, curves in panels.items():
        presets = [p for p in _INITIAL if p in curves] + sorted(set(curves) - set(_INITIAL))
        by_time = {p: {pt["close_time_s"]: pt for pt in curves[p]} for p in presets}
        pairs = {  # the presets whose paired difference to the default the summary has
            p: {pt["close_time_s"]: pt for pt in paired[f"fid-{scenario}-{p}"]}
            for p in presets
            if p != "default" and f"fid-{scenario}-{p}" in paired
        }
        head = ["close"]
        for name in presets:
            head.append(f"`{name}`")
            if name in pairs:
                head.append(f"ΔP {name} − default [95%], McNemar")
        tags = " / ".join(_INITIAL.get(p, p) for p in presets)
        head += [f"contained fraction ({tags})", f"mean CQI ({tags})"]
        rows = [f"**{SCENARIO_TITLES[scenario]}**", "", "| " + " | ".join(head) + " |"]
        rows.append("|" + "---|" * len(head))
        for t in sorted({t for pts in by_time.values() for t in pts}):
            cells = [f"{t:g} s"]
            for name in presets:
                point = by_time[name].get(t)
                cells.append(_rate(point) if point else "—")
                if name in pairs:
                    pair = pairs[name].get(t)
                    cells.append(_diff(pair) if pair else "—")
            for key in ("mean_contained_fraction", "mean_cqi"):
                vals = [by_time[p].get(t) for p in presets]
                cells.append(" / ".join(number(v.get(key), 2) if v else "—" for v in vals))
            rows.append("| " + " | ".join(cells) + " |")
        out.append("\n".join(rows))
    return "\n\n".join(out) + "\n"


def plot_curves(summary: Mapping[str, object], path: Path) -> None:
    """P[success] (dots, 95% Wilson bars) against close time (s) for each contact preset,
    one panel per scenario of ``summary``; the seed's t1 = 15 s and t2 = 20 s marked."""
    use_agg()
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
        ax.legend(fontsize="x-small", loc="best")  # the least-covered corner of each panel
    axes[0][0].set_ylabel("P[success] (CQI < 2, ≥ 90% of the volume held)")
    fig.suptitle("Full net: success against close time per contact model", fontsize="medium")
    save_figure(fig, path)
