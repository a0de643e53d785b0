"""``tethernet design``: reliability-based design optimisation of the launch and the closing
(multi-fidelity BO; the study itself is :mod:`studies.design`)."""

from __future__ import annotations

import argparse

from studies.cli.options import add_settings_study_options, run_settings_study

__all__ = ["DESCRIPTION", "HELP", "add_arguments", "keeps_runs", "run"]

#: One-line help and the description of ``tethernet design``.
HELP = "reliability-based design optimisation of the launch and closing (multi-fidelity BO)"
DESCRIPTION = (
    "Searches corner-mass launch speed and angle, closing force and close time over the DoE: "
    "maximise P[success], or (RBDO) minimise the launch kinetic energy subject to P[success] "
    ">= a target, by multi-fidelity BO (9x9 net + full net, cost-aware acquisition) and "
    "single-fidelity BO on the full net; confirms each answer on fresh full-net DoE runs and "
    "writes summary.json, history.json, convergence.png and slice.png. Runs are stored in "
    "OUT/runs.sqlite, so an interrupted study resumes."
)


def keeps_runs(args: argparse.Namespace) -> bool:
    """Every run is stored in OUT/runs.sqlite as it finishes: a rerun continues."""
    return True


def run(args: argparse.Namespace) -> int:
    """``tethernet design``; returns the exit status."""
    from studies.design import load_settings, run_design_study

    return run_settings_study(args, "design", load_settings, run_design_study)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``tethernet design``."""
    add_settings_study_options(
        p,
        "design TOML file (default: studies/design.toml)",
        "reduced settings from the [quick] section (default file: the 9x9 net as the target "
        "fidelity, the 7x7 net as the cheap one, two design variables, tiny budgets; about "
        "10 min on 2 cores); outputs are labelled REDUCED",
        "./design, or ./design-quick with --quick",
    )
