"""A dense close-time table built in blocks across sessions: one store per block, committed
compressed as it grows (``docs/results/flights/``, issue 32).

A table of 200 full-net flights takes more CPU than one working session has, and one SQLite
store of it would be a 40 MB file re-committed at every commit.  So the table lives in a
folder of block stores ``runs-AAA-BBB.sqlite`` (DoE runs ``AAA`` to ``BBB``), each committed
as ``runs-AAA-BBB.sqlite.xz``.  This module does the bookkeeping that was done by hand:

- :func:`unpack` decompresses every committed block that has no store beside it yet (a store
  already there is newer than its ``.xz`` and is kept);
- :func:`plan_blocks` lists the blocks that tile runs ``0 .. n-1``: the ones present, then new
  ones of ``block_size`` runs;
- :func:`snapshot` compresses a store into its ``.xz`` while it may still be written to (an
  SQLite online backup, so the snapshot is a consistent store of the flights finished so far);
- :func:`build` flies each block in turn through ``tethernet flights`` (the same command a user
  types, so the same checks, stored ids and resumption), with every other block as a
  ``--read-store``, snapshotting the growing block every ``snapshot_every_s``; with
  ``summary``, it then reads the whole table (nothing flown) into that JSON file.

Usage (resumes where the last session stopped; commit the ``.xz`` files as they grow)::

    python -m studies.flight_blocks docs/results/flights --seed 32000 --n 200 --workers 2
    python -m studies.flight_blocks docs/results/flights --seed 32000 --n 200 --snapshot-only
"""

from __future__ import annotations

import argparse
import lzma
import re
import shutil
import sqlite3
import sys
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "FlightBlock",
    "build",
    "main",
    "plan_blocks",
    "refresh",
    "snapshot",
    "stores_in",
    "unpack",
]

_NAME = re.compile(r"^runs-(\d{3,})-(\d{3,})\.sqlite$")


@dataclass(frozen=True)
class FlightBlock:
    """DoE runs ``start .. start + n - 1`` of a table, stored at ``path`` (a ``.sqlite``)."""

    start: int
    n: int
    path: Path

    @property
    def stop(self) -> int:
        """The last DoE run of the block (inclusive)."""
        return self.start + self.n - 1

    @property
    def archive(self) -> Path:
        """The compressed copy that is committed (``<path>.xz``)."""
        return self.path.with_name(self.path.name + ".xz")


def block_path(directory: Path, start: int, n: int) -> Path:
    """The store of runs ``start .. start + n - 1`` in ``directory`` (``runs-AAA-BBB.sqlite``)."""
    return directory / f"runs-{start:03d}-{start + n - 1:03d}.sqlite"


def _present(directory: Path) -> list[FlightBlock]:
    """The blocks in ``directory`` (a store or its ``.xz``), by first run."""
    found: dict[int, FlightBlock] = {}
    for path in directory.iterdir():
        name = path.name.removesuffix(".xz")
        match = _NAME.match(name)
        if match is None:
            continue
        start, stop = int(match[1]), int(match[2])
        if stop < start:
            raise ValueError(f"block {path.name}: its last run {stop} is before its first {start}")
        found[start] = FlightBlock(start, stop - start + 1, directory / name)
    return [found[k] for k in sorted(found)]


def plan_blocks(directory: Path, n: int, block_size: int) -> list[FlightBlock]:
    """The blocks that tile DoE runs ``0 .. n - 1``: those in ``directory``, then new ones of
    ``block_size`` runs (the last one shorter where ``n`` ends it).

    :raises ValueError: where the blocks present overlap, leave a gap, or reach past ``n``.
    """
    if n < 1 or block_size < 1:
        raise ValueError(f"n = {n} and block_size = {block_size} must both be >= 1")
    blocks = _present(directory)
    end = 0
    for block in blocks:
        if block.start != end:
            what = "overlaps the one before" if block.start < end else f"leaves runs {end}.."
            raise ValueError(f"block {block.path.name} {what} (expected it to start at {end})")
        end = block.stop + 1
    if end > n:
        raise ValueError(f"the blocks in {directory} reach run {end - 1}, past n - 1 = {n - 1}")
    while end < n:
        size = min(block_size, n - end)
        blocks.append(FlightBlock(end, size, block_path(directory, end, size)))
        end += size
    return blocks


def unpack(blocks: Sequence[FlightBlock]) -> list[FlightBlock]:
    """Decompress each block's ``.xz`` that has no store beside it; returns those unpacked."""
    done = []
    for block in blocks:
        if block.archive.is_file() and not block.path.exists():
            tmp = block.path.with_name(block.path.name + ".part")
            with lzma.open(block.archive) as src, tmp.open("wb") as dst:
                shutil.copyfileobj(src, dst, 1 << 20)
            tmp.replace(block.path)
            done.append(block)
    return done


def stores_in(directory: Path) -> list[Path]:
    """The block stores of the table in ``directory``, by first run, each committed ``.xz``
    without a store beside it decompressed first (:func:`unpack`)."""
    blocks = _present(directory)
    unpack(blocks)
    return [b.path for b in blocks]


def contents(path: Path, *, immutable: bool = False) -> tuple[int, int]:
    """``(flights, outcomes)`` the store at ``path`` holds: its observation sequences and its
    stored runs, every rule's ((0, 0): no store); ``immutable``: a copy nobody writes to, read
    without the ``-shm``/``-wal`` files SQLite would otherwise create beside a store in WAL
    mode."""
    if not path.is_file():
        return (0, 0)
    conn = sqlite3.connect(f"file:{path}?{'immutable=1' if immutable else 'mode=ro'}", uri=True)
    try:
        tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        flights, runs = (
            int(conn.execute(f"SELECT count(*) FROM {t}").fetchone()[0]) if t in tables else 0
            for t in ("flights", "runs")
        )
        return flights, runs
    finally:
        conn.close()


def flights_stored(path: Path, *, immutable: bool = False) -> int:
    """How many flights (observation sequences) the store at ``path`` holds (0: no store)."""
    return contents(path, immutable=immutable)[0]


def snapshot(block: FlightBlock, preset: int = 9) -> int:
    """Compress the block's store into its ``.xz`` (replaced atomically), consistent even while
    another process writes to the store; returns the number of flights in the snapshot."""
    copy = block.path.with_name(block.path.name + ".snapshot")
    copy.unlink(missing_ok=True)
    src = sqlite3.connect(f"file:{block.path}?mode=ro", uri=True)
    dst = sqlite3.connect(copy)
    try:
        src.backup(dst)
        dst.execute("PRAGMA journal_mode=DELETE")  # one self-contained file, no -wal beside it
    finally:
        dst.close()
        src.close()
    n_flights = flights_stored(copy, immutable=True)
    tmp = block.archive.with_name(block.archive.name + ".part")
    with copy.open("rb") as src_file, lzma.open(tmp, "wb", preset=preset) as out:
        shutil.copyfileobj(src_file, out, 1 << 20)
    tmp.replace(block.archive)
    copy.unlink()
    return n_flights


def archived(block: FlightBlock) -> tuple[int, int]:
    """``(flights, outcomes)`` the block's ``.xz`` holds ((0, 0): no archive)."""
    if not block.archive.is_file():
        return (0, 0)
    copy = block.path.with_name(block.path.name + ".snapshot")
    with lzma.open(block.archive) as src, copy.open("wb") as dst:
        shutil.copyfileobj(src, dst, 1 << 20)
    try:
        return contents(copy, immutable=True)
    finally:
        copy.unlink()


def refresh(block: FlightBlock) -> int | None:
    """Snapshot the block's store where it holds more flights or outcomes than its ``.xz`` (so
    an archive already up to date is not rewritten); returns the flights snapshot, or None."""
    now, then = contents(block.path), archived(block)
    if now[0] > then[0] or now[1] > then[1]:
        return snapshot(block)
    return None


def _flights_argv(
    block: FlightBlock, others: Sequence[FlightBlock], seed: int, workers: int, extra: Sequence[str]
) -> list[str]:
    argv = ["flights", "--start", str(block.start), "--n", str(block.n), "--seed", str(seed)]
    argv += ["--store", str(block.path), "--workers", str(workers), "--no-progress", *extra]
    for other in others:
        if other.path.is_file():
            argv += ["--read-store", str(other.path)]
    return argv


def build(
    directory: Path,
    *,
    seed: int,
    n: int,
    extra: Sequence[str] = (),
    summary: Path | None = None,
    block_size: int = 24,
    workers: int = 1,
    snapshot_every_s: float = 1800.0,
    final: Sequence[str] = (),
) -> int:
    """Fly every block of the table that is not complete, then (with ``summary``) read the
    whole table into that JSON file; returns the exit status of ``tethernet flights``.

    :param directory: the table's folder of block stores.
    :param seed: the table's study seed.
    :param n: DoE runs in the whole table.
    :param block_size: runs in each new block.
    :param workers: processes flying in parallel.
    :param snapshot_every_s: seconds between snapshots of the block being flown (its ``.xz``).
    :param summary: where to write the whole table's answers once every block is complete.
    :param extra: more ``tethernet flights`` options (the grid, the model), the same for every
        block.
    :param final: ``tethernet flights`` options of the whole table's reading only (with
        ``summary``): its figures (``--figures DIR``, ``--mark-s T``).
    """
    from studies.cli import main as tethernet

    blocks = plan_blocks(directory, n, block_size)
    unpack(blocks)
    with_rules = "--rules" in extra  # a block of whole flights may still lack some rules
    for block in blocks:
        if flights_stored(block.path) >= block.n and not with_rules:
            refresh(block)  # finished by an earlier run that stopped before its snapshot
            continue
        others = [b for b in blocks if b is not block]
        stop = threading.Event()

        def every(b: FlightBlock = block, halt: threading.Event = stop) -> None:
            while not halt.wait(snapshot_every_s):
                if b.path.is_file():
                    print(f"snapshot {b.archive.name}: {snapshot(b)} flights", file=sys.stderr)

        thread = threading.Thread(target=every, daemon=True)
        thread.start()
        try:
            status = tethernet(_flights_argv(block, others, seed, workers, extra))
        finally:
            stop.set()
            thread.join()
            if block.path.is_file() and (n_flights := refresh(block)) is not None:
                print(f"{block.archive.name}: {n_flights} flights", file=sys.stderr)
        if status != 0:
            return status
    if summary is None:
        return 0
    whole = FlightBlock(0, n, blocks[-1].path)
    argv = _flights_argv(whole, blocks[:-1], seed, 1, [*extra, "--summary", str(summary), *final])
    return tethernet(argv)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m studies.flight_blocks",
        description="Build (or resume) a dense close-time table in blocks of DoE runs, one "
        "store a block, each compressed beside it (.xz, the file to commit) as it grows.",
    )
    p.add_argument("directory", type=Path, help="the table's folder (runs-AAA-BBB.sqlite[.xz])")
    for flag, default, text in (
        ("--seed", None, "the table's study seed (required)"),
        ("--n", None, "DoE runs in the whole table (required)"),
        ("--block-size", 24, "runs in a new block (24)"),
        ("--workers", 1, "processes flying in parallel (1)"),
    ):
        p.add_argument(flag, type=int, default=default, required=default is None, help=text)
    p.add_argument(
        "--snapshot-every-min",
        type=float,
        default=30.0,
        help="minutes between snapshots (.xz) of the block being flown (30)",
    )
    p.add_argument("--summary", type=Path, help="when complete, write the table's JSON here")
    p.add_argument(
        "--figures",
        type=Path,
        help="with --summary: also draw the whole table into this folder (tethernet flights "
        "--figures)",
    )
    p.add_argument(
        "--mark-s",
        type=float,
        action="append",
        default=[],
        help="with --figures: a close time (s) to mark on the success curve (repeatable)",
    )
    p.add_argument(
        "--rules",
        type=Path,
        help="closing rules also flown on every flight ([[rules]] tables: tethernet flights "
        "--rules)",
    )
    p.add_argument(
        "--config",
        type=Path,
        help="TOML file of the capture model (tethernet flights --config), e.g. a [contact] "
        "preset for the contact-robustness flights",
    )
    p.add_argument(
        "--preset",
        choices=("full", "small", "tiny"),
        help="model preset the --config file starts from (tethernet flights' default full)",
    )
    for flag, text in (
        ("--grid-start-s", "first grid close time, s (tethernet flights' default 12)"),
        ("--grid-stop-s", "last grid close time, s (default 36)"),
        ("--grid-step-s", "grid spacing, s (default 1)"),
    ):
        p.add_argument(flag, type=float, help=text)
    p.add_argument(
        "--blind",
        action="store_true",
        help="each block flown with tethernet flights --blind: nothing about outcomes is "
        "printed (a held-out table under a protocol with no interim look); not with --summary",
    )
    p.add_argument(
        "--snapshot-only",
        action="store_true",
        help="only compress each block's store that holds more flights than its .xz into it "
        "(fly nothing)",
    )
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m studies.flight_blocks``: see the module's docstring."""
    p = _parser()
    args = p.parse_args(argv)
    if not args.directory.is_dir():
        p.error(f"directory {args.directory} is not a folder")
    for name in ("seed", "n", "block_size", "workers"):
        low = 0 if name == "seed" else 1
        if getattr(args, name) < low:
            p.error(f"--{name.replace('_', '-')} = {getattr(args, name)} must be >= {low}")
    if args.blind and args.summary is not None:
        p.error("--blind shows no outcomes: --summary is refused with it")
    if (args.figures is not None or args.mark_s) and args.summary is None:
        p.error("--figures and --mark-s draw the whole table: give --summary too")
    if not args.snapshot_every_min > 0:
        p.error(f"--snapshot-every-min = {args.snapshot_every_min} must be > 0")
    try:
        blocks = plan_blocks(args.directory, args.n, args.block_size)
    except ValueError as err:
        p.error(str(err))
    if args.snapshot_only:
        for block in blocks:
            n_flights = refresh(block)
            if n_flights is not None:
                print(f"{block.archive.name}: {n_flights} of {block.n} flights")
        return 0
    return build(
        args.directory,
        seed=args.seed,
        n=args.n,
        block_size=args.block_size,
        workers=args.workers,
        snapshot_every_s=60.0 * args.snapshot_every_min,
        summary=args.summary,
        extra=_passed_through(args),
        final=_final_options(args),
    )


def _final_options(args: argparse.Namespace) -> tuple[str, ...]:
    """The figure options of the whole table's reading."""
    out: list[str] = [] if args.figures is None else ["--figures", str(args.figures)]
    for t in args.mark_s:
        out += ["--mark-s", str(t)]
    return tuple(out)


def _passed_through(args: argparse.Namespace) -> tuple[str, ...]:
    """The ``tethernet flights`` options given to this command, for every block alike."""
    out: list[str] = []
    for name in ("rules", "config", "preset", "grid_start_s", "grid_stop_s", "grid_step_s"):
        value = getattr(args, name)
        if value is not None:
            out += [f"--{name.replace('_', '-')}", str(value)]
    return (*out, "--blind") if args.blind else tuple(out)


if __name__ == "__main__":
    sys.exit(main())
