"""Result stores under concurrency and on read-only media (issue 13): processes started
together on one fresh store all succeed, lose and duplicate nothing and agree with a serial
run; a read-only store serves what it holds and refuses new runs before any simulation."""

from __future__ import annotations

import json
import os
import sqlite3
import stat
import subprocess
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from capture.scenario import Scenario
from reliability import MonteCarlo, ResultStore, estimate
from reliability.store import OUTCOME_SCHEMA, ReadOnlyStoreError, StoreFormatError
from reliability.synthetic import BernoulliSimulator

N_PROCESSES = 4
ROUNDS = 20
N_RUNS = 12
RULES = (16.0, 16.0, 18.0, 18.0)  # two processes on the same rule, two on another
SIM = BernoulliSimulator(p=0.6, p_by_rule=((18.0, 0.3),))

_WORKER = textwrap.dedent(
    """
    import json, os, sys, time
    from capture.scenario import Scenario
    from reliability import MonteCarlo, estimate
    from reliability.synthetic import BernoulliSimulator

    folder, me, rule, rounds, n_proc, n_runs = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), \\
        int(sys.argv[4]), int(sys.argv[5]), int(sys.argv[6])
    sim = BernoulliSimulator(p=0.6, p_by_rule=((18.0, 0.3),))
    out = []
    for k in range(rounds):
        # file barrier: every process starts round k at the same moment, on a fresh store
        open(os.path.join(folder, f"ready-{k}-{me}"), "w").close()
        give_up = time.monotonic() + 30.0  # a twin that died must not hang the test
        while sum(n.startswith(f"ready-{k}-") for n in os.listdir(folder)) < n_proc:
            if time.monotonic() > give_up:
                sys.exit(f"round {k}: the other processes never arrived")
            time.sleep(0.0005)
        mc = MonteCarlo(simulator=sim, store=os.path.join(folder, f"round-{k}.sqlite"))
        est = estimate(rule, Scenario(), n_runs, seed=7, n_bootstrap=0, mc=mc)
        out.append([[r["sample_index"], r["success"], r["cqi"]] for r in est.records])
    print(json.dumps(out))
    """
)


def _physics(records: Any) -> list[list[Any]]:
    return [[r["sample_index"], r["success"], r["cqi"]] for r in records]


@pytest.mark.slow  # 4 processes, 20 rounds
def test_processes_started_together_on_one_fresh_store(tmp_path: Path) -> None:
    script = tmp_path / "worker.py"
    script.write_text(_WORKER)
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                *(str(a) for a in (script, tmp_path, i, rule, ROUNDS, N_PROCESSES, N_RUNS)),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for i, rule in enumerate(RULES)
    ]
    outputs = [proc.communicate(timeout=120) for proc in procs]
    for proc, (_, err) in zip(procs, outputs, strict=True):
        assert proc.returncode == 0, err[-3000:]
    results = [json.loads(out) for out, _ in outputs]
    serial = {
        rule: _physics(
            estimate(
                rule, Scenario(), N_RUNS, seed=7, n_bootstrap=0, mc=MonteCarlo(simulator=SIM)
            ).records
        )
        for rule in set(RULES)
    }
    for rounds, rule in zip(results, RULES, strict=True):
        assert len(rounds) == ROUNDS
        for records in rounds:
            assert records == serial[rule]
    for k in range(ROUNDS):
        with ResultStore(tmp_path / f"round-{k}.sqlite") as store:
            (study,) = store.studies()
            sid = study["study_id"]
            assert store.count() == N_RUNS * len(set(RULES))  # nothing lost or duplicated
            for rule in set(RULES):
                rid = f"fixed:{rule!r}"
                assert store.completed(sid, rid) == set(range(N_RUNS))
                assert _physics(store.load(sid, rid)) == serial[rule]


# ---------------------------------------------------------------------------- read-only
def _deny_writes(monkeypatch: pytest.MonkeyPatch, *paths: Path) -> None:
    """chmod the paths read-only; where that binds no one (root), also make the store's
    access check see them so (sqlite's ``mode=ro`` then keeps even root from writing)."""
    for path in paths:
        path.chmod(stat.S_IRUSR | stat.S_IXUSR if path.is_dir() else stat.S_IRUSR)
    denied = [p.resolve() for p in paths]
    real = os.access

    def access(path: Any, mode: int, *args: Any, **kwargs: Any) -> bool:
        if mode & os.W_OK and Path(path).resolve() in denied:
            return False
        return real(path, mode, *args, **kwargs)

    import reliability.store

    monkeypatch.setattr(reliability.store.os, "access", access)


@pytest.fixture()
def full_store(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """A store holding every run of a small study, then made read-only (file and folder)."""
    folder = tmp_path / "archive"
    folder.mkdir()
    path = folder / "r.sqlite"
    estimate(16.0, Scenario(), 6, seed=1, n_bootstrap=0, mc=MonteCarlo(simulator=SIM, store=path))
    _deny_writes(monkeypatch, path, folder)
    yield path
    folder.chmod(stat.S_IRWXU)
    path.chmod(stat.S_IRUSR | stat.S_IWUSR)


def test_read_only_store_in_read_only_folder_is_readable(full_store: Path) -> None:
    before = full_store.read_bytes()
    est = estimate(
        16.0, Scenario(), 6, seed=1, n_bootstrap=0, mc=MonteCarlo(simulator=SIM, store=full_store)
    )
    assert est.n == 6
    assert sorted(p.name for p in full_store.parent.iterdir()) == ["r.sqlite"]
    assert full_store.read_bytes() == before
    with ResultStore(full_store) as store:
        assert store.read_only and store.count() == 6


def test_new_runs_on_a_read_only_store_are_refused_before_any_simulation(
    full_store: Path,
) -> None:
    calls: list[int] = []

    def counting(*args: Any, **kwargs: Any) -> Any:
        calls.append(1)
        return SIM(*args, **kwargs)

    counting.simulator_id = SIM.simulator_id  # type: ignore[attr-defined]
    for n, rule in ((8, 16.0), (6, 18.0)):  # more runs of the rule, or another rule
        with pytest.raises(ReadOnlyStoreError) as err:
            estimate(
                rule, Scenario(), n, seed=1, mc=MonteCarlo(simulator=counting, store=full_store)
            )
        assert "cannot be written" in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(ReadOnlyStoreError, match="cannot be written"):  # a new study
        estimate(
            16.0, Scenario(), 6, 2, mc=MonteCarlo(simulator=counting, store=full_store, study="new")
        )
    assert calls == []


def test_read_only_file_in_writable_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "r.sqlite"
    estimate(16.0, Scenario(), 4, seed=1, n_bootstrap=0, mc=MonteCarlo(simulator=SIM, store=path))
    _deny_writes(monkeypatch, path)
    try:
        before = path.read_bytes()
        est = estimate(
            16.0, Scenario(), 4, seed=1, n_bootstrap=0, mc=MonteCarlo(simulator=SIM, store=path)
        )
        assert est.n == 4
        with pytest.raises(ReadOnlyStoreError, match="the file is read-only"):
            estimate(16.0, Scenario(), 5, seed=1, mc=MonteCarlo(simulator=SIM, store=path))
        assert path.read_bytes() == before
    finally:
        path.chmod(stat.S_IRUSR | stat.S_IWUSR)


def test_immutable_copy_of_a_full_store_is_read_without_writing(tmp_path: Path) -> None:
    """Whatever the user's rights, a store that holds every run is opened read-only and not
    changed (no schema write, no -wal/-shm left behind)."""
    path = tmp_path / "r.sqlite"
    estimate(16.0, Scenario(), 4, seed=1, n_bootstrap=0, mc=MonteCarlo(simulator=SIM, store=path))
    before = path.read_bytes()
    with ResultStore(path) as store:
        assert store.read_only
        sid = store.studies()[0]["study_id"]
        assert store.completed(sid, "fixed:16.0") == {0, 1, 2, 3}
    estimate(16.0, Scenario(), 4, seed=1, n_bootstrap=0, mc=MonteCarlo(simulator=SIM, store=path))
    assert path.read_bytes() == before


# ---------------------------------------------------------------------------- old / odd rows
def test_a_row_missing_success_is_refused_in_one_line(tmp_path: Path) -> None:
    path = tmp_path / "r.sqlite"
    estimate(16.0, Scenario(), 3, seed=1, n_bootstrap=0, mc=MonteCarlo(simulator=SIM, store=path))
    con = sqlite3.connect(path)
    (text,) = con.execute("SELECT outcome_json FROM runs WHERE sample_index = 1").fetchone()
    record = json.loads(text)
    del record["success"]
    con.execute("UPDATE runs SET outcome_json = ? WHERE sample_index = 1", (json.dumps(record),))
    con.commit()
    con.close()
    with pytest.raises(StoreFormatError) as err:
        estimate(16.0, Scenario(), 3, seed=1, mc=MonteCarlo(simulator=SIM, store=path))
    msg = str(err.value)
    assert "\n" not in msg and "sample 1" in msg and "lacks success" in msg


def test_store_written_by_the_previous_version_still_opens(tmp_path: Path) -> None:
    """A store in a default rollback journal (as made by the code before issue 13) opens,
    serves its runs and takes new ones."""
    path = tmp_path / "old.sqlite"
    estimate(16.0, Scenario(), 3, seed=1, n_bootstrap=0, mc=MonteCarlo(simulator=SIM, store=path))
    con = sqlite3.connect(path)
    con.execute("PRAGMA journal_mode=DELETE")
    con.close()
    est = estimate(
        16.0, Scenario(), 5, seed=1, n_bootstrap=0, mc=MonteCarlo(simulator=SIM, store=path)
    )
    assert est.sample_indices == tuple(range(5))


_RO_CHECK = textwrap.dedent(
    """
    import sys
    from capture.scenario import Scenario
    from reliability import MonteCarlo, estimate
    from reliability.synthetic import BernoulliSimulator

    calls = []
    base = BernoulliSimulator(p=0.6, p_by_rule=((18.0, 0.3),))

    def counting(*args, **kwargs):
        calls.append(1)
        return base(*args, **kwargs)

    counting.simulator_id = base.simulator_id
    for n in (6, 8):
        try:
            mc = MonteCarlo(simulator=counting, store=sys.argv[1])
            est = estimate(16.0, Scenario(), n, seed=1, mc=mc)
            print(f"n={n} ok {est.n} simulated={len(calls)}")
        except ValueError as err:
            print(f"n={n} {type(err).__name__} simulated={len(calls)}: {err}")
    """
)


@pytest.mark.slow  # a second Python process in a read-only mount namespace
def test_store_on_a_read_only_file_system(tmp_path: Path) -> None:
    """The real thing: a read-only bind mount (a private mount namespace, where allowed)."""
    import shutil

    if shutil.which("unshare") is None or shutil.which("mount") is None:
        pytest.skip("needs unshare and mount")
    folder = tmp_path / "archive"
    folder.mkdir()
    path = folder / "r.sqlite"
    estimate(16.0, Scenario(), 6, seed=1, n_bootstrap=0, mc=MonteCarlo(simulator=SIM, store=path))
    script = tmp_path / "check.py"
    script.write_text(_RO_CHECK)
    shell = (
        f"mount --bind {folder} {folder} && mount -o remount,bind,ro {folder} || exit 77; "
        f"touch {folder}/probe 2>/dev/null && exit 78; {sys.executable} {script} {path}"
    )
    proc = subprocess.run(
        ["unshare", "-m", "sh", "-c", shell], capture_output=True, text=True, timeout=120
    )
    if proc.returncode in (1, 77, 78) and not proc.stdout:
        pytest.skip(f"no read-only bind mount here ({proc.stderr.strip()[:100]})")
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = proc.stdout.strip().splitlines()
    assert lines[0] == "n=6 ok 6 simulated=0"
    assert lines[1].startswith("n=8 ReadOnlyStoreError simulated=0: ")
    assert "cannot be written" in lines[1] and "2 runs of 'fixed:16.0' are not in it" in lines[1]


# ---------------------------------------------------------------------------- outcome schema 2
def _schema_1_store(path: Path) -> bytes:
    """A store of 4 runs as made before outcome schema 2 (no meta table); its bytes."""
    estimate(16.0, Scenario(), 4, seed=1, mc=MonteCarlo(simulator=SIM, store=path), n_bootstrap=0)
    con = sqlite3.connect(path)
    con.execute("DROP TABLE meta")
    con.execute("PRAGMA journal_mode=DELETE")
    con.commit()
    con.close()
    return path.read_bytes()


def test_read_only_schema_1_store_is_served_unmigrated_then_migrated_once_writable(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    folder = tmp_path / "archive"
    folder.mkdir()
    path = folder / "old.sqlite"
    before = _schema_1_store(path)
    _deny_writes(monkeypatch, path, folder)
    try:
        with pytest.warns(UserWarning, match="cannot be written, so it is not migrated"):
            est = estimate(16.0, Scenario(), 4, seed=1, mc=MonteCarlo(simulator=SIM, store=path))
        assert est.n == 4 and path.read_bytes() == before
        with pytest.warns(UserWarning), pytest.raises(ReadOnlyStoreError):
            estimate(16.0, Scenario(), 5, seed=1, mc=MonteCarlo(simulator=SIM, store=path))
    finally:
        folder.chmod(stat.S_IRWXU)
        path.chmod(stat.S_IRUSR | stat.S_IWUSR)
    monkeypatch.undo()
    with pytest.warns(UserWarning, match="migrated from outcome schema 1 to 2; its 4 earlier"):
        ResultStore(path).close()
    con = sqlite3.connect(path)
    meta = dict(con.execute("SELECT key, value FROM meta").fetchall())
    con.close()
    assert meta == {"outcome_schema": str(OUTCOME_SCHEMA), "migrated_from": "1"}
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # migrated once: no second warning
        est = estimate(
            16.0, Scenario(), 6, seed=1, mc=MonteCarlo(simulator=SIM, store=path), n_bootstrap=0
        )
    assert est.sample_indices == tuple(range(6))


def test_twin_rows_compare_the_contained_fraction_and_final_window(tmp_path: Path) -> None:
    """A twin process's copy of a run (only its wall time differs) is skipped, NaN fields
    included; a run differing only in its final-window series is refused, naming the field."""
    import dataclasses

    from capture.config import CaptureConfig
    from reliability.synthetic import synthetic_outcome

    nan = float("nan")
    window = {
        "samples": [{"time_s": 15.0, "cqi": 1.25, "n_locked": 3}, {"time_s": 20.0, "cqi": nan}]
    }
    runs = [
        dataclasses.replace(synthetic_outcome(1, 0, success=True, cqi=1.5), window=window),
        dataclasses.replace(
            synthetic_outcome(1, 1, success=False, diverged=True, cqi=nan), window=window
        ),
    ]
    assert runs[1].contained_fraction != runs[1].contained_fraction  # NaN for a diverged run
    cfg = CaptureConfig()
    src = {"kind": "scenario", **Scenario().to_dict()}
    path = tmp_path / "twins.sqlite"
    with ResultStore(path) as a, ResultStore(path) as b:
        sid = a.open_study(config=cfg, uncertainty=cfg.uncertainty, seed=1, scenario_source=src)
        assert (
            b.open_study(config=cfg, uncertainty=cfg.uncertainty, seed=1, scenario_source=src)
            == sid
        )
        assert a.add(sid, "fixed:16.0", runs) == 2
        twins = [dataclasses.replace(r, wall_time_s=r.wall_time_s + 3.0) for r in runs]
        assert b.add(sid, "fixed:16.0", twins) == 0
        moved = {
            "samples": [{"time_s": 15.0, "cqi": 1.2500001, "n_locked": 3}, window["samples"][1]]
        }
        with pytest.raises(ValueError, match=r"sample index 0 .*window\.samples\[0\]\.cqi"):
            b.add(sid, "fixed:16.0", [dataclasses.replace(runs[0], window=moved)])
        assert a.count(sid) == 2
