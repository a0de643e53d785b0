"""``tethernet design``: reliability-based design optimisation of the launch and the closing
(multi-fidelity BO; the study itself is :mod:`studies.design`)."""

from __future__ import annotations

from studies.cli.options import settings_study_command

__all__ = ["COMMAND"]

#: ``tethernet design``: :func:`studies.design.run_design_study` on a design TOML file.
COMMAND = settings_study_command(
    "design",
    "run_design_study",
    help="reliability-based design optimisation of the launch and closing (multi-fidelity BO)",
    description=(
        "Searches corner-mass launch speed and angle, closing force and close time over the "
        "DoE: maximise P[success], or (RBDO) minimise the launch kinetic energy subject to "
        "P[success] >= a target, by multi-fidelity BO (9x9 net + full net, cost-aware "
        "acquisition) and single-fidelity BO on the full net; confirms each answer on fresh "
        "full-net DoE runs and writes summary.json, history.json, convergence.png and "
        "slice.png. Runs are stored in OUT/runs.sqlite, so an interrupted study resumes."
    ),
    quick_help="reduced settings from the [quick] section (default file: the 9x9 net as the "
    "target fidelity, the 7x7 net as the cheap one, two design variables, tiny budgets; about "
    "10 min on 2 cores); outputs are labelled REDUCED",
)
