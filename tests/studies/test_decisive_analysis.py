"""studies.decisive: the frozen rules (refused when a file or an id changed), the held-out
analyses read from stores (refused before every flight is stored), the threshold curves and
the simultaneous band's coverage, and the command line end to end on synthetic stores."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from capture import DoESampler
from capture.config import CaptureConfig, contact_preset
from capture.validation import InputError
from reliability.flights import flights_study
from reliability.store import ResultStore
from reliability.synthetic import synthetic_outcome
from studies.decisive import primary_family
from studies.decisive.__main__ import main as decisive
from studies.decisive.analysis import (
    analyse,
    difference_band,
    read_flights,
    threshold_successes,
)
from studies.decisive.frozen import freeze, load_frozen
from studies.decisive.primary import GRID_S
from studies.decisive.report import _distinct_names

REPO = Path(__file__).resolve().parents[2]
POLICY = REPO / "docs/results/full/policy_seed/seed_0/checkpoints/step_000160000"
SCENARIO_AWARE = REPO / "docs/results/full/baseline/scenario_aware.json"

# each rule's success probability; one uniform draw a flight shared by every rule (paired)
P_RULE = {"fixed:21.0": 0.70, "fixed:24.15": 0.62, "L": 0.86, "P": 0.80}


def _outcome(seed: int, i: int, u: float, p: float, close_time_s: float) -> dict[str, object]:
    success = u < p
    cqi = 1.0 + u / p if success else 2.0 + (u - p) / (1.0 - p)
    scenario = DoESampler().scenario_for_run(seed, i)
    return synthetic_outcome(
        seed, i, success=success, cqi=cqi, scenario=scenario, close_time_s=close_time_s
    ).to_dict()


def _write_store(
    path: Path,
    seed: int,
    indices: range,
    rules: dict[str, float],
    *,
    grid: bool = True,
    config: CaptureConfig | None = None,
) -> None:
    """Synthetic flights of ``seed`` under the flights' study key: each rule id's outcomes,
    and (``grid``) every grid time's, with success probability peaking at 21 s."""
    config = config if config is not None else CaptureConfig()
    db = ResultStore(path)
    sid = db.open_study(**flights_study(seed, config, config.uncertainty, "default"))
    rng = np.random.default_rng(np.random.SeedSequence([seed, 7]))
    u = rng.random(max(indices) + 1)
    for i in indices:
        for rid, p in rules.items():
            # the policy closes at 21.0 s on even flights, 21.1 s on odd ones
            close_s = 21.0 + 0.1 * (i % 2) if rid == "P" else 21.0
            db.add(sid, rid, [_outcome(seed, i, u[i], p, close_s)])
        if grid:
            for t in GRID_S:
                p = max(0.05, 0.70 - 0.03 * abs(t - 21.0))
                # flights the fixed times all miss are caught by some other grid time
                p = 0.99 if (u[i] > 0.9 and t == 30.0) else p
                db.add(sid, f"fixed:{t}", [_outcome(seed, i, u[i], p, t)])
            db.add_flight(sid, i, b"synthetic")
    db.close()


IDS = {"F*": "fixed:21.0", "F_BO": "fixed:24.15", "L*": "L", "PPO_seed": "P"}
#: The report's figures.
_FIGURES = ("threshold_curves.png", "difference_bands.png")


def test_the_analyses_read_every_rule_from_the_stores_and_agree_with_their_definitions(
    tmp_path: Path,
) -> None:
    seed, n = 34000, 60
    a, b = tmp_path / "runs-000-029.sqlite", tmp_path / "runs-030-059.sqlite"
    _write_store(a, seed, range(0, 30), P_RULE)
    _write_store(b, seed, range(30, 60), P_RULE)
    data = read_flights([a, b], IDS, seed=seed, n=n, grid_s=GRID_S, n_bootstrap=200)
    assert {k: e.n for k, e in data.estimates.items()} == dict.fromkeys(IDS, n)
    assert len(data.created_utc) == 2
    result = analyse(data, n_bootstrap=200)
    # the primary family is the protocol's function on the same estimates
    again = primary_family(data.estimates, n=n, seed=seed, n_bootstrap=200)
    assert [(t.name, t.holm_pvalue) for t in result.primary] == [
        (t.name, t.holm_pvalue) for t in again
    ]
    # hindsight: the flights some grid time captures, read from the grid's outcomes
    assert data.table is not None
    assert result.hindsight is not None
    assert result.hindsight.successes == int(data.table.success.any(axis=1).sum())
    f_star = data.estimates["F*"].p_hat
    gap = result.hindsight.p - f_star
    assert result.rules["L*"].gap_share == pytest.approx(
        (data.estimates["L*"].p_hat - f_star) / gap
    )
    assert result.rules["F*"].gap_share == pytest.approx(0.0)
    # the synthetic flights hold the target exactly when they succeed
    for name, est in data.estimates.items():
        assert result.rules[name].n_not_contained == est.n - est.k > 0, name
    # the reported median close is an observed instant, the one the median control closes at
    # (half the flights close at 21.0 s, half at 21.1 s: not their midpoint)
    assert result.rules["PPO_seed"].median_close_time_s == 21.0
    # threshold curves: at c = 2 each is the rule's P[success]; they never fall as c grows
    for name, curve in result.curves.items():
        j = curve.thresholds.index(2.0)
        assert curve.successes[j] == data.estimates[name].k
        assert all(np.diff(curve.successes) >= 0)
        assert all(
            lo <= k / n <= hi
            for lo, k, hi in zip(curve.low, curve.successes, curve.high, strict=True)
        )
    # the difference band is centred on the paired difference of the curves
    band = result.bands["L*"]
    diff = np.subtract(result.curves["L*"].p, result.curves["F*"].p)
    np.testing.assert_allclose(band.diff, diff, atol=1e-12)
    assert all(lo <= d <= hi for lo, d, hi in zip(band.low, band.diff, band.high, strict=True))
    # secondary: F_BO against F*, not the primary pairs again
    assert [t.name for t in result.secondary] == ["F_BO vs F*"]
    json.dumps(result.to_json(), allow_nan=True)


def test_no_analysis_before_every_flight_is_stored(tmp_path: Path) -> None:
    seed = 34000
    path = tmp_path / "runs-000-039.sqlite"
    _write_store(path, seed, range(40), {k: v for k, v in P_RULE.items() if k != "P"})
    _write_store(path, seed, range(39), {"P": 0.8}, grid=False)
    with pytest.raises(InputError, match=r"rule PPO_seed \(P\) has 39 of the 40 flights"):
        read_flights([path], IDS, seed=seed, n=40)
    with pytest.raises(InputError, match=r"different configuration .*seed: 34000 -> 1"):
        read_flights([path], IDS, seed=1, n=40)
    with pytest.raises(InputError, match="none of the 0 stores holds the flights of seed 1"):
        read_flights([], IDS, seed=1, n=40)


def test_threshold_successes_refuse_records_scored_under_another_convention() -> None:
    ok = _outcome(5, 0, 0.2, 0.9, 21.0)
    m = threshold_successes([ok], [1.0, 1.5, 2.0, 2.5])
    cqi = float(ok["cqi"])  # type: ignore[arg-type]
    assert m[0].tolist() == [cqi < 1.0, cqi < 1.5, True, True]
    bad = {**ok, "success": False}
    with pytest.raises(ValueError, match=r"stored verdict is not 'held and CQI < 2\.0'"):
        threshold_successes([bad], [2.0])
    # a run held by the volume rule but never closed fails at every threshold
    never = {**ok, "close_time_s": None, "success": False}
    assert not threshold_successes([never], [3.0]).any()


def test_the_simultaneous_band_covers_the_whole_true_difference_curve() -> None:
    """Over 200 synthetic studies of 400 paired flights (the protocol's N), the 95%
    simultaneous band contains the true P_a(c) − P_b(c) at all 9 thresholds at once in 187 of
    them (93.5%; 91.5% at 150 flights: the bootstrap's usual shortfall on 0/1 data, said in
    docs/results/decisive), and is wider than a pointwise 1.96 s band, which covers the curve
    far less often."""
    thresholds = np.linspace(1.2, 2.8, 9)
    rng = np.random.default_rng(np.random.SeedSequence(2026))

    def draw(n: int) -> tuple[np.ndarray, np.ndarray]:
        base = rng.random(n)
        cqi_a = 1.0 + 2.0 * base
        cqi_b = 1.0 + 2.0 * np.clip(base + rng.normal(0.06, 0.08, n), 0, 1)  # b a bit worse
        return cqi_a[:, None] < thresholds, cqi_b[:, None] < thresholds

    big_a, big_b = draw(2_000_000)
    truth = big_a.mean(axis=0) - big_b.mean(axis=0)
    covered = covered_pointwise = 0
    for k in range(200):
        a, b = draw(400)
        band = difference_band(a, b, thresholds, n_bootstrap=1000, seed=k)
        low, high, diff = np.array(band.low), np.array(band.high), np.array(band.diff)
        covered += bool(np.all((low <= truth) & (truth <= high)))
        half = (high - diff) / band.critical_value * 1.96
        covered_pointwise += bool(np.all(np.abs(diff - truth) <= half))
        assert band.critical_value > 1.96
    # 95% nominal (190 of 200 expected, binomial sd 3.1); a pointwise band covers ~60%
    assert covered >= 180, (covered, covered_pointwise)
    assert covered_pointwise < 150


def _rules_file(folder: Path) -> Path:
    for suffix in (".safetensors", ".json"):  # the JSON names its weights file
        shutil.copy(POLICY.with_suffix(suffix), folder / POLICY.with_suffix(suffix).name)
    shutil.copy(SCENARIO_AWARE, folder / "scenario_aware.json")
    path = folder / "rules.toml"
    path.write_text(
        "[[rules]]\n"
        'key = "F_star"\nkind = "fixed"\nparameters = { close_time_s = 21.0 }\n'
        "[[rules]]\n"
        'key = "F_BO"\nkind = "fixed"\nparameters = { close_time_s = 24.15 }\n'
        "[[rules]]\n"
        'key = "SA"\nkind = "scenario_aware"\nparameters = { path = "scenario_aware.json" }\n'
        "[[rules]]\n"
        'key = "PPO_seed"\nkind = "policy"\n'
        'parameters = { path = "step_000160000.safetensors", actions = "median" }\n',
        encoding="utf-8",
    )
    return path


def test_frozen_rules_are_refused_once_a_file_or_the_rules_change(tmp_path: Path) -> None:
    rules = _rules_file(tmp_path)
    frozen = freeze(rules, tmp_path / "frozen.json", l_star="SA")
    ids = frozen.rule_ids()
    assert ids["F*"] == "fixed:21.0" and ids["F_BO"] == "fixed:24.15"
    assert ids["PPO_seed"].startswith("policy:") and ids["PPO_seed"].endswith(":median")
    assert ids["L*"] == ids["SA"]
    ppo = dict(next(r for r in frozen.rules if r.key == "PPO_seed").files)
    assert set(ppo) == {"step_000160000.json", "step_000160000.safetensors"}
    assert load_frozen(tmp_path / "frozen.json").rule_ids() == ids
    # the primary family's four rules (here SA is L*) as a rules file of their own
    from studies.compare.settings import load_rules_file, settings_rule

    primary = load_rules_file(tmp_path / "primary_rules.toml").rules
    assert {str(e["key"]): settings_rule(e).rule_id for e in primary} == {
        "F_star": ids["F*"],
        "F_BO": ids["F_BO"],
        "SA": ids["SA"],
        "PPO_seed": ids["PPO_seed"],
    }
    # one changed byte of the policy's weights
    weights = tmp_path / "step_000160000.safetensors"
    original = weights.read_bytes()
    weights.write_bytes(original[:-1] + bytes([original[-1] ^ 1]))
    with pytest.raises(
        InputError, match=r"rule PPO_seed's file .*step_000160000\.safetensors changed"
    ):
        load_frozen(tmp_path / "frozen.json")
    weights.write_bytes(original)
    # another close time in the rules file
    rules.write_text(rules.read_text().replace("24.15", "24.0"), encoding="utf-8")
    with pytest.raises(InputError, match=r"the rules file's file .* changed since it was frozen"):
        load_frozen(tmp_path / "frozen.json")


def test_freezing_needs_the_primary_rules_and_an_l_star_among_the_candidates(
    tmp_path: Path,
) -> None:
    rules = _rules_file(tmp_path)
    with pytest.raises(InputError, match="l_star = 'PPO_seed' must be the key of one of its"):
        freeze(rules, tmp_path / "frozen.json", l_star="PPO_seed")
    rules.write_text(rules.read_text().replace('key = "F_BO"', 'key = "F_nominal"'))
    with pytest.raises(InputError, match="F_nominal are not the protocol's"):
        freeze(rules, tmp_path / "frozen.json", l_star="SA")
    assert not (tmp_path / "frozen.json").exists()


def test_the_command_line_freezes_reports_and_refuses_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rules = _rules_file(tmp_path)
    assert decisive(["freeze", str(rules), "--l-star", "SA"]) == 0
    ids = load_frozen(tmp_path / "frozen.json").rule_ids()
    held = tmp_path / "held-out"
    held.mkdir()
    probs = {ids["F*"]: 0.7, ids["F_BO"]: 0.62, ids["SA"]: 0.86, ids["PPO_seed"]: 0.8}
    _write_store(held / "runs-000-039.sqlite", 34000, range(40), probs)
    bouncy = tmp_path / "bouncy"
    bouncy.mkdir()
    config = CaptureConfig(contact=contact_preset("bouncy"))
    _write_store(bouncy / "runs-000-019.sqlite", 34000, range(20), probs, grid=False, config=config)
    out = tmp_path / "report"
    argv = ["report", str(tmp_path / "frozen.json"), "--held-out", str(held), "--out", str(out)]
    contact = ["--contact", f"bouncy={bouncy}", "--n-contact", "20", "--n-bootstrap", "50"]
    assert decisive([*argv, *contact, "--n", "40"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert [t["name"] for t in summary["primary"]] == [
        "L* vs F*",
        "PPO_seed vs F*",
        "PPO_seed vs F_BO",
    ]
    assert summary["held_out"]["n"] == 40
    assert [t["n"] for t in summary["contact"]["bouncy"]] == [20, 20, 20]
    assert summary["provenance"]["frozen_utc"]
    for name in ("report.md", "report.html", *(f"figures/{f}" for f in _FIGURES)):
        assert (out / name).is_file()
    report = (out / "report.md").read_text()
    for t in summary["primary"]:
        a, _, b = t["name"].partition(" vs ")
        verb = "captures" if t["shown_better"] else "is not shown to capture"
        assert f"{a} {verb} more often than {b}: " in report, t["name"]
    # each claim carries the contact model's own ΔP and interval, as stored
    for u in summary["contact"]["bouncy"]:
        lo, hi = u["diff_success_ci"]
        said = "shown better" if u["shown_better"] else "not shown"
        assert (
            f"Under the 'bouncy' contact model: ΔP {u['diff_success']:+.3f} "
            f"({lo:+.3f} to {hi:+.3f}), {said}." in report
        ), u["name"]
    capsys.readouterr()
    # one more flight than stored: one line, exit 2
    assert decisive([*argv, "--n", "41"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: rule") and "of the 41 flights" in err and "\n" not in err


def test_real_flights_of_a_small_model_go_from_frozen_rules_to_the_report(
    tmp_path: Path, tiny_toml: Path
) -> None:
    """The whole path on real (small-model) flights: rules frozen, the table flown in blocks
    with them (studies.flight_blocks), the report read from its stores; each rule's outcomes
    there are the grid's where it closes on the grid."""
    from studies.flight_blocks import build

    rules = tmp_path / "rules.toml"
    rules.write_text(
        "[[rules]]\n"
        'key = "F_star"\nkind = "fixed"\nparameters = { close_time_s = 0.3 }\n'
        "[[rules]]\n"
        'key = "F_BO"\nkind = "fixed"\nparameters = { close_time_s = 0.35 }\n'
        "[[rules]]\n"
        'key = "SA"\nkind = "distance_below"\n'
        "parameters = { distance_m = 100.0, min_time_s = 0.25 }\n"
        "[[rules]]\n"
        'key = "PPO_seed"\nkind = "distance_below"\n'
        "parameters = { distance_m = 100.0, min_time_s = 0.22 }\n",
        encoding="utf-8",
    )
    assert decisive(["freeze", str(rules), "--l-star", "SA"]) == 0
    model = ["--preset", "small", "--config", str(tiny_toml)]
    grid = ["--grid-start-s", "0.2", "--grid-stop-s", "0.4", "--grid-step-s", "0.1"]
    held = tmp_path / "held-out"
    held.mkdir()
    extra = [*model, *grid, "--rules", str(rules)]
    assert build(held, seed=34000, n=3, block_size=2, extra=extra) == 0
    out = tmp_path / "report"
    argv = ["report", str(tmp_path / "frozen.json"), "--held-out", str(held), "--n", "3"]
    argv += [*model, *grid, "--n-bootstrap", "20", "--out", str(out), "--no-figures"]
    assert decisive(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    rules_out = summary["rules"]
    assert {k: v["n"] for k, v in rules_out.items()} == dict.fromkeys(
        ("F*", "F_BO", "SA", "PPO_seed", "L*"), 3
    )
    assert rules_out["L*"]["rule_id"] == rules_out["SA"]["rule_id"]
    assert summary["hindsight_bound"]["n"] == 3
    assert rules_out["F*"]["successes"] <= summary["hindsight_bound"]["successes"]
    # these flights were registered after the protocol's commit (a git clone: CI's)
    assert summary["provenance"]["protocol_first"] is True
    assert (out / "report.md").read_text().count("| L* vs F* |") == 1
    # real runs carry their final-window series: re-scored under every convention, and the
    # default convention's successes are the verdicts'
    default = summary["conventions"]["default"]
    assert {k: v["k"] for k, v in default.items()} == {
        k: v["successes"] for k, v in rules_out.items()
    }
    assert all(
        "skipped" not in v for conv in summary["conventions"].values() for v in conv.values()
    )
    # the report again, from the stores alone: the same summary but for its provenance
    again = tmp_path / "again"
    assert decisive([*argv[:-3], "--out", str(again), "--no-figures"]) == 0
    second = json.loads((again / "summary.json").read_text())
    summary.pop("provenance"), second.pop("provenance")
    assert second == summary
    # the state-blind controls: made from PPO_seed's held-out close times, flown blind for
    # themselves alone, then compared with PPO_seed as secondary tests
    assert decisive(["controls", str(tmp_path / "frozen.json"), "--held-out", str(held),
                     "--n", "3", *model]) == 0  # fmt: skip
    controls = tmp_path / "controls.toml"
    assert "random_close" in controls.read_text() and "median_close" in controls.read_text()
    blind = [*model, *grid, "--rules", str(controls), "--blind"]
    assert build(held, seed=34000, n=3, block_size=2, extra=blind) == 0
    with_controls = tmp_path / "with-controls"
    argv = [*argv[:-3], "--out", str(with_controls), "--no-figures", "--controls", str(controls)]
    assert decisive(argv) == 0
    third = json.loads((with_controls / "summary.json").read_text())
    assert {"random_control", "median_control"} <= set(third["rules"])
    names = [t["name"] for t in third["secondary"]]
    assert "PPO_seed vs random_control" in names and "PPO_seed vs median_control" in names
    assert third["primary"] == summary["primary"]  # the primary family is untouched


def test_the_rules_file_is_assembled_from_the_choices_and_frozen(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """F* from the training table, F_BO the reference's 24.15 s, the learned rules and L* from
    the learned folder, the PPO picks from the selection stores: written, then frozen."""
    from reliability.flights import build_table
    from studies.decisive.assemble import assemble_rules
    from surrogates.learned_rules import fit_threshold_rule
    from tests.studies.test_decisive_selection import RULES, _store
    from tests.surrogates.test_learned_rules import synthetic_flights

    train = tmp_path / "flights"
    train.mkdir()
    _write_store(train / "runs-000-029.sqlite", 32000, range(30), {})
    learned = tmp_path / "learned"
    (learned / "rules").mkdir(parents=True)
    fit_threshold_rule(synthetic_flights(30, 1)).save(learned / "rules" / "threshold")
    (learned / "best_rule.json").write_text(json.dumps({"chosen": {"kind": "threshold"}}))
    selection = tmp_path / "selection"
    selection.mkdir()
    from studies.compare.settings import load_rules_file, settings_rule

    ids = {str(e["key"]): settings_rule(e).rule_id for e in load_rules_file(RULES).rules}
    successes = dict.fromkeys(ids.values(), 5)
    successes[ids["PPO_seed_140032_sto"]] = 20
    successes[ids["PPO_rel_s1_20480_det"]] = 21
    _store(selection / "runs-000-029.sqlite", successes, {})
    out = tmp_path / "decisive" / "rules.toml"
    choices = dict(
        training=[train / "runs-000-029.sqlite"],
        learned=learned,
        selection=[selection / "runs-000-029.sqlite"],
        selection_rules=RULES,
        n_training=30,
        n_selection=30,
    )
    frozen = assemble_rules(out, **choices)
    table = build_table(GRID_S, 30, 32000, read_stores=[ResultStore(train / "runs-000-029.sqlite")])
    f_star = table.best_fixed_time(n_bootstrap=0).close_time_s
    capsys.readouterr()
    assert decisive(["best-fixed", str(train), "--seed", "32000", "--n", "30"]) == 0
    assert f"# F* = {f_star:g} s" in capsys.readouterr().out
    got = frozen.rule_ids()
    assert got["F*"] == f"fixed:{f_star}" and got["F_BO"] == "fixed:24.15"
    assert got["L*"] == got["L_thr"] and frozen.l_star == "L_thr"
    assert got["PPO_seed"] == ids["PPO_seed_140032_sto"]
    assert got["PPO_rel"] == ids["PPO_rel_s1_20480_det"]
    assert load_frozen(out.parent / "frozen.json").rule_ids() == got
    # the policies lie outside the manifest's folder: recorded relative, so a clone reads them
    manifest = json.loads((out.parent / "frozen.json").read_text())
    ppo_files = next(r["files"] for r in manifest["rules"] if r["key"] == "PPO_seed")
    assert ppo_files and all(f.startswith("../") for f in ppo_files)
    # no L* chosen: refused in one line
    (learned / "best_rule.json").write_text("{}")
    with pytest.raises(InputError, match="no L\\* chosen"):
        assemble_rules(out, **choices)


def test_a_rule_frozen_under_two_names_is_drawn_once_with_both() -> None:
    """L* is one of the learned rules under a second name: the figures draw it once."""
    from types import SimpleNamespace

    rules = {
        name: SimpleNamespace(rule_id=rule_id)
        for name, rule_id in [("F*", "fixed:21.0"), ("L_bi", "learned:a"), ("L*", "learned:a")]
    }
    assert _distinct_names(SimpleNamespace(rules=rules)) == {  # type: ignore[arg-type]
        "F*": "F*",
        "L_bi": "L_bi (= L*)",
    }
