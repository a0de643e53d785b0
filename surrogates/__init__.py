"""surrogates: GP surrogates and reliability-based Bayesian optimisation of the closing time.

- :class:`SuccessGP` / :class:`CQIGP` (:mod:`surrogates.models`): 1-D BoTorch ``SingleTaskGP``
  surrogates of P[success] (binomial noise of Monte Carlo proportions, smoothed) and of the
  mean CQI versus close time.
- :func:`run_loop` -> :class:`LoopResult` (:mod:`surrogates.loop`): the one Bayesian-
  optimisation loop of both optimisers below, wired from composable parts (candidates and
  their snapping, the Monte Carlo objective, the model, the recommendation, the acquisition,
  a :class:`Budget` in target-fidelity-equivalent runs with the cheap fidelity's share and the
  target fidelity's reserve, an optional stopping rule).
- :func:`optimise_close_time` -> :class:`OptimisationResult` (:mod:`surrogates.optimise`), the
  loop over a one-dimensional :class:`CloseTimeSpace`:
  space-filling design, then batches of an acquisition (default qLogNoisyExpectedImprovement;
  settings in :class:`BOSettings`), each candidate a
  :func:`reliability.estimate` on common random numbers; stops on budget or when no close time
  can beat the incumbent by more than a tolerance; fresh confirmation run; resumable through
  the reliability store.
- :func:`grid_search` -> :class:`GridResult` (:mod:`surrogates.grid`): ground-truth grid on the
  same runs, reusing shared flight (:mod:`capture.branching`).
- :class:`ScenarioAwareCloseTime` / :func:`fit_scenario_aware` -> :class:`ScenarioAwareFit`
  (:mod:`surrogates.scenario_aware`): BO over a Latin hypercube of DoE scenarios, then a
  scikit-learn GP from the launch-time scenario estimate to the close time, as an episodic
  closing rule with leave-one-out error and JSON save/load.
- :class:`LearnedClosingRule` / :func:`load_learned_rule` (:mod:`surrogates.learned_rules`,
  trained from :mod:`surrogates.flight_data`, judged by :mod:`surrogates.learning_curve`):
  closing rules learned from dense counterfactual-flight tables (a success model with a
  cross-validated threshold, Longstaff–Schwartz stopping, a BoTorch-fitted contextual close
  time, the scenario-aware map refitted), saved as JSON + npz and loaded without pickle.
- :class:`BumpSimulator` / :class:`ScenarioBumpSimulator` (:mod:`surrogates.synthetic`):
  synthetic closing models with a known success curve (the latter's optimum moves with
  distance), for tests.

- :class:`DesignSpace` / :class:`Design` (:mod:`surrogates.design`) and
  :func:`optimise_design` -> :class:`DesignResult` (:mod:`surrogates.multifidelity`; settings
  :class:`DesignBOSettings`): the loop over the launch-and-closing design space, a
  reliability-based design optimisation of the launch and the closing, multi-fidelity
  (:class:`MultiFidelitySuccessGP` in :mod:`surrogates.mf_model`, cost-aware MF-MES / qMFKG
  in :mod:`surrogates.mf_acquisition`, a full-net reserve after the initial design) or
  single-fidelity (qLogNEI);
  :class:`DesignBumpSimulator` (:mod:`surrogates.synthetic_design`) is its synthetic
  two-fidelity test problem.

Imports :mod:`capture` and :mod:`reliability` only.
"""

from surrogates.design import Design, DesignSpace, seed_design
from surrogates.grid import GridResult, grid_search
from surrogates.learned_rules import LearnedClosingRule, LearnedRuleError, load_learned_rule
from surrogates.loop import Budget, LoopIteration, LoopResult, LoopState, run_loop
from surrogates.models import CQIGP, SuccessGP, smoothed_proportion
from surrogates.multifidelity import (
    DesignBOSettings,
    DesignResult,
    Fidelity,
    MultiFidelitySuccessGP,
    estimate_design,
    optimise_design,
)
from surrogates.optimise import (
    BOSettings,
    CloseTimeSpace,
    EvaluatedPoint,
    IterationRecord,
    OptimisationResult,
    evaluate_point,
    log_noisy_expected_improvement,
    optimise_close_time,
)
from surrogates.scenario_aware import (
    LeaveOneOutError,
    ScenarioAwareCloseTime,
    ScenarioAwareFit,
    fit_scenario_aware,
    observation_features,
    scenario_features,
)
from surrogates.synthetic import BumpSimulator, ScenarioBumpSimulator
from surrogates.synthetic_design import DesignBumpSimulator

__all__ = [
    "CQIGP",
    "BOSettings",
    "Budget",
    "BumpSimulator",
    "CloseTimeSpace",
    "Design",
    "DesignBOSettings",
    "DesignBumpSimulator",
    "DesignResult",
    "DesignSpace",
    "EvaluatedPoint",
    "Fidelity",
    "GridResult",
    "IterationRecord",
    "LearnedClosingRule",
    "LearnedRuleError",
    "LeaveOneOutError",
    "LoopIteration",
    "LoopResult",
    "LoopState",
    "MultiFidelitySuccessGP",
    "OptimisationResult",
    "ScenarioAwareCloseTime",
    "ScenarioAwareFit",
    "ScenarioBumpSimulator",
    "SuccessGP",
    "estimate_design",
    "evaluate_point",
    "fit_scenario_aware",
    "grid_search",
    "load_learned_rule",
    "log_noisy_expected_improvement",
    "observation_features",
    "optimise_close_time",
    "optimise_design",
    "run_loop",
    "scenario_features",
    "seed_design",
    "smoothed_proportion",
]
