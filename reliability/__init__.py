"""reliability: Monte Carlo success probability, paired comparison, runners, result store,
sensitivity.

- :class:`MonteCarlo`: where a study's runs go (config, uncertainty, runner, store, study
  name, simulator), the one context every Monte Carlo function takes as ``mc``.
- :func:`estimate` -> :class:`SuccessEstimate`: P[success] of a closing rule with exact
  (Clopper–Pearson) and Wilson intervals, CQI statistics with bootstrap intervals, N_L
  histogram, diverged runs; fixed budget or sequential to a target interval half-width;
  resumable through a :class:`ResultStore` (SQLite).
- :func:`compare` -> :class:`Comparison`: paired difference of two rules on the same runs
  (exact McNemar, Newcombe's paired ΔP interval, paired bootstrap of ΔCQI); :func:`holm`
  adjusts a family's p-values.
- :class:`Rule` (:mod:`reliability.rules`): a closing rule as data (key, kind, label, stored-run
  id, parameters) of a kind in the one registry (:func:`register_rule_kind`, :func:`make_rule`);
  :class:`RulePair`, a paired comparison of two.
- :class:`OutcomeTable` (:mod:`reliability.outcomes`): runs as typed columns, one row per run;
  ``to_pandas()``, Parquet, CSV (``tethernet export``).
- :func:`state_blind_controls` (:mod:`reliability.controls`): a per-run random close time from
  a policy's own close-time distribution, and its median as a fixed time.
- :func:`close_time_dependence` (:mod:`reliability.dependence`): R² of a rule's close time on
  distance, tilt and spin, with partial-dependence data and a plot.
- Runners (:mod:`reliability.runners`): serial, ``mujoco.batch`` threads, joblib/loky
  processes, Dask cluster; identical outcomes for the same tasks.
- :func:`sensitivity` -> :class:`SensitivityResult`: Sobol / Morris indices (SALib) of CQI and
  success to seed Table 5 noise margins and Table 4 scenario variables.

Run ``i`` of a study always has the same scenario and noise for any closing rule (common
random numbers; :mod:`reliability.estimate`).  Imports only :mod:`capture` from tethernet.
"""

from reliability.compare import Comparison, compare, holm, mcnemar_exact, paired_difference_ci
from reliability.context import MonteCarlo
from reliability.controls import EmpiricalCloseTimeRule, median_close_time, state_blind_controls
from reliability.dependence import CloseTimeDependence, close_time_dependence, distance_tilt_spin
from reliability.estimate import Statistic, SuccessEstimate, estimate
from reliability.outcomes import OutcomeTable
from reliability.rules import (
    Rule,
    RuleKind,
    RulePair,
    make_rule,
    register_rule_kind,
    rule_kind,
    rule_kinds,
)
from reliability.runners import (
    BACKENDS,
    BatchRunner,
    DaskRunner,
    LokyRunner,
    Runner,
    RunSpec,
    SchedulerUnreachableError,
    SerialRunner,
    make_runner,
)
from reliability.sensitivity import (
    Factor,
    SensitivityResult,
    SensitivitySettings,
    default_factors,
    sensitivity,
)
from reliability.store import ResultStore, StudyMismatchError

__all__ = [
    "BACKENDS",
    "BatchRunner",
    "CloseTimeDependence",
    "Comparison",
    "DaskRunner",
    "EmpiricalCloseTimeRule",
    "Factor",
    "LokyRunner",
    "MonteCarlo",
    "OutcomeTable",
    "ResultStore",
    "Rule",
    "RuleKind",
    "RulePair",
    "RunSpec",
    "Runner",
    "SchedulerUnreachableError",
    "SensitivityResult",
    "SensitivitySettings",
    "SerialRunner",
    "Statistic",
    "StudyMismatchError",
    "SuccessEstimate",
    "close_time_dependence",
    "compare",
    "default_factors",
    "distance_tilt_spin",
    "estimate",
    "holm",
    "make_rule",
    "make_runner",
    "mcnemar_exact",
    "median_close_time",
    "paired_difference_ci",
    "register_rule_kind",
    "rule_kind",
    "rule_kinds",
    "sensitivity",
    "state_blind_controls",
]
