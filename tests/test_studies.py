"""Study scripts: the fidelity report's statistics on synthetic stored runs."""

from __future__ import annotations

import json

import pytest

from studies import fidelity


def _row(model: str, seed: int, cqi: float, success: bool) -> dict:
    k, dt = {m[0]: (m[1], m[2]) for m in fidelity.MODELS}[model]
    return {
        "model": model,
        "stiffness_n_per_m": k,
        "timestep_s": dt,
        "close_time_s": 16.0,
        "seed": seed,
        "cqi": cqi,
        "success": success,
        "diverged": False,
        "wall_time_s": 10.0,
        "end_time_s": 36.0,
    }


def test_fidelity_report_pairs_runs_by_seed(tmp_path) -> None:
    rows = []
    for seed in range(4):
        rows.append(_row("default", seed, 1.0 + 0.1 * seed, True))
        # the reference is worse by exactly 0.2 on every seed, and fails on seed 3
        rows.append(_row("kevlar", seed, 1.2 + 0.1 * seed, seed != 3))
    path = tmp_path / "runs.jsonl"
    path.write_text("\n".join(json.dumps(r) for r in rows) + "\n{broken line\n")
    text = fidelity.report(path)
    kevlar = next(line for line in text.splitlines() if line.startswith("| kevlar"))
    # paired difference +0.200 with zero spread -> interval collapses to the value
    assert "+0.200 [+0.200, +0.200] (n=4)" in kevlar
    assert "3/4 = 0.75" in kevlar and "| -0.25 |" in kevlar
    default = next(line for line in text.splitlines() if line.startswith("| default"))
    assert "4/4 = 1.00" in default
    assert "1.150 [" in default  # mean of 1.0, 1.1, 1.2, 1.3


def test_fidelity_plan_is_seed_major_and_resumable(tmp_path) -> None:
    jobs = fidelity.plan([16.0], [0, 1], ["default", "kevlar"])
    assert [(j[0], j[4]) for j in jobs] == [
        ("default", 0),
        ("kevlar", 0),
        ("default", 1),
        ("kevlar", 1),
    ]
    assert fidelity.load_runs(tmp_path / "missing.jsonl") == []
    with pytest.raises(SystemExit):
        fidelity.main(["run", "--models", "nonexistent"])
