"""Fidelity study: does the fast default thread model give the same captures as stiffer ones?

Runs the nominal scenario (30 m, no spin) with seed Table 5 noise for a set of close times and
seeds under the default thread stiffness / timestep and under stiffer, smaller-timestep
references up to the Kevlar-like EA/L of the seed's threads, then writes ``docs/fidelity.md``
with mean CQI and success rate (95% Wilson intervals) per model and the paired difference to
the default (same seeds -> same noise draws).

Resumable: every finished run is appended to a JSON-lines file and skipped on the next call.

    python -m studies.fidelity run --workers 2          # long: see docs/fidelity.md for cost
    python -m studies.fidelity report                   # rewrite docs/fidelity.md
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from capture.config import CaptureConfig
from capture.scenario import Scenario
from capture.sim import simulate

#: (label, thread stiffness N/m, timestep s).  The first is the default.
MODELS: tuple[tuple[str, float, float], ...] = (
    ("default", 8.0e4, 1.0 / 600.0),
    ("soft-1ms", 8.0e4, 1.0e-3),
    ("stiff", 1.0e6, 2.5e-4),
    ("kevlar", 5.8e6, 1.0e-4),
)
_LABELS = {(k, dt): label for label, k, dt in MODELS}

DEFAULT_RESULTS = Path("docs/fidelity_runs.jsonl")
DEFAULT_REPORT = Path("docs/fidelity.md")


def model_config(stiffness_n_per_m: float, timestep_s: float) -> CaptureConfig:
    base = CaptureConfig()
    return replace(
        base,
        net=replace(base.net, thread_stiffness_n_per_m=stiffness_n_per_m),
        sim=replace(base.sim, timestep_s=timestep_s),
    )


def _one(label: str, k: float, dt: float, close_time_s: float, seed: int) -> dict[str, Any]:
    out = simulate(Scenario.nominal(), close_time_s, seed=seed, config=model_config(k, dt))
    row = out.to_dict()
    row.update(model=label, stiffness_n_per_m=k, timestep_s=dt)
    return row


def _key(k: float, dt: float, close_time_s: float, seed: int) -> str:
    return f"{k:g}|{dt:g}|{close_time_s:g}|{seed}"


def load_runs(path: Path) -> list[dict[str, Any]]:
    """Stored runs, labelled by their (stiffness, timestep) in :data:`MODELS`."""
    if not path.exists():
        return []
    rows = []
    for line in path.read_text().splitlines():
        if line.strip():
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue  # a line cut by an interruption; the run is redone
            label = _LABELS.get((row["stiffness_n_per_m"], row["timestep_s"]))
            if label is not None:
                row["model"] = label
                rows.append(row)
    return rows


def plan(
    close_times_s: Iterable[float], seeds: Iterable[int], models: Iterable[str]
) -> list[tuple[str, float, float, float, int]]:
    """Jobs in seed-major order so an interrupted study stays balanced across models."""
    wanted = set(models)
    jobs = []
    for seed in seeds:
        for t in close_times_s:
            for label, k, dt in MODELS:
                if label in wanted:
                    jobs.append((label, k, dt, float(t), int(seed)))
    return jobs


def run(
    results: Path, close_times_s: list[float], seeds: list[int], models: list[str], workers: int
) -> None:
    done = {
        _key(r["stiffness_n_per_m"], r["timestep_s"], r["close_time_s"], r["seed"])
        for r in load_runs(results)
    }
    jobs = [j for j in plan(close_times_s, seeds, models) if _key(*j[1:]) not in done]
    print(f"{len(jobs)} runs to do ({len(done)} already in {results})", flush=True)
    results.parent.mkdir(parents=True, exist_ok=True)
    with ProcessPoolExecutor(max_workers=workers) as pool, results.open("a") as fh:
        futures = {pool.submit(_one, *job): job for job in jobs}
        for n, fut in enumerate(as_completed(futures), 1):
            row = fut.result()
            fh.write(json.dumps(row) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
            print(
                f"[{n}/{len(jobs)}] {row['model']} T={row['close_time_s']:g} seed={row['seed']}"
                f" CQI={row['cqi']:.3f} success={row['success']} wall={row['wall_time_s']:.0f}s",
                flush=True,
            )


def _wilson(k: int, n: int) -> tuple[float, float]:
    ci = stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    return float(ci.low), float(ci.high)


def _mean_ci(x: np.ndarray) -> tuple[float, float, float]:
    m = float(np.mean(x))
    if len(x) < 2:
        return m, math.nan, math.nan
    half = float(stats.t.ppf(0.975, len(x) - 1) * np.std(x, ddof=1) / math.sqrt(len(x)))
    return m, m - half, m + half


_DISCUSSION_MARK = "<!-- discussion: kept when the table is regenerated -->"


def _discussion(out: Path) -> str:
    """The hand-written discussion below the marker in an existing report, kept verbatim."""
    if out.exists() and _DISCUSSION_MARK in out.read_text():
        return "\n" + _DISCUSSION_MARK + out.read_text().split(_DISCUSSION_MARK, 1)[1]
    return "\n" + _DISCUSSION_MARK + "\n"


def report(results: Path) -> str:
    """The summary table (markdown) of the runs stored in ``results``."""
    rows = load_runs(results)
    by: dict[tuple[str, float], dict[int, dict[str, Any]]] = {}
    for r in rows:
        by.setdefault((r["model"], float(r["close_time_s"])), {})[int(r["seed"])] = r
    labels = [m[0] for m in MODELS]
    times = sorted({t for _, t in by})
    lines = [
        "# Fidelity study: thread stiffness and timestep",
        "",
        "Generated by `python -m studies.fidelity report` from the runs in "
        f"`{results.as_posix()}` (made by `python -m studies.fidelity run`).",
        "",
        "Nominal scenario (30 m, zero orientation and spin), seed Table 5 noise, one run per "
        "seed; the same seed gives every model the same noise draws, so differences are "
        "paired. Success = CQI < 2 with the target enclosed. Intervals are 95%: Wilson for "
        "success rates, Student t for means.",
        "",
        "| model | k (N/m) | dt (ms) | close time (s) | n | diverged | mean CQI [95% CI] | "
        "success [95% CI] | paired ΔCQI vs default [95% CI] | Δ success vs default |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    model_params = {m[0]: (m[1], m[2]) for m in MODELS}
    for t in times:
        base = by.get(("default", t), {})
        for label in labels:
            runs = by.get((label, t))
            if not runs:
                continue
            k, dt = model_params[label]
            n = len(runs)
            div = sum(bool(r["diverged"]) for r in runs.values())
            ok = sum(bool(r["success"]) for r in runs.values())
            cqi = np.array([r["cqi"] for r in runs.values() if not r["diverged"]])
            m, lo, hi = _mean_ci(cqi) if cqi.size else (math.nan,) * 3
            plo, phi = _wilson(ok, n)
            if label == "default" or not base:
                dcqi = dsucc = "—"
            else:
                common = sorted(set(runs) & set(base))
                d = np.array(
                    [
                        runs[s]["cqi"] - base[s]["cqi"]
                        for s in common
                        if not (runs[s]["diverged"] or base[s]["diverged"])
                    ]
                )
                dm, dlo, dhi = _mean_ci(d) if d.size else (math.nan,) * 3
                dcqi = f"{dm:+.3f} [{dlo:+.3f}, {dhi:+.3f}] (n={d.size})"
                ds = np.mean(
                    [float(runs[s]["success"]) - float(base[s]["success"]) for s in common]
                )
                dsucc = f"{ds:+.2f}"
            lines.append(
                f"| {label} | {k:.3g} | {dt * 1e3:g} | {t:g} | {n} | {div} | "
                f"{m:.3f} [{lo:.3f}, {hi:.3f}] | {ok}/{n} = {ok / n:.2f} "
                f"[{plo:.2f}, {phi:.2f}] | {dcqi} | {dsucc} |"
            )
    walls = {}
    for label in labels:
        w = [r["wall_time_s"] / max(r["end_time_s"], 1e-9) for r in rows if r["model"] == label]
        if w:
            walls[label] = float(np.mean(w))
    lines += [
        "",
        "Measured cost per run (wall seconds per simulated second, as recorded while the study "
        "ran with up to five processes sharing 2 cores; idle single-core numbers are in "
        "`benchmarks/README.md`):",
        "",
    ]
    lines += [f"- {label}: {w:.2f} s/s ({1 / w:.2f}x real time)" for label, w in walls.items()]
    text = "\n".join(lines) + "\n"
    return text


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m studies.fidelity",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run (or resume) the study's simulations")
    r.add_argument("--results", type=Path, default=DEFAULT_RESULTS, help="JSON-lines run store")
    r.add_argument("--close-times-s", type=float, nargs="+", default=[12.0, 16.0, 20.0])
    r.add_argument("--seeds", type=int, default=20, help="seeds 0..N-1 per model and time")
    r.add_argument(
        "--models", nargs="+", default=[m[0] for m in MODELS], choices=[m[0] for m in MODELS]
    )
    r.add_argument("--workers", type=int, default=2, help="worker processes")
    g = sub.add_parser("report", help="write the summary (docs/fidelity.md) from stored runs")
    g.add_argument("--results", type=Path, default=DEFAULT_RESULTS)
    g.add_argument("--out", type=Path, default=DEFAULT_REPORT, help="markdown file to write")
    args = p.parse_args(argv)
    if args.cmd == "run":
        run(args.results, args.close_times_s, list(range(args.seeds)), args.models, args.workers)
    else:
        text = report(args.results)
        args.out.write_text(text + _discussion(args.out))
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
