"""The decisive comparison's primary family, as pre-registered (issue 34).

``docs/results/decisive/protocol.md`` fixes, before any held-out run: the held-out seed
(34000), the number of flights (N = 400, no interim look, no early stopping), the three
primary tests and how each is read.  This module is that analysis and nothing else, so that
what the report says is what the protocol committed to:

- :func:`primary_family` takes the four frozen rules' estimates on the held-out flights and
  refuses to run before every one holds exactly :data:`N_HELD_OUT` runs of
  :data:`HELD_OUT_SEED` (the protocol's "no interim look" made a check, not a promise);
- each primary test is the exact two-sided McNemar test with Newcombe's interval of the paired
  difference ΔP (:func:`reliability.compare.compare`), the three p-values Holm-adjusted
  together (:func:`reliability.compare.holm`, family-wise 0.05);
- a rule "is shown better" only when its Holm-adjusted p is below 0.05 **and** its ΔP
  interval lies above 0; otherwise the answer is "not shown", with the interval, which bounds
  the lead the data allow (protocol §5).

Example::

    tests = primary_family({"L*": l, "F*": f, "PPO_seed": ppo, "F_BO": f_bo})
    for t in tests:
        print(t.name, t.verdict, t.comparison.diff_success_ci, t.holm_pvalue)
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from reliability.compare import Comparison, compare, holm
from reliability.estimate import SuccessEstimate

__all__ = [
    "FAMILY_ALPHA",
    "GRID_S",
    "HELD_OUT_SEED",
    "N_HELD_OUT",
    "PRIMARY",
    "SELECTION_SEED",
    "TRAINING_SEED",
    "PrimaryTest",
    "primary_family",
]

#: The training table's study seed (protocol §3): every rule is fitted on it.
TRAINING_SEED = 32000
#: The selection table's study seed (protocol §3): choosing among fitted variants only.
SELECTION_SEED = 33000
#: The held-out study seed (protocol §3): used for the primary and secondary analyses only.
HELD_OUT_SEED = 34000
#: Held-out flights, fixed in advance (protocol §6).
N_HELD_OUT = 400
#: The dense grid of every table (protocol §3): close at 12, 13, ..., 36 s.
GRID_S: tuple[float, ...] = tuple(float(t) for t in range(12, 37))
#: Family-wise error rate of the primary family under Holm (protocol §5).
FAMILY_ALPHA = 0.05
#: The primary family (protocol §5): (name, rule a, rule b), a tested against b.
PRIMARY: tuple[tuple[str, str, str], ...] = (
    ("L* vs F*", "L*", "F*"),
    ("PPO_seed vs F*", "PPO_seed", "F*"),
    ("PPO_seed vs F_BO", "PPO_seed", "F_BO"),
)


@dataclass(frozen=True)
class PrimaryTest:
    """One primary test on the held-out flights.

    :ivar name: e.g. ``"L* vs F*"``.
    :ivar comparison: the paired comparison of rule a against rule b (exact McNemar p,
        ΔP = P_a − P_b with its Newcombe interval, the CQI difference).
    :ivar holm_pvalue: the McNemar p Holm-adjusted over the family.
    :ivar shown_better: Holm-adjusted p < :data:`FAMILY_ALPHA` and the ΔP interval above 0.
    """

    name: str
    comparison: Comparison
    holm_pvalue: float
    shown_better: bool

    @property
    def verdict(self) -> str:
        """``"shown better"`` or ``"not shown"`` with the ΔP interval (protocol §5)."""
        if self.shown_better:
            return "shown better"
        lo, hi = self.comparison.diff_success_ci
        return f"not shown (ΔP interval [{lo:+.3f}, {hi:+.3f}])"


def _check_held_out(name: str, est: SuccessEstimate, n: int, seed: int) -> None:
    indices = sorted(int(i) for i in est.sample_indices)
    if indices != list(range(n)):
        raise ValueError(
            f"rule {name!r} has {len(indices)} held-out runs; the protocol's primary analysis "
            f"runs once, on runs 0..{n - 1} all stored (no interim look, protocol §6)"
        )
    seeds = {int(r["seed"]) for r in est.records}
    if seeds != {seed}:
        raise ValueError(
            f"rule {name!r}: runs of seed(s) {sorted(seeds)}; the held-out seed is {seed}"
        )


def primary_family(
    estimates: Mapping[str, SuccessEstimate],
    *,
    n: int = N_HELD_OUT,
    seed: int = HELD_OUT_SEED,
    n_bootstrap: int = 2000,
) -> tuple[PrimaryTest, ...]:
    """The protocol's three primary tests, Holm-adjusted together.

    :param estimates: each frozen rule's estimate on the held-out flights, by its protocol
        name (``"L*"``, ``"F*"``, ``"PPO_seed"``, ``"F_BO"``; others are ignored).
    :param n: held-out flights each must cover exactly (runs ``0 .. n-1``); the protocol's
        :data:`N_HELD_OUT` unless a test of this function says otherwise.
    :param seed: their study seed (the protocol's :data:`HELD_OUT_SEED`).
    :param n_bootstrap: resamples of the CQI difference's interval (secondary to the test).
    :return: the tests in the protocol's order.
    :raises ValueError: when a rule is missing, or covers other runs or another seed.
    """
    missing = sorted({r for _, a, b in PRIMARY for r in (a, b)} - set(estimates))
    if missing:
        raise ValueError(f"the primary family needs the rules {missing}; given {sorted(estimates)}")
    for _, a, b in PRIMARY:
        for name in (a, b):
            _check_held_out(name, estimates[name], n, seed)
    comparisons = [
        compare(estimates[a], estimates[b], n_bootstrap=n_bootstrap) for _, a, b in PRIMARY
    ]
    adjusted = holm([c.mcnemar_pvalue for c in comparisons])
    return tuple(
        PrimaryTest(
            name,
            c,
            float(p),
            bool(p < FAMILY_ALPHA and c.diff_success_ci[0] > 0.0),
        )
        for (name, _, _), c, p in zip(PRIMARY, comparisons, adjusted, strict=True)
    )
