"""The typed outcome table: one row per run, typed columns (:class:`OutcomeTable`).

Every study (a comparison's sections, a store's studies) ends in runs: a rule, a run identity
(study seed, sample index), the scenario, the verdict and its parts.  :class:`OutcomeTable`
holds them as columns (numpy arrays of one dtype each, listed with their units in
:data:`COLUMNS`), built from run records (:meth:`OutcomeTable.from_records`) or a result store
(:meth:`OutcomeTable.from_store`), and exported with :meth:`~OutcomeTable.to_pandas`,
:meth:`~OutcomeTable.to_parquet` (pyarrow) or :meth:`~OutcomeTable.to_csv`
(``tethernet export``).

Missing values: a run that never closed has ``close_time_s`` NaN; a float a record predates
(older outcome schemas) is NaN; a flag it predates is null (``pandas.BooleanDtype`` / a null
in Parquet); a missing text is ``""``.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["COLUMNS", "Column", "OutcomeTable"]


@dataclass(frozen=True)
class Column:
    """One column of the outcome table.

    :ivar name: column name (with its unit as a suffix where it has one).
    :ivar dtype: ``"str"``, ``"int64"``, ``"float64"``, ``"bool"`` (never missing) or
        ``"bool?"`` (null where the record predates it).
    :ivar doc: what it holds.
    """

    name: str
    dtype: str
    doc: str


#: The columns, in table order.
COLUMNS: tuple[Column, ...] = (
    Column("study", "str", "study name in the store (e.g. 'compare:doe')"),
    Column("rule_key", "str", "the rule's key in its study (the rule id when not known)"),
    Column("rule_kind", "str", "the rule's registered kind ('' when not known)"),
    Column("rule_id", "str", "the id the run is stored under, e.g. 'fixed:24.15'"),
    Column("seed", "int64", "study seed"),
    Column("sample_index", "int64", "run index within the study"),
    Column("distance_m", "float64", "target distance (m)"),
    Column("orientation_x_rad", "float64", "target Euler angle x (rad)"),
    Column("orientation_y_rad", "float64", "target Euler angle y (rad)"),
    Column("orientation_z_rad", "float64", "target Euler angle z (rad)"),
    Column("angular_velocity_x_rad_s", "float64", "target angular velocity x (rad/s)"),
    Column("angular_velocity_y_rad_s", "float64", "target angular velocity y (rad/s)"),
    Column("angular_velocity_z_rad_s", "float64", "target angular velocity z (rad/s)"),
    Column("success", "bool", "CQI below the threshold with the target enclosed"),
    Column("cqi", "float64", "Capture Quality Index (NaN: diverged)"),
    Column("volume_term", "float64", "CQI's volume term"),
    Column("area_term", "float64", "CQI's area term"),
    Column("position_term", "float64", "CQI's position term"),
    Column("target_contained", "bool?", "target enclosed by the net's hull"),
    Column("contained_fraction", "float64", "share of the target's volume inside the hull"),
    Column("cqi_only_success", "bool?", "the verdict without the containment guard"),
    Column("n_locked", "int64", "drawstring pairs locked (of 12)"),
    Column("close_time_s", "float64", "commanded close time (s; NaN: never closed)"),
    Column("close_start_time_s", "float64", "when closing started (s)"),
    Column("end_time_s", "float64", "end of the run (s)"),
    Column("premature", "bool?", "closed before the net reached the target"),
    Column("net_target_distance_at_close_m", "float64", "net-target distance at the close (m)"),
    Column("max_thread_penetration_m", "float64", "deepest thread penetration of the target (m)"),
    Column("diverged", "bool", "the simulation diverged"),
    Column("diverged_reason", "str", "why ('' when it did not)"),
    Column("cpu_time_s", "float64", "CPU time of the run (s)"),
    Column("wall_time_s", "float64", "wall time of the run (s)"),
)

_BY_NAME = {c.name: c for c in COLUMNS}
_REQUIRED = ("seed", "sample_index", "success", "diverged")


def _float(value: Any) -> float:
    return math.nan if value is None else float(value)


def _vector(scenario: Mapping[str, Any], name: str) -> list[float]:
    v = scenario.get(name)
    return [math.nan] * 3 if v is None else [float(x) for x in v]


def _row(
    record: Mapping[str, Any], study: str, key: str, kind: str, rule_id: str
) -> dict[str, Any]:
    """One record as a row (values of the columns' Python types)."""
    missing = [name for name in _REQUIRED if name not in record]
    if missing:
        raise ValueError(
            f"run record of rule {rule_id!r} has no {', '.join(missing)}: not a run outcome"
        )
    scenario = record.get("scenario") or {}
    ori = _vector(scenario, "orientation_rad")
    omega = _vector(scenario, "angular_velocity_rad_s")
    row: dict[str, Any] = {
        "study": study,
        "rule_key": key,
        "rule_kind": kind,
        "rule_id": rule_id,
        "distance_m": _float(scenario.get("distance_m")),
        "orientation_x_rad": ori[0],
        "orientation_y_rad": ori[1],
        "orientation_z_rad": ori[2],
        "angular_velocity_x_rad_s": omega[0],
        "angular_velocity_y_rad_s": omega[1],
        "angular_velocity_z_rad_s": omega[2],
    }
    for col in COLUMNS:
        if col.name in row:
            continue
        value = record.get(col.name)
        if col.dtype == "float64":
            row[col.name] = _float(value)
        elif col.dtype == "int64":
            row[col.name] = -1 if value is None else int(value)
        elif col.dtype == "bool":
            row[col.name] = bool(value)
        elif col.dtype == "bool?":
            row[col.name] = None if value is None else bool(value)
        else:
            row[col.name] = "" if value is None else str(value)
    return row


class OutcomeTable:
    """Runs as typed columns: ``table["cqi"]`` is a (n,) float64 array, ``table["success"]``
    a (n,) bool array, ``table["rule_id"]`` a (n,) array of str; :data:`COLUMNS` lists them
    with their dtypes and units.

    :param columns: name -> (n,) array for every column of :data:`COLUMNS` (converted to the
        column's dtype; ``"bool?"`` columns as object arrays of True / False / None).
    :raises ValueError: for a missing or unknown column, or columns of different lengths.
    """

    def __init__(self, columns: Mapping[str, Sequence[Any] | NDArray[Any]]) -> None:
        unknown = sorted(set(columns) - set(_BY_NAME))
        missing = [c.name for c in COLUMNS if c.name not in columns]
        if unknown or missing:
            raise ValueError(
                f"outcome table columns: unknown {unknown or 'none'}, missing {missing or 'none'}"
            )
        self._columns: dict[str, NDArray[Any]] = {}
        for col in COLUMNS:
            dtype = {"str": object, "bool?": object}.get(col.dtype, col.dtype)
            self._columns[col.name] = np.asarray(columns[col.name], dtype=dtype)
        lengths = {len(a) for a in self._columns.values()}
        if len(lengths) > 1:
            raise ValueError(f"outcome table columns have different lengths {sorted(lengths)}")

    @classmethod
    def from_records(
        cls,
        records: Iterable[Mapping[str, Any]],
        *,
        rule_id: str,
        study: str = "",
        rule_key: str | None = None,
        rule_kind: str = "",
    ) -> OutcomeTable:
        """The table of one rule's run records (``CaptureOutcome.to_dict()`` form, as in
        :attr:`reliability.SuccessEstimate.records` or :meth:`ResultStore.load`)."""
        key = rule_id if rule_key is None else rule_key
        rows = [_row(r, study, key, rule_kind, rule_id) for r in records]
        return cls({c.name: [row[c.name] for row in rows] for c in COLUMNS})

    @classmethod
    def from_store(cls, path: str | Path, *, study: str | None = None) -> OutcomeTable:
        """Every stored run of a :class:`~reliability.store.ResultStore` file (of the study
        named ``study`` only, when given), by study, rule id and sample index.

        :raises ValueError: when no study of the store has that name.
        """
        from reliability.store import ResultStore

        with ResultStore(path) as db:
            studies = [s for s in db.studies() if study is None or s["name"] == study]
            if study is not None and not studies:
                names = sorted({s["name"] for s in db.studies()})
                raise ValueError(
                    f"study = {study!r} is not in store {path}; its studies: "
                    f"{', '.join(map(str, names)) or 'none'}"
                )
            parts = [
                cls.from_records(db.load(s["study_id"], rid), rule_id=rid, study=str(s["name"]))
                for s in studies
                for rid in db.rules(s["study_id"])
            ]
        return cls.concat(parts)

    @classmethod
    def concat(cls, tables: Iterable[OutcomeTable]) -> OutcomeTable:
        """The rows of ``tables`` one after another."""
        tables = list(tables)
        return cls(
            {
                c.name: np.concatenate([t[c.name] for t in tables])
                if tables
                else np.empty(0, dtype=object)
                for c in COLUMNS
            }
        )

    def __len__(self) -> int:
        return len(self._columns["rule_id"])

    def __getitem__(self, name: str) -> NDArray[Any]:
        """The column ``name`` (a read-only view)."""
        try:
            view = self._columns[name].view()
        except KeyError:
            raise KeyError(f"no column {name!r}; columns: {', '.join(_BY_NAME)}") from None
        view.flags.writeable = False
        return view

    @property
    def column_names(self) -> tuple[str, ...]:
        """The column names, in table order."""
        return tuple(c.name for c in COLUMNS)

    def rows(self) -> list[dict[str, Any]]:
        """Every row as a dict of Python values (None for a null flag)."""
        out = []
        for i in range(len(self)):
            out.append({name: _python(self._columns[name][i]) for name in self.column_names})
        return out

    def select(self, **equal: Any) -> OutcomeTable:
        """The rows whose columns equal the given values, e.g.
        ``table.select(study="compare:doe", rule_key="policy")``.

        :raises KeyError: for an unknown column.
        """
        mask = np.ones(len(self), dtype=bool)
        for name, value in equal.items():
            mask &= np.asarray(self[name] == value, dtype=bool)
        return OutcomeTable({c.name: self._columns[c.name][mask] for c in COLUMNS})

    def records(self) -> list[dict[str, Any]]:
        """The rows as run records (the fields :class:`~reliability.SuccessEstimate` and the
        analyses read: identity, scenario, verdict, CQI, locks, close time, cost); NaN and
        null become None as in a stored record."""
        out = []
        for row in self.rows():
            rec = {k: (None if _blank(v) else v) for k, v in row.items()}
            rec["scenario"] = {
                "distance_m": row["distance_m"],
                "orientation_rad": [row[f"orientation_{a}_rad"] for a in "xyz"],
                "angular_velocity_rad_s": [row[f"angular_velocity_{a}_rad_s"] for a in "xyz"],
            }
            out.append(rec)
        return out

    def success_estimate(self, *, n_bootstrap: int = 2000, bootstrap_seed: int = 0) -> Any:
        """P[success] of the table's runs (:meth:`reliability.SuccessEstimate.from_outcomes`):
        the same numbers as an estimate of the stored records.

        :raises ValueError: when the table holds runs of several rules or studies (select one
            first), no run, or a run without the CQI-only verdict.
        """
        from reliability.estimate import SuccessEstimate

        for name in ("rule_id", "study"):
            values = sorted(set(self._columns[name]))
            if len(values) != 1:
                raise ValueError(
                    f"success_estimate needs the runs of one {name}, got {values[:5]}: select "
                    "one first"
                )
        if any(v is None for v in self._columns["cqi_only_success"]):
            raise ValueError("a run has no cqi_only_success (an old outcome schema)")
        return SuccessEstimate.from_outcomes(
            self.records(),
            str(self._columns["rule_id"][0]),
            n_bootstrap=n_bootstrap,
            bootstrap_seed=bootstrap_seed,
        )

    def to_pandas(self) -> Any:
        """A ``pandas.DataFrame`` with one dtype per column (``string``, ``int64``, ``float64``,
        ``bool``, nullable ``boolean`` for the ``"bool?"`` columns).

        :raises ImportError: with the install hint, when pandas is missing.
        """
        try:
            import pandas as pd  # type: ignore[import-untyped]
        except ImportError as err:  # pragma: no cover - pandas comes with the report extra
            raise ImportError(f"to_pandas needs pandas: pip install pandas ({err})") from None
        data = {}
        for col in COLUMNS:
            values = self._columns[col.name]
            dtype = {"str": "string", "bool?": "boolean"}.get(col.dtype, col.dtype)
            data[col.name] = pd.array(list(values) if dtype != col.dtype else values, dtype=dtype)
        return pd.DataFrame(data)

    def to_parquet(self, path: str | Path) -> Path:
        """Write the table as a Parquet file (pyarrow; the column dtypes kept, null flags as
        nulls).

        :raises ImportError: with the install hint, when pyarrow is missing.
        """
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError as err:  # pragma: no cover - pyarrow is in the report extra
            raise ImportError(
                f"Parquet export needs pyarrow: pip install 'tethernet[report]' ({err})"
            ) from None
        types = {
            "str": pa.string(),
            "int64": pa.int64(),
            "float64": pa.float64(),
            "bool": pa.bool_(),
            "bool?": pa.bool_(),
        }
        arrays = [
            pa.array([_python(v) for v in self._columns[c.name]], type=types[c.dtype])
            for c in COLUMNS
        ]
        out = Path(path)
        pq.write_table(pa.Table.from_arrays(arrays, names=list(self.column_names)), out)
        return out

    def to_csv(self, path: str | Path) -> Path:
        """Write the table as CSV (a header row; empty cells for NaN and null)."""
        out = Path(path)
        with out.open("w", newline="", encoding="utf-8") as fh:
            writer = csv.writer(fh)
            writer.writerow(self.column_names)
            for row in self.rows():
                writer.writerow(["" if _blank(v) else v for v in row.values()])
        return out


def _python(value: Any) -> Any:
    """A numpy scalar as its Python value."""
    return value.item() if isinstance(value, np.generic) else value


def _blank(value: Any) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value))
