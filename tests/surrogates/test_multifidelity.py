"""Multi-fidelity design optimisation on a synthetic two-fidelity problem with a known optimum.

The key test (issue 15): multi-fidelity BO settles on the optimum with >= 40% less
target-fidelity-equivalent cost than single-fidelity BO, averaged over 10 seeds.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, replace

import numpy as np
import pytest

from capture.config import preset
from capture.records import CaptureOutcome
from capture.runspec import RunSpec
from reliability.synthetic import RunSimulator
from surrogates.design import DesignSpace
from surrogates.multifidelity import DesignBOSettings, Fidelity, optimise_design
from surrogates.synthetic_design import DesignBumpSimulator, settled_cost

HIGH_SIM = DesignBumpSimulator()  # optimum speed_scale 1.15, close 17.5 s, P = 0.9
LOW_SIM = HIGH_SIM.low_fidelity()  # +0.08 offset and a tilt, 4x cheaper
SPACE_2D = DesignSpace(
    speed_scale=(0.6, 1.4),
    launch_angle_deg=(34.06, 34.06),
    close_force_n=(50.0, 50.0),
    close_time_s=(8.0, 25.0),
)
HIGH = Fidelity("high", preset("full"), simulator=HIGH_SIM, cost_per_run_s=4.0)
LOW = Fidelity("low", preset("full"), simulator=LOW_SIM, cost_per_run_s=1.0)
TOLERANCE = 0.05  # a recommendation within 0.05 of the optimum's P[success] counts as reached
BUDGET = 300.0  # target-equivalent runs per search


def _search(method: str, seed: int, **kw):  # type: ignore[no-untyped-def]
    settings = DesignBOSettings(
        method=method,  # type: ignore[arg-type]
        budget_runs=kw.pop("budget_runs", BUDGET),
        runs_per_point=20,
        seed=seed,
        rng_seed=seed,
        confirm_n=kw.pop("confirm_n", 0),
        **kw,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return optimise_design(SPACE_2D, settings=settings, high=HIGH, low=LOW)


def test_low_fidelity_bias_is_the_stated_one() -> None:
    opt = HIGH_SIM.optimum
    assert HIGH_SIM.p(opt) == pytest.approx(0.9)
    assert LOW_SIM.p(opt) == pytest.approx(0.98)
    # The tilt moves the low model's best speed above the true optimum's.
    grid = np.array([[v, 34.06, 50.0, 17.5] for v in np.linspace(0.6, 1.4, 801)])
    assert grid[np.argmax(LOW_SIM.p(grid)), 0] > opt.speed_scale + 0.005


@pytest.mark.slow  # Bayesian optimisation (GP fits)
def test_budget_and_fidelity_accounting() -> None:
    res = _search("multi_fidelity", 0, budget_runs=120.0)
    assert res.spent_equivalent_runs <= 120.0 + 1e-9
    spent = res.runs["high"] + res.runs["low"] * 0.25
    assert spent == pytest.approx(res.spent_equivalent_runs)
    assert res.runs["low"] > 0 and res.runs["high"] > 0
    assert {p.fidelity for p in res.points} == {"high", "low"}
    d = res.to_dict()
    assert d["runs_per_hour"] == {"high": 900.0, "low": 3600.0}
    # Determinism: same arguments, same proposals and answer.
    again = _search("multi_fidelity", 0, budget_runs=120.0)
    assert [p.design for p in again.points] == [p.design for p in res.points]


@pytest.mark.slow
def test_multi_fidelity_saves_at_least_40_percent_of_target_cost() -> None:
    """20 searches: 74 s of CPU, 4.6 min wall on a shared 2-core machine (load ~9).

    Measured (this seed set): settled cost MF 86.0 +- 8.0, SF 168.0 +- 53.1 equivalent runs,
    saving 48.8%; the per-seed savings range from -12% to 67%.  An SF search that never
    settles counts the budget (censored: understates SF's cost, so conservative here).
    """
    mf, sf = [], []
    for seed in range(10):
        mf.append(
            settled_cost(_search("multi_fidelity", seed).iterations, HIGH_SIM, TOLERANCE, BUDGET)
        )
        sf.append(
            settled_cost(_search("single_fidelity", seed).iterations, HIGH_SIM, TOLERANCE, BUDGET)
        )
    mf_a, sf_a = np.array(mf), np.array(sf)
    saving = 1.0 - mf_a.mean() / sf_a.mean()
    print(
        f"MF settled cost {mf_a.mean():.1f} +- {mf_a.std():.1f}, SF {sf_a.mean():.1f} +- "
        f"{sf_a.std():.1f}; saving {saving:.1%}; MF {mf}, SF {sf}"
    )
    assert int(np.sum(mf_a < BUDGET)) >= 9  # MF reaches the optimum in (almost) every seed
    assert saving >= 0.40


@pytest.mark.slow  # Bayesian optimisation (GP fits)
def test_rbdo_single_fidelity_trades_reliability_for_launch_energy() -> None:
    """Constrained qLogNEI: the cheapest design with P >= 0.5 launches slower than the
    max-reliability optimum (true answer: speed_scale ~0.97 at close time 17.5 s)."""
    res = _search("single_fidelity", 0, problem="rbdo", target=0.5, confirm_n=100)
    assert res.design.speed_scale < 1.1
    assert HIGH_SIM.p(res.design) >= 0.45
    assert res.confirmation is not None
    assert res.meets_target == (res.confirmation.ci_exact[0] >= 0.5)
    assert res.to_dict()["meets_target"] is res.meets_target


@pytest.mark.slow  # Bayesian optimisation (GP fits)
def test_rbdo_reports_a_confirmation_that_misses_the_target() -> None:
    # P[success] <= 0.9 everywhere: with 100 confirmation runs the lower 95% Clopper-Pearson
    # bound cannot reach 0.89, and the result must say so.
    res = _search(
        "single_fidelity", 1, problem="rbdo", target=0.89, confirm_n=100, budget_runs=160.0
    )
    assert res.confirmation is not None and res.confirmation.ci_exact[0] < 0.89
    assert res.meets_target is False


@pytest.mark.slow  # Bayesian optimisation (GP fits)
def test_rbdo_multi_fidelity_knowledge_gradient_runs_within_budget() -> None:
    """~25 s on a busy 2-core machine (one-shot qMFKG optimisation, tiny settings)."""
    res = _search(
        "multi_fidelity",
        2,
        problem="rbdo",
        target=0.5,
        budget_runs=80.0,
        num_fantasies=4,
        raw_samples=16,
        num_restarts=1,
    )
    assert res.spent_equivalent_runs <= 80.0 + 1e-9
    assert len(res.iterations) >= 2  # at least one qMFKG proposal was evaluated
    assert "KnowledgeGradient" in res.settings["acquisition"]


def test_acquisition_is_a_parameter() -> None:
    """A user acquisition (any callable of a ProposalContext) proposes the batches."""
    seen = []

    def centre(ctx):  # type: ignore[no-untyped-def]
        seen.append((ctx.q, ctx.fidelities_s, ctx.space.dim))
        return [(np.full(ctx.space.dim, 0.5), 1.0)]

    res = optimise_design(
        SPACE_2D,
        settings=DesignBOSettings(method="single_fidelity", budget_runs=100.0, confirm_n=0),
        high=HIGH,
        acquisition=centre,
    )
    assert seen[0] == (2, (1.0,), 2)
    assert res.points[-1].iteration == 1
    assert res.points[-1].design.speed_scale == pytest.approx(1.0)
    assert res.settings["acquisition"] == "centre"


@dataclass(frozen=True)
class _Timed(RunSimulator):
    """A bump simulator whose runs report the given wall and CPU time (None: no CPU time, as
    in records stored before it was kept)."""

    inner: DesignBumpSimulator
    wall_s: float
    cpu_s: float | None

    @property
    def simulator_id(self) -> str:
        return f"timed({self.inner.simulator_id}, {self.wall_s}, {self.cpu_s})"

    def simulate_run(self, run: RunSpec) -> CaptureOutcome:
        cpu = math.nan if self.cpu_s is None else self.cpu_s
        return replace(self.inner.simulate_run(run), wall_time_s=self.wall_s, cpu_time_s=cpu)


def test_measured_cost_is_cpu_time_falling_back_to_wall_time() -> None:
    """The cost per run is the runs' CPU time, which load and batch threads do not distort
    (here the wall times say the cheap model is the dearer); without CPU time, wall time."""
    high = Fidelity("high", preset("full"), simulator=_Timed(HIGH_SIM, 2.0, 8.0))
    low = Fidelity("low", preset("full"), simulator=_Timed(LOW_SIM, 3.0, None))
    settings = DesignBOSettings(budget_runs=40.0, runs_per_point=5, confirm_n=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = optimise_design(SPACE_2D, settings=settings, high=high, low=low)
    assert res.cost_per_run_s == {"high": 8.0, "low": 3.0}
    assert res.cost_basis == {"high": "cpu time", "low": "wall time"}
    spent = res.runs["high"] + res.runs["low"] * 3.0 / 8.0
    assert res.spent_equivalent_runs == pytest.approx(spent)
    given = replace(low, cost_per_run_s=1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = optimise_design(SPACE_2D, settings=settings, high=high, low=given)
    assert res.cost_basis == {"high": "cpu time", "low": "given"}
    assert res.cost_per_run_s["low"] == 1.0


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"budget_runs": 2_000_000}, r"budget_runs = 2000000: expected a finite number in \(0, "),
        ({"target": 1.0}, r"target = 1.0: expected a finite number in \(0, 1\)"),
        ({"runs_per_point": 0}, r"runs_per_point = 0: expected an integer in \[1, 1000000\]"),
        ({"problem": "cheap"}, r"problem = 'cheap': expected one of 'max_reliability', 'rbdo'"),
    ],
)
def test_bad_settings_name_field_value_and_range(change: dict, message: str) -> None:
    from capture.validation import InputError

    with pytest.raises(InputError, match=message):
        DesignBOSettings(**change).checked(2)
    with pytest.raises(InputError, match=message):
        optimise_design(SPACE_2D, settings=DesignBOSettings(**change), high=HIGH, low=LOW)
