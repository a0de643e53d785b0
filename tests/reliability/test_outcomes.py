"""reliability.outcomes: the typed outcome table (one row per run) and ``tethernet export``."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from capture.config import CaptureConfig
from capture.scenario import DoESampler
from reliability.context import MonteCarlo
from reliability.estimate import estimate
from reliability.outcomes import COLUMNS, OutcomeTable
from studies.cli import main
from surrogates.synthetic import ScenarioBumpSimulator


@pytest.fixture()
def store(tmp_path: Path, tiny_config: CaptureConfig) -> tuple[Path, dict[str, list[dict]]]:
    """A store with two rules' DoE runs (synthetic simulator) and the records estimate gave."""
    path = tmp_path / "report" / "runs.sqlite"
    path.parent.mkdir()
    sim = ScenarioBumpSimulator()
    records = {}
    for t in (15.0, 17.5):
        mc = MonteCarlo(config=tiny_config, simulator=sim, store=path, study="compare:doe")
        est = estimate(t, DoESampler(), 7, seed=4, mc=mc, n_bootstrap=0)
        records[est.rule_id] = list(est.records)
    return path, records


def test_columns_are_typed_and_equal_the_records(store: tuple[Path, dict]) -> None:
    path, records = store
    table = OutcomeTable.from_store(path)
    assert len(table) == 14 and table.column_names == tuple(c.name for c in COLUMNS)
    assert table["cqi"].dtype == np.float64 and table["success"].dtype == np.bool_
    assert table["sample_index"].dtype == np.int64
    for rid, recs in records.items():
        rows = [r for r in table.rows() if r["rule_id"] == rid]
        assert [r["sample_index"] for r in rows] == [r["sample_index"] for r in recs]
        assert [r["success"] for r in rows] == [bool(r["success"]) for r in recs]
        assert [r["distance_m"] for r in rows] == [r["scenario"]["distance_m"] for r in recs]
        assert {r["study"] for r in rows} == {"compare:doe"} and rows[0]["rule_key"] == rid
    with pytest.raises(ValueError, match="read-only"):
        table["cqi"][0] = 0.0


def test_missing_values_and_bad_records() -> None:
    rec = {"seed": 1, "sample_index": 0, "success": False, "diverged": False, "cqi": 1.5}
    table = OutcomeTable.from_records([rec], rule_id="never", rule_key="k", rule_kind="fixed")
    (row,) = table.rows()
    assert math.isnan(row["close_time_s"]) and math.isnan(row["distance_m"])
    assert row["target_contained"] is None and row["diverged_reason"] == ""
    assert (row["rule_key"], row["rule_kind"], row["n_locked"]) == ("k", "fixed", -1)
    with pytest.raises(ValueError, match="rule 'x' has no success, diverged: not a run outcome"):
        OutcomeTable.from_records([{"seed": 1, "sample_index": 0}], rule_id="x")
    with pytest.raises(ValueError, match="missing"):
        OutcomeTable({"cqi": [1.0]})
    pytest.importorskip("pandas")  # comes with SALib (the sensitivity extra)
    df = table.to_pandas()
    assert str(df["target_contained"].dtype) == "boolean" and df["target_contained"].isna().all()
    assert str(df["rule_id"].dtype) == "string" and str(df["n_locked"].dtype) == "int64"


def test_parquet_and_csv_round_trip(store: tuple[Path, dict], tmp_path: Path) -> None:
    pytest.importorskip("pyarrow")
    pd = pytest.importorskip("pandas")

    table = OutcomeTable.from_store(store[0], study="compare:doe")
    back = pd.read_parquet(table.to_parquet(tmp_path / "t.parquet"))
    want = table.to_pandas()
    assert list(back.columns) == list(want.columns)
    assert back["success"].tolist() == want["success"].tolist()
    assert np.allclose(back["cqi"], want["cqi"], equal_nan=True)
    with table.to_csv(tmp_path / "t.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 14 and rows[0]["rule_id"] == table["rule_id"][0]
    with pytest.raises(ValueError, match=r"study = 'nope' is not in store .*compare:doe"):
        OutcomeTable.from_store(store[0], study="nope")


def test_tethernet_export_names_the_report_keys(
    store: tuple[Path, dict], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("pyarrow")
    pd = pytest.importorskip("pandas")

    path = store[0]
    summary = {"rules": {"fixed": {"rule_id": "fixed:15.0"}, "late": {"rule_id": "fixed:17.5"}}}
    (path.parent / "summary.json").write_text(json.dumps(summary))
    out = tmp_path / "runs.parquet"
    assert main(["export", str(path.parent), "--out", str(out)]) == 0
    assert "14 runs written" in capsys.readouterr().out
    df = pd.read_parquet(out)
    assert dict(zip(df["rule_id"], df["rule_key"], strict=True)) == {
        "fixed:15.0": "fixed",
        "fixed:17.5": "late",
    }
    assert main(["export", str(path), "--out", str(out)]) == 2  # exists, no --force
    assert "exists: give --force" in capsys.readouterr().err
    assert main(["export", str(path), "--out", str(tmp_path / "t.xlsx")]) == 2
    assert "must end in .parquet or .csv" in capsys.readouterr().err
    assert main(["export", str(tmp_path / "none"), "--out", str(out), "--force"]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_analyses_over_the_table_give_the_estimates_of_the_records(
    store: tuple[Path, dict],
) -> None:
    from reliability import SuccessEstimate, compare

    path, records = store
    table = OutcomeTable.from_store(path)
    ests = {}
    for rid, recs in records.items():
        got = table.select(study="compare:doe", rule_id=rid).success_estimate(n_bootstrap=50)
        want = SuccessEstimate.from_outcomes(recs, rid, n_bootstrap=50)
        for name in ("n", "k", "p_hat", "ci_exact", "n_locked_hist", "sample_indices"):
            assert getattr(got, name) == getattr(want, name), name
        assert got.cqi["mean"] == want.cqi["mean"]
        ests[rid] = (got, want)
    (a, a0), (b, b0) = ests.values()
    assert compare(a, b).to_dict() == compare(a0, b0).to_dict()
    assert len(table.select(rule_id="fixed:15.0")) == 7 and len(table.select(study="x")) == 0
    with pytest.raises(ValueError, match="needs the runs of one rule_id"):
        table.success_estimate()
    with pytest.raises(KeyError, match="no column 'colour'"):
        table.select(colour="red")
