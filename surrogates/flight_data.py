"""Training data for closing rules learned from counterfactual flights (issue 33).

A dense close-time table (:func:`reliability.flights.build_table`) gives, for N flights and a
grid of T close times, whether closing there captures the target; its store also holds each
flight's observations at every 0.1 s decision instant (:func:`reliability.flights.
pack_observations`).  :class:`TrainingFlights` joins the two: for every flight, the outcome of
closing at each grid time *and* what the sensors showed at that instant, which is the whole
input of a rule learned from flights (:mod:`surrogates.learned_rules`).

**Only observations.** Every feature (:func:`instant_features`) is computed from the 26-float
observation vector a policy sees (seed Table 2 with seed Table 5 noise,
:meth:`capture.records.Observation.as_vector`, the layout of
:data:`reliability.flights.OBSERVATION_COLUMNS`), never from the simulator's hidden state:

========================  ====================================================================
feature                   definition (units)
========================  ====================================================================
``time_s``                the decision instant (s)
``gap_m``                 observed target z minus the mean observed corner-mass z (m): how far
                          the net's mouth still is from the target along the launch axis
``opening_m``             mean distance of the 4 observed corner masses from their centroid (m)
``offset_m``              distance in x-y of the observed target from the corners' centroid (m)
``tilt_now_rad``          observed target Euler angle x at this instant (rad)
``distance0_m``           norm of the target position observed at launch (t = 0) (m)
``tilt0_rad``             observed Euler angle x at launch (rad)
``spin_y0_rad_s``         observed angular velocity y at launch (rad/s)
``spin_z0_rad_s``         observed angular velocity z at launch (rad/s)
========================  ====================================================================

The last four are the launch-time scenario estimate
(:func:`surrogates.features.observation_features` with the DoE's free dimensions), the input
of the contextual and scenario-aware rules.  The features are computed by the same numpy code
from a stored table and from a live observation (one row), so a rule decides bit for bit the
same on both.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from capture.config import CaptureConfig
from capture.uncertainty import UncertaintyModel
from capture.validation import InputError
from reliability.flight_tables import CloseTimeTable
from reliability.flights import (
    OBSERVATION_COLUMNS,
    build_table,
    flights_study,
    unpack_observations,
)
from reliability.store import ResultStore

__all__ = [
    "FEATURE_NAMES",
    "LAUNCH_FEATURE_NAMES",
    "OBSERVATION_WIDTH",
    "TrainingFlights",
    "instant_features",
    "launch_features",
    "observation_matrix",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Floats in one observation vector (26).
OBSERVATION_WIDTH = sum(w for _, w in OBSERVATION_COLUMNS)

#: The launch-time scenario estimate (from the observation at t = 0).
LAUNCH_FEATURE_NAMES: tuple[str, ...] = (
    "distance0_m",
    "tilt0_rad",
    "spin_y0_rad_s",
    "spin_z0_rad_s",
)

#: Every feature of a decision instant, in :func:`instant_features` column order.
FEATURE_NAMES: tuple[str, ...] = (
    "time_s",
    "gap_m",
    "opening_m",
    "offset_m",
    "tilt_now_rad",
    *LAUNCH_FEATURE_NAMES,
)

# column offsets in the 26-float vector
_TIME, _POS, _ORI, _ANG, _CORNERS = 0, 1, 4, 7, 10


def observation_matrix(columns: dict[str, FloatArray]) -> FloatArray:
    """(K, 26) observation vectors from :func:`reliability.flights.unpack_observations`'s
    columns (the layout of :meth:`capture.records.Observation.as_vector`)."""
    k = int(np.asarray(columns["time_s"]).shape[0])
    parts = [
        np.asarray(columns[name], dtype=np.float64).reshape(k, w) for name, w in OBSERVATION_COLUMNS
    ]
    return np.concatenate(parts, axis=1) if k else np.zeros((0, OBSERVATION_WIDTH))


def launch_features(launch: FloatArray) -> FloatArray:
    """(4,) launch-time scenario estimate (:data:`LAUNCH_FEATURE_NAMES`) from the (26,)
    observation at t = 0: observed distance (m), tilt (rad), spin y and z (rad/s)."""
    v = np.asarray(launch, dtype=np.float64).reshape(OBSERVATION_WIDTH)
    pos = v[_POS : _POS + 3]
    distance = np.sqrt(pos[0] * pos[0] + pos[1] * pos[1] + pos[2] * pos[2])
    return np.array([distance, v[_ORI], v[_ANG + 1], v[_ANG + 2]], dtype=np.float64)


def instant_features(rows: FloatArray, launch: FloatArray) -> FloatArray:
    """(K, 9) features (:data:`FEATURE_NAMES`) of K decision instants of one flight.

    :param rows: (K, 26) observation vectors at the instants.
    :param launch: (26,) the flight's observation at t = 0.
    """
    x = np.asarray(rows, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != OBSERVATION_WIDTH:
        raise ValueError(f"rows has shape {x.shape}; it must be (K, {OBSERVATION_WIDTH})")
    corners = x[:, _CORNERS : _CORNERS + 12].reshape(-1, 4, 3)
    centroid = (corners[:, 0] + corners[:, 1] + corners[:, 2] + corners[:, 3]) / 4.0
    d = corners - centroid[:, None, :]
    radius = np.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2 + d[..., 2] ** 2)
    opening = (radius[:, 0] + radius[:, 1] + radius[:, 2] + radius[:, 3]) / 4.0
    gap = x[:, _POS + 2] - centroid[:, 2]
    offset = np.sqrt((x[:, _POS] - centroid[:, 0]) ** 2 + (x[:, _POS + 1] - centroid[:, 1]) ** 2)
    start = np.broadcast_to(launch_features(launch), (x.shape[0], len(LAUNCH_FEATURE_NAMES)))
    return np.column_stack([x[:, _TIME], gap, opening, offset, x[:, _ORI], start])


@dataclass(frozen=True, eq=False)
class TrainingFlights:
    """A dense close-time table with each flight's observations at its grid instants.

    :param table: the outcomes, (N flights, T grid times).
    :param observations: (N, T, 26) the observation vector at each grid instant (NaN where
        the flight diverged before that instant, so no rule can decide there).
    :param launch: (N, 26) each flight's observation at t = 0.
    :param provenance: JSON-able id of the table (seed, sample indices, grid, store study
        ids); recorded in every rule learned from it.
    """

    table: CloseTimeTable
    observations: FloatArray
    launch: FloatArray
    provenance: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n, t = self.table.success.shape
        obs = np.asarray(self.observations, dtype=np.float64)
        if obs.shape != (n, t, OBSERVATION_WIDTH):
            raise ValueError(
                f"observations has shape {obs.shape}; it must be ({n}, {t}, {OBSERVATION_WIDTH})"
            )
        launch = np.asarray(self.launch, dtype=np.float64)
        if launch.shape != (n, OBSERVATION_WIDTH) or not np.all(np.isfinite(launch)):
            raise ValueError(
                f"launch has shape {launch.shape}; it must be ({n}, {OBSERVATION_WIDTH}), finite"
            )
        object.__setattr__(self, "observations", obs)
        object.__setattr__(self, "launch", launch)

    @property
    def n_flights(self) -> int:
        return self.table.n_flights

    @property
    def close_times_s(self) -> FloatArray:
        return self.table.close_times_s

    @property
    def available(self) -> BoolArray:
        """(N, T) whether the flight was intact (observed) at each grid instant."""
        return np.all(np.isfinite(self.observations), axis=2)

    def features(self) -> FloatArray:
        """(N, T, 9) :func:`instant_features` at every grid instant (NaN where unavailable)."""
        return np.stack(
            [instant_features(self.observations[i], self.launch[i]) for i in range(self.n_flights)]
        )

    def launch_features(self) -> FloatArray:
        """(N, 4) each flight's launch-time scenario estimate."""
        return np.stack([launch_features(row) for row in self.launch])

    def subset(
        self, rows: Sequence[int] | NDArray[np.int64], *, resample: bool = False
    ) -> TrainingFlights:
        """The flights ``rows`` (positions, not sample indices), provenance noting them.

        :param resample: rows may repeat (a bootstrap resample): the copies are numbered
            0 .. len(rows)-1 and the provenance keeps the original indices.
        """
        r = np.asarray(rows, dtype=np.int64)
        if r.size == 0:
            raise ValueError("subset needs at least one flight")
        t = self.table
        original = [int(i) for i in t.sample_indices[r]]
        table = CloseTimeTable(
            t.close_times_s,
            t.success[r],
            t.cqi[r],
            np.arange(r.size) if resample else t.sample_indices[r],
            None if t.scenarios is None else t.scenarios[r],
        )
        prov = dict(self.provenance)
        prov["sample_indices"] = original
        if resample:
            prov["resampled"] = True
        return TrainingFlights(table, self.observations[r], self.launch[r], prov)

    def first(self, k: int) -> TrainingFlights:
        """The first ``k`` flights (in the table's order: by sample index)."""
        if not 1 <= k <= self.n_flights:
            raise ValueError(
                f"k = {k!r} is outside the allowed range [1, {self.n_flights}] (flights)"
            )
        return self.subset(np.arange(k))

    # ---- building ---------------------------------------------------------------------
    @classmethod
    def from_columns(
        cls,
        table: CloseTimeTable,
        columns: Sequence[dict[str, FloatArray]],
        provenance: dict[str, Any] | None = None,
        *,
        control_interval_s: float = 0.1,
    ) -> TrainingFlights:
        """From a table and each flight's unpacked observation columns (one dict a flight, in
        the table's order; instant k at t = k × ``control_interval_s``).

        :raises InputError: if a flight's observations do not start at t = 0 or a grid time
            is not a decision instant.
        """
        times = table.close_times_s
        ks = np.rint(times / control_interval_s).astype(np.int64)
        if np.any(np.abs(ks * control_interval_s - times) > 1e-6):
            raise InputError(
                f"close_times_s {times.tolist()} are not all decision instants "
                f"(every {control_interval_s:g} s)"
            )
        if len(columns) != table.n_flights:
            raise InputError(
                f"{len(columns)} flights' observations for a table of {table.n_flights}"
            )
        obs = np.full((table.n_flights, times.size, OBSERVATION_WIDTH), np.nan)
        launch = np.zeros((table.n_flights, OBSERVATION_WIDTH))
        for i, cols in enumerate(columns):
            m = observation_matrix(cols)
            if m.shape[0] == 0 or abs(m[0, _TIME]) > 1e-9:
                raise InputError(
                    f"flight {int(table.sample_indices[i])}: its observations do not start at t = 0"
                )
            launch[i] = m[0]
            have = ks < m.shape[0]
            obs[i, have] = m[ks[have]]
            if np.any(np.abs(obs[i, have, _TIME] - times[have]) > 1e-6):
                raise InputError(
                    f"flight {int(table.sample_indices[i])}: observation times are off the grid"
                )
        return cls(table, obs, launch, dict(provenance or {}))

    @classmethod
    def from_stores(
        cls,
        stores: Sequence[str | Path],
        seed: int,
        close_times_s: Sequence[float],
        n: int,
        *,
        start: int = 0,
        config: CaptureConfig | None = None,
        uncertainty: UncertaintyModel | None = None,
        study: str = "default",
    ) -> TrainingFlights:
        """Read DoE flights ``start .. start+n-1`` of ``seed`` from table stores (read only;
        nothing is flown: every flight must be complete in one of them).

        :param config: the table's capture model (default seed Table 1).
        :param uncertainty: its noise model (default ``config.uncertainty``).
        :raises InputError: if a flight is in none of the stores.
        """
        config = config if config is not None else CaptureConfig()
        uncertainty = uncertainty if uncertainty is not None else config.uncertainty
        dbs = [ResultStore(p) for p in stores]  # opened read-only; nothing is written
        try:
            table = build_table(
                close_times_s,
                n,
                seed,
                start=start,
                config=config,
                uncertainty=uncertainty,
                read_stores=dbs,
                study=study,
            )
            columns: list[dict[str, FloatArray]] = []
            study_ids: list[str] = []
            key = flights_study(seed, config, uncertainty, study)
            for i in table.sample_indices.tolist():
                blob = None
                for db in dbs:
                    sid = db.find_study(**key)
                    if sid is not None and (blob := db.flight(sid, int(i))) is not None:
                        if sid not in study_ids:
                            study_ids.append(sid)
                        break
                if blob is None:
                    raise InputError(f"flight {i} of seed {seed}: no stored observations")
                columns.append(unpack_observations(blob))
        finally:
            for db in dbs:
                db.close()
        provenance = {
            "seed": int(seed),
            "sample_indices": [int(i) for i in table.sample_indices],
            "close_times_s": [float(t) for t in table.close_times_s],
            "study": study,
            "study_ids": study_ids,
            "stores": [Path(p).name for p in stores],
        }
        return cls.from_columns(
            table, columns, provenance, control_interval_s=config.sim.control_interval_s
        )
