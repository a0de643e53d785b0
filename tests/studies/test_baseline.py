"""Ground-truth grid (surrogates.grid) and the baseline study's report (studies.baseline)."""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import pytest

from capture import Scenario
from capture.config import CaptureConfig
from capture.records import physics_record
from reliability.context import MonteCarlo
from studies.baseline import load_settings, run_baseline
from studies.cli import baseline
from surrogates.grid import grid_search
from surrogates.scenario_aware import ScenarioAwareCloseTime
from surrogates.synthetic import ScenarioBumpSimulator


@pytest.mark.slow  # 12 physics runs
def test_grid_branching_matches_plain_estimates(
    small_config: CaptureConfig, tmp_path: Path
) -> None:
    times = [9.0, 6.0]
    mc = MonteCarlo(config=small_config)
    branched = grid_search(Scenario(), times, 2, seed=1, mc=mc)
    plain = grid_search(Scenario(), times, 2, seed=1, branching=False, mc=mc)
    stored = grid_search(Scenario(), times, 2, seed=1, mc=mc.replace(store=tmp_path / "g.sqlite"))
    assert branched.branching and not plain.branching and stored.branching
    assert branched.close_times_s == (6.0, 9.0) and branched.runs == 4
    for a, b, c in zip(branched.estimates, plain.estimates, stored.estimates, strict=True):
        strip = [physics_record(r) for r in a.records]
        assert strip == [physics_record(r) for r in b.records]
        assert strip == [physics_record(r) for r in c.records]
    with pytest.raises(ValueError, match=r"close_times_s entry 70\.0 is outside"):
        grid_search(Scenario(), [70.0], 2, mc=MonteCarlo(config=small_config))


@pytest.mark.slow  # the whole study twice: BO, grid, DoE and the scenario-aware fit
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
    # Optimum 16 s at the nominal 30 m, moving 0.6 s per metre over the DoE.
    bump = ScenarioBumpSimulator(peak_at_30m_s=16.0, slope_s_per_m=0.6, width_s=2.5)
    summary = run_baseline(settings, tmp_path / "rep", simulator=bump, verbose=False)
    rep = tmp_path / "rep"
    for name in (
        "history.json",
        "grid.json",
        "summary.json",
        "gp.png",
        "scenario_aware.json",
        "scenario_aware.png",
    ):
        assert (rep / name).stat().st_size > 0, name
    on_disk = json.loads((rep / "summary.json").read_text())
    assert on_disk["reduced"] is True and "REDUCED" in on_disk["note"]
    assert on_disk["runs"]["bo"] <= 60 and on_disk["runs"]["grid"] == 5 * 10
    assert on_disk["confirmation"]["n"] == 20
    assert summary["best_close_time_s"] == on_disk["best_close_time_s"]
    history = json.loads((rep / "history.json").read_text())
    assert len(history["points"]) == on_disk["runs"]["bo"] // 10
    assert on_disk["best_on_bound"] is False and on_disk["bound_note"] == ""
    # Scenario-aware baseline: quick settings (4 scenarios x 30 runs), saved rule, LOO error,
    # and the paired comparison on the same DoE runs as the fixed time's DoE estimate.
    sa = on_disk["scenario_aware"]
    assert sa["reduced"] is True and "REDUCED" in sa["note"]
    rule = ScenarioAwareCloseTime.load(rep / "scenario_aware.json")
    assert sa["rule_id"] == rule.rule_id
    assert len(sa["training"]["scenarios"]) == 4 and sa["runs"]["training"] <= 4 * 30
    assert sa["loo_cross_validation"]["n"] == 4
    doe = sa["doe_comparison"]
    fixed, aware, test = doe["fixed"], doe["scenario_aware"], doe["paired_test"]
    assert fixed["n"] == aware["n"] == test["n"] == 10
    assert fixed["p_success"] == on_disk["doe"]["p_hat"] == test["p_b"]
    assert aware["p_success"] == test["p_a"] and aware["rule_id"] == rule.rule_id
    assert fixed["mean_close_time_s"] == pytest.approx(summary["best_close_time_s"])
    assert 0.0 <= test["mcnemar_pvalue"] <= 1.0
    assert aware["ci_exact"][0] <= aware["p_success"] <= aware["ci_exact"][1]
    # A search interval that ends below the optimum: the summary says the best is on a bound.
    low = replace(settings, bounds_s=(11.0, 14.0), sa_enabled=False, grid_step_s=3.0)
    low_summary = run_baseline(low, tmp_path / "low", simulator=bump, verbose=False)
    assert low_summary["best_close_time_s"] > 13.9 and low_summary["best_on_bound"] is True
    assert "bound" in low_summary["bound_note"] and low_summary["scenario_aware"] is None


def test_cli_parser_and_settings_errors(tmp_path: Path) -> None:
    parser = argparse.ArgumentParser()
    baseline.COMMAND.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["baseline", "--quick", "--out", str(tmp_path)])
    assert args.quick and args.out == tmp_path and callable(args.func)
    full = load_settings()
    assert not full.reduced and full.preset == "full" and full.confirm_n == 100
    bad = tmp_path / "bad.toml"
    bad.write_text("[optimiser]\nbudget = 3\n")
    with pytest.raises(ValueError, match=r"unknown key 'budget' in .* \[optimiser\]"):
        load_settings(bad)
