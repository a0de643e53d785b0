"""``tethernet baseline``: the fixed-close-time baseline study (:mod:`studies.baseline`)."""

from __future__ import annotations

from studies.cli.options import settings_study_command

__all__ = ["COMMAND"]

#: ``tethernet baseline``: :func:`studies.baseline.run_baseline` on a baseline TOML file.
COMMAND = settings_study_command(
    "baseline",
    "run_baseline",
    help="optimise the fixed close time by Bayesian optimisation and write a report",
    description=(
        "Reliability-based Bayesian optimisation of a fixed closing time for one scenario "
        "(GP surrogate of P[success], qLogNoisyExpectedImprovement), a fresh confirmation "
        "estimate, a ground-truth grid on the same runs, the optimised time over the DoE, "
        "the scenario-aware baseline (BO on a Latin hypercube of DoE scenarios, a GP map "
        "from the launch-time scenario estimate to the close time, compared with the fixed "
        "time over the DoE on the same runs), and a report directory (history.json, "
        "grid.json, summary.json, gp.png, scenario_aware.json, scenario_aware.png). Runs "
        "are stored in OUT/runs.sqlite, so an interrupted study resumes."
    ),
    quick_help="reduced settings from the [quick] section (small net, few runs); outputs are "
    "labelled REDUCED",
)
