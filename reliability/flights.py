"""Dense close-time tables from counterfactual flights (issue 32, item 3).

:func:`build_table` flies N DoE runs of a study seed once each (:class:`capture.flights.
FlightRecord`) and captures each at every close time of a grid, storing as it goes, in a
:class:`~reliability.store.ResultStore`:

- every outcome under the fixed rule of its close time (``fixed:24.0``), in the study that
  :func:`reliability.estimate` uses for the same config, noise, seed and DoE, so any stored
  outcome is also what ``tethernet reliability --doe --seed S --close-time-s T`` reads (and
  recomputes bit for bit);
- each flight's observations at every decision instant up to the last grid time
  (:func:`pack_observations`: a compressed ``.npz`` of float64 columns, read back without
  pickle), the sensors a closing rule would have read: training data for rules learned from
  the table (issue 33);
- with ``rules``, each closing rule's own outcome on the same flight (its close instant from
  the flight's observations, :func:`capture.flights.evaluate_rules`), under the rule's id, as
  :func:`reliability.rule_flights.estimate_rules` stores it: a held-out table that gives the
  hindsight bound and every frozen rule's outcome from one flight a run (issue 34).

A killed build resumes where it stopped: flights whose outcomes and observations are all
stored are not flown again, and rules added to a stored table are flown for themselves
alone.  The result is a :class:`~reliability.flight_tables.CloseTimeTable`.  Run ``i`` is
``(seed, i)`` whatever the worker count, so the same seed gives the same table on any backend.
"""

from __future__ import annotations

import functools
import io
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from capture.config import CaptureConfig
from capture.flights import FlightRecord, evaluate_rules
from capture.records import CaptureOutcome, ClosingRule, Observation
from capture.scenario import DoESampler
from capture.uncertainty import UncertaintyModel
from capture.validation import MAX_RUNS, InputError, check_int
from reliability._progress import progress_bar
from reliability.context import MonteCarlo
from reliability.estimate import (
    StudyArguments,
    SuccessEstimate,
    rule_id_for,
    study_arguments,
)
from reliability.flight_tables import CloseTimeTable
from reliability.rules import Rule
from reliability.store import ResultStore

__all__ = [
    "OBSERVATION_COLUMNS",
    "FlightResult",
    "build_table",
    "flights_study",
    "fly",
    "pack_observations",
    "rule_estimates",
    "unpack_observations",
]

#: The columns of a packed observation (name, width), in order: 26 floats an instant.
OBSERVATION_COLUMNS: tuple[tuple[str, int], ...] = (
    ("time_s", 1),
    ("target_position_m", 3),
    ("target_orientation_rad", 3),
    ("target_angular_velocity_rad_s", 3),
    ("corner_positions_m", 12),
    ("closure_flag", 1),
    ("launch_velocity_m_s", 3),
)


def pack_observations(observations: Sequence[Observation]) -> bytes:
    """A compressed ``.npz`` of the observations: ``values`` (K, 26) float64 in
    :data:`OBSERVATION_COLUMNS` order and ``columns`` (their names, a unicode array)."""
    rows = [
        np.concatenate(
            [
                np.ravel(np.asarray(getattr(obs, name), dtype=float))
                for name, _ in OBSERVATION_COLUMNS
            ]
        )
        for obs in observations
    ]
    width = sum(w for _, w in OBSERVATION_COLUMNS)
    values = np.array(rows, dtype=np.float64).reshape(len(rows), width)
    names = np.array([name for name, _ in OBSERVATION_COLUMNS])
    buffer = io.BytesIO()
    np.savez_compressed(buffer, values=values, columns=names)
    return buffer.getvalue()


def unpack_observations(blob: bytes) -> dict[str, NDArray[np.float64]]:
    """The observations of :func:`pack_observations`, by column: ``time_s`` (K,),
    ``corner_positions_m`` (K, 4, 3), the others (K, 3) or (K,).  Loaded without pickle.

    :raises InputError: if the blob is not such an archive.
    """
    try:
        with np.load(io.BytesIO(blob), allow_pickle=False) as archive:
            values, names = archive["values"], [str(n) for n in archive["columns"]]
    except (ValueError, KeyError, OSError, EOFError) as err:
        raise InputError(f"stored flight observations are unreadable ({err})") from None
    if names != [n for n, _ in OBSERVATION_COLUMNS] or values.ndim != 2:
        raise InputError(f"stored flight observations have columns {names}, not the expected ones")
    out: dict[str, NDArray[np.float64]] = {}
    start = 0
    for name, width in OBSERVATION_COLUMNS:
        block = values[:, start : start + width]
        out[name] = (
            block[:, 0]
            if width == 1
            else block.reshape(-1, 4, 3)
            if name == "corner_positions_m"
            else block
        )
        start += width
    return out


@dataclass(frozen=True)
class FlightResult:
    """One flight's outcomes (one per grid close time, in grid order), observations, and the
    outcomes of the extra closing rules asked for (in their order)."""

    sample_index: int
    outcomes: tuple[CaptureOutcome, ...]
    observations: bytes
    rule_outcomes: tuple[CaptureOutcome, ...] = ()


def fly(
    seed: int,
    sample_index: int,
    close_times_s: Sequence[float],
    *,
    config: CaptureConfig,
    uncertainty: UncertaintyModel,
    rules: Sequence[ClosingRule] = (),
) -> FlightResult:
    """Fly DoE run ``(seed, sample_index)`` once and capture it at every close time, and at
    each of ``rules``' own close instants (each outcome bit-identical, but for timings, to
    simulating that close time or rule alone)."""
    scenario = DoESampler().scenario_for_run(seed, sample_index)
    flight = FlightRecord(scenario, seed, sample_index, config=config, uncertainty=uncertainty)
    steps = [flight._run._to_step(float(t)) for t in close_times_s]
    outcomes = tuple(flight.outcome_at_step(s) for s in steps)
    rule_outcomes = tuple(evaluate_rules(flight, rules)) if rules else ()
    last = min(max(steps) // flight.decision_steps, flight.n_decision_instants - 1)
    observations = []
    for k in range(last + 1):
        obs = flight.observation(k)
        if obs is None:  # the flight diverged before this instant
            break
        observations.append(obs)
    return FlightResult(sample_index, outcomes, pack_observations(observations), rule_outcomes)


def _grid(close_times_s: Sequence[float], deadline_s: float) -> list[float]:
    times = [round(float(t), 9) for t in close_times_s]
    if not times:
        raise InputError("close_times_s is empty: give at least one close time")
    bad = [t for t in times if not (0.0 <= t <= deadline_s)]
    if bad:
        raise InputError(
            f"close time {bad[0]!r} s is outside the allowed range [0, {deadline_s:g}] s "
            "(closing.close_deadline_s)"
        )
    if sorted(set(times)) != times:
        raise InputError("close_times_s must be strictly increasing")
    return times


def build_table(
    close_times_s: Sequence[float],
    n: int,
    seed: int,
    *,
    start: int = 0,
    config: CaptureConfig | None = None,
    uncertainty: UncertaintyModel | None = None,
    store: ResultStore | None = None,
    read_stores: Sequence[ResultStore] = (),
    study: str = "default",
    rules: Sequence[ClosingRule | Rule] = (),
    n_workers: int = 1,
    progress: bool = False,
) -> CloseTimeTable:
    """The dense table of DoE runs ``start .. start+n-1`` of ``seed`` over ``close_times_s``.

    :param close_times_s: strictly increasing, evenly spaced close times (s), within the
        closing deadline.
    :param n: number of flights (DoE runs).
    :param seed: study seed (a fresh one for a table that will train rules).
    :param start: the first DoE run's index (a table built in blocks, one store a block).
    :param config: capture model (default seed Table 1).
    :param uncertainty: noise model (default ``config.uncertainty``).
    :param store: where outcomes and observations are stored as each flight finishes (None:
        nothing is stored, nothing resumes).
    :param read_stores: stores of earlier blocks of the same table (same config, noise and
        seed), read only: a flight complete in one of them is taken from it, not flown again.
    :param study: the study's name in the stores.
    :param rules: closing rules also evaluated on every flight (close times, policies,
        state-blind controls, :class:`~reliability.rules.Rule` s), each outcome stored under
        the rule's id (a callable needs an id of its own, a ``rule_id`` attribute or a
        :class:`~reliability.rules.Rule`); a rule whose id is a grid time's (``fixed:21.0``) is
        that column.  Rules added to a table already flown fly each flight again for
        themselves alone (to their close instants, no grid capture), their outcomes written
        to ``store``.  The table returned is the grid's.
    :param n_workers: processes flying in parallel (joblib/loky; 1 flies here).
    :param progress: draw a progress bar on stderr.
    """
    config = config if config is not None else CaptureConfig()
    uncertainty = uncertainty if uncertainty is not None else config.uncertainty
    n = check_int("n", n, minimum=1, maximum=MAX_RUNS)
    seed = check_int("seed", seed, minimum=0)
    start = check_int("start", start, minimum=0, maximum=MAX_RUNS)
    n_workers = check_int("n_workers", n_workers, minimum=1, maximum=1024)
    times = _grid(close_times_s, config.closing.close_deadline_s)
    grid_ids = [rule_id_for(t, None, required=True) for t in times]
    extra_ids, extra = _extra_rules(rules, grid_ids, config)
    outcomes: dict[int, list[dict[str, Any]]] = {}
    wanted = list(range(start, start + n))
    key = flights_study(seed, config, uncertainty, study)
    # each flight's grid (with its observations) from the first store that holds it whole;
    # the extra rules' outcomes from any store
    ruled: dict[int, set[int]] = {i: set() for i in wanted}
    for db in [*read_stores, *([store] if store is not None else [])]:
        found_sid = db.find_study(**key)
        if found_sid is None:
            continue
        missing = [i for i in wanted if i not in outcomes]
        outcomes.update(_stored_flights(db, found_sid, grid_ids, missing))
        for k, rid in enumerate(extra_ids):
            for i in db.completed(found_sid, rid) & set(wanted):
                ruled[i].add(k)
    # a flight lacking its grid is flown whole; one lacking only some rules, for those alone
    jobs = [
        _Job(i, tuple(range(len(extra))), whole=True)
        if i not in outcomes
        else _Job(i, tuple(k for k in range(len(extra)) if k not in ruled[i]), whole=False)
        for i in wanted
    ]
    jobs = [j for j in jobs if j.whole or j.rules]
    sid = ""
    if store is not None:
        sid = store.open_study(**key)
        if jobs:
            store.require_runnable(sid, f"{len(jobs)} flights are not in it whole")

    def record(job: _Job, result: FlightResult) -> None:
        ids = [extra_ids[k] for k in job.rules]
        if store is not None:
            for rid, out in zip(
                [*(grid_ids if job.whole else []), *ids],
                [*result.outcomes, *result.rule_outcomes],
                strict=True,
            ):
                store.add(sid, rid, [out])
            if job.whole:
                store.add_flight(sid, result.sample_index, result.observations)
        if job.whole:
            outcomes[result.sample_index] = [o.to_dict() for o in result.outcomes]

    if jobs and store is None and read_stores:
        raise InputError(
            f"{len(jobs)} of the {n} flights (first: run {jobs[0].index}) lack outcomes in "
            "the stores read; give a store to write them to"
        )
    run = functools.partial(
        _run_job, seed=seed, times=times, config=config, uncertainty=uncertainty, rules=extra
    )
    with progress_bar(n, f"flights of seed {seed}", progress) as bar:
        bar.advance(n - len(jobs))
        if n_workers == 1 or len(jobs) <= 1:
            for job in jobs:
                record(job, run(job))
                bar.advance(1)
        else:
            from joblib import Parallel, delayed

            parallel = Parallel(n_jobs=min(n_workers, len(jobs)), return_as="generator_unordered")
            for job, result in parallel(delayed(_run_labelled)(run, job) for job in jobs):
                record(job, result)
                bar.advance(1)
    return _table(times, outcomes, seed)


@dataclass(frozen=True)
class _Job:
    """One flight to fly: ``whole`` (every grid time, its observations and the ``rules``), or
    only the ``rules`` (positions in the extra rules) a table stored without them lacks."""

    index: int
    rules: tuple[int, ...]
    whole: bool


def _run_job(
    job: _Job,
    *,
    seed: int,
    times: Sequence[float],
    config: CaptureConfig,
    uncertainty: UncertaintyModel,
    rules: Sequence[ClosingRule],
) -> FlightResult:
    """The job's outcomes: a whole flight (:func:`fly`), or the flight flown for its missing
    rules alone (no grid capture, each outcome bit-identical to the rule simulated alone)."""
    chosen = [rules[k] for k in job.rules]
    if job.whole:
        return fly(seed, job.index, times, config=config, uncertainty=uncertainty, rules=chosen)
    scenario = DoESampler().scenario_for_run(seed, job.index)
    flight = FlightRecord(scenario, seed, job.index, config=config, uncertainty=uncertainty)
    return FlightResult(job.index, (), b"", tuple(evaluate_rules(flight, chosen)))


def _run_labelled(run: functools.partial[FlightResult], job: _Job) -> tuple[_Job, FlightResult]:
    return job, run(job)


def _extra_rules(
    rules: Sequence[ClosingRule | Rule], grid_ids: Sequence[str], config: CaptureConfig
) -> tuple[list[str], tuple[ClosingRule, ...]]:
    """The ids and runnable rules of ``rules`` that are not grid columns
    (:func:`reliability.rule_flights.checked_rules`: checked, ids required and distinct)."""
    from reliability.rule_flights import checked_rules

    try:
        runnable, ids = checked_rules(rules, config)
    except (TypeError, ValueError) as err:
        raise InputError(f"rules: {err}") from None
    extra = [(rid, r) for rid, r in zip(ids, runnable, strict=True) if rid not in grid_ids]
    return [rid for rid, _ in extra], tuple(r for _, r in extra)


def flights_study(
    seed: int, config: CaptureConfig, uncertainty: UncertaintyModel, study: str
) -> StudyArguments:
    """The store key of the flights of ``seed``: the DoE study that
    :func:`reliability.estimate` opens for the same config, noise and study name
    (capture's own simulator), so a flight's outcomes serve it too."""
    mc = MonteCarlo(config=config, uncertainty=uncertainty, study=study)
    return study_arguments(DoESampler(), seed, mc)


def _stored_flights(
    db: ResultStore, sid: str, rules: list[str], wanted: list[int]
) -> dict[int, list[dict[str, Any]]]:
    """The outcomes (grid order) of the wanted flights that ``db`` holds complete in its study
    ``sid``: every grid rule's outcome and the observations (only the wanted ones are read)."""
    flown = db.flights(sid)
    stored = {rid: {int(r["sample_index"]): r for r in db.load(sid, rid, wanted)} for rid in rules}
    return {
        i: [stored[r][i] for r in rules]
        for i in wanted
        if i in flown and all(i in stored[r] for r in rules)
    }


def rule_estimates(
    stores: Sequence[ResultStore],
    rule_ids: Mapping[str, str],
    *,
    seed: int,
    n: int,
    start: int = 0,
    config: CaptureConfig | None = None,
    uncertainty: UncertaintyModel | None = None,
    study: str = "default",
    n_bootstrap: int = 0,
) -> tuple[dict[str, SuccessEstimate], list[str]]:
    """Each named rule's outcomes on flights ``start .. start+n-1`` of ``seed``, read from a
    table's stores (nothing flown): ``(name -> estimate, when each store registered the
    table's study)``.

    :param rule_ids: name -> the rule id its outcomes are stored under (``fixed:21.0`` for a
        grid time).
    :param n_bootstrap: resamples of each estimate's CQI intervals (0: none).
    :raises InputError: when a rule lacks any of the flights, or no store holds the study.
    """
    config = config if config is not None else CaptureConfig()
    uncertainty = uncertainty if uncertainty is not None else config.uncertainty
    key = flights_study(seed, config, uncertainty, study)
    runs = range(start, start + n)
    records: dict[str, dict[int, dict[str, Any]]] = {name: {} for name in rule_ids}
    created: list[str] = []
    for db in stores:
        sid = db.find_study(**key)
        if sid is None:
            continue
        created += [s["created"] for s in db.studies() if s["study_id"] == sid]
        for name, rid in rule_ids.items():
            for r in db.load(sid, rid, runs):
                records[name].setdefault(int(r["sample_index"]), r)
    if not created:
        raise InputError(
            f"none of the {len(stores)} stores holds the flights of seed {seed} under this "
            "capture model"
        )
    estimates = {}
    for name, rid in rule_ids.items():
        got = records[name]
        if len(got) != n:
            raise InputError(
                f"rule {name} ({rid}) has {len(got)} of the {n} flights of seed {seed} (runs "
                f"{start} to {start + n - 1}) stored; an analysis reads all of them"
            )
        estimates[name] = SuccessEstimate.from_outcomes(
            [got[i] for i in runs],
            rid,
            cqi_threshold=config.cqi.threshold,
            n_bootstrap=n_bootstrap,
            bootstrap_seed=seed,
            stop_reason="fixed budget",
        )
    return estimates, created


def _table(
    times: list[float], outcomes: dict[int, list[dict[str, Any]]], seed: int
) -> CloseTimeTable:
    indices = sorted(outcomes)
    success = np.array([[bool(o["success"]) for o in outcomes[i]] for i in indices])
    cqi = np.array([[float(o["cqi"]) for o in outcomes[i]] for i in indices])
    sampler = DoESampler()
    scenarios = np.array([sampler.scenario_for_run(seed, i).as_vector() for i in indices])
    return CloseTimeTable(np.array(times), success, cqi, np.array(indices), scenarios)
