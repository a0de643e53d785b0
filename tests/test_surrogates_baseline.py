"""Ground-truth grid (surrogates.grid) and the baseline study's report (studies.baseline)."""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import pytest

from capture import Scenario
from capture.config import CaptureConfig
from studies.baseline import add_parser, load_settings, run_baseline
from surrogates.grid import grid_search
from surrogates.synthetic import BumpSimulator


def test_grid_branching_matches_plain_estimates(
    small_config: CaptureConfig, tmp_path: Path
) -> None:
    times = [9.0, 6.0]
    kw = {"config": small_config}
    branched = grid_search(Scenario(), times, 2, seed=1, **kw)  # type: ignore[arg-type]
    plain = grid_search(Scenario(), times, 2, seed=1, branching=False, **kw)  # type: ignore[arg-type]
    stored = grid_search(
        Scenario(),
        times,
        2,
        seed=1,
        store=tmp_path / "g.sqlite",
        **kw,  # type: ignore[arg-type]
    )
    assert branched.branching and not plain.branching and stored.branching
    assert branched.close_times_s == (6.0, 9.0) and branched.runs == 4
    for a, b, c in zip(branched.estimates, plain.estimates, stored.estimates, strict=True):
        strip = [{k: v for k, v in r.items() if k != "wall_time_s"} for r in a.records]
        assert strip == [{k: v for k, v in r.items() if k != "wall_time_s"} for r in b.records]
        assert strip == [{k: v for k, v in r.items() if k != "wall_time_s"} for r in c.records]
    with pytest.raises(ValueError, match=r"close_times_s entry 70\.0 is outside"):
        grid_search(Scenario(), [70.0], 2, config=small_config)


def test_baseline_report_on_synthetic_model(tmp_path: Path) -> None:
    settings = replace(
        load_settings(quick=True),
        bounds_s=(8.0, 24.0),
        budget_runs=60,
        runs_per_point=10,
        confirm_n=20,
        grid_step_s=4.0,
        grid_n=10,
        doe_n=10,
        backend="serial",
        workers=1,
    )
    bump = BumpSimulator(peak_s=16.0)
    summary = run_baseline(settings, tmp_path / "rep", simulator=bump, verbose=False)
    rep = tmp_path / "rep"
    for name in ("history.json", "grid.json", "summary.json", "gp.png"):
        assert (rep / name).stat().st_size > 0, name
    on_disk = json.loads((rep / "summary.json").read_text())
    assert on_disk["reduced"] is True and "REDUCED" in on_disk["note"]
    assert on_disk["runs"]["bo"] <= 60 and on_disk["runs"]["grid"] == 5 * 10
    assert on_disk["confirmation"]["n"] == 20
    assert summary["best_close_time_s"] == on_disk["best_close_time_s"]
    history = json.loads((rep / "history.json").read_text())
    assert len(history["points"]) == on_disk["runs"]["bo"] // 10


def test_cli_parser_and_settings_errors(tmp_path: Path) -> None:
    parser = argparse.ArgumentParser()
    add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["baseline", "--quick", "--out", str(tmp_path)])
    assert args.quick and args.out == tmp_path and callable(args.func)
    full = load_settings()
    assert not full.reduced and full.preset == "full" and full.confirm_n == 100
    bad = tmp_path / "bad.toml"
    bad.write_text("[optimiser]\nbudget = 3\n")
    with pytest.raises(ValueError, match="unknown key 'budget' in \\[optimiser\\]"):
        load_settings(bad)
