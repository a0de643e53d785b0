"""Paired physics-equivalence table of two or more arms written by ``physics_arm.py``.

For each arm against the reference arm (the first ``--arm``), at each close time, over the runs
both arms hold (paired by sample index): the verdict agreement (runs whose success differs),
exact McNemar p, the Newcombe ΔP interval, the mean paired ΔCQI with its t interval and the
median |ΔCQI|, and the issue-30 acceptance rule (verdicts differ in at most 5 per 100 runs,
McNemar p > 0.2, |mean ΔCQI| <= 0.03).  Diverged runs count as failures (their CQI is left out
of the CQI columns, and counted).  Prints a Markdown table and writes JSON::

    python benchmarks/physics_equivalence.py \
        --arm docs/results/physics/mujoco-4.0.1.jsonl \
        --arm docs/results/physics/mujoco-4.2.0.jsonl \
        --arm docs/results/physics/mujoco-4.0.1-perturbed-1e-9m.jsonl \
        --out docs/results/physics/equivalence.json
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from reliability.compare import mcnemar_exact, paired_difference_ci

#: Issue 30's acceptance rule for a change that alters the bits (per 100 runs).
MAX_DIFFERING_PER_100 = 5
MIN_MCNEMAR_P = 0.2
MAX_ABS_MEAN_DELTA_CQI = 0.03


def read_arm(path: Path) -> dict[int, dict[str, Any]]:
    """Run records of one arm by sample index (the last record of an index wins)."""
    runs: dict[int, dict[str, Any]] = {}
    for line in path.read_text().splitlines():
        if line.strip():
            rec = json.loads(line)
            runs[int(rec["sample_index"])] = rec
    return runs


def _label(runs: dict[int, dict[str, Any]], path: Path) -> str:
    first = next(iter(runs.values()))
    pert = first.get("perturb_target_m") or 0.0
    return f"MuJoCo {first['mujoco']}" + (f", target x +{pert:g} m" if pert else "")


def compare_arms(
    ref: dict[int, dict[str, Any]], other: dict[int, dict[str, Any]], close_time_s: float
) -> dict[str, Any]:
    """The paired comparison of ``other`` against ``ref`` at one close time."""
    common = sorted(set(ref) & set(other))

    def branch(rec: dict[str, Any]) -> dict[str, Any]:
        return next(b for b in rec["branches"] if b["close_time_s"] == close_time_s)

    a = [branch(ref[i]) for i in common]
    b = [branch(other[i]) for i in common]
    sa = np.array([x["success"] for x in a])
    sb = np.array([x["success"] for x in b])
    both, a_only = int(np.sum(sa & sb)), int(np.sum(sa & ~sb))
    b_only, neither = int(np.sum(~sa & sb)), int(np.sum(~sa & ~sb))
    n = len(common)
    cqi_pairs = [
        (x["cqi"], y["cqi"])
        for x, y in zip(a, b, strict=True)
        if x["cqi"] is not None and y["cqi"] is not None
    ]
    delta = np.array([y - x for x, y in cqi_pairs])
    mean = float(delta.mean()) if delta.size else math.nan
    if delta.size > 1:
        half = float(stats.t.ppf(0.975, delta.size - 1) * delta.std(ddof=1) / math.sqrt(delta.size))
    else:
        half = math.nan
    p = mcnemar_exact(b_only, a_only)
    lo, hi = paired_difference_ci(both, b_only, a_only, neither) if n else (math.nan, math.nan)
    differing = a_only + b_only
    accepted = (
        n > 0
        and differing <= MAX_DIFFERING_PER_100 * n / 100
        and p > MIN_MCNEMAR_P
        and abs(mean) <= MAX_ABS_MEAN_DELTA_CQI
    )
    return {
        "close_time_s": close_time_s,
        "n_pairs": n,
        "successes_ref": int(sa.sum()),
        "successes_other": int(sb.sum()),
        "verdicts_differ": differing,
        "ref_only_success": a_only,
        "other_only_success": b_only,
        "mcnemar_p": p,
        "delta_p": (int(sb.sum()) - int(sa.sum())) / n if n else math.nan,
        "delta_p_ci95": [lo, hi],
        "cqi_pairs": int(delta.size),
        "mean_delta_cqi": mean,
        "mean_delta_cqi_ci95": [mean - half, mean + half],
        "median_abs_delta_cqi": float(np.median(np.abs(delta))) if delta.size else math.nan,
        "bit_identical_cqi": int(sum(x == y for x, y in cqi_pairs)),
        "diverged_ref": int(sum(x["diverged"] for x in a)),
        "diverged_other": int(sum(x["diverged"] for x in b)),
        "accepted_by_issue_30_rule": bool(accepted),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument(
        "--arm",
        type=Path,
        action="append",
        required=True,
        help="arm JSON lines; the first is the reference",
    )
    p.add_argument("--out", type=Path, default=None, help="write the table as JSON here")
    args = p.parse_args(argv)
    if len(args.arm) < 2:
        raise SystemExit(
            "physics_equivalence: give the reference arm and at least one other (--arm twice)"
        )
    arms = [(path, read_arm(path)) for path in args.arm]
    ref_path, ref = arms[0]
    close_times = [b["close_time_s"] for b in next(iter(ref.values()))["branches"]]
    rows = []
    for path, other in arms[1:]:
        for t in close_times:
            rows.append(
                {
                    "reference": _label(ref, ref_path),
                    "arm": _label(other, path),
                    **compare_arms(ref, other, t),
                }
            )
    print(
        "| arm vs reference | close (s) | pairs | successes ref / arm | verdicts differ "
        "| McNemar p | ΔP [95%] | mean ΔCQI [95%] | median abs ΔCQI | accepted |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['arm']} vs {r['reference']} | {r['close_time_s']:g} | {r['n_pairs']} | "
            f"{r['successes_ref']} / {r['successes_other']} | {r['verdicts_differ']} "
            f"({r['ref_only_success']} + {r['other_only_success']}) | {r['mcnemar_p']:.3g} | "
            f"{r['delta_p']:+.2f} [{r['delta_p_ci95'][0]:+.2f}, {r['delta_p_ci95'][1]:+.2f}] | "
            f"{r['mean_delta_cqi']:+.3f} [{r['mean_delta_cqi_ci95'][0]:+.3f}, "
            f"{r['mean_delta_cqi_ci95'][1]:+.3f}] | {r['median_abs_delta_cqi']:.3f} | "
            f"{'yes' if r['accepted_by_issue_30_rule'] else 'no'} |"
        )
    if args.out is not None:
        args.out.write_text(json.dumps({"rows": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
