"""Global sensitivity of the CQI and of success to the uncertainty sources and the scenario.

Factors (:class:`Factor`) are

- scenario variables of seed Table 4, named as in
  :data:`capture.scenario.SCENARIO_VECTOR_LABELS` (``"distance_m"``, ``"orientation_rad[0]"``,
  ``"angular_velocity_rad_s[1]"``, ``"angular_velocity_rad_s[2]"``), with their Table 4 ranges;
- noise margins of seed Table 5 as dimensionless *scale factors* on a margin group
  (``"noise.target_position"`` = 1.5 runs with 1.5x the seed's target-position margin), by
  default 0-2x: see :data:`NOISE_GROUPS`.

SALib draws the design (Sobol/Saltelli via ``SALib.sample.sobol``, or Morris trajectories as a
cheap screen), every row becomes a :class:`~capture.runspec.RunSpec` (its scenario and its own
uncertainty model) run through the same runners as :func:`reliability.estimate.estimate`, and
SALib analyses the outputs: first- and total-order Sobol indices with bootstrap confidence
intervals, or Morris mu* and sigma.

Noise realisations are common within a SALib block: all rows built from base sample ``j``
(Sobol: A_j, the AB_ij and B_j; Morris: trajectory j) use sample index ``j``, so the same
standard-normal draws are scaled by each row's margins and a row differs from its partners only
in the factors.  The rest of the run-to-run noise is variance no factor explains.

Example::

    settings = SensitivitySettings(method="sobol", n_base=64, max_runs=2000)
    res = sensitivity(16.0, settings=settings, mc=MonteCarlo(runner=make_runner("loky", 2)))
    print(res)
    res.plot("cqi")
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from capture.config import CaptureConfig
from capture.runspec import RunSpec
from capture.scenario import DOE_BOUNDS, SCENARIO_VECTOR_LABELS, DoEBounds, Scenario
from capture.sim import ClosingRule
from capture.uncertainty import UncertaintyModel
from capture.validation import MAX_RUNS, InputError, check_int
from reliability._progress import progress_bar
from reliability.context import MonteCarlo, monte_carlo_or_default, settings_or_default
from reliability.estimate import _check_rule, rule_id_for

__all__ = [
    "NOISE_GROUPS",
    "OUTPUTS",
    "Factor",
    "SensitivityResult",
    "SensitivitySettings",
    "default_factors",
    "plan_runs",
    "scaled_uncertainty",
    "sensitivity",
]

#: Noise factor name (after ``"noise."``) -> the :class:`UncertaintyModel` margin it scales.
NOISE_GROUPS: dict[str, str] = {
    "target_orientation": "target_orientation_margin_rad",
    "target_angular_velocity": "target_angular_velocity_margin_rad_s",
    "corner_position": "corner_position_margin_m",
    "target_position": "target_position_margin_m",
    "launch_velocity": "launch_velocity_margin_m_s",
    "close_delay": "close_delay_margin_s",
}

#: Outputs analysed: the CQI and success (diverged runs excluded, see :func:`sensitivity`).
OUTPUTS: tuple[str, ...] = ("cqi", "success")

Method = Literal["sobol", "morris"]


@dataclass(frozen=True)
class Factor:
    """One input of a sensitivity study and its range.

    :param name: a scenario label (``"distance_m"``, ``"orientation_rad[0]"``, ...) or
        ``"noise.<group>"`` with a group of :data:`NOISE_GROUPS`.
    :param low: lower bound (m, rad, rad/s, or a dimensionless margin scale >= 0).
    :param high: upper bound (> low).
    """

    name: str
    low: float
    high: float

    def __post_init__(self) -> None:
        if not self.is_noise and self.name not in SCENARIO_VECTOR_LABELS:
            allowed = [*SCENARIO_VECTOR_LABELS, *(f"noise.{g}" for g in NOISE_GROUPS)]
            raise ValueError(f"Factor name {self.name!r} is unknown; allowed names: {allowed}")
        if self.is_noise and self.name[len("noise.") :] not in NOISE_GROUPS:
            raise ValueError(
                f"Factor name {self.name!r}: unknown noise group; allowed: "
                + ", ".join(f"noise.{g}" for g in NOISE_GROUPS)
            )
        lo, hi = float(self.low), float(self.high)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(
                f"Factor {self.name}: bounds ({self.low!r}, {self.high!r}) must be finite "
                "with low < high"
            )
        if self.is_noise and lo < 0.0:
            raise ValueError(f"Factor {self.name}: a margin scale must be >= 0, got low = {lo}")
        object.__setattr__(self, "low", lo)
        object.__setattr__(self, "high", hi)

    @property
    def is_noise(self) -> bool:
        """True for a noise-margin scale factor."""
        return self.name.startswith("noise.")


def default_factors(
    bounds: DoEBounds = DOE_BOUNDS, noise_scale: tuple[float, float] = (0.0, 2.0)
) -> tuple[Factor, ...]:
    """The free scenario variables of ``bounds`` (seed Table 4: 4) and the 6 noise groups."""
    lower, upper = bounds.lower_vector(), bounds.upper_vector()
    out = [
        Factor(label, float(lower[i]), float(upper[i]))
        for i, label in enumerate(SCENARIO_VECTOR_LABELS)
        if lower[i] < upper[i]
    ]
    out += [Factor(f"noise.{g}", noise_scale[0], noise_scale[1]) for g in NOISE_GROUPS]
    return tuple(out)


def scaled_uncertainty(base: UncertaintyModel, scales: dict[str, float]) -> UncertaintyModel:
    """``base`` with each named margin group (keys of :data:`NOISE_GROUPS`) scaled."""
    changes: dict[str, Any] = {}
    for group, factor in scales.items():
        name = NOISE_GROUPS[group]
        value = getattr(base, name)
        if isinstance(value, tuple):
            changes[name] = tuple(factor * x for x in value)
        else:
            changes[name] = factor * value
    return dataclasses.replace(base, **changes)


def plan_runs(method: str, n_base: int, n_factors: int, calc_second_order: bool = False) -> int:
    """Runs a design needs: Sobol N(D+2) (N(2D+2) with second order), Morris N(D+1)."""
    if method == "sobol":
        return n_base * ((2 * n_factors + 2) if calc_second_order else (n_factors + 2))
    return n_base * (n_factors + 1)


@dataclass(frozen=True)
class SensitivitySettings:
    """The design and analysis of one sensitivity study (:func:`sensitivity`).

    :param method: ``"sobol"`` (Saltelli design, first/total order) or ``"morris"`` (screen).
    :param n_base: Sobol base samples N (a power of two) or Morris trajectories (>= 2).
    :param max_runs: refuse a design needing more runs than this (Sobol N(D+2), N(2D+2) with
        second order; Morris N(D+1)).
    :param seed: study seed: design scrambling, noise draws, bootstrap.
    :param calc_second_order: also second-order Sobol indices (doubles the runs).
    :param num_levels: Morris grid levels (even, >= 2).
    :param n_resamples: bootstrap resamples for the confidence intervals.
    :param confidence_level: of the intervals.
    :param diverged_cqi: None (default): every Saltelli block / Morris trajectory holding a
        diverged run is left out of the indices (they are counted in ``n_diverged`` and
        ``n_excluded``, with a warning); a number: diverged runs are kept with this CQI and
        success 0.
    :param batch_size: runs per runner call.

    Values are checked by :func:`sensitivity` (some depend on the factors).
    """

    method: Method = "sobol"
    n_base: int = 64
    max_runs: int = 5000
    seed: int = 0
    calc_second_order: bool = False
    num_levels: int = 4
    n_resamples: int = 100
    confidence_level: float = 0.95
    diverged_cqi: float | None = None
    batch_size: int = 64


@dataclass(frozen=True, eq=False)
class SensitivityResult:
    """Sensitivity indices of each output to each factor.

    :ivar method: ``"sobol"`` or ``"morris"``.
    :ivar rule_id: closing rule.
    :ivar factors: the factors, in design-column order.
    :ivar n_base: Sobol base samples N or Morris trajectories.
    :ivar n_runs: runs made.
    :ivar indices: output (``"cqi"``, ``"success"``) -> index name -> (D,) values.  Sobol:
        ``S1``, ``S1_conf``, ``ST``, ``ST_conf`` (confidence half-widths; ``S2`` too with second
        order); Morris: ``mu``, ``mu_star``, ``mu_star_conf``, ``sigma``.
    :ivar X: (n_runs, D) design.
    :ivar Y: output -> (n_runs,) values.
    :ivar n_diverged: runs that diverged.
    :ivar n_excluded: runs left out of the indices: every run of a Saltelli block / Morris
        trajectory with a diverged run (the design needs whole blocks); 0 when
        ``diverged_cqi`` substituted their CQI instead.
    :ivar confidence_level: of the confidence intervals.
    :ivar seed: study seed.
    """

    method: str
    rule_id: str
    factors: tuple[Factor, ...]
    n_base: int
    n_runs: int
    indices: dict[str, dict[str, NDArray[np.float64]]]
    X: NDArray[np.float64] = field(repr=False)
    Y: dict[str, NDArray[np.float64]] = field(repr=False)
    n_diverged: int = 0
    confidence_level: float = 0.95
    n_excluded: int = 0
    seed: int = 0

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.factors)

    def to_dict(self, include_samples: bool = False) -> dict[str, Any]:
        """Plain, JSON-serialisable dict (design and outputs optional)."""
        out: dict[str, Any] = {
            "method": self.method,
            "rule_id": self.rule_id,
            "factors": [dataclasses.asdict(f) for f in self.factors],
            "n_base": self.n_base,
            "n_runs": self.n_runs,
            "n_diverged": self.n_diverged,
            "n_excluded": self.n_excluded,
            "confidence_level": self.confidence_level,
            "seed": self.seed,
            "indices": {
                o: {k: np.asarray(v).tolist() for k, v in idx.items()}
                for o, idx in self.indices.items()
            },
        }
        if include_samples:
            out["X"] = self.X.tolist()
            out["Y"] = {k: v.tolist() for k, v in self.Y.items()}
        return out

    def __str__(self) -> str:
        pct = f"{100 * self.confidence_level:g}%"
        w = max(len(n) for n in self.names)
        lines = [
            f"SensitivityResult  {self.method}  rule {self.rule_id}  {len(self.factors)} factors,"
            f" n_base = {self.n_base}, {self.n_runs} runs ({self.n_diverged} diverged; "
            f"{self.n_excluded} runs of their blocks left out of the indices)"
        ]
        for output, idx in self.indices.items():
            lines.append(f"  output {output}:")
            if self.method == "sobol":
                lines.append(f"    {'factor':{w}}  {'S1':>7} {'+-' + pct:>9}  {'ST':>7} {'+-':>9}")
                for i, name in enumerate(self.names):
                    lines.append(
                        f"    {name:{w}}  {idx['S1'][i]:7.3f} {idx['S1_conf'][i]:9.3f}  "
                        f"{idx['ST'][i]:7.3f} {idx['ST_conf'][i]:9.3f}"
                    )
            else:
                lines.append(
                    f"    {'factor':{w}}  {'mu*':>8} {'+-' + pct:>9}  {'mu':>8}  {'sigma':>8}"
                )
                for i, name in enumerate(self.names):
                    lines.append(
                        f"    {name:{w}}  {idx['mu_star'][i]:8.4f} {idx['mu_star_conf'][i]:9.4f}"
                        f"  {idx['mu'][i]:8.4f}  {idx['sigma'][i]:8.4f}"
                    )
        return "\n".join(lines)

    def plot(self, output: str = "cqi", ax: Any = None) -> Any:
        """Bar plot of the indices of ``output`` with their confidence intervals.

        Sobol: S1 and ST side by side per factor; Morris: mu* per factor.
        :return: the matplotlib Axes.
        """
        if output not in self.indices:
            raise ValueError(f"output = {output!r}; choose one of {list(self.indices)}")
        try:
            import matplotlib.pyplot as plt
        except ImportError as err:
            raise ImportError(
                "SensitivityResult.plot needs matplotlib: pip install 'tethernet[report]'"
            ) from err
        if ax is None:
            _, ax = plt.subplots(figsize=(max(4.0, 0.8 * len(self.factors) + 2), 3.5))
        idx = self.indices[output]
        x = np.arange(len(self.factors))
        if self.method == "sobol":
            ax.bar(x - 0.2, idx["S1"], 0.4, yerr=idx["S1_conf"], capsize=3, label="S1")
            ax.bar(x + 0.2, idx["ST"], 0.4, yerr=idx["ST_conf"], capsize=3, label="ST")
            ax.set_ylabel("Sobol index")
            ax.legend()
        else:
            ax.bar(x, idx["mu_star"], 0.6, yerr=idx["mu_star_conf"], capsize=3)
            ax.set_ylabel("Morris mu*")
        ax.set_xticks(x, self.names, rotation=30, ha="right")
        ax.set_title(f"{self.method} sensitivity of {output} ({self.rule_id})", fontsize="medium")
        return ax


def _row_task(
    row: NDArray[np.float64],
    factors: Sequence[Factor],
    base_vector: NDArray[np.float64],
    base_scenario: Scenario,
    base_uncertainty: UncertaintyModel,
    closing_rule: ClosingRule,
    seed: int,
    sample_index: int,
    config: CaptureConfig,
) -> RunSpec:
    v = base_vector.copy()
    scales: dict[str, float] = {}
    for f, value in zip(factors, row, strict=True):
        if f.is_noise:
            scales[f.name[len("noise.") :]] = float(value)
        else:
            v[SCENARIO_VECTOR_LABELS.index(f.name)] = float(value)
    scenario = Scenario.from_vector(v, allow_extrapolation=base_scenario.allow_extrapolation)
    unc = scaled_uncertainty(base_uncertainty, scales) if scales else base_uncertainty
    return RunSpec(scenario, closing_rule, seed, sample_index, config, unc)


def _check_budget(method: str, n_base: int, d: int, calc_second_order: bool, max_runs: int) -> None:
    """Refuse a design of more than ``max_runs`` runs, saying what would fit."""
    runs = plan_runs(method, n_base, d, calc_second_order)
    if runs <= max_runs:
        return
    if method == "sobol":
        per = (2 * d + 2) if calc_second_order else (d + 2)
        formula = f"{n_base} x ({'2D+2' if calc_second_order else 'D+2'} = {per})"
        fit = max_runs // per
        hint = (
            f"; the largest power of two that fits is n_base = {1 << (fit.bit_length() - 1)}"
            if fit >= 2
            else ""
        )
    else:
        per = d + 1
        formula = f"{n_base} x (D+1 = {per})"
        hint = f"; at most n_base = {max_runs // per} trajectories fit" if max_runs >= per else ""
    raise InputError(
        f"{method} with n_base = {n_base} and D = {d} factors needs {formula} = {runs} runs, "
        f"more than max_runs = {max_runs}{hint}"
    )


def _check_within_doe(facs: Sequence[Factor], base_scenario: Scenario) -> None:
    """Refuse scenario factors outside seed Table 4 unless the scenario allows extrapolation."""
    if base_scenario.allow_extrapolation:
        return
    lower, upper = DOE_BOUNDS.lower_vector(), DOE_BOUNDS.upper_vector()
    for f in facs:
        if not f.is_noise:
            i = SCENARIO_VECTOR_LABELS.index(f.name)
            if f.low < lower[i] - 1e-12 or f.high > upper[i] + 1e-12:
                raise ValueError(
                    f"Factor {f.name} range [{f.low:g}, {f.high:g}] reaches outside seed "
                    f"Table 4's [{lower[i]:g}, {upper[i]:g}]; pass a base_scenario with "
                    "allow_extrapolation=True to allow it"
                )


def _left_out(
    cqi: NDArray[np.float64],
    diverged: NDArray[np.bool_],
    block: int,
    diverged_cqi: float | None,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The CQI to analyse and which runs to keep: with ``diverged_cqi`` diverged runs keep
    that CQI; otherwise every design block (Saltelli block / Morris trajectory of ``block``
    runs) holding a diverged run is left out, with a warning (the designs need whole blocks).
    """
    keep = np.ones(len(cqi), dtype=bool)
    n_div = int(diverged.sum())
    if n_div and diverged_cqi is not None:
        return np.where(diverged, float(diverged_cqi), cqi), keep
    if n_div:
        bad_blocks = np.unique(np.flatnonzero(diverged) // block)
        for b in bad_blocks:
            keep[b * block : (b + 1) * block] = False
        warnings.warn(
            f"{n_div} of {len(cqi)} runs diverged; the {len(bad_blocks)} of "
            f"{len(cqi) // block} design blocks holding them ({int((~keep).sum())} runs) "
            "are left out of the sensitivity indices",
            stacklevel=3,
        )
    return cqi, keep


def _undefined_indices(d: int, opts: SensitivitySettings) -> dict[str, NDArray[np.float64]]:
    """NaN indices of every key :func:`_analyse` gives (fewer than 2 design blocks left)."""
    if opts.method == "sobol":
        out = {k: np.full(d, np.nan) for k in ("S1", "S1_conf", "ST", "ST_conf")}
        if opts.calc_second_order:
            out.update(S2=np.full((d, d), np.nan), S2_conf=np.full((d, d), np.nan))
        return out
    return {k: np.full(d, np.nan) for k in ("mu", "mu_star", "mu_star_conf", "sigma")}


def _analyse(
    problem: dict[str, Any],
    X: NDArray[np.float64],
    y: NDArray[np.float64],
    opts: SensitivitySettings,
) -> dict[str, NDArray[np.float64]]:
    """SALib's indices of one output ``y`` of the design ``X``."""
    from SALib.analyze import morris as morris_analyze
    from SALib.analyze import sobol as sobol_analyze

    common = {
        "num_resamples": opts.n_resamples,
        "conf_level": opts.confidence_level,
        "seed": opts.seed,
    }
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        if opts.method == "sobol":
            res = sobol_analyze.analyze(
                problem, y, calc_second_order=opts.calc_second_order, **common
            )
            keys = ["S1", "S1_conf", "ST", "ST_conf"]
            if opts.calc_second_order:
                keys += ["S2", "S2_conf"]
        else:
            res = morris_analyze.analyze(problem, X, y, num_levels=opts.num_levels, **common)
            keys = ["mu", "mu_star", "mu_star_conf", "sigma"]
    return {k: np.asarray(res[k], dtype=np.float64) for k in keys}


def sensitivity(
    closing_rule: ClosingRule,
    factors: Sequence[Factor] | None = None,
    settings: SensitivitySettings | None = None,
    *,
    mc: MonteCarlo | None = None,
    base_scenario: Scenario | None = None,
    rule_id: str | None = None,
    progress: bool = False,
) -> SensitivityResult:
    """Sobol (or Morris) sensitivity of the CQI and of success to ``factors``.

    :param closing_rule: close time in s, a callable of the observation, or None.
    :param factors: inputs and ranges (default :func:`default_factors`: the 4 free Table 4
        variables and the 6 Table 5 noise groups at 0-2x their margin).
    :param settings: the design and analysis (:class:`SensitivitySettings`: method, n_base,
        max_runs, seed, ...; default ``SensitivitySettings()``).
    :param mc: where the runs go (:class:`~reliability.context.MonteCarlo`): its config, its
        uncertainty (the base noise model the scale factors multiply; default
        ``config.uncertainty``, seed Table 5), runner (each row has its own uncertainty model,
        so :class:`BatchRunner` gains nothing from noise factors) and simulator.  Sensitivity
        runs are not stored: a store is refused.
    :param base_scenario: values of the scenario variables that are not factors (default
        nominal: 30 m, no rotation, no spin).
    :param rule_id: id of the closing rule in the result (default from the rule).
    :param progress: progress bar with ETA.
    :raises ValueError: on a bad budget (the message gives N, D, the runs needed and
        ``max_runs``), unknown or repeated factors, or bad options.
    """
    opts = settings_or_default(SensitivitySettings, settings, caller="sensitivity")
    mc = monte_carlo_or_default(mc)
    if mc.store is not None:
        raise ValueError("sensitivity does not store its runs: give a MonteCarlo without a store")
    method, n_base, max_runs, seed = opts.method, opts.n_base, opts.max_runs, opts.seed
    calc_second_order, num_levels = opts.calc_second_order, opts.num_levels
    n_resamples, confidence_level = opts.n_resamples, opts.confidence_level
    diverged_cqi, batch_size = opts.diverged_cqi, opts.batch_size
    if method not in ("sobol", "morris"):
        raise ValueError(f"method = {method!r} must be 'sobol' or 'morris'")
    facs = tuple(default_factors() if factors is None else factors)
    if not facs:
        raise ValueError("factors is empty; give at least one Factor")
    for f in facs:
        if not isinstance(f, Factor):
            raise TypeError(f"factors must be Factor objects, got {type(f).__name__}")
    names = [f.name for f in facs]
    if len(set(names)) != len(names):
        raise ValueError(f"factor names must be unique, got {names}")
    d = len(facs)
    n_base = check_int("n_base", n_base, minimum=2, maximum=MAX_RUNS)
    max_runs = check_int("max_runs", max_runs, minimum=1, maximum=MAX_RUNS)
    seed = check_int("seed", seed, minimum=0)
    n_resamples = check_int("n_resamples", n_resamples, minimum=1)
    batch_size = check_int("batch_size", batch_size, minimum=1)
    if method == "sobol" and n_base & (n_base - 1):
        below = 1 << (n_base.bit_length() - 1)
        raise InputError(
            f"n_base = {n_base} must be a power of two for Sobol sampling (e.g. {below} or "
            f"{2 * below})"
        )
    if method == "morris" and (num_levels < 2 or num_levels % 2):
        raise InputError(f"num_levels = {num_levels!r} must be an even int >= 2")
    if method == "sobol" and calc_second_order and d < 2:
        raise ValueError("calc_second_order needs at least 2 factors")
    _check_budget(method, n_base, d, calc_second_order, max_runs)
    if not (math.isfinite(confidence_level) and 0.0 < confidence_level < 1.0):
        raise ValueError(f"confidence_level = {confidence_level!r} must be in (0, 1)")
    config, base_unc = mc.capture_config, mc.noise
    base_scenario = base_scenario if base_scenario is not None else Scenario()
    _check_within_doe(facs, base_scenario)
    _check_rule(closing_rule, config)
    rid = rule_id_for(closing_rule, rule_id, required=False)
    sim, run_with = mc.sim, mc.run_with

    from SALib.sample import morris as morris_sample
    from SALib.sample import sobol as sobol_sample

    problem = {"num_vars": d, "names": names, "bounds": [[f.low, f.high] for f in facs]}
    if method == "sobol":
        X = sobol_sample.sample(problem, n_base, calc_second_order=calc_second_order, seed=seed)
        block = (2 * d + 2) if calc_second_order else (d + 2)
    else:
        X = morris_sample.sample(problem, n_base, num_levels=num_levels, seed=seed)
        block = d + 1
    X = np.asarray(X, dtype=np.float64)
    base_vector = base_scenario.as_vector()
    tasks = [
        _row_task(
            row, facs, base_vector, base_scenario, base_unc, closing_rule, seed, j // block, config
        )
        for j, row in enumerate(X)
    ]
    outcomes = []
    with progress_bar(len(tasks), f"{method} {rid}", progress) as bar:
        for start in range(0, len(tasks), batch_size):
            outcomes += run_with.run(
                tasks[start : start + batch_size],
                simulator=sim,
                progress=False,
                on_done=bar.advance,
            )
    cqi = np.array([o.cqi for o in outcomes], dtype=float)
    diverged = np.array([o.diverged or not math.isfinite(o.cqi) for o in outcomes])
    n_div = int(diverged.sum())
    cqi, keep = _left_out(cqi, diverged, block, diverged_cqi)
    Y = {"cqi": cqi, "success": np.array([float(o.success) for o in outcomes])}
    checked = dataclasses.replace(
        opts, n_base=n_base, max_runs=max_runs, seed=seed, n_resamples=n_resamples
    )
    if int(keep.sum()) // block < 2:  # nothing left to analyse: the indices are undefined
        indices = {output: _undefined_indices(d, checked) for output in Y}
    else:
        indices = {output: _analyse(problem, X[keep], y[keep], checked) for output, y in Y.items()}
    return SensitivityResult(
        method=method,
        rule_id=rid,
        factors=facs,
        n_base=n_base,
        n_runs=len(outcomes),
        indices=indices,
        X=X,
        Y=Y,
        n_diverged=n_div,
        confidence_level=confidence_level,
        seed=seed,
        n_excluded=int((~keep).sum()),
    )
