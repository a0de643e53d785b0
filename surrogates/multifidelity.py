"""Multi-fidelity Bayesian design optimisation of capture reliability (BoTorch; issue 15).

:func:`optimise_design` searches a :class:`~surrogates.design.DesignSpace` (launch speed and
angle, closing force, close time) for one of two problem forms:

- ``"max_reliability"``: maximise P[success] over the scenarios (the DoE by default);
- ``"rbdo"``: minimise the launch kinetic energy (:meth:`~surrogates.design.Design.cost_j`)
  subject to P[success] >= ``target`` (default 0.9).

The pieces compose as in BoTorch: the model (:class:`~surrogates.mf_model.MultiFidelitySuccessGP`,
:mod:`surrogates.mf_model`), the acquisition (``acquisition=``, :mod:`surrogates.mf_acquisition`;
default from the settings), the search settings (:class:`DesignBOSettings`,
:mod:`surrogates.design_settings`), the records (:mod:`surrogates.design_results`), and where
the runs go (``mc=``, a :class:`reliability.MonteCarlo`: runner, store, study-name prefix).

Every evaluation is a :func:`reliability.estimate` of ``runs_per_point`` runs of the design's
capture config and close time at one :class:`Fidelity`, with the *same seed* for every design
and fidelity (common random numbers: the same scenarios and noise, run by run), stored in the
result store under study ``<study>:<fidelity>:<design key>``, so a rerun with the same
arguments replays the same proposals from the store and resumes.

**Surrogate.**  ``SingleTaskMultiFidelityGP`` on (unit-cube design, fidelity ``s``), ``s = 1``
the target fidelity and ``s = 0`` the cheap one; binomial observation noise
(:mod:`surrogates.mf_model`).

**Acquisition** (:mod:`surrogates.mf_acquisition`).

- Multi-fidelity (``method="multi_fidelity"``), cost-aware through an
  ``AffineFidelityCostModel`` (cost per point = ``runs_per_point`` x the measured seconds per
  run at the point's fidelity) and ``InverseCostWeightedUtility`` (information or value per
  second of simulation):

  * max-reliability, ``acquisition="mes"`` (default): ``qMultiFidelityMaxValueEntropy``
    maximised over 256 Sobol candidates per fidelity (``optimize_acqf_discrete``);
  * max-reliability with ``acquisition="kg"``, and RBDO always:
    ``qMultiFidelityKnowledgeGradient``, the fidelity of each candidate chosen by
    ``optimize_acqf_mixed``.  The one-shot KG optimisation costs ~30 s per iteration on a busy
    2-core machine, MES ~1 s.

- Single-fidelity (``method="single_fidelity"``, the comparison): ``qLogNoisyExpectedImprovement``
  on the target fidelity only.
- Objective of the RBDO form: the cost is *known* (a function of the design), so it is not
  modelled: the objective is ``-cost(x) / cost_max`` with the outcome constraint
  ``target - P(x) <= 0`` on the GP's samples.  The single-fidelity search is BoTorch's
  constrained qLogNEI (``constraints=[...]``, its fat-tailed smooth feasibility indicator):
  it accounts jointly for the noisy feasibility of the incumbent and the candidates, and needs
  no penalty weight.  qMFKG has no constraint argument, so the multi-fidelity search uses the
  same constraint as a *probability-of-feasibility weight* inside its objective:
  ``(1 - cost/cost_max) * sigmoid((P - target) / eta) - 1`` per posterior sample, whose
  expectation is the cost saving weighted by the probability of feasibility (a smooth
  ``ConstrainedMCObjective``; ``eta = 0.02``).  Both see the same constraint and the same
  known cost.

Batches: ``q = batch_size`` (one per worker) proposals per iteration.

**The loop and the budget.**  The search is :func:`surrogates.loop.run_loop` (the loop the
close-time optimiser runs too) with this module's parts: candidates ``(fidelity name, unit
design)``, :func:`estimate_design` as the objective, the GP above, the recommendation below,
the acquisition, and :func:`design_budget`: ``budget_runs`` target-equivalent runs, at most
``max_low_fraction`` of them on the cheap fidelity, and ``high_reserve`` of them (rounded up
to whole target points) kept for the target fidelity after the initial design: the cheap
fidelity is refused whenever it would eat into the reserve still owed, so a search that ends
on its budget has spent at least that share on the target fidelity after its initial design.
``high_reserve = 0`` is the search before the reserve existed (issue 31 item 4).

**Recommendation** (both methods, after every iteration): over a fixed Sobol set of 1024
designs plus the evaluated ones, with the GP at the target fidelity —
max-reliability: the largest posterior mean; RBDO: the cheapest design whose posterior
probability of feasibility ``P[P(x) >= target]`` is at least ``feasibility_level`` (0.9), or,
if none, the most probably feasible one (flagged).  The final recommendation is confirmed by a
fresh target-fidelity estimate of ``confirm_n`` runs with seed ``confirm_seed`` (not the
search's runs: no winner's curse); for RBDO its lower 95% Clopper–Pearson bound is compared
with the target and a miss is reported (``DesignResult.meets_target`` False), never hidden.

**Cost accounting.**  Spend is counted in *target-fidelity-equivalent runs*: a run at fidelity
``f`` counts ``cost_per_run_s[f] / cost_per_run_s[target]``.  Each fidelity's cost per run is
given (``Fidelity.cost_per_run_s``) or measured as the mean CPU time of its initial-design
runs (``runs_per_hour`` in the result).  CPU time, not wall time: a batch's wall time per run
shrinks with its threads and any run's grows with the load on the machine, and under a
concurrent test suite a wall-time measure once put the 9x9 net's runs at 1.03 of the full
net's where idle they cost 0.37 of it.  Runs stored before CPU time was kept fall back to
wall time (``cost_basis`` in the result says which).

Example::

    from capture import preset
    from reliability import MonteCarlo
    from surrogates import DesignBOSettings, DesignSpace, Fidelity, optimise_design

    space = DesignSpace(launch_angle_deg=(34.06, 34.06))      # fix the angle
    res = optimise_design(
        space,
        settings=DesignBOSettings(problem="rbdo", target=0.9, budget_runs=600),
        high=Fidelity("full", preset("full")),
        low=Fidelity("small", preset("small")),
        mc=MonteCarlo(store="design.sqlite"),
    )
    print(res.design, res.confirmation, res.meets_target)
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray

from capture.scenario import DoESampler, Scenario
from capture.validation import InputError
from reliability.context import MonteCarlo, monte_carlo_or_default, settings_or_default
from reliability.estimate import SuccessEstimate, estimate
from surrogates.design import Design, DesignSpace
from surrogates.design_results import (
    DesignIteration,
    DesignPoint,
    DesignResult,
    Fidelity,
    fit_design_gp,
)
from surrogates.design_settings import DesignBOSettings, Method, Problem
from surrogates.loop import Budget, Candidate, LoopIteration, LoopResult, LoopState, run_loop
from surrogates.mf_acquisition import (
    Acquisition,
    ProposalContext,
    acquisition_label,
    cost_norm,
    default_acquisition,
)
from surrogates.mf_model import LOW_S, TARGET_S, MultiFidelitySuccessGP
from surrogates.models import DTYPE, torch_threads

__all__ = [
    "DesignBOSettings",
    "DesignIteration",
    "DesignPoint",
    "DesignResult",
    "Fidelity",
    "Method",
    "MultiFidelitySuccessGP",
    "Problem",
    "design_budget",
    "estimate_design",
    "optimise_design",
]

log = logging.getLogger(__name__)

#: Sobol candidates for the recommendation.
N_RECOMMEND = 1024

#: A recommendation: (unit design (dim,), its (mean, lower, upper) P[success] at the target
#: fidelity, RBDO posterior probability of feasibility or NaN).
_Recommendation = tuple[NDArray[np.float64], tuple[float, float, float], float]


def estimate_design(
    design: Design,
    fidelity: Fidelity,
    scenarios: Scenario | DoESampler,
    n: int,
    seed: int,
    *,
    mc: MonteCarlo | None = None,
    n_bootstrap: int = 2000,
) -> SuccessEstimate:
    """:func:`reliability.estimate` of ``design`` at ``fidelity``: its capture config
    (:meth:`~surrogates.design.Design.to_config` over the fidelity's) and close time, sample
    indices ``0..n-1`` of ``seed``.

    :param mc: runner, store, uncertainty and study name (default
        ``design:<fidelity>:<design key>``: one study per configuration); its config and
        simulator are the fidelity's (``mc.simulator`` where the fidelity has none).
    """
    mc = monte_carlo_or_default(mc)
    return estimate(
        design.closing_rule,
        scenarios,
        n=n,
        seed=seed,
        mc=mc.replace(
            config=design.to_config(fidelity.config),
            simulator=fidelity.simulator if fidelity.simulator is not None else mc.simulator,
            study=mc.study_name(f"design:{fidelity.name}:{design.key}"),
        ),
        n_bootstrap=n_bootstrap,
    )


class _Search:
    """The parts of one design search for :func:`surrogates.loop.run_loop`: its candidates
    (``(fidelity name, unit design)``), the evaluation, the pricing of its budget (each
    fidelity's cost per run, given or measured) and the recommendation."""

    def __init__(
        self,
        space: DesignSpace,
        scenarios: Scenario | DoESampler,
        settings: DesignBOSettings,
        fidelities: dict[str, Fidelity],
        mc: MonteCarlo,
    ) -> None:
        self.space, self.scenarios, self.s, self.fids, self.mc = (
            space, scenarios, settings, fidelities, mc
        )  # fmt: skip
        names = list(fidelities)
        self.high = names[0]
        self.low = names[1] if len(names) > 1 else None
        self.s_of = {self.high: TARGET_S, **({self.low: LOW_S} if self.low else {})}
        self.cost_s: dict[str, float] = {}
        self.cost_basis: dict[str, str] = {}
        self.cost_of = cost_norm(space)
        self.study = mc.study_name("design")
        self.sobol_rec = self._sobol(settings.rng_seed + 7, N_RECOMMEND)

    def _sobol(self, seed: int, n: int) -> NDArray[np.float64]:
        from scipy.stats import qmc

        # The first n points of the 2^m-point draw are random(n)'s, without SciPy's warning
        # that n is not a power of 2 (the initial designs are 4-10 points).
        m = max(0, math.ceil(math.log2(max(n, 1))))
        sobol = qmc.Sobol(d=self.space.dim, scramble=True, seed=seed)
        return np.asarray(sobol.random_base2(m)[:n])

    def snap(self, u: ArrayLike) -> tuple[float, ...]:
        r = self.s.resolution
        arr = np.asarray(u, dtype=float).reshape(-1)
        return tuple(float(min(1.0, max(0.0, round(round(v / r) * r, 9)))) for v in arr)

    def snap_candidate(self, candidate: Candidate) -> Candidate:
        return candidate[0], self.snap(candidate[1])

    def evaluate(self, candidate: Candidate, iteration: int) -> DesignPoint:
        fname, u = candidate
        design = self.space.from_unit([u])[0]
        est = estimate_design(
            design,
            self.fids[fname],
            self.scenarios,
            self.s.runs_per_point,
            self.s.seed,
            mc=self.mc.replace(study=f"{self.study}:{fname}:{design.key}"),
            n_bootstrap=0,
        )
        log.info("design/eval it=%d fidelity=%s %s k=%d n=%d", iteration, fname, design.key,
                 est.k, est.n)  # fmt: skip
        return DesignPoint(
            iteration,
            fname,
            self.s_of[fname],
            design,
            est.k,
            est.n,
            est.wall_time_s,
            est.cpu_time_s,
        )

    def initial_design(self) -> list[Candidate]:
        """Scrambled Sobol points, the first ``n_initial_high`` of them also (or only) at the
        target fidelity so that the fidelities share designs (the bias is then identified
        directly); the cheap ones first."""
        n_low, n_high = self.s.n_initial_low or 0, self.s.n_initial_high or 0
        init = self._sobol(self.s.rng_seed, max(n_low, n_high))
        out: list[Candidate] = []
        if self.low is not None:
            out += [(self.low, self.snap(u)) for u in init[:n_low]]
        return out + [(self.high, self.snap(u)) for u in init[:n_high]]

    def price(self, points: Sequence[DesignPoint]) -> Budget:
        """The budget, with each fidelity's cost per run given or measured from the initial
        design's runs (CPU time, else wall time)."""
        for name, f in self.fids.items():
            if f.cost_per_run_s is not None:
                self.cost_s[name], self.cost_basis[name] = float(f.cost_per_run_s), "given"
                continue
            rs = [p for p in points if p.fidelity == name]
            n = max(1, sum(p.n for p in rs))
            cpu = sum(p.cpu_time_s for p in rs) / n  # NaN if a run lacks it
            if math.isfinite(cpu) and cpu > 0:
                self.cost_s[name], self.cost_basis[name] = cpu, "cpu time"
                continue
            wall = sum(p.wall_time_s for p in rs) / n
            if not wall > 0:
                raise InputError(
                    f"fidelity {name!r}: its runs report neither CPU nor wall time, so its "
                    "cost cannot be measured; give Fidelity.cost_per_run_s"
                )
            self.cost_s[name], self.cost_basis[name] = wall, "wall time"
        return design_budget(self.s, self.high, self.low, self.cost_s)

    def recommend(
        self,
        gp: MultiFidelitySuccessGP,
        points: Sequence[DesignPoint],
        evaluated: Sequence[Candidate],
    ) -> _Recommendation:
        """(unit design, its (mean, lower, upper) at the target fidelity, RBDO feasibility)."""
        seen = np.array([u for (_, u) in evaluated], dtype=float).reshape(-1, self.space.dim)
        cand = np.vstack([self.sobol_rec, seen])
        mean, lower, upper = gp.predict(cand)
        if self.s.problem == "max_reliability":
            i = int(np.argmax(mean))
            feas = float("nan")
        else:
            pof = gp.feasibility(cand, self.s.target)
            ok = np.flatnonzero(pof >= self.s.feasibility_level)
            cost = self.cost_of(torch.tensor(cand, dtype=DTYPE)).numpy()
            i = int(ok[np.argmin(cost[ok])]) if ok.size else int(np.argmax(pof))
            feas = float(pof[i])
        return cand[i], (float(mean[i]), float(lower[i]), float(upper[i])), feas

    def proposals(
        self, acquisition: Acquisition
    ) -> Callable[[LoopState[MultiFidelitySuccessGP, _Recommendation]], list[Candidate]]:
        """The loop's acquisition: ``acquisition`` asked through a :class:`ProposalContext`,
        its ``(unit design, s)`` rows mapped back to candidates."""
        name_of = {s: n for n, s in self.s_of.items()}

        def propose(state: LoopState[MultiFidelitySuccessGP, _Recommendation]) -> list[Candidate]:
            ctx = ProposalContext(
                gp=state.model,
                space=self.space,
                settings=self.s,
                fidelities_s=tuple(self.s_of[n] for n in state.fidelities),
                q=state.q,
                seed=state.seed,
                point_cost_s={
                    self.s_of[n]: self.s.runs_per_point * self.cost_s[n] for n in self.fids
                },
                incumbent_u=state.recommendation[0],
                cost_of=self.cost_of,
            )
            return [(name_of[s], tuple(float(v) for v in u)) for u, s in acquisition(ctx)]

        return propose


def design_budget(
    settings: DesignBOSettings,
    high: str,
    low: str | None,
    cost_per_run_s: dict[str, float],
) -> Budget:
    """The :class:`~surrogates.loop.Budget` of a design search (``settings`` checked):
    ``budget_runs`` target-equivalent runs, ``batch_size`` proposals asked every iteration,
    the cheap fidelity within ``max_low_fraction`` and ``high_reserve`` of the budget kept for
    the target fidelity after the initial design.

    :param cost_per_run_s: seconds per run of each fidelity (given or measured).
    """
    return Budget(
        total_runs=settings.budget_runs,
        runs_per_point=settings.runs_per_point,
        batch_size=settings.batch_size,
        target=high,
        cheap=low,
        cost_per_run_s=cost_per_run_s,
        max_cheap_fraction=settings.max_low_fraction,
        target_reserve=settings.high_reserve,
        fit_batch=False,
    )


def _run_search(
    search: _Search,
    acquisition: Acquisition,
    on_iteration: Callable[[DesignIteration], None] | None,
) -> tuple[LoopResult[DesignPoint, MultiFidelitySuccessGP, _Recommendation], list[DesignIteration]]:
    """Initial design, then fit / recommend / propose / evaluate
    (:func:`surrogates.loop.run_loop`) until the budget is spent or nothing new is proposed;
    returns the loop's result and the iterations as :class:`DesignIteration` records."""
    space = search.space
    iterations: list[DesignIteration] = []

    def report(it: LoopIteration[_Recommendation]) -> None:
        rec_u, rec_post, feas = it.recommendation
        record = DesignIteration(
            iteration=it.iteration,
            spent_equivalent_runs=it.spent,
            runs=it.runs,
            design=space.from_unit([rec_u])[0],
            mean=rec_post[0],
            lower=rec_post[1],
            upper=rec_post[2],
            feasibility=feas,
            proposed=tuple((f, space.from_unit([u])[0]) for f, u in it.proposed),
        )
        iterations.append(record)
        if on_iteration is not None:
            on_iteration(record)

    loop = run_loop(
        search.initial_design(),
        search.evaluate,
        lambda points: fit_design_gp(points, space),
        search.recommend,
        search.proposals(acquisition),
        search.price,
        snap=search.snap_candidate,
        rng_seed=search.s.rng_seed,
        on_iteration=report,
    )
    return loop, iterations


def _settings_record(
    space: DesignSpace,
    s: DesignBOSettings,
    fids: dict[str, Fidelity],
    acquisition: Acquisition,
    study: str,
) -> dict[str, Any]:
    """What fixes a search, JSON-able (:attr:`DesignResult.settings`); ``s`` checked."""
    s_of = dict(zip(fids, (TARGET_S, LOW_S), strict=False))
    rbdo_note = " (RBDO: outcome constraint P >= target, known cost objective)"
    return {
        "space": space.to_dict(),
        "problem": s.problem,
        "target": s.target,
        "method": s.method,
        "fidelities": {
            name: {"s": s_of[name], "cost_per_run_s_given": f.cost_per_run_s}
            for name, f in fids.items()
        },
        "budget_equivalent_runs": float(s.budget_runs),
        "runs_per_point": s.runs_per_point,
        "batch_size": s.batch_size,
        "n_initial_low": s.n_initial_low,
        "n_initial_high": s.n_initial_high,
        "seed": s.seed,
        "confirm_n": s.confirm_n,
        "confirm_seed": s.confirm_seed,
        "rng_seed": s.rng_seed,
        "feasibility_level": s.feasibility_level,
        "acquisition": acquisition_label(acquisition) + (rbdo_note if s.problem == "rbdo" else ""),
        "num_restarts": s.num_restarts,
        "raw_samples": s.raw_samples,
        "num_fantasies": s.num_fantasies,
        "mc_samples": s.mc_samples,
        "max_low_fraction": s.max_low_fraction,
        # a search without a reserve (every search before it existed) records none
        **({"high_reserve": s.high_reserve} if s.high_reserve > 0 else {}),
        "study": study,
    }


def _fidelities(
    s: DesignBOSettings, high: Fidelity | None, low: Fidelity | None
) -> dict[str, Fidelity]:
    """``{high name: high, low name: low}`` (low only for the multi-fidelity method)."""
    high = high if high is not None else Fidelity("full")
    if not s.multi_fidelity:
        return {high.name: high}
    if low is None:
        raise InputError("method = 'multi_fidelity' needs a low fidelity (low=Fidelity(...))")
    if low.name == high.name:
        raise InputError(f"low and high fidelities need different names, both {low.name!r}")
    return {high.name: high, low.name: low}


def optimise_design(
    space: DesignSpace | None = None,
    scenarios: Scenario | DoESampler | None = None,
    settings: DesignBOSettings | None = None,
    *,
    high: Fidelity | None = None,
    low: Fidelity | None = None,
    mc: MonteCarlo | None = None,
    acquisition: Acquisition | None = None,
    on_iteration: Callable[[DesignIteration], None] | None = None,
) -> DesignResult:
    """Reliability-based design optimisation, multi- or single-fidelity (module docstring).

    :param space: the design space (default: a :class:`~surrogates.design.DesignSpace` with its
        default bounds).
    :param scenarios: a :class:`~capture.scenario.DoESampler` (default: the seed's DoE) or one
        scenario.
    :param settings: the search (:class:`DesignBOSettings`: problem form, method, budget, runs
        per point, batch size, seeds, confirmation, optimiser options; default
        ``DesignBOSettings()``).
    :param high: the target fidelity (default ``Fidelity("full")``, seed Table 1).
    :param low: the cheap fidelity (multi-fidelity only; e.g. ``Fidelity("small",
        preset("small"))``).
    :param mc: where the runs go (:class:`reliability.MonteCarlo`: runner, store (resumable),
        study-name prefix (default ``"design"``; confirmation ``<study>:confirm:...``),
        uncertainty); the config and simulator of each run are its fidelity's.
    :param acquisition: proposes each batch from a
        :class:`~surrogates.mf_acquisition.ProposalContext` (default
        :func:`~surrogates.mf_acquisition.default_acquisition` of the settings).
    :param on_iteration: called with each :class:`DesignIteration`.
    :raises InputError: on an invalid setting (the message names it) or a budget below the
        initial design's.
    """
    s = settings_or_default(DesignBOSettings, settings, caller="optimise_design")
    mc = monte_carlo_or_default(mc)
    space = space if space is not None else DesignSpace()
    scenarios = scenarios if scenarios is not None else DoESampler()
    s = s.checked(space.dim)
    fids = _fidelities(s, high, low)
    acquisition = acquisition if acquisition is not None else default_acquisition(s)
    target = next(iter(fids.values()))
    with mc.opened() as ctx:
        search = _Search(space, scenarios, s, fids, ctx)
        with torch.random.fork_rng(), torch_threads(s.torch_num_threads):
            loop, iterations = _run_search(search, acquisition, on_iteration)
        rec_u, rec_post, _ = loop.recommendation
        design = space.from_unit([rec_u])[0]
        confirmation = None
        meets: bool | None = None
        if s.confirm_n > 0:
            assert s.confirm_seed is not None
            confirmation = estimate_design(
                design,
                target,
                scenarios,
                s.confirm_n,
                s.confirm_seed,
                mc=ctx.replace(study=f"{search.study}:confirm:{target.name}:{design.key}"),
            )
            if s.problem == "rbdo":
                meets = bool(confirmation.ci_exact[0] >= s.target)
        return DesignResult(
            design=design,
            posterior=rec_post,
            confirmation=confirmation,
            meets_target=meets,
            points=loop.points,
            iterations=tuple(iterations),
            runs=loop.runs,
            spent_equivalent_runs=loop.spent,
            cost_per_run_s=dict(search.cost_s),
            cost_basis=dict(search.cost_basis),
            stop_reason=loop.stop_reason,
            settings=_settings_record(space, s, fids, acquisition, search.study),
            model=loop.model,
            space=space,
        )
