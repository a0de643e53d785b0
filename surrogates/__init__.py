"""surrogates: GP surrogates and reliability-based Bayesian optimisation of the closing time.

- :class:`SuccessGP` / :class:`CQIGP` (:mod:`surrogates.models`): 1-D BoTorch ``SingleTaskGP``
  surrogates of P[success] (binomial noise of Monte Carlo proportions, smoothed) and of the
  mean CQI versus close time.
- :func:`optimise_close_time` -> :class:`OptimisationResult` (:mod:`surrogates.optimise`):
  space-filling design, then qLogNoisyExpectedImprovement batches, each candidate a
  :func:`reliability.estimate` on common random numbers; stops on budget or when no close time
  can beat the incumbent by more than a tolerance; fresh confirmation run; resumable through
  the reliability store.
- :func:`grid_search` -> :class:`GridResult` (:mod:`surrogates.grid`): ground-truth grid on the
  same runs, reusing shared flight (:mod:`capture.branching`).
- :class:`BumpSimulator` (:mod:`surrogates.synthetic`): synthetic closing model with a known
  success curve, for tests.

Imports :mod:`capture` and :mod:`reliability` only.
"""

from surrogates.grid import GridResult, grid_search
from surrogates.models import CQIGP, SuccessGP, smoothed_proportion
from surrogates.optimise import (
    EvaluatedPoint,
    IterationRecord,
    OptimisationResult,
    optimise_close_time,
)
from surrogates.synthetic import BumpSimulator

__all__ = [
    "CQIGP",
    "BumpSimulator",
    "EvaluatedPoint",
    "GridResult",
    "IterationRecord",
    "OptimisationResult",
    "SuccessGP",
    "grid_search",
    "optimise_close_time",
    "smoothed_proportion",
]
