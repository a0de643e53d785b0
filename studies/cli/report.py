"""``tethernet report``: the policy comparison study (:mod:`studies.compare`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from studies.cli import options
from studies.compare.records import CONTROL_KINDS, SECOND_POLICY

if TYPE_CHECKING:
    from studies.compare import CompareResult

__all__ = ["COMMAND"]


def run(args: argparse.Namespace) -> int:
    """``tethernet report``; returns the exit status."""
    from studies.compare import load_settings
    from studies.compare import run as run_study

    settings = options.study_settings(load_settings, args)
    res = run_study(
        settings,
        policy_dir=args.policy,
        second_policy_dir=args.second_policy,
        baseline_dir=args.baseline,
        out_dir=args.out,
        progress=not args.no_progress,
        force=args.force,
    )
    print(_console_summary(res))
    return 0


def _console_summary(res: CompareResult) -> str:
    lines = []
    if res.reduced:
        lines.append("REDUCED run (--quick or a small net): not comparable with the seed")
    for section, title in (("scenario", "baseline scenario"), ("doe", "DoE (seed Table 4)")):
        lines.append(f"{title}:")
        for key, est in res.estimates[section].items():
            label = res.rules[key].label
            lines.append(
                f"  {label:28} P[success] = {est.p_hat:.3f} "
                f"[{est.ci_exact[0]:.3f}, {est.ci_exact[1]:.3f}] (n = {est.n}), mean CQI "
                f"{est.cqi['mean'].value:.3f}"
            )
    doe = res.comparisons.get("doe", {})
    for name, c in doe.items():
        pair = res.pairs[name]
        control = pair.b.kind in CONTROL_KINDS
        if control or pair.a.key == SECOND_POLICY:
            what = f"{pair.a.key} vs {pair.b.key}{' control' if control else ''}".replace("_", " ")
            lines.append(
                f"{what}: ΔP = {c.diff_success:+.3f} "
                f"[{c.diff_success_ci[0]:+.3f}, {c.diff_success_ci[1]:+.3f}] (Newcombe), "
                f"Holm-adjusted McNemar p = {res.holm['doe'][name]:.3g}"
            )
    lines.append(f"report: {res.report_html}")
    return "\n".join(lines)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``tethernet report``."""
    options.add_settings_options(
        p,
        "compare TOML file (default: studies/compare.toml, full settings)",
        "REDUCED settings from the [quick] section (small net, quick baseline, a few "
        "thousand PPO steps, 10-20 runs per rule); every output says it is reduced",
    )
    p.add_argument(
        "--policy",
        type=Path,
        default=None,
        metavar="RUN_DIR",
        help="trained policy: a training run directory (best_model.safetensors, else its "
        "latest checkpoint) or a model .safetensors (default: train one into OUT/policy)",
    )
    p.add_argument(
        "--second-policy",
        type=Path,
        default=None,
        metavar="RUN_DIR",
        help="a second trained policy (e.g. the other objective's), the same kinds of path as "
        "--policy: run on the same runs as every rule, with state-blind controls of its own, "
        "and compared (Holm-adjusted) with the fixed and scenario-aware rules, its controls "
        "and the first policy",
    )
    p.add_argument(
        "--baseline",
        type=Path,
        default=None,
        metavar="REPORT_DIR",
        help="a `tethernet baseline` report directory of the same scenario and capture model "
        "(default: run the baseline study into OUT/baseline)",
    )
    options.add_output_options(p, "report", "./report, or ./report-quick with --quick")
    options.add_runner_options(p, from_config=True)
    p.add_argument(
        "--no-progress", action="store_true", help="no progress messages or bars on stderr"
    )


#: ``tethernet report``: every run is stored in OUT/runs.sqlite as it finishes (a rerun continues).
COMMAND = options.Command(
    "report",
    help="compare the learned policy with the fixed and scenario-aware close times; write the "
    "report",
    description=(
        "The comparison study: the PPO closing policy, the BO-optimised fixed close time "
        "and the scenario-aware close time, on the same common-random-number runs, on the "
        "baseline's scenario, over the seed Table 4 DoE and per DoE region. A policy or "
        "baseline not given is produced first. Writes OUT/report.html (self-contained), "
        "OUT/report.md with OUT/figures/, and OUT/summary.json; every run is stored in "
        "OUT/runs.sqlite, so a rerun reuses them and gives the same numbers."
    ),
    add_arguments=add_arguments,
    run=run,
    keeps_runs=True,
)
