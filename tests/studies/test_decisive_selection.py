"""studies.decisive.selection: the PPO candidates read from the selection table's stores, the
protocol's choice (P, then lower mean CQI, then the later checkpoint) and its rule for further
training blocks."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import pytest

from capture import DoESampler
from capture.config import CaptureConfig
from capture.validation import InputError
from reliability.flights import flights_study
from reliability.store import ResultStore
from reliability.synthetic import synthetic_outcome
from studies.compare.settings import load_rules_file, settings_rule
from studies.decisive.__main__ import main as decisive
from studies.decisive.selection import (
    MIN_GAIN,
    PolicyPoint,
    block_decision,
    choose,
    read_policy_points,
)

RULES = Path(__file__).resolve().parents[2] / "docs/results/selection/rules.toml"
SEED, N = 33000, 30


def _store(path: Path, successes_of: dict[str, int], cqi_offset: dict[str, float]) -> None:
    """Each rule id captures its first ``successes_of[id]`` flights (CQI 1.5 + its offset),
    and fails the rest (CQI 2.5)."""
    config = CaptureConfig()
    db = ResultStore(path)
    sid = db.open_study(**flights_study(SEED, config, config.uncertainty, "default"))
    for rid, k in successes_of.items():
        db.add(
            sid,
            rid,
            [
                synthetic_outcome(
                    SEED,
                    i,
                    success=i < k,
                    cqi=1.5 + cqi_offset.get(rid, 0.0) if i < k else 2.5,
                    scenario=DoESampler().scenario_for_run(SEED, i),
                    close_time_s=20.0 + 0.1 * i,
                )
                for i in range(N)
            ],
        )
    db.close()


def _ids() -> dict[str, str]:
    return {str(e["key"]): settings_rule(e).rule_id for e in load_rules_file(RULES).rules}


def test_the_choice_is_read_from_the_stores_with_the_protocol_s_tie_rules(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ids = _ids()
    successes = dict.fromkeys(ids.values(), 10)
    # seed objective: two candidates tie on 20 successes; the lower mean CQI wins, though it is
    # the earlier checkpoint
    successes[ids["PPO_seed_140032_med"]] = 20
    successes[ids["PPO_seed_120064_det"]] = 20
    # a learning-curve checkpoint does better still, but is not a candidate (20k steps)
    successes[ids["PPO_seed_curve_20224_med"]] = 25
    # reliability objective: two tie on successes and CQI; the later checkpoint wins
    successes[ids["PPO_rel_s1_16384_sto"]] = 22
    successes[ids["PPO_rel_s0_18432_med"]] = 22
    offset = {ids["PPO_seed_140032_med"]: 0.1}
    table = tmp_path / "selection"
    table.mkdir()
    _store(table / "runs-000-029.sqlite", successes, offset)
    points = read_policy_points(RULES, [table / "runs-000-029.sqlite"], seed=SEED, n=N)
    by_key = {p.key: p for p in points}
    assert len(points) == len(ids)  # every rule of the file is a policy
    assert not by_key["PPO_seed_curve_20224_med"].candidate
    assert by_key["PPO_seed_120064_det"].candidate
    assert by_key["PPO_seed_140032_med"].objective == "seed"
    assert by_key["PPO_rel_s0_18432_med"].objective == "reliability"
    assert by_key["PPO_rel_s0_18432_med"].actions == "median"
    assert by_key["PPO_seed_140032_med"].global_step == 140032
    assert by_key["PPO_seed_120064_det"].mean_cqi == pytest.approx((20 * 1.5 + 10 * 2.5) / 30)
    assert choose(points, "seed").key == "PPO_seed_120064_det"
    assert choose(points, "reliability").key == "PPO_rel_s0_18432_med"
    # the command line says the same, and that the first block after 160k (to 200,192 steps)
    # raised the best P by nothing here: no further block
    assert decisive(["select-ppo", str(table), "--rules", str(RULES), "--n", str(N)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("PPO_seed: PPO_seed_120064_det (")
    assert "next block: stop (the block to 200192 steps raised the best P by +0.000" in out
    # the same outcomes are PPO's learning curve, each at its run's simulated training seconds
    from policy.train import training_simulated_s
    from studies.learned_rules import ppo_curve

    curve = {
        q.point.key: q for q in ppo_curve(RULES, [table / "runs-000-029.sqlite"], seed=SEED, n=N)
    }
    rel = curve["PPO_rel_s0_curve_4096_med"]
    assert rel.point.decision_interval_s == 0.5 and not rel.point.candidate
    assert rel.training_simulated_s == training_simulated_s(rel.point.run, 4096, 0.5)
    seed_pts = sorted(
        (q for q in curve.values() if q.point.objective == "seed"),
        key=lambda q: q.point.global_step,
    )
    assert [q.training_simulated_s for q in seed_pts] == sorted(
        q.training_simulated_s for q in seed_pts
    )
    assert 20_000 < curve["PPO_seed_160000_med"].training_simulated_s < 30_000
    # a flight missing for one rule: refused, nothing chosen
    with pytest.raises(InputError, match=r"has 30 of the 31 flights"):
        read_policy_points(RULES, [table / "runs-000-029.sqlite"], seed=SEED, n=N + 1)


def _point(step: int, p: float, objective: str = "seed") -> PolicyPoint:
    return PolicyPoint(
        f"k{step}",
        f"policy:{step}",
        objective,
        "run",
        step,
        "median",
        0,
        100,
        p,
        (0, 1),
        1.8,
        math.nan,
    )


def test_training_goes_on_only_while_a_block_raises_the_best_p_by_the_protocol_s_gain() -> None:
    before = [_point(120_064, 0.80), _point(140_032, 0.83), _point(160_000, 0.81)]
    assert block_decision(before, "seed").train_next  # the first block is always trained
    # block 160k-200k: best 0.83 -> 0.85, a gain of exactly MIN_GAIN: on
    up = [*before, _point(180_000, 0.84), _point(200_000, 0.83 + MIN_GAIN)]
    d = block_decision(up, "seed")
    assert d.train_next and d.best_before == 0.83 and d.trained_to == 200_000
    # block 200k-240k: best 0.85 -> 0.86, less than MIN_GAIN: stop
    flat = [*up, _point(220_000, 0.86), _point(240_000, 0.80)]
    d = block_decision(flat, "seed")
    assert not d.train_next and "less than" in d.reason
    # the most training ends it whatever the gain
    last = [replace(_point(480_000, 0.99), key="end"), *flat]
    assert not block_decision(last, "seed").train_next
    with pytest.raises(InputError, match="no reliability-objective checkpoint"):
        choose(before, "reliability")


def test_a_written_choice_names_its_run_relative_to_the_working_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    inside = replace(_point(120_064, 0.8), run=str(tmp_path / "ppo" / "seed_0"))
    outside = replace(_point(120_064, 0.8), run="/elsewhere/seed_0")
    assert inside.to_json()["run"] == "ppo/seed_0"
    assert outside.to_json()["run"] == "/elsewhere/seed_0"
    assert inside.run == str(tmp_path / "ppo" / "seed_0")  # the point itself keeps its path


@pytest.mark.parametrize(
    "step", ["best-fixed", "select-ppo", "assemble", "freeze", "controls", "report"]
)
def test_each_step_help_says_what_it_does_and_no_placeholder_defaults(
    step: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exit_info:
        decisive([step, "--help"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    # the step's one-line summary heads its --help (not only the list of steps)
    head = text.split("positional arguments:")[0]
    assert len(head.split("\n\n", 1)[1].strip()) > 20
    assert "(default: None)" not in text
