"""``tethernet baseline``: the fixed-close-time baseline study (issue 4).

Optimises the close time for one scenario by reliability-based Bayesian optimisation
(:func:`surrogates.optimise_close_time`), confirms it on fresh runs, runs the ground-truth grid
(:func:`surrogates.grid_search`, same common random numbers, shared flight reused), evaluates
the optimised time over the whole DoE (seed Table 4), fits the scenario-aware baseline
(:func:`surrogates.fit_scenario_aware`: BO on a Latin hypercube of DoE scenarios, then a GP map
from the launch-time scenario estimate to the close time), evaluates the single fixed time and
the scenario-aware rule over the DoE on the same common-random-number runs (each run flown once
for both, :func:`reliability.rule_flights.estimate_rules`) with the paired test, and writes a
report directory:

- ``history.json``: every evaluated close time (k, n, p-hat, mean CQI) and the incumbent per
  iteration;
- ``grid.json``: the grid estimates;
- ``summary.json``: best close time (and ``best_on_bound``: whether it lies on a search
  bound, so the true optimum may lie outside), confirmation P[success] with 95% intervals and
  mean CQI next to the seed's 96% / 1.010, grid optimum and whether it lies in the
  confirmation interval, runs used by BO versus the grid, the DoE-wide estimate, the
  ``scenario_aware`` section (training optima, leave-one-out error, fixed vs scenario-aware
  over the DoE with P[success] + 95% intervals, mean CQI and the exact McNemar test), settings,
  wall times;
- ``gp.png``: GP mean and 95% interval of P[success] versus close time with the evaluated
  points, the grid and the incumbent per iteration;
- ``scenario_aware.json``: the fitted scenario-aware rule
  (:meth:`surrogates.ScenarioAwareCloseTime.load` reads it back, predictions bit for bit);
- ``scenario_aware.png``: leave-one-out predicted versus optimised close time of the training
  scenarios, and the optimised close times versus distance with the rule's prediction.

``--quick`` replaces the settings with the ``[quick]`` section (a 9x9 net, few runs): every
output then says ``"reduced": true`` and the plot title says REDUCED.

The console command is :mod:`studies.cli.baseline`; this module is library code.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from capture.config import PRESETS, is_reduced_preset
from capture.settings import (
    check_settings,
    load_settings_file,
    section_values,
    setting,
    setting_label,
)
from capture.validation import MAX_RUNS, InputError
from studies.baseline_plots import plot_gp, plot_scenario_aware
from studies.fields import runs_setting, seed_setting
from studies.outputs import check_output_dir, dumps, progress_printer, write_text
from studies.runner import HasRunner, claimed_runner, runner_setting
from studies.seed_reference import SEED_FIXED_MEAN_CQI, SEED_FIXED_P_SUCCESS

if TYPE_CHECKING:
    from reliability.context import MonteCarlo
    from reliability.estimate import SuccessEstimate
    from reliability.runners import Simulator
    from reliability.store import ResultStore
    from studies.outputs import JSONObject
    from surrogates.grid import GridResult
    from surrogates.optimise import BOSettings, OptimisationResult
    from surrogates.scenario_aware import LeaveOneOutError, ScenarioAwareFit

__all__ = ["BaselineSettings", "load_settings", "run_baseline"]

#: The seed paper's fixed-close-time result (seed §IV; defined in :mod:`studies.seed_reference`).
SEED_P_SUCCESS = SEED_FIXED_P_SUCCESS
SEED_MEAN_CQI = SEED_FIXED_MEAN_CQI

_DEFAULT_CONFIG = Path(__file__).with_name("baseline.toml")


@dataclass(frozen=True)
class BaselineSettings(HasRunner):
    """Settings of the baseline study (see ``studies/baseline.toml`` for each key's meaning);
    each field declares its ``[section] key``, unit and range (:func:`capture.settings.setting`)."""

    preset: str = setting("full", toml="model.preset", choices=PRESETS, doc="capture preset")
    model_config: str | None = setting(
        None, toml="model.config", kind="path", doc="capture TOML over the preset"
    )
    distance_m: float = setting(
        30.0,
        toml="scenario.distance_m",
        doc="target distance of the one scenario optimised for (seed Table 4)",
        unit="m",
        minimum=0.0,
        exclusive_minimum=True,
    )
    orientation_rad: tuple[float, float, float] = setting(
        (0.0, 0.0, 0.0),
        toml="scenario.orientation_rad",
        doc="target orientation (roll, pitch, yaw)",
        kind="numbers",
        size=3,
        unit="rad",
    )
    angular_velocity_rad_s: tuple[float, float, float] = setting(
        (0.0, 0.0, 0.0),
        toml="scenario.angular_velocity_rad_s",
        doc="target angular velocity",
        kind="numbers",
        size=3,
        unit="rad/s",
    )
    bounds_s: tuple[float, float] = setting(
        (10.0, 25.0),
        toml="optimiser.bounds_s",
        kind="numbers",
        size=2,
        unit="s",
        doc="close-time search bounds, 0 <= lo < hi <= 60",
    )
    budget_runs: int = runs_setting(
        400, "optimiser.budget_runs", "Monte Carlo runs for the search (confirmation excluded)"
    )
    runs_per_point: int = runs_setting(
        40, "optimiser.runs_per_point", "runs per evaluated close time (common random numbers)"
    )
    batch_size: int = setting(
        2,
        toml="optimiser.batch_size",
        doc="candidates per BO iteration (qLogNEI q)",
        minimum=1,
        maximum=64,
    )
    seed: int = seed_setting(0, "optimiser.seed", "study seed of the search and the grid")
    tolerance: float = setting(
        0.01,
        toml="optimiser.tolerance",
        doc="stop when no close time can beat the incumbent by more",
        minimum=0.0,
        maximum=1.0,
        exclusive_minimum=True,
    )
    confirm_n: int = runs_setting(
        100,
        "optimiser.confirm_n",
        "fresh confirmation runs at the best close time (seed + 1)",
        minimum=0,
    )
    rng_seed: int = seed_setting(
        0, "optimiser.rng_seed", "seeds the BO's designs and acquisition optimiser"
    )
    grid_step_s: float = setting(
        1.0,
        toml="grid.step_s",
        doc="ground-truth grid spacing over the bounds (same runs)",
        unit="s",
        minimum=0.0,
        exclusive_minimum=True,
    )
    grid_n: int = runs_setting(100, "grid.n", "runs per grid close time")
    doe_n: int = runs_setting(
        100, "doe.n", "runs of the optimised close time over the DoE (seed Table 4)"
    )
    backend: str = runner_setting("backend")
    workers: int = runner_setting("workers")
    scheduler: str | None = runner_setting("scheduler")
    scheduler_timeout_s: float = runner_setting("scheduler_timeout_s")
    sa_enabled: bool = setting(
        True, toml="scenario_aware.enabled", doc="fit and compare the scenario-aware close time"
    )
    sa_n_scenarios: int = setting(
        12,
        toml="scenario_aware.n_scenarios",
        doc="training scenarios (a Latin hypercube of the DoE)",
        minimum=3,
        maximum=10_000,
    )
    sa_budget_runs: int = runs_setting(
        160, "scenario_aware.budget_runs", "BO runs per training scenario"
    )
    sa_runs_per_point: int = runs_setting(
        20, "scenario_aware.runs_per_point", "runs per close time in each training scenario's BO"
    )
    sa_n_initial: int = setting(
        4,
        toml="scenario_aware.n_initial",
        doc="BO initial design per training scenario",
        minimum=1,
        maximum=10_000,
    )
    sa_seed: int = seed_setting(
        2, "scenario_aware.seed", "training runs' study seed (disjoint from the [doe] runs)"
    )
    sa_design_seed: int = seed_setting(
        0, "scenario_aware.design_seed", "seed of the Latin hypercube of scenarios"
    )
    reduced: bool = False
    #: the file's ``[quick]`` values by field name, kept for :func:`capture.settings.apply_quick`
    quick: dict[str, object] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        _validate(self)
        # A reduced net is a reduced model whatever the budgets: say so in every output.
        if is_reduced_preset(self.preset):
            object.__setattr__(self, "reduced", True)

    def to_dict(self) -> JSONObject:
        """The settings, JSON-able (``quick`` left out)."""
        out: JSONObject = asdict(self)
        out.pop("quick")
        return out


def _name(field_name: str) -> str:
    return setting_label(BaselineSettings, field_name)


def _validate(s: BaselineSettings) -> None:
    """Every field checked, each message naming its ``[section] key`` (before any work)."""
    check_settings(s)
    t_lo, t_hi = (float(t) for t in s.bounds_s)
    if not 0.0 <= t_lo < t_hi <= 60.0:
        raise InputError(f"{_name('bounds_s')} = {list(s.bounds_s)}: expected 0 <= lo < hi <= 60 s")
    step = float(s.grid_step_s)
    grid_runs = (int((t_hi - t_lo) / step + 1e-9) + 1) * s.grid_n
    if grid_runs > MAX_RUNS:
        raise InputError(
            f"[grid] step_s = {step:g} with n = {s.grid_n} asks for {grid_runs:,} runs, more "
            f"than MAX_RUNS = {MAX_RUNS:,}"
        )
    # The optimisers' budget rule: budget >= initial design x runs per point (the main
    # optimiser's initial design is max(4, 2 * batch_size) close times).
    checks = [("budget_runs", s.budget_runs, max(4, 2 * s.batch_size), s.runs_per_point)]
    if s.sa_enabled:
        checks.append(("sa_budget_runs", s.sa_budget_runs, s.sa_n_initial, s.sa_runs_per_point))
    for name, budget, n_init, per in checks:
        if budget < n_init * per:
            raise InputError(
                f"{_name(name)} = {budget} is smaller than the initial design "
                f"{n_init} x {per} runs = {n_init * per}"
            )
    s.runner  # noqa: B018  (validates the [runner] fields)


def load_settings(path: Path | None = None, *, quick: bool = False) -> BaselineSettings:
    """Read a baseline TOML file (default ``studies/baseline.toml``) with the one settings
    loader (:func:`capture.settings.load_settings_file`); ``quick`` applies its ``[quick]``
    section and marks the settings reduced.

    :raises InputError: on an unreadable file, malformed TOML, an unknown section/key, a bad
        value (naming its section and key), or ``quick`` on a file without ``[quick]``.
    """
    return load_settings_file(
        BaselineSettings, _DEFAULT_CONFIG if path is None else path, quick=quick
    )


def _bound_tolerance_s(bounds_s: tuple[float, float], resolution_s: float = 0.01) -> float:
    """How close to a bound counts as on it (s): 1% of the search range, at least the BO's
    close-time resolution (the acquisition optimiser stops a step or two short of a bound)."""
    return max(resolution_s, 0.01 * (bounds_s[1] - bounds_s[0]))


def _on_bound(t_s: float, bounds_s: tuple[float, float], resolution_s: float = 0.01) -> bool:
    """Whether close time ``t_s`` lies on a search bound (within :func:`_bound_tolerance_s`)."""
    tol = _bound_tolerance_s(bounds_s, resolution_s)
    return bool(min(abs(t_s - bounds_s[0]), abs(t_s - bounds_s[1])) <= tol + 1e-9)


def _headline(est: SuccessEstimate) -> JSONObject:
    """P[success] with 95% intervals, mean CQI with its bootstrap interval, mean close time."""
    close = [r["close_time_s"] for r in est.records if r["close_time_s"] is not None]
    return {
        "rule_id": est.rule_id,
        "n": est.n,
        "k": est.k,
        "p_success": est.p_hat,
        "ci_exact": list(est.ci_exact),
        "ci_wilson": list(est.ci_wilson),
        "p_cqi_only": est.p_cqi_only,
        "mean_cqi": est.cqi["mean"].to_dict(),
        "mean_close_time_s": float(sum(close) / len(close)) if close else None,
        "n_never_closed": est.n - len(close),
        "n_diverged": est.n_diverged,
    }


@dataclass(frozen=True)
class _Context:
    """Where the baseline's runs go and how it reports (shared by its phases)."""

    settings: BaselineSettings
    mc: MonteCarlo  # config, runner, store and simulator of every phase
    say: Callable[[str], None]
    label: str
    wall: dict[str, float]
    out_dir: Path


def _bo_settings(settings: BaselineSettings, *, scenario_aware: bool = False) -> BOSettings:
    """The :class:`surrogates.BOSettings` of the baseline's search: the ``[optimiser]`` keys,
    which are BOSettings fields, on ``BOSettings()``; or (``scenario_aware``) of each
    scenario-aware training scenario's: the ``[scenario_aware]`` keys that are BOSettings
    fields with the ``[optimiser]`` search bounds, batch size, tolerance and generator seed, on
    ``SCENARIO_AWARE_BO`` (no confirmation)."""
    from surrogates.optimise import BOSettings
    from surrogates.scenario_aware import SCENARIO_AWARE_BO

    search = section_values(settings, "optimiser")
    search["bounds_s"] = tuple(search["bounds_s"])
    if not scenario_aware:
        return BOSettings().replace(**search)
    training = section_values(settings, "scenario_aware")
    own = {k: training[k] for k in ("budget_runs", "runs_per_point", "seed", "n_initial")}
    shared = {k: search[k] for k in ("bounds_s", "batch_size", "tolerance", "rng_seed")}
    return SCENARIO_AWARE_BO.replace(**shared, **own)


def run_baseline(
    settings: BaselineSettings,
    out_dir: Path,
    *,
    simulator: Simulator | None = None,
    store: ResultStore | str | Path | None = None,
    verbose: bool = True,
    force: bool = False,
) -> JSONObject:
    """Run the study and write the report to ``out_dir``; returns the summary dict.

    :param simulator: stand-in simulator (tests: a synthetic closing model); default physics.
    :param store: result store (or path); default ``out_dir / "runs.sqlite"`` (resumable).
    :param verbose: print progress lines.
    :param force: write into ``out_dir`` even when it is a non-empty folder that is not a
        previous ``tethernet baseline`` output.
    :raises InputError: on an output folder that is not a previous baseline output.
    """
    import numpy as np

    from capture.config import CaptureConfig, preset
    from capture.scenario import DoESampler, Scenario
    from reliability import MonteCarlo
    from reliability.rule_flights import estimate_rules
    from surrogates.grid import grid_search
    from surrogates.optimise import optimise_close_time

    say = progress_printer(verbose)

    # checked now, claimed (--force's removals) only once the inputs and the runner are good
    out = check_output_dir(Path(out_dir), "tethernet baseline", force=force)
    base = preset(settings.preset)
    config = (
        base
        if settings.model_config is None
        else CaptureConfig.from_toml(settings.model_config, base)
    )
    scenario = Scenario(
        distance_m=settings.distance_m,
        orientation_rad=settings.orientation_rad,
        angular_velocity_rad_s=settings.angular_velocity_rad_s,
    )
    db = store if store is not None else out_dir / "runs.sqlite"
    lo, hi = settings.bounds_s
    if not (math.isfinite(settings.grid_step_s) and settings.grid_step_s > 0):
        raise ValueError(f"grid step_s = {settings.grid_step_s!r} must be > 0 s")
    grid_times = [float(t) for t in np.arange(lo, hi + 1e-9, settings.grid_step_s)]
    wall: dict[str, float] = {}
    label = "REDUCED (--quick or small net) " if settings.reduced else ""
    with claimed_runner(out, settings.runner) as runner:
        mc = MonteCarlo(config=config, runner=runner, store=db, simulator=simulator)
        say(f"{label}baseline: optimising the close time over [{lo:g}, {hi:g}] s")
        t0 = time.perf_counter()
        bo = _bo_settings(settings)
        result = optimise_close_time(
            scenario,
            bo,
            mc=mc.replace(study="baseline"),
            on_iteration=lambda it: say(
                f"  iteration {it.iteration}: incumbent {it.incumbent_close_time_s:.2f} s, "
                f"P = {it.incumbent_mean:.3f}, max gain {it.max_gain:.3f}, "
                f"{it.runs_used} runs"
            ),
        )
        wall["optimise_s"] = time.perf_counter() - t0
        say(f"  best close time {result.best_close_time_s:.2f} s ({result.stop_reason})")
        t0 = time.perf_counter()
        grid = grid_search(
            scenario, grid_times, settings.grid_n, settings.seed, mc=mc.replace(study="baseline")
        )
        wall["grid_s"] = time.perf_counter() - t0
        say(f"  grid optimum {grid.best_close_time_s:.2f} s, p-hat {grid.best.p_hat:.3f}")
        ctx = _Context(settings, mc, say, label, wall, out_dir)
        fitted = _fit_scenario_aware(ctx) if settings.sa_enabled else None
        # the optimised time and the scenario-aware rule over the same DoE runs, each run flown
        # once for both (reliability.rule_flights: outcomes bit-identical to one at a time)
        t0 = time.perf_counter()
        doe, *sa_doe = estimate_rules(
            [result.best_close_time_s, *([] if fitted is None else [fitted[0].rule])],
            DoESampler(),
            settings.doe_n,
            settings.seed,
            mc=mc.replace(study="baseline:doe"),
        )
        wall["doe_s"] = time.perf_counter() - t0
        sa = None if fitted is None else _scenario_aware(ctx, fitted, doe, sa_doe[0], result)
    conf = result.confirmation
    summary = _summary(settings, result, grid, doe, sa, wall)
    best_on_bound = bool(summary["best_on_bound"])
    write_text(
        out_dir / "history.json",
        dumps(
            {
                "reduced": settings.reduced,
                "points": [p.to_dict() for p in result.points],
                "iterations": [it.to_dict() for it in result.iterations],
            },
            indent=2,
        )
        + "\n",
    )
    write_text(
        out_dir / "grid.json",
        dumps({"reduced": settings.reduced, **grid.to_dict()}, indent=2) + "\n",
    )
    write_text(out_dir / "summary.json", dumps(summary, indent=2) + "\n")
    plot_gp(result, grid, settings, out_dir / "gp.png")
    if conf is not None:
        say(
            f"{label}confirmation at {result.best_close_time_s:.2f} s: P[success] = "
            f"{conf.p_hat:.3f} [{conf.ci_exact[0]:.3f}, {conf.ci_exact[1]:.3f}] (n = {conf.n}), "
            f"mean CQI {conf.cqi['mean'].value:.3f}; seed: {SEED_P_SUCCESS:.2f} / "
            f"{SEED_MEAN_CQI:.3f}"
        )
    if best_on_bound:
        say(f"{label}NOTE: {summary['bound_note']}")
    say(f"{label}report written to {out_dir}")
    return summary


def _fit_scenario_aware(ctx: _Context) -> tuple[ScenarioAwareFit, LeaveOneOutError]:
    """Fit the scenario-aware rule (BO on a Latin hypercube of DoE scenarios, then the GP map),
    save it as ``scenario_aware.json``; the fit and its leave-one-out error."""
    from surrogates.scenario_aware import fit_scenario_aware

    settings, mc, say, label = ctx.settings, ctx.mc, ctx.say, ctx.label
    lo, hi = settings.bounds_s
    say(
        f"{label}scenario-aware baseline: BO for {settings.sa_n_scenarios} DoE scenarios "
        f"(Latin hypercube), {settings.sa_budget_runs} runs each, seed {settings.sa_seed}"
    )
    t0 = time.perf_counter()
    bo = _bo_settings(settings, scenario_aware=True)
    fit = fit_scenario_aware(
        settings.sa_n_scenarios,
        bo,
        mc=mc.replace(study="baseline:scenario-aware"),
        design_seed=settings.sa_design_seed,
        on_scenario=lambda i, sc, r: say(
            f"  scenario {i}: distance {sc.distance_m:.2f} m, tilt "
            f"{sc.orientation_rad[0]:.2f} rad, spin "
            f"({sc.angular_velocity_rad_s[1]:+.3f}, {sc.angular_velocity_rad_s[2]:+.3f}) "
            f"rad/s -> best {r.best_close_time_s:.2f} s"
            + (" (on a bound)" if _on_bound(r.best_close_time_s, (lo, hi)) else "")
        ),
    )
    ctx.wall["scenario_aware_fit_s"] = time.perf_counter() - t0
    fit.rule.provenance = {
        "training": fit.settings,
        "model_preset": settings.preset,
        "reduced": settings.reduced,
    }
    rule = fit.rule
    rule.save(ctx.out_dir / "scenario_aware.json")
    loo = rule.cross_validated_error()
    say(
        f"  {rule.rule_id}: leave-one-out RMSE {loo.rmse_s:.2f} s, MAE {loo.mae_s:.2f} s "
        f"(predict-the-mean RMSE {loo.mean_predictor_rmse_s:.2f} s)"
    )
    return fit, loo


def _scenario_aware(
    ctx: _Context,
    fitted: tuple[ScenarioAwareFit, LeaveOneOutError],
    doe: SuccessEstimate,
    sa_doe: SuccessEstimate,
    result: OptimisationResult,
) -> JSONObject:
    """The scenario-aware rule (``fitted``: :func:`_fit_scenario_aware`'s) against the fixed
    time over the DoE on the same runs (``doe`` and ``sa_doe``); the ``scenario_aware``
    section of ``summary.json`` (and ``scenario_aware.png``)."""
    from reliability import compare

    settings, say, label, out_dir = ctx.settings, ctx.say, ctx.label, ctx.out_dir
    fit, loo = fitted
    rule = fit.rule
    comp = compare(sa_doe, doe, seed=settings.seed)
    on_bound = fit.on_bound()
    sa: JSONObject = {
        "reduced": settings.reduced,
        "note": (
            "REDUCED settings (--quick): few training scenarios with tiny BO budgets; "
            "the map and its LOO error are indicative only"
            if settings.reduced
            else "full settings"
        )
        + "; trained on true scenarios, applied to the launch-time (t = 0) estimate with "
        "seed Table 5 noise",
        "rule_id": rule.rule_id,
        "file": "scenario_aware.json",
        "plot": "scenario_aware.png",
        "regressor": "sklearn GaussianProcessRegressor, ConstantKernel*RBF(ARD)+"
        "WhiteKernel, standardised features, normalize_y",
        "features": list(rule.feature_labels),
        "kernel": rule.kernel_params_,
        "training": fit.to_dict(),
        "n_training_optima_on_bound": int(sum(on_bound)),
        "loo_cross_validation": loo.to_dict(),
        "doe_comparison": {
            "n": settings.doe_n,
            "seed": settings.seed,
            "study": "baseline:doe",
            "paired": "same sample indices, scenarios and noise draws (common random numbers)",
            "fixed": _headline(doe),
            "scenario_aware": _headline(sa_doe),
            "paired_test": {
                "a": "scenario_aware",
                "b": "fixed",
                **comp.to_dict(),
            },
        },
        "runs": {"training": fit.runs_used, "doe": sa_doe.n},
    }
    plot_scenario_aware(fit, loo, settings, out_dir / "scenario_aware.png")
    say(
        f"{label}over the DoE (n = {settings.doe_n}, same runs): fixed "
        f"{result.best_close_time_s:.2f} s P = {doe.p_hat:.3f} "
        f"[{doe.ci_exact[0]:.3f}, {doe.ci_exact[1]:.3f}], scenario-aware P = "
        f"{sa_doe.p_hat:.3f} [{sa_doe.ci_exact[0]:.3f}, {sa_doe.ci_exact[1]:.3f}]; "
        f"McNemar p = {comp.mcnemar_pvalue:.3g}"
    )
    return sa


def _summary(
    settings: BaselineSettings,
    result: OptimisationResult,
    grid: GridResult,
    doe: SuccessEstimate,
    sa: JSONObject | None,
    wall: dict[str, float],
) -> JSONObject:
    """The content of ``summary.json``."""
    lo, hi = settings.bounds_s
    conf = result.confirmation
    resolution = float(result.settings["resolution_s"])
    best_on_bound = _on_bound(result.best_close_time_s, (lo, hi), resolution)
    grid_in_ci = bool(conf.ci_exact[0] <= grid.best.p_hat <= conf.ci_exact[1]) if conf else None
    return {
        "reduced": settings.reduced,
        "note": (
            "REDUCED settings (--quick or the small 9x9 net): not comparable with the seed"
            if settings.reduced
            else "full settings"
        ),
        "best_close_time_s": result.best_close_time_s,
        "best_on_bound": best_on_bound,
        "best_on_bound_tolerance_s": _bound_tolerance_s((lo, hi), resolution),
        "bounds_s": [lo, hi],
        "bound_note": (
            f"the best close time lies on a search bound of [{lo:g}, {hi:g}] s: the true "
            "optimum may lie outside; widen bounds_s"
            if best_on_bound
            else ""
        ),
        "stop_reason": result.stop_reason,
        "posterior_at_best": dict(
            zip(("mean", "lower", "upper"), result.best_posterior, strict=True)
        ),
        "confirmation": conf.to_dict(include_records=False) if conf else None,
        "seed_reference": {"p_success": SEED_P_SUCCESS, "mean_cqi": SEED_MEAN_CQI},
        "grid": {
            "best_close_time_s": grid.best_close_time_s,
            "best_p_hat": grid.best.p_hat,
            "best_ci_exact": list(grid.best.ci_exact),
            "grid_optimum_in_confirmation_ci": grid_in_ci,
            "runs": grid.runs,
            "branching": grid.branching,
        },
        "runs": {
            "bo": result.runs_used,
            "grid": grid.runs,
            "bo_over_grid": result.runs_used / grid.runs,
        },
        "doe": doe.to_dict(include_records=False),
        "scenario_aware": sa,
        "wall_time_s": wall,
        "settings": settings.to_dict(),
        "optimiser_settings": result.settings,
    }
