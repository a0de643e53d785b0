"""``tethernet design``: reliability-based design optimisation with multi-fidelity BO (issue 15).

Searches the launch-and-closing design space (:class:`surrogates.DesignSpace`) over the DoE
with :func:`surrogates.optimise_design`, multi-fidelity (cheap 9x9 net + full net) and, as the
comparison, single-fidelity on the full net, with the same budget in full-net-equivalent runs;
confirms each answer and the seed-default design on the same fresh full-net DoE runs; writes:

- ``summary.json``: per method the chosen design, its launch energy (J), its confirmed
  P[success] with the exact (Clopper–Pearson) and Wilson 95% intervals, for RBDO the lower
  bound against the target and ``meets_target`` (a miss is reported as such), the runs spent
  per fidelity and in full-net-equivalent runs, the measured cost per fidelity (s per run,
  runs/h), and the chosen design against the seed-default one paired on the same
  confirmation runs (``vs_seed_design``: ΔP with Newcombe's interval, exact McNemar, ΔCQI);
  the seed-default design's own estimate; settings;
- ``history.json``: every evaluation and the recommendation per iteration, both methods;
- ``convergence.png``: the recommendation's posterior P[success] (95% band) and its launch
  energy against full-net-equivalent runs, both methods, with the final confirmations;
- ``slice.png``: the multi-fidelity GP's P[success] at the full-net fidelity over two design
  variables (the others at the chosen design's values), with the evaluated points.

Runs persist in ``OUT/runs.sqlite``: an interrupted study resumes (the searches are
deterministic given their data and replay from the store).  ``--quick`` applies the
``[quick]`` section and labels every output REDUCED (a file without one is refused); the
default file's ``[quick]`` makes the 9x9 net the target fidelity and the 7x7 net
(``preset("tiny")``) the cheap one, so "full net" above reads "9x9 net" there.

Settings are read by :func:`load_settings` (:func:`capture.settings.load_settings_file`: the
one settings loader and ``[quick]`` overlay) and validated whole at load time (every field,
with its file, section, value and range in the message); the runner is the shared
``[runner]`` section (:class:`studies.runner.RunnerSettings`); ``OUT`` is claimed by
:func:`studies.outputs.claim_output_dir` (``--force`` to write into a foreign folder) and every
JSON file is strict JSON.  The console wiring is :mod:`studies.cli.design`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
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
from capture.validation import MAX_RUNS, InputError, check_float
from studies.design_plots import plot_convergence, plot_slice
from studies.fields import runs_setting, seed_setting
from studies.outputs import check_output_dir, dumps, progress_printer, write_text
from studies.runner import HasRunner, claimed_runner, runner_setting

if TYPE_CHECKING:
    from reliability.context import MonteCarlo
    from reliability.estimate import SuccessEstimate
    from reliability.runners import Simulator
    from reliability.store import ResultStore
    from studies.outputs import JSONObject
    from surrogates.design import DesignSpace
    from surrogates.design_results import DesignResult, Fidelity
    from surrogates.design_settings import DesignBOSettings

__all__ = ["DesignStudySettings", "load_settings", "run_design_study"]

_DEFAULT_CONFIG = Path(__file__).with_name("design.toml")

#: The methods of the study: (method, store study-name prefix).
_METHODS = (("multi_fidelity", "design:mf"), ("single_fidelity", "design:sf"))


@dataclass(frozen=True)
class DesignStudySettings(HasRunner):
    """Settings of the design study (see ``studies/design.toml`` for each key's meaning);
    every field is validated on construction (:class:`~capture.validation.InputError` naming
    its ``[section] key``, the value and the allowed range)."""

    high: str = setting("full", toml="model.high", choices=PRESETS, doc="target fidelity")
    low: str = setting("small", toml="model.low", choices=PRESETS, doc="cheap fidelity")
    model_config: str | None = setting(None, toml="model.config", kind="path")
    design: dict[str, list[float] | float] = setting(  # noqa: RUF009  (a dataclass field)
        toml="design", kind="", default_factory=dict, doc="[lower, upper] or a value per variable"
    )
    form: str = setting("rbdo", toml="problem.form", choices=("rbdo", "max_reliability"))
    target: float = setting(0.9, toml="problem.target", kind="")
    budget_runs: float = setting(600.0, toml="optimiser.budget_runs", kind="", unit="runs")
    runs_per_point: int = runs_setting(20, "optimiser.runs_per_point")
    batch_size: int = setting(2, toml="optimiser.batch_size", minimum=1, maximum=64)
    seed: int = seed_setting(0, "optimiser.seed")
    confirm_n: int = runs_setting(100, "optimiser.confirm_n", minimum=0)
    rng_seed: int = seed_setting(0, "optimiser.rng_seed")
    acquisition: str = setting("mes", toml="optimiser.acquisition", choices=("mes", "kg"))
    num_fantasies: int = setting(8, toml="optimiser.num_fantasies", minimum=1, maximum=1024)
    num_restarts: int = setting(4, toml="optimiser.num_restarts", minimum=1, maximum=1000)
    raw_samples: int = setting(64, toml="optimiser.raw_samples", minimum=1, maximum=100_000)
    single_fidelity: bool = setting(True, toml="optimiser.single_fidelity")
    seed_close_time_s: float = setting(
        16.0, toml="optimiser.seed_close_time_s", unit="s", minimum=0.0, maximum=60.0
    )
    cost_per_run_s: dict[str, float] | None = setting(  # noqa: RUF009  (a dataclass field)
        None, toml="optimiser.cost_per_run_s", kind="", unit="s"
    )
    high_reserve: float = setting(0.2, toml="optimiser.high_reserve", kind="")
    backend: str = runner_setting("backend")
    workers: int = runner_setting("workers")
    scheduler: str | None = runner_setting("scheduler")
    scheduler_timeout_s: float = runner_setting("scheduler_timeout_s")
    reduced: bool = False

    def __post_init__(self) -> None:
        _validate(self)
        if is_reduced_preset(self.high):  # a reduced net as the target: a reduced study
            object.__setattr__(self, "reduced", True)

    def bo_settings(self, method: str) -> DesignBOSettings:
        """The :class:`surrogates.DesignBOSettings` of one search (``method``)."""
        from surrogates.design_settings import DesignBOSettings

        return DesignBOSettings(
            problem=self.form,  # type: ignore[arg-type]
            target=self.target,
            method=method,  # type: ignore[arg-type]
            **{
                key: value
                for key, value in section_values(self, "optimiser").items()
                if key not in _STUDY_OPTIMISER_KEYS
            },
        )

    def to_dict(self) -> JSONObject:
        """The settings, JSON-able; ``high_reserve`` only where it is not 0 (a study without a
        reserve, as every study before it existed, records none: its summary regenerates)."""
        out: JSONObject = asdict(self)
        if self.high_reserve == 0.0:
            del out["high_reserve"]
        return out


#: The ``[optimiser]`` keys that are the study's own; the others are
#: :class:`surrogates.DesignBOSettings` fields (:meth:`DesignStudySettings.bo_settings` passes
#: them on by key).
_STUDY_OPTIMISER_KEYS: tuple[str, ...] = ("single_fidelity", "seed_close_time_s", "cost_per_run_s")


def _name(field_name: str) -> str:
    return setting_label(DesignStudySettings, field_name)


def _validate(s: DesignStudySettings) -> None:
    """Every field checked, each message naming its ``[section] key`` (before any work)."""
    from surrogates.design import DesignSpace

    check_settings(s)
    if s.low == s.high:
        raise InputError(f"{_name('low')} = {s.low!r}: expected a model other than high")
    space = DesignSpace.from_dict(s.design)
    target = check_float(
        _name("target"), s.target, minimum=0.0, maximum=1.0, exclusive_minimum=True
    )
    if target >= 1.0:
        raise InputError(f"{_name('target')} = {target!r}: expected a finite number in (0, 1)")
    budget = check_float(
        _name("budget_runs"), s.budget_runs, minimum=0.0, maximum=MAX_RUNS, exclusive_minimum=True
    )
    _check_costs(s)
    # The target-fidelity part of each search's initial design must fit the budget (the
    # cheap part's cost is measured from its runs).
    n_high = max(4, space.dim + 2) if s.single_fidelity else 2
    if budget < n_high * s.runs_per_point:
        raise InputError(
            f"{_name('budget_runs')} = {budget:g} is smaller than the initial design's "
            f"{n_high} x {s.runs_per_point} {s.high}-net runs = {n_high * s.runs_per_point}"
        )
    reserve = check_float(_name("high_reserve"), s.high_reserve, minimum=0.0, maximum=1.0)
    if reserve >= 1.0:
        raise InputError(
            f"{_name('high_reserve')} = {reserve!r}: expected a finite number in [0, 1)"
        )
    # the multi-fidelity search's two initial target-fidelity points and its reserve (rounded
    # up to whole points) must fit the budget
    kept = math.ceil(reserve * budget / s.runs_per_point - 1e-9) * s.runs_per_point
    if 2 * s.runs_per_point + kept > budget + 1e-9:
        raise InputError(
            f"{_name('high_reserve')} = {reserve!r} keeps {kept} {s.high}-net runs, which with "
            f"the initial design's 2 x {s.runs_per_point} exceed {_name('budget_runs')} = "
            f"{budget:g}"
        )
    s.runner  # noqa: B018  (validates the [runner] fields)


def _check_costs(s: DesignStudySettings) -> None:
    """``[optimiser] cost_per_run_s``: None, or seconds of a core per run by model name."""
    costs, label = s.cost_per_run_s, _name("cost_per_run_s")
    if costs is None:
        return
    if not isinstance(costs, dict):
        raise InputError(
            f"{label} = {costs!r}: expected a table of seconds per run by model, "
            f"e.g. {{ {s.high} = 36.0, {s.low} = 15.0 }}"
        )
    for name, value in costs.items():
        if name not in (s.high, s.low):
            raise InputError(
                f"{label}: unknown model {name!r}; expected the study's models "
                f"{s.high!r} (high) and {s.low!r} (low)"
            )
        check_float(
            f"{label}.{name}", value, minimum=0.0, maximum=1_000_000, exclusive_minimum=True
        )


def load_settings(path: Path | None = None, *, quick: bool = False) -> DesignStudySettings:
    """Read a design-study TOML file (default ``studies/design.toml``); ``quick`` applies its
    ``[quick]`` section and marks the settings REDUCED.

    :raises InputError: on an unreadable file, malformed TOML, an unknown section/key, a bad
        value (naming the file, its section and key, the value and the allowed range), or
        ``quick`` on a file without ``[quick]``.
    """
    return load_settings_file(
        DesignStudySettings, _DEFAULT_CONFIG if path is None else path, quick=quick
    )


def _target_note(res: DesignResult, target: float) -> str:
    """Whether an RBDO answer's confirmation meets the target, in words."""
    conf = res.confirmation
    if conf is None:
        return "no confirmation"
    if res.meets_target:
        return f"lower 95% Clopper-Pearson bound {conf.ci_exact[0]:.3f} >= target {target:g}"
    return f"MISSES THE TARGET: lower 95% Clopper-Pearson bound {conf.ci_exact[0]:.3f} < {target:g}"


def _method_summary(res: DesignResult, target: float, form: str) -> JSONObject:
    """One method's entry of ``summary.json``."""
    conf = res.confirmation
    out: JSONObject = {
        "design": res.design.to_dict(),
        "cost_j": res.cost_j,
        "posterior": dict(zip(("mean", "lower", "upper"), res.posterior, strict=True)),
        "confirmation": None,
        "runs": dict(res.runs),
        "spent_equivalent_runs": res.spent_equivalent_runs,
        "cost_per_run_s": dict(res.cost_per_run_s),
        "runs_per_hour": {k: 3600.0 / v for k, v in res.cost_per_run_s.items()},
        "cost_basis": dict(res.cost_basis),
        "stop_reason": res.stop_reason,
        "acquisition": res.settings["acquisition"],
    }
    if conf is not None:
        out["confirmation"] = {
            "n": conf.n,
            "k": conf.k,
            "p_success": conf.p_hat,
            "ci_exact": list(conf.ci_exact),
            "ci_wilson": list(conf.ci_wilson),
            "n_diverged": conf.n_diverged,
            "cqi_mean": _cqi_mean(conf),
        }
    if form == "rbdo":
        out["target"] = target
        out["meets_target"] = res.meets_target
        out["target_note"] = _target_note(res, target)
    return out


@dataclass(frozen=True)
class _Study:
    """What the phases of one design study share."""

    settings: DesignStudySettings
    space: DesignSpace
    high: Fidelity
    low: Fidelity
    mc: MonteCarlo
    say: Callable[[str], None]
    label: str


def _fidelities(
    settings: DesignStudySettings,
    simulators: dict[str, Simulator] | None,
    costs_per_run_s: dict[str, float] | None,
) -> tuple[Fidelity, Fidelity]:
    """The target and cheap :class:`surrogates.Fidelity` (presets, model overrides, stand-in
    simulators and given costs applied)."""
    from capture.config import CaptureConfig, preset
    from surrogates.design_results import Fidelity

    sims, costs = simulators or {}, costs_per_run_s or {}

    def fidelity(name: str) -> Fidelity:
        base = preset(name)
        if settings.model_config is not None:
            base = CaptureConfig.from_toml(settings.model_config, base)
        return Fidelity(name, base, simulator=sims.get(name), cost_per_run_s=costs.get(name))

    return fidelity(settings.high), fidelity(settings.low)


def _search(study: _Study, method: str, prefix: str) -> DesignResult:
    """One design optimisation (``method``) over the DoE; its :class:`surrogates.DesignResult`."""
    from capture.scenario import DoESampler
    from surrogates.multifidelity import optimise_design

    s, say = study.settings, study.say
    say(
        f"{study.label}design: {method} BO ({s.form}), {s.budget_runs:g} equivalent runs "
        f"of the {s.high!r} net"
    )
    return optimise_design(
        study.space,
        DoESampler(),
        s.bo_settings(method),
        high=study.high,
        low=study.low if method == "multi_fidelity" else None,
        mc=study.mc.replace(study=prefix),
        on_iteration=lambda it: say(
            f"  iteration {it.iteration}: {it.spent_equivalent_runs:.0f} eq. runs, "
            f"P = {it.mean:.3f} [{it.lower:.3f}, {it.upper:.3f}], {it.design.cost_j():.0f} J"
        ),
    )


def _seed_design_estimate(study: _Study) -> tuple[JSONObject, SuccessEstimate] | None:
    """The seed-default design on the same fresh confirmation runs: its summary and its
    :class:`reliability.SuccessEstimate` (None without confirmation runs)."""
    from capture.scenario import DoESampler
    from surrogates.design import seed_design
    from surrogates.multifidelity import estimate_design

    s = study.settings
    if s.confirm_n <= 0:
        return None
    ref = seed_design(s.seed_close_time_s)
    est = estimate_design(
        ref,
        study.high,
        DoESampler(),
        s.confirm_n,
        s.seed + 1,
        mc=study.mc.replace(study=f"design:confirm-seed:{study.high.name}:{ref.key}"),
    )
    summary: JSONObject = {
        "design": ref.to_dict(),
        "cost_j": ref.cost_j(),
        "n": est.n,
        "k": est.k,
        "p_success": est.p_hat,
        "ci_exact": list(est.ci_exact),
        "cqi_mean": _cqi_mean(est),
    }
    return summary, est


def _cqi_mean(est: SuccessEstimate) -> dict[str, float] | None:
    """Mean CQI of an estimate's non-diverged runs with its bootstrap interval (None if none)."""
    stat = est.cqi.get("mean")
    return None if stat is None else stat.to_dict()


def _vs_seed_design(res: DesignResult, seed_est: SuccessEstimate | None) -> JSONObject | None:
    """The chosen design against the seed-default one, paired on the same confirmation runs
    (:func:`reliability.compare`: ΔP with Newcombe's interval, exact McNemar, ΔCQI)."""
    from reliability.compare import compare

    if res.confirmation is None or seed_est is None:
        return None
    return compare(res.confirmation, seed_est).to_dict()


def _summary(
    s: DesignStudySettings,
    results: dict[str, DesignResult],
    seed: tuple[JSONObject, SuccessEstimate] | None,
    wall: JSONObject,
) -> JSONObject:
    """The content of ``summary.json``."""
    seed_summary, seed_est = seed if seed is not None else (None, None)
    methods: dict[str, JSONObject] = {}
    for method, res in results.items():
        methods[method] = _method_summary(res, s.target, s.form)
        methods[method]["vs_seed_design"] = _vs_seed_design(res, seed_est)
    summary: JSONObject = {
        "reduced": s.reduced,
        "note": (
            f"REDUCED (--quick or a reduced target net): target fidelity {s.high!r}, "
            f"{s.confirm_n} confirmation runs a design"
            if s.reduced
            else "full settings"
        ),
        "problem": s.form,
        "target": s.target if s.form == "rbdo" else None,
        "cost": "launch kinetic energy of the four corner masses, 4 * 1/2 m_c |v|^2 (J)",
        "equivalent_runs": f"runs at {s.low!r} count cost_per_run_s[{s.low!r}] / "
        f"cost_per_run_s[{s.high!r}] runs at {s.high!r} (the target fidelity)",
        "confirmation_runs": f"fresh {s.high}-net DoE runs, seed {s.seed + 1}; "
        "the same runs for every design (common random numbers)",
        **methods,
        "seed_design": seed_summary,
        "wall_time_s": wall,
        "settings": s.to_dict(),
    }
    if "single_fidelity" in results:
        mf_eq = results["multi_fidelity"].spent_equivalent_runs
        sf_eq = results["single_fidelity"].spent_equivalent_runs
        summary["spend_ratio_mf_over_sf"] = mf_eq / sf_eq if sf_eq > 0 else None
    return summary


def _write_outputs(
    s: DesignStudySettings, results: dict[str, DesignResult], summary: JSONObject, out_dir: Path
) -> None:
    """``history.json``, ``summary.json`` (strict JSON), ``convergence.png``, ``slice.png``."""
    history = {
        "reduced": s.reduced,
        **{
            m: {
                "points": [p.to_dict() for p in r.points],
                "iterations": [it.to_dict() for it in r.iterations],
            }
            for m, r in results.items()
        },
    }
    write_text(out_dir / "history.json", dumps(history, indent=2) + "\n")
    write_text(out_dir / "summary.json", dumps(summary, indent=2) + "\n")
    plot_convergence(results, s, out_dir / "convergence.png")
    plot_slice(results["multi_fidelity"], s, out_dir / "slice.png")


def _report(study: _Study, results: dict[str, DesignResult]) -> None:
    """One line per method: the design, its energy, its confirmation, the target verdict."""
    for method, res in results.items():
        conf = res.confirmation
        line = f"{study.label}{method}: design {res.design.to_dict()}, {res.cost_j:.0f} J"
        if conf is not None:
            line += (
                f", confirmed P[success] = {conf.p_hat:.3f} [{conf.ci_exact[0]:.3f}, "
                f"{conf.ci_exact[1]:.3f}] (n = {conf.n})"
            )
        if study.settings.form == "rbdo":
            line += f" -- {_target_note(res, study.settings.target)}"
        study.say(line)


def run_design_study(
    settings: DesignStudySettings,
    out_dir: Path,
    *,
    simulators: dict[str, Simulator] | None = None,
    costs_per_run_s: dict[str, float] | None = None,
    store: ResultStore | str | Path | None = None,
    verbose: bool = True,
    force: bool = False,
) -> JSONObject:
    """Run the study and write the report to ``out_dir``; returns the summary dict.
    ``store`` (default ``out_dir / "runs.sqlite"``: resumable), ``verbose`` and ``force``
    (write into a non-empty folder that is not a previous ``tethernet design`` output) are as
    :func:`studies.baseline.run_baseline`'s.

    :param simulators: per fidelity name (``settings.high``/``settings.low``) a stand-in
        simulator (tests: :class:`surrogates.synthetic_design.DesignBumpSimulator`); default
        physics.
    :param costs_per_run_s: per fidelity name a given cost (s of a core per run), over
        ``settings.cost_per_run_s``; a fidelity given neither has its cost measured from the
        CPU time of its initial-design runs.
    :raises InputError: on an output folder that is not a previous design output.
    """
    from reliability.context import MonteCarlo
    from surrogates.design import DesignSpace

    say = progress_printer(verbose)

    # checked now; claimed_runner claims it once the fidelities and the runner are good
    out = check_output_dir(Path(out_dir), "tethernet design", force=force)
    out_dir = out.path
    costs = {**(settings.cost_per_run_s or {}), **(costs_per_run_s or {})}
    high, low = _fidelities(settings, simulators, costs)
    label = "REDUCED " if settings.reduced else ""
    results: dict[str, DesignResult] = {}
    wall: JSONObject = {}
    db = store if store is not None else out_dir / "runs.sqlite"
    methods = _METHODS if settings.single_fidelity else _METHODS[:1]
    with claimed_runner(out, settings.runner) as runner:
        with MonteCarlo(runner=runner, store=db).opened() as mc:
            study = _Study(
                settings, DesignSpace.from_dict(settings.design), high, low, mc, say, label
            )
            for method, prefix in methods:
                t0 = time.perf_counter()
                results[method] = _search(study, method, prefix)
                wall[f"{method}_s"] = time.perf_counter() - t0
            seed = _seed_design_estimate(study)
    summary = _summary(settings, results, seed, wall)
    _write_outputs(settings, results, summary, out_dir)
    _report(study, results)
    say(f"{label}report written to {out_dir}")
    return summary
