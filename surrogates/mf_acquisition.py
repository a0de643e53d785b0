"""Acquisitions of the design optimisation (issue 15; BoTorch): one batch of proposals each.

An acquisition is a callable ``acquisition(ctx: ProposalContext) -> [(unit design (dim,),
fidelity s), ...]``: it builds a BoTorch acquisition function on the fitted
:class:`~surrogates.mf_model.MultiFidelitySuccessGP` and maximises it with a BoTorch
optimiser.  :func:`surrogates.optimise_design` takes one as ``acquisition=`` (default
:func:`default_acquisition` of its settings); the three built in:

- :data:`MF_MAX_VALUE_ENTROPY` (multi-fidelity max-reliability, ``acquisition = "mes"``):
  ``qMultiFidelityMaxValueEntropy`` (cost-weighted) maximised over 256 Sobol candidates per
  fidelity (``optimize_acqf_discrete``, sequential greedy for ``q > 1``);
- :data:`MF_KNOWLEDGE_GRADIENT` (multi-fidelity RBDO, or ``acquisition = "kg"``):
  ``qMultiFidelityKnowledgeGradient`` with the target-fidelity projection, each candidate's
  fidelity chosen by ``optimize_acqf_mixed``; for RBDO its objective is the known cost saving
  weighted by a smooth probability of feasibility (qMFKG has no constraint argument);
- :data:`TARGET_LOG_NEI` (single-fidelity): ``qLogNoisyExpectedImprovement`` on the target
  fidelity; for RBDO BoTorch's constrained form (the known cost as the objective, ``target -
  P <= 0`` as the outcome constraint).

The multi-fidelity ones are cost-aware through ``AffineFidelityCostModel`` (cost per point =
the seconds of simulation of one evaluation at the point's fidelity) and
``InverseCostWeightedUtility``.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from surrogates.design import DesignSpace
from surrogates.design_settings import DesignBOSettings
from surrogates.mf_model import LOW_S, TARGET_S, MultiFidelitySuccessGP
from surrogates.models import DTYPE

__all__ = [
    "MF_KNOWLEDGE_GRADIENT",
    "MF_MAX_VALUE_ENTROPY",
    "TARGET_LOG_NEI",
    "DesignAcquisition",
    "ProposalContext",
    "Proposals",
    "acquisition_label",
    "cost_norm",
    "default_acquisition",
]

#: Sobol candidates (per fidelity) of the multi-fidelity max-value entropy search.
N_MES_CANDIDATES = 256
#: Temperature of the probability-of-feasibility weight in the multi-fidelity RBDO objective.
FEASIBILITY_ETA = 0.02

#: ``[(unit design (dim,), fidelity s), ...]``: one batch of proposals.
Proposals = list[tuple[NDArray[np.float64], float]]


@dataclass(frozen=True)
class ProposalContext:
    """What an acquisition needs to propose one batch.

    :ivar gp: the GP fitted to every evaluated point.
    :ivar space: the design space (``space.dim`` unit-cube coordinates, then the fidelity).
    :ivar settings: the checked search settings (problem, target, optimiser options).
    :ivar fidelities_s: the fidelities a proposal may use (the budget's and the cheap share's).
    :ivar q: proposals wanted.
    :ivar seed: seed of this iteration's QMC samples and restarts.
    :ivar point_cost_s: seconds of simulation of one evaluation, per fidelity ``s``.
    :ivar incumbent_u: the current recommendation (unit cube, (dim,)).
    :ivar cost_of: torch map unit design (..., dim [+ 1]) -> launch energy / its maximum.
    """

    gp: MultiFidelitySuccessGP
    space: DesignSpace
    settings: DesignBOSettings
    fidelities_s: tuple[float, ...]
    q: int
    seed: int
    point_cost_s: dict[float, float]
    incumbent_u: NDArray[np.float64]
    cost_of: Callable[[torch.Tensor], torch.Tensor]

    @property
    def rbdo(self) -> bool:
        return self.settings.problem == "rbdo"

    def rbdo_objective(self, samples: torch.Tensor, X: torch.Tensor | None = None) -> torch.Tensor:
        """Known cost saving weighted by a smooth probability of feasibility, in [-1, 0)."""
        assert X is not None
        feas = torch.sigmoid((samples[..., 0] - self.settings.target) / FEASIBILITY_ETA)
        return (1.0 - self.cost_of(X)) * feas - 1.0

    def neg_cost(self, samples: torch.Tensor, X: torch.Tensor | None = None) -> torch.Tensor:
        """The known cost as a deterministic objective of the inputs (not modelled)."""
        assert X is not None
        return (-self.cost_of(X)).expand(samples.shape[:-1])


#: An acquisition: one batch of proposals from a :class:`ProposalContext`.
Acquisition = Callable[[ProposalContext], Proposals]


@dataclass(frozen=True)
class DesignAcquisition:
    """A named acquisition (:data:`Acquisition`): ``label`` is how results record it."""

    label: str
    propose: Acquisition

    def __call__(self, ctx: ProposalContext) -> Proposals:
        return self.propose(ctx)


def acquisition_label(acquisition: Acquisition) -> str:
    """How a result records an acquisition (its ``label``, else its name)."""
    label = getattr(acquisition, "label", None)
    return str(label) if label else getattr(acquisition, "__name__", type(acquisition).__name__)


def cost_norm(space: DesignSpace) -> Callable[[torch.Tensor], torch.Tensor]:
    """Torch map unit-cube design (..., dim [+ fidelity]) -> launch energy / its maximum.

    The energy is ``2 m_c s^2 |V_eb|^2``: proportional to ``speed_scale^2``."""
    b = space.bounds
    active = list(space.active)
    if 0 in active:
        j = active.index(0)
        lo, hi = float(b[0, 0]), float(b[1, 0])

        def cost(x: torch.Tensor) -> torch.Tensor:
            v = lo + x[..., j] * (hi - lo)
            return (v / hi) ** 2

        return cost

    def const(x: torch.Tensor) -> torch.Tensor:
        return torch.full(x.shape[:-1], 1.0, dtype=x.dtype)

    return const


def _rows(cand: torch.Tensor, dim: int) -> Proposals:
    out = cand.detach().reshape(-1, dim + 1).numpy()
    return [(row[:dim].astype(float), float(row[dim])) for row in out]


def _cost_utility(ctx: ProposalContext) -> Any:
    """``InverseCostWeightedUtility`` of the affine cost in the fidelity column."""
    from botorch.acquisition.cost_aware import InverseCostWeightedUtility
    from botorch.models.cost import AffineFidelityCostModel

    c_low, c_high = ctx.point_cost_s[LOW_S], ctx.point_cost_s[TARGET_S]
    d = ctx.space.dim
    cost_model = AffineFidelityCostModel(fidelity_weights={d: c_high - c_low}, fixed_cost=c_low)
    return InverseCostWeightedUtility(cost_model=cost_model)


def _project(dim: int) -> Callable[[torch.Tensor], torch.Tensor]:
    from botorch.acquisition.utils import project_to_target_fidelity

    def project(x: torch.Tensor) -> torch.Tensor:
        return project_to_target_fidelity(X=x, target_fidelities={dim: TARGET_S}, d=dim + 1)

    return project


def _mf_max_value_entropy(ctx: ProposalContext) -> Proposals:
    from botorch.acquisition.max_value_entropy_search import qMultiFidelityMaxValueEntropy
    from botorch.optim import optimize_acqf_discrete
    from scipy.stats import qmc

    dim, n = ctx.space.dim, N_MES_CANDIDATES
    sob = qmc.Sobol(d=dim, scramble=True, seed=ctx.seed).random(n)
    cand_set = torch.tensor(np.column_stack([sob, np.full(n, TARGET_S)]), dtype=DTYPE)
    mes = qMultiFidelityMaxValueEntropy(
        ctx.gp.model_,
        candidate_set=cand_set,
        num_fantasies=ctx.settings.num_fantasies,
        num_y_samples=64,
        cost_aware_utility=_cost_utility(ctx),
        project=_project(dim),
    )
    choices = torch.cat(
        [
            torch.cat([cand_set[:, :dim], torch.full((n, 1), s, dtype=DTYPE)], dim=-1)
            for s in ctx.fidelities_s
        ]
    )
    cand, _ = optimize_acqf_discrete(mes, q=ctx.q, choices=choices)
    return _rows(cand, dim)


def _mf_knowledge_gradient(ctx: ProposalContext) -> Proposals:
    from botorch.acquisition import PosteriorMean, qMultiFidelityKnowledgeGradient
    from botorch.acquisition.objective import GenericMCObjective
    from botorch.optim import optimize_acqf_mixed

    dim, model, s = ctx.space.dim, ctx.gp.model_, ctx.settings
    x_rec = torch.tensor(np.append(ctx.incumbent_u, TARGET_S), dtype=DTYPE).reshape(1, 1, -1)
    objective: Any = None
    with torch.no_grad():
        if ctx.rbdo:
            objective = GenericMCObjective(ctx.rbdo_objective)
            z = model.posterior(x_rec).rsample(torch.Size([256]))
            current = ctx.rbdo_objective(z, x_rec).mean()
        else:
            current = PosteriorMean(model)(x_rec).squeeze()
    acqf = qMultiFidelityKnowledgeGradient(
        model=model,
        num_fantasies=s.num_fantasies,
        objective=objective,
        current_value=current,
        cost_aware_utility=_cost_utility(ctx),
        project=_project(dim),
    )
    with warnings.catch_warnings():
        # Choosing between the fidelities, optimize_acqf_mixed re-evaluates qMFKG, whose
        # value-function start points are Boltzmann-sampled from one value per batch; the
        # std() of one value warns and BoTorch's standardize then uses unit scale, as meant.
        warnings.filterwarnings("ignore", message=r"std\(\): degrees of freedom is <= 0")
        cand, _ = optimize_acqf_mixed(
            acqf,
            bounds=torch.tensor([[0.0] * (dim + 1), [1.0] * (dim + 1)], dtype=DTYPE),
            q=ctx.q,
            num_restarts=s.num_restarts,
            raw_samples=s.raw_samples,
            fixed_features_list=[{dim: f} for f in ctx.fidelities_s],
            options={"seed": ctx.seed, "batch_limit": 4, "maxiter": 60},
        )
    return _rows(cand, dim)


def _target_log_nei(ctx: ProposalContext) -> Proposals:
    from botorch.acquisition.fixed_feature import FixedFeatureAcquisitionFunction
    from botorch.acquisition.logei import qLogNoisyExpectedImprovement
    from botorch.acquisition.objective import GenericMCObjective
    from botorch.optim import optimize_acqf
    from botorch.sampling.normal import SobolQMCNormalSampler

    dim, gp, s = ctx.space.dim, ctx.gp, ctx.settings
    x_base = torch.tensor(np.column_stack([gp.train_x_, gp.train_s_]), dtype=DTYPE)  # all s = 1
    kwargs: dict[str, Any] = {}
    if ctx.rbdo:
        target = s.target
        kwargs["objective"] = GenericMCObjective(ctx.neg_cost)
        kwargs["constraints"] = [lambda z: target - z[..., 0]]  # P >= target
    acqf_full = qLogNoisyExpectedImprovement(
        gp.model_,
        X_baseline=x_base,
        sampler=SobolQMCNormalSampler(sample_shape=torch.Size([s.mc_samples]), seed=ctx.seed),
        prune_baseline=True,
        **kwargs,
    )
    acqf = FixedFeatureAcquisitionFunction(acqf_full, d=dim + 1, columns=[dim], values=[TARGET_S])
    c, _ = optimize_acqf(
        acqf,
        bounds=torch.tensor([[0.0] * dim, [1.0] * dim], dtype=DTYPE),
        q=ctx.q,
        num_restarts=s.num_restarts,
        raw_samples=s.raw_samples,
        options={"seed": ctx.seed},
    )
    return _rows(torch.cat([c, torch.full((c.shape[0], 1), TARGET_S, dtype=DTYPE)], dim=-1), dim)


_COST_AWARE = " + AffineFidelityCostModel + InverseCostWeightedUtility"
MF_MAX_VALUE_ENTROPY = DesignAcquisition(
    "qMultiFidelityMaxValueEntropy" + _COST_AWARE, _mf_max_value_entropy
)
MF_KNOWLEDGE_GRADIENT = DesignAcquisition(
    "qMultiFidelityKnowledgeGradient" + _COST_AWARE, _mf_knowledge_gradient
)
TARGET_LOG_NEI = DesignAcquisition("qLogNoisyExpectedImprovement", _target_log_nei)


def default_acquisition(settings: DesignBOSettings) -> DesignAcquisition:
    """The acquisition of ``settings``: single-fidelity qLogNEI; multi-fidelity MES for
    max-reliability with ``acquisition = "mes"``, else qMFKG."""
    if not settings.multi_fidelity:
        return TARGET_LOG_NEI
    if settings.problem == "max_reliability" and settings.acquisition == "mes":
        return MF_MAX_VALUE_ENTROPY
    return MF_KNOWLEDGE_GRADIENT
