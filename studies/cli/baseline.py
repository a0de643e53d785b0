"""``tethernet baseline``: the fixed-close-time baseline study (:mod:`studies.baseline`)."""

from __future__ import annotations

import argparse

from studies.cli.options import add_settings_study_options, run_settings_study

__all__ = ["DESCRIPTION", "HELP", "add_arguments", "keeps_runs", "run"]

#: ``tethernet baseline --help``: the one-line summary and the description.
HELP = "optimise the fixed close time by Bayesian optimisation and write a report"
DESCRIPTION = (
    "Reliability-based Bayesian optimisation of a fixed closing time for one scenario "
    "(GP surrogate of P[success], qLogNoisyExpectedImprovement), a fresh confirmation "
    "estimate, a ground-truth grid on the same runs, the optimised time over the DoE, "
    "the scenario-aware baseline (BO on a Latin hypercube of DoE scenarios, a GP map "
    "from the launch-time scenario estimate to the close time, compared with the fixed "
    "time over the DoE on the same runs), and a report directory (history.json, "
    "grid.json, summary.json, gp.png, scenario_aware.json, scenario_aware.png). Runs "
    "are stored in OUT/runs.sqlite, so an interrupted study resumes."
)


def keeps_runs(args: argparse.Namespace) -> bool:
    """Every run is stored in OUT/runs.sqlite as it finishes: a rerun continues."""
    return True


def run(args: argparse.Namespace) -> int:
    """``tethernet baseline``; returns the exit status."""
    from studies.baseline import load_settings, run_baseline

    return run_settings_study(args, "baseline", load_settings, run_baseline)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``tethernet baseline``."""
    add_settings_study_options(
        p,
        "baseline TOML file (default: studies/baseline.toml)",
        "reduced settings from the [quick] section (small net, few runs); outputs are "
        "labelled REDUCED",
        "./baseline, or ./baseline-quick with --quick",
    )
