"""The result store: capture runs persisted as they finish, in one SQLite file.

Schema (stdlib :mod:`sqlite3`, write-ahead log, one transaction per :meth:`ResultStore.add`)::

    studies(study_id TEXT PRIMARY KEY, name TEXT UNIQUE, config_json TEXT,
            package_version TEXT, created TEXT)
    runs(study_id, rule_id, sample_index, outcome_json,
         PRIMARY KEY (study_id, rule_id, sample_index))
    meta(key TEXT PRIMARY KEY, value TEXT)        -- outcome_schema, migrated_from
    flights(study_id, sample_index, observations BLOB,   -- counterfactual flights' sensors
            PRIMARY KEY (study_id, sample_index))

Outcome schema (``meta.outcome_schema``, :data:`OUTCOME_SCHEMA`): 2 adds the contained
fraction and the final-window series (``window``) to every outcome, from which
:func:`capture.cqi.rescore` re-scores a run under any convention.  A store without a ``meta``
table holds schema-1 outcomes: opening it migrates it (its runs are kept as they are and
``meta.migrated_from`` records 1; those runs have no series, and re-scoring them raises
:class:`capture.cqi.NotRescorableError` saying so).  A store of a newer schema is refused
(:class:`StoreFormatError`).

A *study* is everything that fixes the runs apart from the closing rule: the capture config,
the uncertainty model, the study seed, where the scenarios come from, the simulator and the
physics (MuJoCo version and model schema, :func:`capture.model.physics_version`).  Its
``study_id`` is a hash of exactly that (:func:`study_key`), so the runs of any number of
closing rules in one study are paired by sample index.  A study also has a *name* (default
``"default"``); opening a name with a different configuration is refused
(:class:`StudyMismatchError`) and nothing is written, so results of two configurations are
never mixed.  A study stored under another physics (or before the key recorded it: taken as
:data:`capture.model.LEGACY_PHYSICS`) with the same configuration is found under its stored id,
serves its runs and refuses new ones (:class:`PhysicsMismatchError`), so two physics are never
mixed either.  Runs are only ever inserted, never replaced.

**Several processes on one store** (issue 13): every write is an ``INSERT … ON CONFLICT DO
NOTHING`` in a ``BEGIN IMMEDIATE`` transaction with a 60 s busy timeout, so studies started
together register once, and a process that finds a run already stored by a twin process (the
same study, rule and sample index) skips it when it is the same run (every field but the
timings, :data:`capture.records.TIMING_FIELDS`, equal as canonical JSON, the contained
fraction and final-window series included) and refuses it, naming what differs, when it is
not.  A schema-1 store is migrated in the transaction that opens it for writing, so twin
processes migrate it once.

**Read-only stores**: an existing store is opened read-only (``mode=ro``; ``immutable=1`` in a
folder that cannot be written) and switched to read-write only when something must be
written; where it cannot be written, :meth:`ResultStore.require_writable` raises
:class:`ReadOnlyStoreError`, which studies call before running anything.  A read-only
schema-1 store is not migrated: its runs are served as stored (with a warning).

Example::

    with ResultStore("results.sqlite") as store:
        sid = store.open_study(config=cfg, uncertainty=cfg.uncertainty, seed=0,
                               scenario_source={"kind": "scenario", **Scenario().to_dict()})
        store.add(sid, "fixed:16.0", outcomes)
        done = store.completed(sid, "fixed:16.0")      # {0, 1, ...}
        store.export_csv("runs.csv")
"""

from __future__ import annotations

import contextlib
import csv
import datetime as _dt
import hashlib
import json
import os
import sqlite3
import stat
import time
import warnings
from collections.abc import Callable, Iterable, Mapping
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

from capture.config import CaptureConfig
from capture.model import LEGACY_PHYSICS, describe_physics, physics_version
from capture.records import physics_record
from capture.sim import CaptureOutcome
from capture.uncertainty import UncertaintyModel
from capture.validation import InputError
from reliability._lifetime import ClosesOnExit

__all__ = [
    "OUTCOME_SCHEMA",
    "PhysicsMismatchError",
    "ReadOnlyStoreError",
    "ResultStore",
    "StoreFormatError",
    "StudyMismatchError",
    "flatten_record",
    "package_version",
    "study_key",
]

#: Version of the stored outcome records (see the module docstring).
OUTCOME_SCHEMA = 2

#: Seconds a writer waits for another process's transaction before giving up.
BUSY_TIMEOUT_S = 60.0

#: Fields every stored outcome record has (what the estimates read; schema-1 records too).
REQUIRED_FIELDS = (
    "sample_index",
    "success",
    "cqi_only_success",
    "diverged",
    "cqi",
    "n_locked",
    "wall_time_s",
    "end_time_s",
)

_SCHEMA = """
CREATE TABLE IF NOT EXISTS studies (
    study_id TEXT PRIMARY KEY,
    name TEXT NOT NULL UNIQUE,
    config_json TEXT NOT NULL,
    package_version TEXT NOT NULL,
    created TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS runs (
    study_id TEXT NOT NULL REFERENCES studies(study_id),
    rule_id TEXT NOT NULL,
    sample_index INTEGER NOT NULL,
    outcome_json TEXT NOT NULL,
    PRIMARY KEY (study_id, rule_id, sample_index)
);
CREATE TABLE IF NOT EXISTS meta (
    key TEXT PRIMARY KEY,
    value TEXT
);
CREATE TABLE IF NOT EXISTS flights (
    study_id TEXT NOT NULL REFERENCES studies(study_id),
    sample_index INTEGER NOT NULL,
    observations BLOB NOT NULL,
    PRIMARY KEY (study_id, sample_index)
);
"""


def _stored_schema(conn: sqlite3.Connection, tables: set[str], path: Path) -> int | None:
    """The outcome schema of a store: None for a file without the store's tables yet, 1 for a
    store without a ``meta`` table (made before schema 2).

    :raises StoreFormatError: for a schema newer than :data:`OUTCOME_SCHEMA` (or unreadable).
    """
    if not {"studies", "runs"} <= tables:
        return None
    if "meta" not in tables:
        return 1
    row = conn.execute("SELECT value FROM meta WHERE key = 'outcome_schema'").fetchone()
    try:
        stored = 1 if row is None else int(row[0])
    except (TypeError, ValueError):
        raise StoreFormatError(
            f"{path}: meta.outcome_schema = {row[0]!r} is not an integer; give another --store file"
        ) from None
    if stored > OUTCOME_SCHEMA:
        raise StoreFormatError(
            f"{path} holds outcome schema {stored}, newer than this tethernet's "
            f"{OUTCOME_SCHEMA}; upgrade tethernet or give another --store file"
        )
    return stored


def _migration_warning(path: Path, n_old: int) -> None:
    warnings.warn(
        f"store {path}: migrated from outcome schema 1 to {OUTCOME_SCHEMA}; its "
        f"{n_old} earlier runs have no contained fraction or final-window series and "
        "cannot be re-scored under another convention",
        stacklevel=4,
    )


#: The first 16 bytes of every SQLite 3 database file.
SQLITE_HEADER = b"SQLite format 3\x00"


def check_store_path(path: str | Path) -> Path:
    """A store path that can be opened: an existing regular, readable file, or a new name in
    an existing folder that can be written.  Nothing is created.

    :raises StoreFormatError: (one line, naming the file) otherwise.
    """
    p = Path(path)
    if p.is_dir():
        raise StoreFormatError(f"store {p} is a directory; give a file name")
    if not p.parent.is_dir():
        raise StoreFormatError(f"store {p}: its folder {p.parent} does not exist")
    if p.exists():
        if not stat.S_ISREG(p.stat().st_mode):
            raise StoreFormatError(
                f"store {p} is not a regular file (a FIFO, device or socket); give an SQLite file"
            )
        if not os.access(p, os.R_OK):
            raise StoreFormatError(f"store {p} cannot be read (permission denied)")
        try:
            with p.open("rb") as fh:
                head = fh.read(len(SQLITE_HEADER))
        except OSError as err:
            raise StoreFormatError(f"store {p} cannot be read ({err.strerror or err})") from None
        if head and head != SQLITE_HEADER:  # (SQLite would take a short file for a new one)
            raise StoreFormatError(
                f"{p} is not a tethernet result store (not an SQLite file: it does not start "
                "with the SQLite header)"
            )
    elif not os.access(p.parent, os.W_OK | os.X_OK):
        raise ReadOnlyStoreError(
            f"store {p} cannot be created: its folder {p.parent} cannot be written"
        )
    return p


def _check_record(record: Mapping[str, Any], index: Any, where: str) -> None:
    """A stored outcome's key fields have their types, and its sample index is its row's."""

    def bad(field: str, want: str) -> StoreFormatError:
        return StoreFormatError(
            f"{where}, sample {index}: {field} = {record.get(field)!r} is not {want} (a damaged "
            "or edited store); use another --store file"
        )

    si = record["sample_index"]
    if not isinstance(si, int) or isinstance(si, bool) or not isinstance(index, int):
        raise bad("sample_index", "an integer")
    if si != index:
        raise bad("sample_index", f"the row's key {index}")
    for name in ("success", "cqi_only_success", "diverged"):
        v = record[name]
        if not (isinstance(v, bool) or (isinstance(v, int) and v in (0, 1))):
            raise bad(name, "true or false")
    for name in ("cqi", "wall_time_s", "end_time_s"):
        v = record[name]
        if v is not None and (not isinstance(v, int | float) or isinstance(v, bool)):
            raise bad(name, "a number")
    n = record["n_locked"]
    if not isinstance(n, int) or isinstance(n, bool) or n < 0:
        raise bad("n_locked", "a non-negative integer")


class StudyMismatchError(InputError):
    """A study name is already in the store with a different configuration."""


class ReadOnlyStoreError(InputError):
    """A store that cannot be written was asked to take new runs or a new study."""


class PhysicsMismatchError(InputError):
    """New runs refused: the study's stored runs were simulated under another physics
    (MuJoCo version or model schema, :func:`capture.model.physics_version`)."""


class StoreFormatError(InputError):
    """A stored row lacks what this version reads (written by another program or version)."""


def package_version() -> str:
    """Installed version of the ``tethernet`` distribution (``"unknown"`` if not installed)."""
    try:
        return version("tethernet")
    except PackageNotFoundError:  # pragma: no cover - running from a bare checkout
        return "unknown"


def study_key(
    *,
    config: CaptureConfig,
    uncertainty: UncertaintyModel,
    seed: int,
    scenario_source: Mapping[str, Any],
    simulator: str = "capture.sim.simulate",
    physics: Mapping[str, Any] | None = None,
) -> tuple[str, dict[str, Any]]:
    """``(study_id, description)`` of a study.

    :param config: capture configuration (its ``to_dict()`` is hashed).
    :param uncertainty: the noise model the runs use.
    :param seed: study seed.
    :param scenario_source: JSON-serialisable description of where run ``i``'s scenario comes
        from (a fixed scenario's dict, or the DoE bounds).
    :param simulator: :func:`reliability.runners.simulator_id` of the simulator.
    :param physics: the physics version the runs are simulated with (default the installed
        one, :func:`capture.model.physics_version`): the same config under another MuJoCo or
        model schema is another study, so a store never mixes runs of two physics.
    :return: a 16-hex-digit SHA-256 prefix of the canonical JSON of the description, and the
        description itself.
    """
    desc: dict[str, Any] = {
        "config": config.to_dict(),
        "uncertainty": uncertainty.to_dict(),
        "seed": int(seed),
        "scenarios": dict(scenario_source),
        "simulator": simulator,
        "physics": dict(physics if physics is not None else physics_version()),
    }
    return _hash_description(desc), desc


def _canonical(desc: Mapping[str, Any]) -> str:
    return json.dumps(desc, sort_keys=True, separators=(",", ":"), allow_nan=True)


def _hash_description(desc: Mapping[str, Any]) -> str:
    return hashlib.sha256(_canonical(desc).encode("utf-8")).hexdigest()[:16]


def _without_physics(desc: Mapping[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in desc.items() if k != "physics"}


def stored_physics(desc: Mapping[str, Any]) -> dict[str, Any]:
    """The physics a stored study's runs were simulated with: its description's ``physics``,
    or :data:`capture.model.LEGACY_PHYSICS` for studies stored before the key recorded it."""
    return dict(desc.get("physics", LEGACY_PHYSICS))


def flatten_record(record: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Flatten nested dicts/lists to ``"scenario.orientation_rad[0]"``-style columns."""
    out: dict[str, Any] = {}
    for key, value in record.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten_record(value, f"{name}."))
        elif isinstance(value, list | tuple):
            for i, v in enumerate(value):
                if isinstance(v, Mapping):
                    out.update(flatten_record(v, f"{name}[{i}]."))
                else:
                    out[f"{name}[{i}]"] = v
        else:
            out[name] = value
    return out


def _differences(old: Mapping[str, Any], new: Mapping[str, Any], limit: int = 3) -> str:
    a, b = flatten_record(old), flatten_record(new)
    diffs = [
        f"{k}: {a.get(k, '<absent>')!r} -> {b.get(k, '<absent>')!r}"
        for k in sorted(set(a) | set(b))
        if a.get(k, "<absent>") != b.get(k, "<absent>")
    ]
    more = f" and {len(diffs) - limit} more" if len(diffs) > limit else ""
    return "; ".join(diffs[:limit]) + more


def _as_record(outcome: CaptureOutcome | Mapping[str, Any]) -> dict[str, Any]:
    if isinstance(outcome, CaptureOutcome):
        return outcome.to_dict()
    if isinstance(outcome, Mapping):
        return dict(outcome)
    raise TypeError(f"expected a CaptureOutcome or a dict, got {type(outcome).__name__}")


def _set_wal(conn: sqlite3.Connection, attempts: int = 200) -> None:
    """Put the database in write-ahead-log mode (once per file; twin processes creating the
    same fresh file may find it locked for a moment, so retry)."""
    for attempt in range(attempts):
        try:
            if conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal":
                return
            conn.execute("PRAGMA journal_mode=WAL").fetchone()
            return
        except sqlite3.OperationalError as err:
            if "locked" not in str(err) or attempt == attempts - 1:
                raise
            time.sleep(0.01)


def _same_run(a: Mapping[str, Any], b: Mapping[str, Any]) -> bool:
    """Two records of one run agree in every field but the timings (wall and CPU time): the
    contained fraction and the final-window series (schema 2) included, a field one lacks
    counting as a difference.  Compared as canonical JSON text, so NaN (a diverged run's CQI,
    contained fraction or window values) equals NaN and floats must agree to the bit."""

    def text(r: Mapping[str, Any]) -> str:
        return json.dumps(physics_record(r), sort_keys=True, allow_nan=True)

    return text(a) == text(b)


class ResultStore(ClosesOnExit):
    """Capture runs of one or more studies in a SQLite file (created if missing).

    :param path: database file.

    Each :meth:`add` is one transaction: a study killed mid-way keeps every run it stored
    and no partial write.  An existing file is opened read-only until something has to be
    written (see the module docstring).  The store is a context manager (:meth:`close` on
    exit).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = check_store_path(path)
        self.read_only = False
        #: study id -> (name, stored physics, this physics) of studies that serve reads only
        self._foreign_physics: dict[str, tuple[str, dict[str, Any], dict[str, Any]]] = {}
        # SQLite may create the -wal / -shm files even to read a store it then refuses: such
        # files this call created are removed again, so that a refused store is left as it was.
        side = [self.path.with_name(self.path.name + s) for s in ("-wal", "-shm")]
        existed = {q for q in side if q.exists() or q.is_symlink()}
        try:
            self._open()
        except InputError:
            with contextlib.suppress(Exception):
                self._conn.close()
            for q in side:
                if q not in existed and q.is_file() and not q.is_symlink():
                    q.unlink(missing_ok=True)
            raise

    def _open(self) -> None:
        """Open the file (read-only first when it exists; see the module docstring)."""
        if self.path.exists():
            self._conn = self._connect(read_only=True)
            self.read_only = True
            tables = self._tables()
            self._check_tables(tables)
            try:
                stored = _stored_schema(self._conn, tables, self.path)
            except StoreFormatError:
                self._conn.close()
                raise
            if stored is None:
                # an empty file (perhaps just created by a twin process): add the schema
                if not self.writable:
                    self._conn.close()
                    raise ReadOnlyStoreError(
                        f"{self._read_only_message()} and holds no result store yet"
                    )
                self._open_writable()
            elif stored < OUTCOME_SCHEMA:
                if self.writable:
                    self._open_writable()  # migrates it
                else:
                    warnings.warn(
                        f"store {self.path}: outcome schema {stored} (before {OUTCOME_SCHEMA}) "
                        "and it cannot be written, so it is not migrated; its runs are served "
                        "as stored and cannot be re-scored under another convention",
                        stacklevel=2,
                    )
        else:
            self._open_writable()

    # ---- connections --------------------------------------------------------------------
    def _connect(self, *, read_only: bool) -> sqlite3.Connection:
        try:
            if read_only:
                from urllib.parse import quote

                immutable = "" if os.access(self.path.parent, os.W_OK) else "&immutable=1"
                uri = f"file:{quote(str(self.path.absolute()))}?mode=ro{immutable}"
                conn = sqlite3.connect(uri, uri=True, timeout=BUSY_TIMEOUT_S)
            else:
                conn = sqlite3.connect(str(self.path), timeout=BUSY_TIMEOUT_S)
            conn.isolation_level = None  # explicit BEGIN IMMEDIATE / COMMIT below
            conn.execute(f"PRAGMA busy_timeout = {int(BUSY_TIMEOUT_S * 1000)}")
            conn.execute("PRAGMA foreign_keys=ON")
            return conn
        except sqlite3.DatabaseError as err:
            raise StoreFormatError(f"{self.path} is not a tethernet result store ({err})") from None

    def _tables(self) -> set[str]:
        try:
            return {
                r[0]
                for r in self._conn.execute("SELECT name FROM sqlite_master WHERE type='table'")
            }
        except sqlite3.DatabaseError as err:
            self._conn.close()
            raise StoreFormatError(f"{self.path} is not a tethernet result store ({err})") from None

    def _check_tables(self, tables: set[str]) -> None:
        if tables and not {"studies", "runs"} <= tables:
            self._conn.close()
            raise StoreFormatError(
                f"{self.path} is an SQLite database but not a tethernet result store "
                f"(tables {sorted(tables)}); give another --store file"
            )

    def _open_writable(self) -> None:
        conn = self._connect(read_only=False)
        old: sqlite3.Connection | None = getattr(self, "_conn", None)
        self._conn = conn
        try:
            _set_wal(conn)
            conn.execute("PRAGMA synchronous=NORMAL")
            # The schema (and a schema-1 store's migration) in one transaction: a twin
            # process sees all of it or none, and only one of them migrates.
            conn.execute("BEGIN IMMEDIATE")
            try:
                tables = self._tables()
                self._check_tables(tables)
                stored = _stored_schema(conn, tables, self.path)
                for statement in _SCHEMA.split(";"):
                    if statement.strip():
                        conn.execute(statement)
                n_old = 0
                if stored != OUTCOME_SCHEMA:
                    n_old = conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
                    if stored == 1 and n_old:
                        conn.execute("INSERT OR REPLACE INTO meta VALUES ('migrated_from', '1')")
                    conn.execute(
                        "INSERT OR REPLACE INTO meta VALUES ('outcome_schema', ?)",
                        (str(OUTCOME_SCHEMA),),
                    )
            except BaseException:
                if conn.in_transaction:
                    conn.execute("ROLLBACK")
                raise
            conn.execute("COMMIT")
            if stored == 1 and n_old:
                _migration_warning(self.path, n_old)
        except sqlite3.OperationalError as err:
            conn.close()
            if old is not None:
                self._conn = old
            if self.writable and "readonly" not in str(err).lower():
                raise
            raise ReadOnlyStoreError(self._read_only_message(str(err))) from None
        except sqlite3.DatabaseError as err:
            conn.close()
            raise StoreFormatError(f"{self.path} is not a tethernet result store ({err})") from None
        except ValueError:  # not a store, or a newer outcome schema: unusable, close both
            conn.close()
            if old is not None:
                old.close()
            raise
        if old is not None:
            old.close()
        self.read_only = False

    def _read_only_message(self, detail: str = "") -> str:
        why = (
            "the file is read-only"
            if self.path.exists() and not os.access(self.path, os.W_OK)
            else f"its folder {self.path.parent} cannot be written"
            if not os.access(self.path.parent, os.W_OK)
            else detail or "it cannot be written"
        )
        return f"store {self.path} cannot be written ({why})"

    @property
    def writable(self) -> bool:
        """Whether the store could be written (its file and folder are writable)."""
        return os.access(self.path.parent, os.W_OK) and (
            not self.path.exists() or os.access(self.path, os.W_OK)
        )

    def require_writable(self, needed: str = "") -> None:
        """Switch to a read-write connection, or raise :class:`ReadOnlyStoreError` saying why
        (``needed``: what would have been written, for the message)."""
        if not self.read_only:
            return
        if not self.writable:
            what = f" and {needed}" if needed else ""
            raise ReadOnlyStoreError(
                f"{self._read_only_message()}{what}; copy it to a writable place (or make it "
                "writable) to add runs, or ask only for runs it holds"
            )
        self._open_writable()

    def _write(self, statements: Callable[[sqlite3.Connection], Any], needed: str) -> Any:
        """Run ``statements`` in one ``BEGIN IMMEDIATE`` transaction (rolled back on error)."""
        self.require_writable(needed)
        conn = self._conn
        try:
            conn.execute("BEGIN IMMEDIATE")
        except sqlite3.OperationalError as err:
            if "readonly" in str(err) or "read-only" in str(err):
                raise ReadOnlyStoreError(self._read_only_message(str(err))) from None
            raise
        try:
            result = statements(conn)
        except BaseException:
            conn.execute("ROLLBACK")
            raise
        conn.execute("COMMIT")
        return result

    # ---- studies ------------------------------------------------------------------------
    def open_study(
        self,
        *,
        config: CaptureConfig,
        uncertainty: UncertaintyModel,
        seed: int,
        scenario_source: Mapping[str, Any],
        simulator: str = "capture.sim.simulate",
        name: str = "default",
    ) -> str:
        """Register (or find) a study; returns its ``study_id``.  Safe to call from several
        processes at once: the study is registered once.

        :raises StudyMismatchError: if ``name`` is already stored with a different
            configuration (the message lists what differs); nothing is written then.
        :raises ReadOnlyStoreError: if the study is new and the store cannot be written.
        """
        sid, desc = self._study_key(config, uncertainty, seed, scenario_source, simulator, name)
        found = self._find_study(sid, desc, name)
        if found is None:
            created = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
            row = (sid, name, json.dumps(desc, sort_keys=True), package_version(), created)
            self._write(
                lambda c: c.execute(
                    "INSERT INTO studies VALUES (?, ?, ?, ?, ?) ON CONFLICT DO NOTHING", row
                ),
                needed=f"study {name!r} is not in it",
            )
            # A twin process may have registered the name first: check it as stored.
            found = self._find_study(sid, desc, name)
        return found if found is not None else sid

    def find_study(
        self,
        *,
        config: CaptureConfig,
        uncertainty: UncertaintyModel,
        seed: int,
        scenario_source: Mapping[str, Any],
        simulator: str = "capture.sim.simulate",
        name: str = "default",
    ) -> str | None:
        """The ``study_id`` of a study already stored (as :meth:`open_study` would return it),
        or None; writes nothing, so it reads a store it may not change.

        :raises StudyMismatchError: if ``name`` is stored with a different configuration.
        """
        sid, desc = self._study_key(config, uncertainty, seed, scenario_source, simulator, name)
        return self._find_study(sid, desc, name)

    @staticmethod
    def _study_key(
        config: CaptureConfig,
        uncertainty: UncertaintyModel,
        seed: int,
        scenario_source: Mapping[str, Any],
        simulator: str,
        name: str,
    ) -> tuple[str, dict[str, Any]]:
        if not isinstance(name, str) or not name.strip():
            raise InputError(f"study name = {name!r} must be a non-empty string (--study)")
        return study_key(
            config=config,
            uncertainty=uncertainty,
            seed=seed,
            scenario_source=scenario_source,
            simulator=simulator,
        )

    def _note_physics(self, sid: str, name: str, stored: Mapping[str, Any]) -> None:
        """Remember a study whose stored physics is not this one: it serves reads only."""
        current = physics_version()
        if dict(stored) != current:
            self._foreign_physics[sid] = (name, dict(stored), current)

    def _find_study(self, sid: str, desc: Mapping[str, Any], name: str) -> str | None:
        """The stored id of the study ``desc`` (under ``name`` or another name), or None;
        raises on a name stored with another configuration.

        A study stored under another physics (or before the key recorded it) with the same
        configuration is the same study: its id is returned and it is marked read-only for new
        runs (:meth:`require_runnable`)."""
        row = self._conn.execute(
            "SELECT study_id, config_json, package_version FROM studies WHERE name = ?", (name,)
        ).fetchone()
        if row is not None:
            stored_desc = json.loads(row[1])
            if _canonical(_without_physics(stored_desc)) != _canonical(_without_physics(desc)):
                n_runs = self._conn.execute(
                    "SELECT COUNT(*) FROM runs WHERE study_id = ?", (row[0],)
                ).fetchone()[0]
                raise StudyMismatchError(
                    f"store {self.path}: study {name!r} (id {row[0]}, {n_runs} runs) was run "
                    f"with a different configuration than this one (id {sid}): "
                    f"{_differences(_without_physics(stored_desc), _without_physics(desc))}; "
                    "nothing was written. Use the original configuration to resume, or another "
                    "store file or study name"
                )
            self._note_physics(row[0], name, stored_physics(stored_desc))
            if row[2] != package_version():
                warnings.warn(
                    f"store {self.path}: study {name!r} was started with tethernet {row[2]}, "
                    f"this is {package_version()}",
                    stacklevel=3,
                )
            return str(row[0])
        # The same study under another name: this physics' id, or the id it had before the
        # key recorded the physics.
        for candidate in (sid, _hash_description(_without_physics(desc))):
            other = self._conn.execute(
                "SELECT name, config_json FROM studies WHERE study_id = ?", (candidate,)
            ).fetchone()
            if other is not None:
                self._note_physics(candidate, other[0], stored_physics(json.loads(other[1])))
                return candidate
        return None

    def require_runnable(self, study_id: str, needed: str = "") -> None:
        """Check that new runs of ``study_id`` may be added, before any is simulated: the
        study's stored physics is this one and the store can be written.

        :raises PhysicsMismatchError: naming both physics versions, when the study's runs were
            simulated under another MuJoCo version or model schema (its runs are still served
            by :meth:`load`, so its reports regenerate).
        :raises ReadOnlyStoreError: if the store cannot be written.
        """
        foreign = self._foreign_physics.get(study_id)
        if foreign is not None:
            name, stored, current = foreign
            what = f" ({needed})" if needed else ""
            raise PhysicsMismatchError(
                f"store {self.path}: study {name!r} was simulated under "
                f"{describe_physics(stored)} and this is {describe_physics(current)}: its runs "
                f"are served as stored, but new runs{what} would mix two physics; run them in "
                "another --store file or study name"
            )
        self.require_writable(needed)

    def studies(self) -> list[dict[str, Any]]:
        """Every study: id, name, description (config etc.), package version, creation time."""
        rows = self._conn.execute(
            "SELECT study_id, name, config_json, package_version, created FROM studies "
            "ORDER BY created, study_id"
        ).fetchall()
        return [
            {
                "study_id": r[0],
                "name": r[1],
                "description": json.loads(r[2]),
                "package_version": r[3],
                "created": r[4],
            }
            for r in rows
        ]

    def rules(self, study_id: str) -> list[str]:
        """The closing-rule ids that have runs in ``study_id``."""
        rows = self._conn.execute(
            "SELECT DISTINCT rule_id FROM runs WHERE study_id = ? ORDER BY rule_id", (study_id,)
        )
        return [r[0] for r in rows]

    # ---- runs ---------------------------------------------------------------------------
    def completed(self, study_id: str, rule_id: str) -> set[int]:
        """Sample indices stored for (study, rule)."""
        rows = self._conn.execute(
            "SELECT sample_index FROM runs WHERE study_id = ? AND rule_id = ?", (study_id, rule_id)
        )
        return {int(r[0]) for r in rows}

    def load(
        self, study_id: str, rule_id: str, indices: Iterable[int] | None = None
    ) -> list[dict[str, Any]]:
        """Stored outcome records (``CaptureOutcome.to_dict()`` form), by sample index.

        :param indices: only these sample indices (None: all).
        """
        rows = self._conn.execute(
            "SELECT sample_index, outcome_json FROM runs WHERE study_id = ? AND rule_id = ? "
            "ORDER BY sample_index",
            (study_id, rule_id),
        ).fetchall()
        wanted = None if indices is None else {int(i) for i in indices}
        out = []
        for index, text in rows:
            if wanted is not None and int(index) not in wanted:
                continue
            try:
                record = json.loads(text)
            except json.JSONDecodeError as err:
                raise StoreFormatError(
                    f"store {self.path}: study {study_id}, rule {rule_id!r}, sample {index}: "
                    f"the stored outcome is not JSON ({err})"
                ) from None
            missing = [
                f for f in REQUIRED_FIELDS if not isinstance(record, dict) or f not in record
            ]
            if missing:
                raise StoreFormatError(
                    f"store {self.path}: study {study_id}, rule {rule_id!r}, sample {index}: "
                    f"the stored run lacks {', '.join(missing)} (written by another program or "
                    "version); use another --store file, or delete that rule's runs to rerun them"
                )
            _check_record(record, index, f"store {self.path}: study {study_id}, rule {rule_id!r}")
            out.append(record)
        return out

    def add(
        self,
        study_id: str,
        rule_id: str,
        outcomes: Iterable[CaptureOutcome | Mapping[str, Any]],
    ) -> int:
        """Insert runs in one transaction; returns how many were new.

        A run already stored (by a twin process running the same study) is skipped when it
        is the same run (every field but the timings) and refused when it differs.

        :raises ValueError: if a stored run differs from the new one, a sample index is
            repeated in the batch or the study is unknown; nothing of the batch is written.
        :raises ReadOnlyStoreError: if the store cannot be written.
        """
        records = [_as_record(o) for o in outcomes]
        if records:
            self.require_runnable(study_id, f"{len(records)} runs of rule {rule_id!r}")
        rows = [
            (study_id, rule_id, int(r["sample_index"]), json.dumps(r, allow_nan=True))
            for r in records
        ]
        where = f"store {self.path}: study {study_id!r}, rule {rule_id!r}"
        indices = [r[2] for r in rows]
        repeated = sorted({i for i in indices if indices.count(i) > 1})
        if repeated:
            raise ValueError(
                f"{where}: sample indices {repeated[:10]} are repeated in the batch; nothing of "
                "this batch was written"
            )
        if not rows:
            return 0

        def insert(conn: sqlite3.Connection) -> int:
            if (
                conn.execute("SELECT 1 FROM studies WHERE study_id = ?", (study_id,)).fetchone()
                is None
            ):
                raise ValueError(
                    f"{where}: the study is unknown (register it with open_study first); "
                    "nothing of this batch was written"
                )
            new = 0
            for row in rows:
                cur = conn.execute(
                    "INSERT INTO runs VALUES (?, ?, ?, ?) ON CONFLICT DO NOTHING", row
                )
                if cur.rowcount == 1:
                    new += 1
                    continue
                stored = conn.execute(
                    "SELECT outcome_json FROM runs WHERE study_id = ? AND rule_id = ? "
                    "AND sample_index = ?",
                    row[:3],
                ).fetchone()[0]
                old, fresh = json.loads(stored), json.loads(row[3])
                if not _same_run(old, fresh):
                    raise ValueError(
                        f"{where}: sample index {row[2]} is already stored with a different "
                        f"outcome ({_differences(old, fresh)}); nothing of this batch was "
                        "written. Another program or version wrote this store: use another "
                        "--store file"
                    )
            return new

        return int(
            self._write(insert, needed=f"{len(rows)} runs of rule {rule_id!r} are not in it")
        )

    def count(self, study_id: str | None = None) -> int:
        """Number of stored runs (of one study, or all)."""
        if study_id is None:
            return int(self._conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0])
        return int(
            self._conn.execute(
                "SELECT COUNT(*) FROM runs WHERE study_id = ?", (study_id,)
            ).fetchone()[0]
        )

    # ---- export -------------------------------------------------------------------------
    def rows(self, study_id: str | None = None) -> list[dict[str, Any]]:
        """Flat rows (study, rule, then every outcome field flattened) for export."""
        names = {s["study_id"]: s["name"] for s in self.studies()}
        query = "SELECT study_id, rule_id, sample_index, outcome_json FROM runs"
        params: tuple[Any, ...] = ()
        if study_id is not None:
            query += " WHERE study_id = ?"
            params = (study_id,)
        query += " ORDER BY study_id, rule_id, sample_index"
        out = []
        for sid, rule, _idx, text in self._conn.execute(query, params):
            row: dict[str, Any] = {"study_id": sid, "study_name": names.get(sid), "rule_id": rule}
            row.update(flatten_record(json.loads(text)))
            out.append(row)
        return out

    def export_csv(self, path: str | Path, study_id: str | None = None) -> int:
        """Write runs as CSV (one row per run, flattened columns); returns the row count."""
        rows = self.rows(study_id)
        columns: dict[str, None] = {}
        for r in rows:
            columns.update(dict.fromkeys(r))
        with open(path, "w", newline="", encoding="utf-8") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(columns))
            writer.writeheader()
            writer.writerows(rows)
        return len(rows)

    def export_parquet(self, path: str | Path, study_id: str | None = None) -> int:
        """Write runs as Parquet (needs pyarrow); returns the row count."""
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError as err:
            raise ImportError(
                "export_parquet needs pyarrow: pip install 'tethernet[report]' (or pyarrow)"
            ) from err
        rows = self.rows(study_id)
        columns: dict[str, None] = {}
        for r in rows:
            columns.update(dict.fromkeys(r))
        table = pa.Table.from_pylist([{c: r.get(c) for c in columns} for r in rows])
        pq.write_table(table, str(path))
        return len(rows)

    # ---- lifetime -----------------------------------------------------------------------
    # ---- flights ------------------------------------------------------------------------
    def add_flight(self, study_id: str, sample_index: int, observations: bytes) -> bool:
        """Store a flight's recorded observations (an opaque, compressed blob:
        :func:`reliability.flights.pack_observations`); returns whether it was new.  A flight
        already stored is kept as it is (the same run gives the same observations)."""

        def insert(conn: sqlite3.Connection) -> bool:
            cur = conn.execute(
                "INSERT INTO flights VALUES (?, ?, ?) ON CONFLICT DO NOTHING",
                (study_id, int(sample_index), sqlite3.Binary(observations)),
            )
            return cur.rowcount == 1

        self.require_runnable(study_id, f"the observations of flight {sample_index}")
        return bool(self._write(insert, needed=f"flight {sample_index} is not in it"))

    def flight(self, study_id: str, sample_index: int) -> bytes | None:
        """A flight's stored observations blob, or None (also for a store from before flights
        were stored)."""
        if "flights" not in self._tables():
            return None
        row = self._conn.execute(
            "SELECT observations FROM flights WHERE study_id = ? AND sample_index = ?",
            (study_id, int(sample_index)),
        ).fetchone()
        return None if row is None else bytes(row[0])

    def flights(self, study_id: str) -> set[int]:
        """Sample indices whose observations are stored for ``study_id``."""
        if "flights" not in self._tables():
            return set()
        rows = self._conn.execute(
            "SELECT sample_index FROM flights WHERE study_id = ?", (study_id,)
        )
        return {int(r[0]) for r in rows}

    def close(self) -> None:
        """Close the database connection."""
        self._conn.close()

    def __repr__(self) -> str:
        return f"ResultStore({str(self.path)!r})"
