"""Issue-11 measurements on the full net: thread contact, contact models, the verdict.

Subcommands of ``python -m studies.fidelity`` (docs/fidelity.md, "Contact and verdict")::

    penetration  20 DoE runs (DoE seed 100) at close 16 s and 20 s: largest thread penetration
    bias         9x9 preset vs full net on >= 40 common DoE runs at 16 s and 20 s: paired ΔP, ΔCQI
    window       P[success] vs close time (8-40 s every 4 s, 20 runs a point, seed noise on,
                 nominal scenario) for the contact presets default / mujoco-default / bouncy
    corners      the same curves at the two DoE corners (25 m and 35 m, largest spin; at
                 35 m also 18 s and 22 s, :data:`EXTRA_CURVE_TIMES_S`);
                 both with ``default`` among the presets also give every other preset's
                 paired difference to it per close time; ``--plot`` draws the curves and
                 ``--markdown`` writes them as tables
    stiff        default vs the stiff reference (k = 1e6 N/m at dt = 0.25 ms), 20 paired runs
                 at close 16 s at each corner, and at 20 s at 35 m (:data:`STIFF_CLOSE_TIMES_S`)
    conventions  P[success] of a stored study under every named convention (re-scored from
                 the final-window series; nothing is simulated)
    opening      one run (nominal, or a corner with --scenario), recorded: the fraction of
                 the target's volume inside the *open* net's convex hull, and the hull's
                 volume, before and after the close (why a late close fails:
                 :func:`open_net_hull`)

Every point is a :func:`reliability.estimate` (DoE studies) or a :func:`surrogates.grid_search`
(one scenario, close-time curves: with one worker each run flies once and branches into every
close time, :mod:`capture.branching`) on a :class:`reliability.MonteCarlo` whose store keeps
every finished run: a killed study resumes where it stopped, and runs grow in steps across the
models (:func:`plan`), so an interrupted study stays balanced.  Run ``i`` of
every model has the same noise draws (and DoE scenario), so model differences are paired
(:func:`reliability.compare`: Newcombe interval of ΔP, paired bootstrap of ΔCQI).  Intervals of
single rates are Wilson's.

    python -m studies.fidelity window --store S --workers 2 --out docs/fidelity_data/window.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from capture.config import CaptureConfig, contact_preset, preset
from capture.scenario import DoESampler, Scenario
from capture.validation import MAX_RUNS, InputError, check_choice, check_float, check_int
from reliability.synthetic import RunSimulator
from studies.fidelity_records import (
    FidelityCurvePoint,
    FidelityPaired,
    FidelityPairedPoint,
    FidelityPoint,
)
from studies.runner import MAX_WORKERS, RunnerSettings

if TYPE_CHECKING:
    from capture.records import CaptureOutcome, Trajectory
    from capture.runspec import RunSpec
    from reliability.estimate import SuccessEstimate
    from reliability.runners import Runner, Simulator
    from reliability.store import ResultStore

#: A command's summary (printed and written as JSON): its keys and shapes are the command's.
Summary = dict[str, object]

#: Runs added per model and close time before moving on to the next (balance on interruption).
STEP = 5


def plan(n: int, step: int = STEP) -> list[int]:
    """The run counts a study grows through (``step``, ``2 step``, ..., ``n``): every model
    gets its next ``step`` runs before any model gets more, so an interrupted study stays
    balanced."""
    if n < 1:
        raise ValueError(f"n = {n} must be >= 1")
    return sorted({*range(min(step, n), n, step), n})


__all__ = [
    "COMMANDS",
    "CORNERS",
    "DEFAULT_STORE",
    "DOE_SEED",
    "SCRIPT_SIMULATOR_ID",
    "ScriptSimulator",
    "add_parsers",
    "curve_times_s",
    "main",
    "measure",
    "open_net_hull",
    "opening",
]

#: Study seed (and DoE seed) of the DoE studies; the one-scenario studies use seed 0.
DOE_SEED = 100

#: Where the runs are kept unless ``--store`` says otherwise.
DEFAULT_STORE = Path("docs/fidelity_contact_runs.sqlite")

#: The contact presets the close-time curves compare (capture.config.contact_preset).
PRESETS = ("default", "mujoco-default", "bouncy")

#: The close-time grid of the curves (s).
CURVE_TIMES_S = tuple(float(t) for t in range(8, 41, 4))

#: Close times (s) a scenario's curve adds to :data:`CURVE_TIMES_S`.  At the 35 m corner the
#: 4 s grid found one capturing close time (20 s: 25 of 30 runs at 10 a preset; 16 s and
#: 24 s: 0-3 of 10), so the window's edges there need the 2 s points the issue allows
#: (measured 2026-12-21).  This refines where the curve is sampled, not how a run is scored.
EXTRA_CURVE_TIMES_S: dict[str, tuple[float, ...]] = {"35m-spin": (18.0, 22.0)}


def curve_times_s(scenario: str) -> tuple[float, ...]:
    """The close times (s) of scenario ``scenario``'s curve, ascending."""
    return tuple(sorted({*CURVE_TIMES_S, *EXTRA_CURVE_TIMES_S.get(scenario, ())}))


#: The two DoE corners of issue 11: nearest and farthest, with the largest spin of Table 4.
CORNERS = {
    "25m-spin": Scenario(distance_m=25.0, angular_velocity_rad_s=(0.0, math.pi / 18, math.pi / 18)),
    "35m-spin": Scenario(distance_m=35.0, angular_velocity_rad_s=(0.0, math.pi / 18, math.pi / 18)),
}


def stiff_reference(base: CaptureConfig) -> CaptureConfig:
    """``base`` with the stiff reference threads: k = 1e6 N/m at dt = 0.25 ms."""
    return base.replace(
        net=dataclasses.replace(base.net, thread_stiffness_n_per_m=1e6),
        sim=dataclasses.replace(base.sim, timestep_s=0.00025),
    )


# ---- running (resumable) ------------------------------------------------------------------

#: The simulator id under which ``scripts/fidelity_study.py`` (this module's first version)
#: stored its studies; ``--script-store`` extends such a store.
SCRIPT_SIMULATOR_ID = "capture.branching.simulate_close_times"


@dataclasses.dataclass(frozen=True)
class ScriptSimulator(RunSimulator):
    """:func:`capture.simulate` (or ``base``) under the id of a script-made store's studies.

    Branched runs are bit-identical to :func:`capture.simulate`'s (capture.branching), so a
    store of ``scripts/fidelity_study.py`` can be extended run by run; its runs keep their
    study and rule ids (``fixed:16``).  Without branching: each close time flies its own run.
    """

    base: Simulator | None = None
    simulator_id: str = SCRIPT_SIMULATOR_ID

    def simulate_run(self, run: RunSpec) -> CaptureOutcome:
        """``run`` by ``base``, else by :func:`capture.simulate`."""
        from capture.sim import simulate
        from reliability.runners import run_task

        return run_task(run, self.base if self.base is not None else simulate)


@dataclasses.dataclass(frozen=True)
class _Study:
    """Where one study's runs go and how they are made."""

    db: ResultStore  # open
    pool: Runner
    workers: int
    progress: bool = True
    simulator: Simulator | None = None  # None: capture's own (which allows branching)
    script_store: bool = False  # studies keyed as scripts/fidelity_study.py keyed them

    def estimates(
        self,
        name: str,
        config: CaptureConfig,
        scenarios: Scenario | DoESampler,
        seed: int,
        n: int,
        times_s: Sequence[float],
    ) -> dict[float, SuccessEstimate]:
        """Close time (s) -> :class:`reliability.SuccessEstimate` of runs ``0 .. n-1`` of study
        ``name`` (made if missing, else loaded from the store)."""
        from reliability import MonteCarlo, estimate
        from surrogates.grid import grid_search

        sim: Simulator | None = (
            ScriptSimulator(self.simulator) if self.script_store else self.simulator
        )
        mc = MonteCarlo(config=config, runner=self.pool, store=self.db, study=name, simulator=sim)
        if self.script_store:  # its rule ids read "fixed:16", not estimate's "fixed:16.0"
            out = {
                float(t): estimate(float(t), scenarios, n, seed, mc=mc, rule_id=f"fixed:{t:g}")
                for t in times_s
            }
        elif isinstance(scenarios, Scenario):
            grid = grid_search(scenarios, times_s, n, seed, mc=mc, branching=self.workers == 1)
            out = dict(zip(grid.close_times_s, grid.estimates, strict=True))
        else:
            out = {float(t): estimate(float(t), scenarios, n, seed, mc=mc) for t in times_s}
        if self.progress:
            cells = ", ".join(f"{t:g} s {e.k}/{e.n}" for t, e in out.items())
            print(f"[{name}] n={n}: {cells}", flush=True)
        return out


def _grown(
    study: _Study,
    models: Sequence[tuple[str, CaptureConfig, Scenario | DoESampler, int]],
    n: int,
    times_s: Sequence[float],
) -> dict[str, dict[float, SuccessEstimate]]:
    """Every model's estimates at ``n`` runs, grown in steps across the models."""
    out: dict[str, dict[float, SuccessEstimate]] = {}
    for n_k in plan(n):
        for name, config, scenarios, seed in models:
            out[name] = study.estimates(name, config, scenarios, seed, n_k, times_s)
    return out


# ---- summaries ------------------------------------------------------------------------------


def _values(records: Sequence[Mapping[str, object]], key: str) -> list[float]:
    """The numbers (bools count) at ``key`` of the outcome records that have one."""
    return [float(v) for r in records if isinstance(v := r.get(key), int | float)]


def _mean(records: Sequence[Mapping[str, object]], key: str) -> float | None:
    vals = _values(records, key)
    return float(np.mean(vals)) if vals else None


def _point(est: SuccessEstimate) -> FidelityPoint:
    """One close time's summary: successes with the Wilson interval, means of the verdict's
    quantities, and the successes under the seed's CQI-only and the centre-guard verdicts."""
    recs = est.records
    return {
        "n": est.n,
        "successes": est.k,
        "wilson95": list(est.ci_wilson),
        "diverged": est.n_diverged,
        "mean_cqi": _mean(recs, "cqi"),
        "mean_contained_fraction": _mean(recs, "contained_fraction"),
        "mean_n_locked": _mean(recs, "n_locked"),
        "cqi_only_successes": sum(bool(r["cqi_only_success"]) for r in recs),
        "centre_guard_successes": sum(
            bool(r["cqi_only_success"] and r["target_contained"]) for r in recs
        ),
    }


def _paired(a: SuccessEstimate, b: SuccessEstimate) -> FidelityPaired:
    """``a - b`` over their common runs (:func:`reliability.compare`)."""
    from reliability import compare

    c = compare(a, b)
    return {
        "n_pairs": c.n,
        "p_a": c.p_a,
        "p_b": c.p_b,
        "dP": c.diff_success,
        "dP_ci95": list(c.diff_success_ci),
        "dP_ci_method": c.diff_success_ci_method,
        "mcnemar_p": c.mcnemar_pvalue,
        "n_cqi_pairs": c.n_cqi_pairs,
        "dCQI": c.diff_cqi_mean,
        "dCQI_ci95": list(c.diff_cqi_ci),
    }


# ---- commands -------------------------------------------------------------------------------


def cmd_penetration(study: _Study, args: argparse.Namespace) -> Summary:
    """Largest thread penetration on DoE runs at 16 s and 20 s (issue 11: <= 0.05 m)."""
    doe = DoESampler(seed=DOE_SEED)
    ests = _grown(study, [("fid-full-doe", CaptureConfig(), doe, DOE_SEED)], args.n, (16.0, 20.0))
    out: Summary = {}
    for t, est in ests["fid-full-doe"].items():
        pen = _values(est.records, "max_thread_penetration_m")
        out[f"{t:g}"] = {
            **_point(est),
            "max_thread_penetration_m": max(pen) if pen else None,
            "median_thread_penetration_m": float(np.median(pen)) if pen else None,
        }
    return out


def cmd_bias(study: _Study, args: argparse.Namespace) -> Summary:
    """The 9x9 preset against the full net on common DoE runs: paired ΔP and ΔCQI."""
    doe = DoESampler(seed=DOE_SEED)
    models = [
        ("fid-full-doe", CaptureConfig(), doe, DOE_SEED),
        ("fid-small-doe", preset("small"), doe, DOE_SEED),
    ]
    ests = _grown(study, models, args.n, (16.0, 20.0))
    out: Summary = {}
    for t, full in ests["fid-full-doe"].items():
        small = ests["fid-small-doe"][t]
        pen = _values(small.records, "max_thread_penetration_m")
        out[f"{t:g}"] = {
            "small_minus_full": _paired(small, full),
            "small": _point(small),
            "full": _point(full),
            "median_penetration_small_m": float(np.median(pen)) if pen else None,
        }
    return out


def _curves(
    study: _Study, args: argparse.Namespace, scenarios: dict[str, Scenario], seed: int = 0
) -> Summary:
    """Per model (``fid-<where>-<preset>``) its close-time curve, and with ``default`` among
    the presets every other preset's paired differences to it (``paired_minus_default``)."""
    groups = {
        where: [
            (f"fid-{where}-{name}", CaptureConfig(contact=contact_preset(name)), scen, seed)
            for name in args.presets
        ]
        for where, scen in scenarios.items()
    }
    models = [m for group in groups.values() for m in group]
    # the 16 s point of every model first (the headline), then the whole curve
    _grown(study, models, args.n, (16.0,))
    ests = _grown(study, models, args.n, CURVE_TIMES_S)
    for where, group in groups.items():  # then a scenario's extra close times, if any
        if EXTRA_CURVE_TIMES_S.get(where):
            ests.update(_grown(study, group, args.n, curve_times_s(where)))
    out: Summary = {
        name: [FidelityCurvePoint(close_time_s=t, **_point(e)) for t, e in ests[name].items()]
        for name, *_ in models
    }
    if "default" in args.presets:  # the same runs under each other preset, paired
        out["paired_minus_default"] = {
            f"fid-{where}-{name}": [
                FidelityPairedPoint(close_time_s=t, **_paired(e, ests[f"fid-{where}-default"][t]))
                for t, e in ests[f"fid-{where}-{name}"].items()
            ]
            for where in scenarios
            for name in args.presets
            if name != "default"
        }
    return out


def cmd_window(study: _Study, args: argparse.Namespace) -> Summary:
    """P[success] against close time at the nominal scenario, per contact preset."""
    return _curves(study, args, {"window": Scenario()})


def cmd_corners(study: _Study, args: argparse.Namespace) -> Summary:
    """P[success] against close time at the two DoE corners, per contact preset."""
    return _curves(study, args, CORNERS)


#: Close times (s) of the stiff-reference pairs at each corner: 16 s at both (the study's
#: first point), and at 35 m also 20 s, the one close time of the 4 s grid that captures
#: there (16 s captures 0-1 of 20 under every contact model, so a fidelity check at 16 s
#: alone would compare two failures).
STIFF_CLOSE_TIMES_S: dict[str, tuple[float, ...]] = {"25m-spin": (16.0,), "35m-spin": (16.0, 20.0)}


def cmd_stiff(study: _Study, args: argparse.Namespace) -> Summary:
    """Default against the stiff reference at each corner and close time of
    :data:`STIFF_CLOSE_TIMES_S`, paired; ``{corner: {"16": {...}, ...}}``.

    The default side is the corner curve's own study (``fid-<corner>-default``: same config,
    scenario and seed, so run ``i`` has the same draws as stiff run ``i``); where ``corners``
    has run, its runs are reused and only the stiff runs are simulated."""
    base = CaptureConfig(contact=contact_preset("default"))
    out: Summary = {}
    for corner, scen in CORNERS.items():
        models = [
            (f"fid-{corner}-default", base, scen, 0),
            (f"fid-{corner}-stiff", stiff_reference(base), scen, 0),
        ]
        cells: Summary = {}
        out[corner] = cells
        for t in STIFF_CLOSE_TIMES_S[corner]:
            ests = _grown(study, models, args.n, (t,))
            a, b = ests[models[0][0]][t], ests[models[1][0]][t]
            pen = [_values(e.records, "max_thread_penetration_m") for e in (a, b)]
            cells[f"{t:g}"] = {
                "default_minus_stiff": _paired(a, b),
                "default": _point(a),
                "stiff": _point(b),
                "max_thread_penetration_m": max((max(v) for v in pen if v), default=None),
            }
    return out


def cmd_conventions(study: _Study, args: argparse.Namespace) -> Summary:
    """A stored study's P[success] under every named convention (nothing simulated)."""
    from capture.cqi import conventions_table

    db = study.db
    ids = {s["name"]: s["study_id"] for s in db.studies()}
    if args.study not in ids:
        raise InputError(f"--study = {args.study!r} is not in {db.path}; stored: {sorted(ids)}")
    sid = ids[args.study]
    records = {rule: db.load(sid, rule) for rule in db.rules(sid)}
    table = conventions_table(records)
    if study.progress:
        print(table, flush=True)
    return {"study": args.study, "runs": {r: len(v) for r, v in records.items()}, "table": table}


def open_net_hull(trajectory: Trajectory, config: CaptureConfig) -> list[dict[str, float]]:
    """Per recorded sample of a run: the fraction of the target's volume inside the convex
    hull of the net's nodes (open or closed), the hull's volume and the distance from the
    nodes' mean to the target's centre.

    :param trajectory: a :class:`capture.records.Trajectory` (``simulate_recorded``).
    :return: one ``{"time_s", "held_fraction", "hull_volume_m3", "node_mean_distance_m"}``
        per sample (0 and NaN where the nodes span no volume).
    """
    from scipy.spatial.transform import Rotation

    from capture.cqi import contained_fraction, cylinder_interior_points, hull_of

    body_points = cylinder_interior_points(config.target.radius_m, config.target.length_m)
    rows = []
    for t, nodes, centre, quat in zip(
        trajectory.time_s,
        trajectory.node_positions_m,
        trajectory.target_position_m,
        trajectory.target_quaternion_wxyz,
        strict=True,
    ):
        nodes, centre = np.asarray(nodes, dtype=np.float64), np.asarray(centre, dtype=np.float64)
        points = Rotation.from_quat(np.asarray(quat)[[1, 2, 3, 0]]).apply(body_points) + centre
        hull, metrics = hull_of(nodes)  # the verdict's hull (joggled if the nodes are flat)
        rows.append(
            {
                "time_s": float(t),
                "held_fraction": contained_fraction(hull, points),
                "hull_volume_m3": math.nan if metrics.degenerate else metrics.volume_m3,
                "node_mean_distance_m": float(np.linalg.norm(nodes.mean(axis=0) - centre)),
            }
        )
    return rows


def opening(
    contact: str = "default",
    close_time_s: float = 40.0,
    sample_index: int = 0,
    *,
    scenario: str = "window",
    seed: int = 0,
    record_interval_s: float = 1.0,
    config: CaptureConfig | None = None,
) -> Summary:
    """One run (seed Table 5 noise, run ``sample_index`` of study seed ``seed``: the same run
    as the ``window`` curves' (``scenario="window"``, the nominal scenario) or the
    ``corners`` curves' (a key of :data:`CORNERS`) at that close time), recorded every
    ``record_interval_s`` seconds; its outcome and :func:`open_net_hull` of its samples."""
    from capture.sim import simulate_recorded

    check_choice("--contact", contact, PRESETS)
    check_choice("--scenario", scenario, ("window", *CORNERS))
    close_time_s = check_float("--close-time-s", close_time_s, minimum=0.0, maximum=120.0)
    sample_index = check_int("--sample", sample_index, minimum=0, maximum=MAX_RUNS)
    every = check_float(
        "--every-s", record_interval_s, minimum=0.0, maximum=10.0, exclusive_minimum=True
    )
    base = config if config is not None else CaptureConfig()
    cfg = base.replace(contact=contact_preset(contact))
    out, trajectory, _ = simulate_recorded(
        CORNERS.get(scenario),
        close_time_s,
        seed,
        sample_index,
        config=cfg,
        record_interval_s=every,
    )
    assert trajectory is not None  # a record interval was given
    return {
        "scenario": scenario,
        "contact": contact,
        "close_time_s": close_time_s,
        "sample_index": sample_index,
        "success": out.success,
        "cqi": out.cqi,
        "contained_fraction": out.contained_fraction,
        "samples": open_net_hull(trajectory, cfg),
    }


#: Subcommand -> (function, default runs, help).
COMMANDS: dict[str, tuple[Callable[[_Study, argparse.Namespace], Summary], int, str]] = {
    "penetration": (cmd_penetration, 20, "thread penetration on DoE runs at 16 s and 20 s"),
    "bias": (cmd_bias, 40, "9x9 preset vs full net, paired, on DoE runs at 16 s and 20 s"),
    "window": (cmd_window, 20, "P[success] vs close time per contact preset (nominal)"),
    "corners": (cmd_corners, 20, "P[success] vs close time per contact preset (DoE corners)"),
    "stiff": (cmd_stiff, 20, "default vs stiff reference at the DoE corners (16 s; 35 m: 20 s)"),
    "conventions": (cmd_conventions, 1, "a stored study re-scored under every convention"),
}


def add_parsers(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the subcommands of :data:`COMMANDS` to ``python -m studies.fidelity``'s parser."""
    p = sub.add_parser(
        "opening", help="one recorded nominal run: how much of the target the net's hull holds"
    )
    p.set_defaults(contact_cmd="opening")
    p.add_argument("--contact", default="default", choices=PRESETS, help="contact preset")
    p.add_argument(
        "--scenario",
        default="window",
        choices=("window", *CORNERS),
        help="window: the nominal scenario (30 m, no spin); or a DoE corner of `corners`",
    )
    p.add_argument("--close-time-s", type=float, default=40.0, help="close time (s)")
    p.add_argument("--sample", type=int, default=0, help="run (sample index) of study seed 0")
    p.add_argument("--every-s", type=float, default=1.0, help="record interval (s)")
    p.add_argument("--out", type=Path, default=None, help="also write the JSON here")
    for name, (_, n_default, text) in COMMANDS.items():
        p = sub.add_parser(name, help=text)
        p.set_defaults(contact_cmd=name)
        p.add_argument("--store", type=Path, default=DEFAULT_STORE, help="SQLite result store")
        p.add_argument("--out", type=Path, default=None, help="also write the summary JSON here")
        if name == "conventions":
            p.add_argument("--study", default="fid-full-doe", help="stored study to re-score")
            continue
        p.add_argument("--n", type=int, default=n_default, help=f"runs (default {n_default})")
        p.add_argument("--workers", type=int, default=2, help="worker processes (loky); 1: serial")
        p.add_argument(
            "--script-store",
            action="store_true",
            help="extend a store made by scripts/fidelity_study.py (no branching)",
        )
        if name in ("window", "corners"):
            p.add_argument("--presets", nargs="+", default=list(PRESETS), choices=PRESETS)
            p.add_argument(
                "--plot",
                type=Path,
                default=None,
                help="also draw the curves (P[success] with 95%% Wilson bars) to this PNG/SVG",
            )
            p.add_argument(
                "--markdown",
                type=Path,
                default=None,
                help="also write the curves as Markdown tables (one per scenario) to this file",
            )


def measure(
    command: str,
    store: Path,
    *,
    n: int | None = None,
    workers: int = 2,
    presets: Sequence[str] = PRESETS,
    study: str = "fid-full-doe",
    simulator: Simulator | None = None,
    script_store: bool = False,
    progress: bool = True,
) -> Summary:
    """Run (or resume) one of :data:`COMMANDS` on the runs in ``store``; returns its summary.

    :param n: runs per point (default the command's).
    :param workers: loky worker processes; 1 runs serially (and, with capture's simulator,
        branches each run's shared flight into its close times).
    :param presets: contact presets of the ``window`` / ``corners`` curves.
    :param study: the stored study ``conventions`` re-scores.
    :param simulator: stand-in simulator (tests); default capture's own.
    :param script_store: extend a store made by ``scripts/fidelity_study.py`` (its studies'
        simulator id is :data:`SCRIPT_SIMULATOR_ID`; runs do not branch).
    :raises InputError: on a bad ``n``/``workers``/preset, or ``conventions`` without the study.
    """
    from reliability import ResultStore

    if command not in COMMANDS:
        raise InputError(f"command = {command!r}: expected one of {', '.join(COMMANDS)}")
    func, n_default, _ = COMMANDS[command]
    n = check_int("--n", n_default if n is None else n, minimum=1, maximum=MAX_RUNS)
    workers = check_int("--workers", workers, minimum=1, maximum=MAX_WORKERS)
    for name in presets:
        check_choice("--presets", name, PRESETS)
    if command == "conventions" and not store.exists():
        raise InputError(f"--store = {str(store)!r}: no such store; make its runs first")
    store.parent.mkdir(parents=True, exist_ok=True)
    args = argparse.Namespace(n=n, presets=list(presets), study=study)
    runner = RunnerSettings("serial" if workers == 1 else "loky", workers)
    with ResultStore(store) as db, runner.make_runner() as pool:
        return func(_Study(db, pool, workers, progress, simulator, script_store), args)


def main(args: argparse.Namespace, prog: str = "python -m studies.fidelity") -> int:
    """Run the subcommand ``args.contact_cmd``; print (and with ``--out`` write) its JSON.
    A bad value is one line on stderr and exit status 2."""
    try:
        if args.contact_cmd == "opening":
            summary = opening(
                args.contact,
                args.close_time_s,
                args.sample,
                scenario=args.scenario,
                record_interval_s=args.every_s,
            )
        else:
            summary = measure(
                args.contact_cmd,
                args.store,
                n=getattr(args, "n", None),
                workers=getattr(args, "workers", 1),
                presets=getattr(args, "presets", PRESETS),
                study=getattr(args, "study", "fid-full-doe"),
                script_store=getattr(args, "script_store", False),
            )
    except InputError as err:
        print(f"{prog} {args.contact_cmd}: error: {err}", file=sys.stderr)
        return 2
    text = json.dumps(_strict(summary), indent=1, allow_nan=False)
    print(text)
    if args.out is not None:
        args.out.write_text(text + "\n", encoding="utf-8")
    if getattr(args, "plot", None) is not None:
        from studies.fidelity_plots import plot_curves

        args.plot.parent.mkdir(parents=True, exist_ok=True)
        plot_curves(summary, args.plot)
    if getattr(args, "markdown", None) is not None:
        from studies.fidelity_plots import curve_tables_markdown

        args.markdown.parent.mkdir(parents=True, exist_ok=True)
        args.markdown.write_text(curve_tables_markdown(summary), encoding="utf-8")
    return 0


def _strict(value: object) -> object:
    """``value`` with every non-finite float (an interval of too few pairs) as None."""
    if isinstance(value, dict):
        return {k: _strict(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_strict(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
