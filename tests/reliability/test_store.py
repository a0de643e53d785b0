"""reliability.store: persistence, resumption after a kill, refusal of a mismatched study,
export."""

from __future__ import annotations

import csv
import dataclasses
import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import pytest

from capture.config import CaptureConfig, NetConfig
from capture.records import physics_record
from capture.scenario import DoESampler, Scenario
from reliability import ResultStore, StudyMismatchError, estimate
from reliability.context import MonteCarlo
from reliability.estimate import scenario_source, study_arguments
from reliability.synthetic import BernoulliSimulator, synthetic_outcome


def _dump(path: Path) -> list[tuple[Any, ...]]:
    """Every row of both tables (read-only), to check that nothing changed."""
    con = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    try:
        return [
            *con.execute("SELECT * FROM studies ORDER BY study_id"),
            *con.execute("SELECT * FROM runs ORDER BY study_id, rule_id, sample_index"),
        ]
    finally:
        con.close()


def _physics(records: Any) -> list[dict[str, Any]]:
    return [physics_record(r) for r in records]


def _open(store: ResultStore, config: CaptureConfig, seed: int = 0) -> str:
    return store.open_study(
        config=config,
        uncertainty=config.uncertainty,
        seed=seed,
        scenario_source=scenario_source(Scenario()),
    )


def test_study_arguments_key_the_study_that_the_explicit_arguments_key(tmp_path: Path) -> None:
    cfg = CaptureConfig()
    with ResultStore(tmp_path / "k.sqlite") as store:
        for scenarios in (Scenario(), DoESampler()):
            sid = store.open_study(
                config=cfg,
                uncertainty=cfg.uncertainty,
                seed=3,
                scenario_source=scenario_source(scenarios),
                simulator="capture.sim.simulate",
                name=f"s-{type(scenarios).__name__}",
            )
            mc = MonteCarlo(config=cfg, study=f"s-{type(scenarios).__name__}")
            key = study_arguments(scenarios, 3, mc)
            assert store.find_study(**key) == sid
            assert store.open_study(**key) == sid


def test_add_load_completed_and_no_overwrite(tmp_path: Path) -> None:
    path = tmp_path / "r.sqlite"
    with ResultStore(path) as store:
        mode = store._conn.execute("PRAGMA journal_mode").fetchone()[0]
        assert mode == "wal"
        sid = _open(store, CaptureConfig())
        assert _open(store, CaptureConfig()) == sid  # same study -> same id
        outs = [synthetic_outcome(0, i, success=i % 2 == 0, cqi=1.5) for i in range(4)]
        assert store.add(sid, "fixed:16.0", outs) == 4
        assert store.completed(sid, "fixed:16.0") == {0, 1, 2, 3}
        assert store.completed(sid, "fixed:18.0") == set()
        assert [r["sample_index"] for r in store.load(sid, "fixed:16.0", [1, 3])] == [1, 3]
        assert store.load(sid, "fixed:16.0")[2] == outs[2].to_dict()
        assert store.rules(sid) == ["fixed:16.0"]
        assert store.studies()[0]["package_version"]
        before = _dump(path)
        # A batch with an already-stored index whose outcome differs is refused as a whole.
        again = [synthetic_outcome(0, i, success=True, cqi=1.0) for i in (4, 5, 2)]
        with pytest.raises(
            ValueError,
            match=r"sample index 2 is already stored with a different outcome \(.*cqi: 1\.5 -> "
            r"1\.0.*\); nothing of this batch was written",
        ):
            store.add(sid, "fixed:16.0", again)
        assert _dump(path) == before
        # The same run stored by a twin process (only its timings differ) is skipped.
        twin = dataclasses.replace(
            outs[2], wall_time_s=outs[2].wall_time_s + 1.0, cpu_time_s=outs[2].cpu_time_s + 2.0
        )
        assert store.add(sid, "fixed:16.0", [twin, again[0]]) == 1
        assert store.completed(sid, "fixed:16.0") == {0, 1, 2, 3, 4}
        assert store.load(sid, "fixed:16.0", [2])[0] == outs[2].to_dict()
        before = _dump(path)
        with pytest.raises(ValueError, match="the study is unknown"):
            store.add("0123456789abcdef", "fixed:16.0", again[:1])
        assert _dump(path) == before


def test_store_from_another_config_is_refused_and_left_unchanged(
    tmp_path: Path, tiny_config: CaptureConfig
) -> None:
    path = tmp_path / "r.sqlite"
    sim = BernoulliSimulator(0.6)
    estimate(16.0, Scenario(), 5, 0, mc=MonteCarlo(config=tiny_config, simulator=sim, store=path))
    before = _dump(path)
    assert len(before) == 1 + 5
    other = dataclasses.replace(tiny_config, net=NetConfig(nodes_per_side=7))
    with pytest.raises(StudyMismatchError) as info:
        estimate(16.0, Scenario(), 8, 0, mc=MonteCarlo(config=other, simulator=sim, store=path))
    message = str(info.value)
    assert "study 'default'" in message and "5 runs" in message
    assert "config.net.nodes_per_side: 9 -> 7" in message and "nothing was written" in message
    assert _dump(path) == before
    # Another seed or another simulator is another study too.
    with pytest.raises(StudyMismatchError, match="seed: 0 -> 1"):
        estimate(
            16.0, Scenario(), 8, 1, mc=MonteCarlo(config=tiny_config, simulator=sim, store=path)
        )
    with pytest.raises(StudyMismatchError, match="simulator"):
        estimate(16.0, Scenario(), 8, 0, mc=MonteCarlo(config=tiny_config, store=path))
    assert _dump(path) == before
    # Under another study name it is fine.
    est = estimate(
        16.0, Scenario(), 3, 0, mc=MonteCarlo(config=other, simulator=sim, store=path, study="7x7")
    )
    assert est.n == 3 and len(_dump(path)) == len(before) + 1 + 3


def test_a_file_that_is_not_a_store_is_refused(tmp_path: Path) -> None:
    junk = tmp_path / "junk.sqlite"
    junk.write_bytes(b"this is not a database" * 100)
    with pytest.raises(ValueError, match="is not a tethernet result store"):
        ResultStore(junk)
    other = tmp_path / "other.sqlite"
    con = sqlite3.connect(other)
    con.execute("CREATE TABLE t (x)")
    con.commit()
    con.close()
    with pytest.raises(ValueError, match="not a tethernet result store"):
        ResultStore(other)
    with pytest.raises(ValueError, match="does not exist"):
        ResultStore(tmp_path / "missing" / "r.sqlite")


class _Counting:
    """BernoulliSimulator that counts its calls (same study identity)."""

    def __init__(self, p: float) -> None:
        self.inner = BernoulliSimulator(p)
        self.simulator_id = self.inner.simulator_id
        self.calls: list[int] = []

    def __call__(self, scenario, closing_rule, seed=0, sample_index=0, *, config=None, **kw):  # type: ignore[no-untyped-def]
        self.calls.append(sample_index)
        return self.inner(scenario, closing_rule, seed, sample_index, config=config, **kw)


def test_extending_a_study_runs_only_the_new_indices(tmp_path: Path) -> None:
    path = tmp_path / "r.sqlite"
    sim = _Counting(0.5)
    first = estimate(
        16.0, DoESampler(), 4, 3, batch_size=3, mc=MonteCarlo(simulator=sim, store=path)
    )
    assert sim.calls == [0, 1, 2, 3]
    second = estimate(
        16.0, DoESampler(), 9, 3, batch_size=3, mc=MonteCarlo(simulator=sim, store=path)
    )
    assert sim.calls == [0, 1, 2, 3, 4, 5, 6, 7, 8]
    assert second.records[:4] == first.records
    third = estimate(16.0, DoESampler(), 6, 3, mc=MonteCarlo(simulator=sim, store=path))
    assert len(sim.calls) == 9 and third.records == second.records[:6]
    # Another rule in the same study: its own runs, paired by index.
    estimate(18.0, DoESampler(), 2, 3, mc=MonteCarlo(simulator=sim, store=path))
    with ResultStore(path) as store:
        sid = store.studies()[0]["study_id"]
        assert store.rules(sid) == ["fixed:16.0", "fixed:18.0"]
        assert store.count(sid) == 11


_KILLED_STUDY = textwrap.dedent(
    """
    import dataclasses, os, sys
    from capture.config import ClosingConfig, preset
    from capture.scenario import DoESampler
    from capture.sim import simulate
    from reliability import MonteCarlo, estimate

    config = dataclasses.replace(preset("small"), closing=ClosingConfig(capture_window_s=0.5))
    kill_after = int(sys.argv[2])
    done = []

    def dying_simulate(*args, **kwargs):
        if len(done) == kill_after:
            os._exit(9)  # killed mid-batch: no cleanup, no commit of the batch in flight
        done.append(1)
        return simulate(*args, **kwargs)

    dying_simulate.simulator_id = "capture.sim.simulate"  # the same study as plain simulate
    mc = MonteCarlo(config=config, store=sys.argv[1], simulator=dying_simulate)
    estimate(0.3, DoESampler(), 7, 5, batch_size=2, mc=mc)
    """
)


@pytest.mark.slow  # a study in a process that is killed
def test_killed_study_resumes_to_the_same_records(
    tmp_path: Path, tiny_config: CaptureConfig
) -> None:
    script = tmp_path / "study.py"
    script.write_text(_KILLED_STUDY)
    killed = tmp_path / "killed.sqlite"
    proc = subprocess.run(
        [sys.executable, str(script), str(killed), "5"], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 9, proc.stderr
    with ResultStore(killed) as store:
        sid = store.studies()[0]["study_id"]
        # Every finished run was committed as it finished; only the one in flight was lost.
        assert store.completed(sid, "fixed:0.3") == {0, 1, 2, 3, 4}
    resumed = estimate(
        0.3, DoESampler(), 7, 5, batch_size=2, mc=MonteCarlo(config=tiny_config, store=killed)
    )
    fresh = estimate(
        0.3,
        DoESampler(),
        7,
        5,
        batch_size=2,
        mc=MonteCarlo(config=tiny_config, store=tmp_path / "fresh.sqlite"),
    )
    assert _physics(resumed.records) == _physics(fresh.records)
    assert resumed.sample_indices == tuple(range(7))
    with ResultStore(killed) as store:
        assert store.count() == 7  # no duplicates
        rows = store._conn.execute(
            "SELECT sample_index, COUNT(*) FROM runs GROUP BY sample_index"
        ).fetchall()
        assert rows == [(i, 1) for i in range(7)]
        assert _physics(store.load(sid, "fixed:0.3")) == _physics(fresh.records)


def test_export_csv_and_parquet(tmp_path: Path) -> None:
    path = tmp_path / "r.sqlite"
    estimate(
        16.0,
        Scenario(distance_m=27.0),
        4,
        0,
        mc=MonteCarlo(simulator=BernoulliSimulator(0.5), store=path),
    )
    with ResultStore(path) as store:
        assert store.export_csv(tmp_path / "runs.csv") == 4
        with open(tmp_path / "runs.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
        assert len(rows) == 4 and rows[0]["rule_id"] == "fixed:16.0"
        assert float(rows[0]["scenario.distance_m"]) == 27.0
        assert "scenario.orientation_rad[2]" in rows[0] and "cqi" in rows[0]
        pq = pytest.importorskip("pyarrow.parquet")
        assert store.export_parquet(tmp_path / "runs.parquet") == 4
        table = pq.read_table(tmp_path / "runs.parquet")
        assert table.num_rows == 4 and "scenario.distance_m" in table.column_names
        assert table.column("sample_index").to_pylist() == [0, 1, 2, 3]
