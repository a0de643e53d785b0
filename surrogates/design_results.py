"""Records of a design optimisation (issue 15): the fidelities, each evaluation, the search
state per iteration and the result of :func:`surrogates.optimise_design`; each JSON-able
through ``to_dict()``."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from capture.config import CaptureConfig
from reliability.estimate import SuccessEstimate
from reliability.runners import Simulator
from surrogates.design import Design, DesignSpace
from surrogates.mf_model import MultiFidelitySuccessGP

__all__ = ["DesignIteration", "DesignPoint", "DesignResult", "Fidelity", "fit_design_gp"]


@dataclass(frozen=True)
class Fidelity:
    """One model fidelity: a name, its base capture config and simulator, and its cost.

    :param name: short id (``"full"``, ``"small"``); part of store study names.
    :param config: base configuration; a design replaces its launch velocity and closing force.
    :param simulator: what a run is (default :func:`capture.simulate`).
    :param cost_per_run_s: seconds of one core per run; None: measured from the initial
        design's runs (their mean ``cpu_time_s``, which neither the load on the machine nor
        a batch's threads change; their mean ``wall_time_s`` where a run lacks it).
    """

    name: str
    config: CaptureConfig = field(default_factory=CaptureConfig)
    simulator: Simulator | None = None
    cost_per_run_s: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name or ":" in self.name:
            raise ValueError(f"Fidelity.name = {self.name!r} must be a non-empty name without ':'")
        c = self.cost_per_run_s
        if c is not None and not (isinstance(c, int | float) and math.isfinite(c) and c > 0):
            raise ValueError(f"Fidelity.cost_per_run_s = {c!r} must be > 0 s (or None: measured)")


@dataclass(frozen=True)
class DesignPoint:
    """One evaluated (design, fidelity).

    :ivar iteration: 0 for the initial design, then the BO iteration that proposed it.
    :ivar fidelity: the fidelity's name.
    :ivar s: its GP fidelity input (1 target, 0 cheap).
    :ivar design: the design.
    :ivar k: successes in ``n`` runs (sample indices 0..n-1 of the search seed).
    :ivar n: runs.
    :ivar wall_time_s: summed wall time of the runs (s).
    :ivar cpu_time_s: summed CPU time of the runs (s; NaN where a run lacks it).
    """

    iteration: int
    fidelity: str
    s: float
    design: Design
    k: int
    n: int
    wall_time_s: float
    cpu_time_s: float = math.nan

    @property
    def p_hat(self) -> float:
        return self.k / self.n

    def to_dict(self) -> dict[str, Any]:
        return {
            "iteration": self.iteration,
            "fidelity": self.fidelity,
            "s": self.s,
            "design": self.design.to_dict(),
            "cost_j": self.design.cost_j(),
            "k": self.k,
            "n": self.n,
            "p_hat": self.p_hat,
            "wall_time_s": self.wall_time_s,
            "cpu_time_s": self.cpu_time_s if math.isfinite(self.cpu_time_s) else None,
        }


@dataclass(frozen=True)
class DesignIteration:
    """The search state after one fit.

    :ivar iteration: 0 after the initial design, then 1, 2, ...
    :ivar spent_equivalent_runs: target-fidelity-equivalent runs so far.
    :ivar runs: runs so far per fidelity name.
    :ivar design: the recommendation.
    :ivar mean: its posterior P[success] at the target fidelity.
    :ivar lower: lower end of the 95% posterior interval.
    :ivar upper: upper end.
    :ivar feasibility: RBDO: posterior P[P(x) >= target] (NaN for max-reliability).
    :ivar proposed: ``(fidelity name, design)`` proposals after this fit.
    """

    iteration: int
    spent_equivalent_runs: float
    runs: dict[str, int]
    design: Design
    mean: float
    lower: float
    upper: float
    feasibility: float
    proposed: tuple[tuple[str, Design], ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return {
            "iteration": self.iteration,
            "spent_equivalent_runs": self.spent_equivalent_runs,
            "runs": dict(self.runs),
            "design": self.design.to_dict(),
            "cost_j": self.design.cost_j(),
            "mean": self.mean,
            "lower": self.lower,
            "upper": self.upper,
            "feasibility": None if math.isnan(self.feasibility) else self.feasibility,
            "proposed": [{"fidelity": f, "design": d.to_dict()} for f, d in self.proposed],
        }


@dataclass(frozen=True, eq=False)
class DesignResult:
    """What :func:`optimise_design` found.

    :ivar design: the final recommendation.
    :ivar posterior: its ``(mean, lower, upper)`` P[success] at the target fidelity.
    :ivar confirmation: fresh target-fidelity estimate (None when ``confirm_n = 0``).
    :ivar meets_target: RBDO: the confirmation's lower 95% Clopper–Pearson bound >= target
        (None for max-reliability or without a confirmation).
    :ivar points: every evaluation, in order.
    :ivar iterations: the search state per fit.
    :ivar runs: runs spent per fidelity (confirmation excluded).
    :ivar spent_equivalent_runs: target-fidelity-equivalent runs spent.
    :ivar cost_per_run_s: seconds per run of each fidelity (given or measured).
    :ivar cost_basis: per fidelity, where its cost comes from: ``"given"``
        (``Fidelity.cost_per_run_s``), ``"cpu time"`` or ``"wall time"`` (measured: the mean
        over its initial-design runs).
    :ivar stop_reason: ``"budget"`` or ``"no new candidates"``.
    :ivar settings: the arguments that fix the search (JSON-able).
    :ivar model: the GP fitted to every point.
    :ivar space: the design space.
    """

    design: Design
    posterior: tuple[float, float, float]
    confirmation: SuccessEstimate | None
    meets_target: bool | None
    points: tuple[DesignPoint, ...]
    iterations: tuple[DesignIteration, ...]
    runs: dict[str, int]
    spent_equivalent_runs: float
    cost_per_run_s: dict[str, float]
    cost_basis: dict[str, str]
    stop_reason: str
    settings: dict[str, Any]
    model: MultiFidelitySuccessGP = field(repr=False)
    space: DesignSpace = field(repr=False, default_factory=DesignSpace)

    @property
    def cost_j(self) -> float:
        """Launch kinetic energy of the recommended design (J)."""
        return self.design.cost_j()

    def to_dict(self) -> dict[str, Any]:
        """JSON-able summary (model excluded; the confirmation without its records)."""
        conf = self.confirmation
        return {
            "design": self.design.to_dict(),
            "cost_j": self.cost_j,
            "posterior": dict(zip(("mean", "lower", "upper"), self.posterior, strict=True)),
            "confirmation": conf.to_dict(include_records=False) if conf is not None else None,
            "meets_target": self.meets_target,
            "runs": dict(self.runs),
            "spent_equivalent_runs": self.spent_equivalent_runs,
            "cost_per_run_s": dict(self.cost_per_run_s),
            "runs_per_hour": {k: 3600.0 / v for k, v in self.cost_per_run_s.items()},
            "cost_basis": dict(self.cost_basis),
            "stop_reason": self.stop_reason,
            "points": [p.to_dict() for p in self.points],
            "iterations": [it.to_dict() for it in self.iterations],
            "settings": self.settings,
        }


def fit_design_gp(points: Sequence[DesignPoint], space: DesignSpace) -> MultiFidelitySuccessGP:
    """A :class:`MultiFidelitySuccessGP` fitted to every evaluated point (design mapped to the
    unit cube of ``space``, the point's fidelity input ``s``, ``k`` successes in ``n`` runs)."""
    return MultiFidelitySuccessGP(space.dim).fit(
        space.to_unit([p.design for p in points]),
        [p.s for p in points],
        [p.k for p in points],
        [p.n for p in points],
    )
