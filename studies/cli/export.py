"""``tethernet export``: a result store's runs as one typed table, one row per run
(:class:`reliability.outcomes.OutcomeTable`), written as Parquet or CSV."""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from studies.cli import options
from studies.cli.options import UserError

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

    from reliability.outcomes import OutcomeTable
    from studies.outputs import JSONValue

__all__ = ["COMMAND", "FORMATS"]


#: Output formats by file suffix.
FORMATS = {".parquet": "parquet", ".csv": "csv"}


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``tethernet export``."""
    p.add_argument(
        "store",
        type=Path,
        metavar="STORE",
        help="a result store file (runs.sqlite) or a folder holding one (a report folder)",
    )
    p.add_argument(
        "--out",
        type=Path,
        required=True,
        metavar="FILE",
        help="the table to write: FILE.parquet (needs pyarrow) or FILE.csv",
    )
    p.add_argument(
        "--study", default=None, metavar="NAME", help="only the study NAME (e.g. compare:doe)"
    )
    p.add_argument("--force", action="store_true", help="replace an existing FILE")


def run(args: argparse.Namespace) -> int:
    """``tethernet export``; returns the exit status."""
    from reliability.outcomes import OutcomeTable

    store, keys = _store_and_keys(args.store)
    out: Path = args.out
    fmt = FORMATS.get(out.suffix.lower())
    if fmt is None:
        raise UserError(f"--out = {out} must end in {' or '.join(FORMATS)}")
    if out.is_symlink() or out.is_dir():
        raise UserError(f"--out = {out} is a link or a folder: give a file path")
    if out.exists() and not args.force:
        raise UserError(f"--out = {out} exists: give --force to replace it")
    if out.resolve() == store.resolve():
        raise UserError(f"--out = {out} is the store itself")
    try:
        table = OutcomeTable.from_store(store, study=args.study)
    except ValueError as err:
        raise UserError(str(err)) from None
    if keys:
        table = _with_keys(table, keys)
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        table.to_parquet(out) if fmt == "parquet" else table.to_csv(out)
    except ImportError as err:
        raise UserError(str(err)) from None
    print(f"{len(table)} runs written to {out}")
    return 0


def _store_and_keys(path: Path) -> tuple[Path, dict[str, str]]:
    """The store file of ``path`` and, for a report folder, rule id -> rule key from its
    ``summary.json`` (ids that two keys share are left as ids)."""
    if path.is_dir():
        store = path / "runs.sqlite"
        if not store.is_file():
            raise UserError(f"STORE = {path} is a folder without runs.sqlite")
    elif path.is_file():
        store = path
    else:
        raise UserError(f"STORE = {path} does not exist")
    keys: dict[str, str] = {}
    summary = store.parent / "summary.json"
    if summary.is_file():
        try:
            data: JSONValue = json.loads(summary.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            data = None
        rules = data.get("rules") if isinstance(data, dict) else None
        if not isinstance(rules, dict):
            rules = {}
        by_id: dict[str, list[str]] = {}
        for key, entry in rules.items():
            rule_id = entry.get("rule_id") if isinstance(entry, dict) else None
            if isinstance(rule_id, str):
                by_id.setdefault(rule_id, []).append(key)
        keys = {rid: ks[0] for rid, ks in by_id.items() if len(ks) == 1}
    return store, keys


def _with_keys(table: OutcomeTable, keys: dict[str, str]) -> OutcomeTable:
    """``table`` with its ``rule_key`` column read from ``keys`` (rule id -> key)."""
    from reliability.outcomes import COLUMNS, OutcomeTable

    columns: dict[str, Sequence[str] | NDArray[np.generic]] = {
        c.name: table[c.name] for c in COLUMNS
    }
    columns["rule_key"] = [keys.get(str(rid), str(rid)) for rid in table["rule_id"]]
    return OutcomeTable(columns)


#: ``tethernet export``.
COMMAND = options.Command(
    "export",
    help="write a result store's runs as one table (Parquet or CSV), one row per run",
    description=(
        "Every run stored in a result store (a runs.sqlite, or a report folder holding one) as "
        "one table with typed columns: study, rule key, kind and id, seed, sample index, scenario, "
        "success, CQI and its terms, containment, locked pairs, close time, divergence, cost "
        "(reliability.outcomes.COLUMNS). In a report folder the rules' keys are read from its "
        "summary.json. Reads the store only; simulates nothing."
    ),
    add_arguments=add_arguments,
    run=run,
)
