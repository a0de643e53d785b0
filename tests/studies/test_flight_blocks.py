"""studies.flight_blocks: a dense table built block by block, each block's store compressed
beside it as it grows, resumed from the compressed copies alone, and read whole at the end."""

from __future__ import annotations

import json
import lzma
import sqlite3
from pathlib import Path

import pytest

from studies.flight_blocks import (
    FlightBlock,
    build,
    flights_stored,
    plan_blocks,
    refresh,
    snapshot,
    stores_in,
    unpack,
)


def _touch(directory: Path, *names: str) -> None:
    for name in names:
        (directory / name).write_bytes(b"")


def test_the_plan_keeps_the_blocks_present_and_tiles_the_rest(tmp_path: Path) -> None:
    _touch(tmp_path, "runs-000-015.sqlite.xz", "runs-016-039.sqlite", "runs-016-039.sqlite.xz")
    _touch(tmp_path, "notes.md", "runs-x.sqlite")
    blocks = plan_blocks(tmp_path, 100, 24)
    assert [(b.start, b.n) for b in blocks] == [(0, 16), (16, 24), (40, 24), (64, 24), (88, 12)]
    assert blocks[2].path.name == "runs-040-063.sqlite"
    assert blocks[2].archive.name == "runs-040-063.sqlite.xz"
    assert sum(b.n for b in blocks) == 100


@pytest.mark.parametrize(
    ("names", "message"),
    [
        (("runs-000-015.sqlite", "runs-010-020.sqlite"), "overlaps"),
        (("runs-000-015.sqlite", "runs-020-030.sqlite"), "leaves runs 16"),
        (("runs-005-015.sqlite",), "leaves runs 0"),
        (("runs-000-050.sqlite",), "past n - 1 = 39"),
    ],
)
def test_a_plan_that_cannot_tile_the_table_is_refused(
    tmp_path: Path, names: tuple[str, ...], message: str
) -> None:
    _touch(tmp_path, *names)
    with pytest.raises(ValueError, match=message):
        plan_blocks(tmp_path, 40, 24)


def _store(path: Path, n_flights: int) -> None:
    conn = sqlite3.connect(path)
    conn.execute("PRAGMA journal_mode=WAL")
    conn.execute("CREATE TABLE flights (sample_index INTEGER, observations BLOB)")
    conn.executemany(
        "INSERT INTO flights VALUES (?, ?)", [(i, b"x" * 100) for i in range(n_flights)]
    )
    conn.commit()
    conn.close()


def test_a_snapshot_is_a_consistent_store_taken_while_it_is_written(tmp_path: Path) -> None:
    block = FlightBlock(0, 5, tmp_path / "runs-000-004.sqlite")
    _store(block.path, 3)
    writer = sqlite3.connect(block.path)  # an open writer with uncheckpointed WAL pages
    writer.execute("INSERT INTO flights VALUES (3, x'00')")
    writer.commit()
    assert snapshot(block) == 4
    writer.close()
    block.path.unlink()
    assert not block.path.exists()
    assert unpack([block]) == [block]
    assert flights_stored(block.path) == 4
    # a store already beside its .xz is newer than it and is kept
    _store(tmp_path / "other.sqlite", 1)
    (tmp_path / "other.sqlite").replace(block.path)
    assert unpack([block]) == []
    assert flights_stored(block.path) == 1
    with lzma.open(block.archive) as f:
        assert f.read(16) == b"SQLite format 3\x00"
    # refresh rewrites an archive only where the store holds more flights than it, and reads
    # the archive without leaving files beside it (an archive of a store in WAL mode)
    wal_mode = FlightBlock(0, 5, tmp_path / "runs-005-009.sqlite")
    _store(wal_mode.path, 2)
    wal_mode.archive.write_bytes(lzma.compress(wal_mode.path.read_bytes()))
    assert refresh(wal_mode) is None
    assert not [p.name for p in tmp_path.iterdir() if ".snapshot" in p.name]
    before = block.archive.stat().st_mtime_ns, block.archive.read_bytes()
    assert refresh(block) is None
    assert (block.archive.stat().st_mtime_ns, block.archive.read_bytes()) == before
    block.path.unlink()
    _store(block.path, 5)
    assert refresh(block) == 5


def test_the_stores_of_a_folder_are_its_blocks_in_order_each_archive_unpacked(
    tmp_path: Path,
) -> None:
    late, early = tmp_path / "runs-016-039.sqlite", tmp_path / "runs-000-015.sqlite"
    _store(late, 2)
    _store(early, 3)
    early.with_name(early.name + ".xz").write_bytes(lzma.compress(early.read_bytes()))
    early.unlink()
    (tmp_path / "notes.txt").write_text("not a block")
    assert stores_in(tmp_path) == [early, late]
    assert flights_stored(early) == 3 and flights_stored(late) == 2


def test_rules_added_to_complete_blocks_are_flown_and_their_archives_refreshed(
    tmp_path: Path, tiny_toml: Path
) -> None:
    from studies.flight_blocks import archived, contents

    extra = ["--preset", "small", "--config", str(tiny_toml), "--grid-start-s", "0.2"]
    extra += ["--grid-stop-s", "0.3", "--grid-step-s", "0.1"]
    table = tmp_path / "table"
    table.mkdir()
    assert build(table, seed=4, n=2, block_size=1, extra=extra) == 0
    blocks = [FlightBlock(i, 1, table / f"runs-00{i}-00{i}.sqlite") for i in (0, 1)]
    before = [archived(b) for b in blocks]
    assert before == [(1, 2), (1, 2)]  # one flight, two grid outcomes each
    rules = tmp_path / "rules.toml"
    rules.write_text(
        '[[rules]]\nkey = "late"\nkind = "fixed"\nparameters = { close_time_s = 0.35 }\n'
    )
    assert build(table, seed=4, n=2, block_size=1, extra=[*extra, "--rules", str(rules)]) == 0
    # each block now holds the rule's outcome too, and its archive says so
    assert [contents(b.path) for b in blocks] == [(1, 3), (1, 3)]
    assert [archived(b) for b in blocks] == [(1, 3), (1, 3)]
    # nothing new: the archives are not rewritten
    stamps = [b.archive.stat().st_mtime_ns for b in blocks]
    assert build(table, seed=4, n=2, block_size=1, extra=[*extra, "--rules", str(rules)]) == 0
    assert [b.archive.stat().st_mtime_ns for b in blocks] == stamps


def test_the_model_grid_and_rules_options_reach_every_block_unchanged(tmp_path: Path) -> None:
    from studies.flight_blocks import _parser, _passed_through

    base = [str(tmp_path), "--seed", "34000", "--n", "150"]
    assert _passed_through(_parser().parse_args(base)) == ()
    from studies.flight_blocks import _final_options

    drawn = _parser().parse_args([*base, "--summary", "s.json", "--figures", "f", "--mark-s", "1"])
    assert _final_options(drawn) == ("--figures", "f", "--mark-s", "1.0")
    assert "--figures" not in _passed_through(drawn)
    assert _passed_through(_parser().parse_args([*base, "--blind"])) == ("--blind",)
    given = ["--rules", "r.toml", "--config", "bouncy.toml", "--preset", "small"]
    given += ["--grid-start-s", "21", "--grid-stop-s", "21"]
    assert _passed_through(_parser().parse_args([*base, *given])) == (
        "--rules",
        "r.toml",
        "--config",
        "bouncy.toml",
        "--preset",
        "small",
        "--grid-start-s",
        "21.0",
        "--grid-stop-s",
        "21.0",
    )


def test_a_table_built_in_blocks_resumes_from_its_archives_and_reads_whole(
    tmp_path: Path, tiny_toml: Path
) -> None:
    extra = ["--preset", "small", "--config", str(tiny_toml), "--grid-start-s", "0.2"]
    extra += ["--grid-stop-s", "0.4", "--grid-step-s", "0.1"]
    table = tmp_path / "table"
    table.mkdir()
    assert build(table, seed=4, n=2, block_size=1, extra=extra) == 0
    archives = sorted(p.name for p in table.glob("*.xz"))
    assert archives == ["runs-000-000.sqlite.xz", "runs-001-001.sqlite.xz"]
    # a fresh machine has only the archives: one more run resumes them and adds run 2
    for store in table.glob("*.sqlite"):
        store.unlink()
    summary = tmp_path / "summary.json"
    final = ["--figures", str(tmp_path / "figures"), "--mark-s", "0.25"]
    assert build(table, seed=4, n=3, block_size=1, summary=summary, extra=extra, final=final) == 0
    assert (tmp_path / "figures" / "windows.png").is_file()
    assert flights_stored(table / "runs-000-000.sqlite") == 1
    assert flights_stored(table / "runs-002-002.sqlite") == 1
    whole = json.loads(summary.read_text())
    assert whole["n_flights"] == 3 and whole["first_run"] == 0 and whole["seed"] == 4
    # the same table flown in one store answers the same
    one = tmp_path / "one.sqlite"
    from studies.cli import main

    argv = ["flights", "--n", "3", "--seed", "4", "--store", str(one), *extra]
    assert main([*argv, "--summary", str(tmp_path / "one.json"), "--no-progress"]) == 0
    same = json.loads((tmp_path / "one.json").read_text())
    assert same["success_curve"] == whole["success_curve"]
    assert same["hindsight_bound"] == whole["hindsight_bound"]
