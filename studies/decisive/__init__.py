"""The decisive comparison (issue 34), as pre-registered in
``docs/results/decisive/protocol.md``.

- :mod:`studies.decisive.primary`: the primary family (three exact McNemar tests, Holm), which
  refuses to run before every held-out flight is stored;
- :mod:`studies.decisive.frozen`: the rules frozen before the first held-out flight (a rules
  file and a manifest of rule ids and file hashes, checked again at analysis time);
- :mod:`studies.decisive.analysis`: everything the report says, read from the held-out stores
  (secondary tests, threshold curves with simultaneous bands, CQI terms, hindsight bound,
  contact robustness);
- :mod:`studies.decisive.report`: ``summary.json``, ``report.md``, ``report.html`` and figures.

Usage: ``python -m studies.decisive --help``.
"""

from studies.decisive.primary import (
    FAMILY_ALPHA,
    HELD_OUT_SEED,
    N_HELD_OUT,
    PRIMARY,
    PrimaryTest,
    primary_family,
)

__all__ = [
    "FAMILY_ALPHA",
    "HELD_OUT_SEED",
    "N_HELD_OUT",
    "PRIMARY",
    "PrimaryTest",
    "primary_family",
]
