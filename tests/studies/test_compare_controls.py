"""The comparison report's issue-12 parts on a synthetic simulator: the state-blind controls and
the sentence whether the policy beats them, Holm-adjusted p-values across the report's family,
both action modes side by side, close time against the scenario, the training seeds' spread."""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from capture.config import CaptureConfig, preset
from reliability import holm
from studies.compare import CompareSettings, ReportInputError, run
from studies.report.sections import beats_sentence
from surrogates.synthetic import ScenarioBumpSimulator
from tests.helpers import PolicyStandIn, compare_settings, patch_compare_loaders, write_capture_toml
from tests.helpers import write_baseline_dir as _baseline_dir

SIM = ScenarioBumpSimulator(peak_at_30m_s=16.0, slope_s_per_m=0.6, width_s=1.0)


@dataclass
class StateReadingPolicy(PolicyStandIn):
    """Closes at the simulator's optimal time for the distance it observes."""

    def __post_init__(self) -> None:
        self.rule_id = f"policy:reads-state:{self.actions}"

    def __call__(self, obs: Any) -> bool:
        return bool(obs.time_s >= SIM.optimal_close_time_s(float(obs.target_position_m[2])))


@dataclass
class ClockPolicy(PolicyStandIn):
    """Ignores the state: closes at a time drawn per run (its own stream) in [13, 19] s."""

    def __post_init__(self) -> None:
        self.rule_id = f"policy:clock:{self.actions}"

    def new_episode(self, seed: int = 0, sample_index: int = 0) -> Any:
        ss = np.random.SeedSequence(seed, spawn_key=(sample_index, 7))
        t = float(np.random.default_rng(ss).uniform(13.0, 19.0))
        return lambda obs: bool(obs.time_s >= t)


def _settings(model_toml: Path, **kw: Any) -> CompareSettings:
    return compare_settings(model_toml, **{"seed": 11, "doe_n": 40, **ONE_BIN, **kw})


#: one distance bin and one angular-velocity bin: the regions table has a single cell
ONE_BIN = {"distance_bins": 1, "omega_bins": 1}


def _patch_policy(monkeypatch: pytest.MonkeyPatch, policy_cls: type, model_toml: Path) -> None:
    """The study loads ``policy_cls`` (on the capture model of ``model_toml``) as its policy."""
    config = CaptureConfig.from_toml(model_toml, preset("small"))
    patch_compare_loaders(
        monkeypatch, lambda path, actions="deterministic": policy_cls(config, actions)
    )


def _study(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, policy_cls: type, **kw: Any) -> Any:
    model_toml = write_capture_toml(tmp_path / "model.toml")
    _patch_policy(monkeypatch, policy_cls, model_toml)
    _baseline_dir(tmp_path, model_toml)
    pol = kw.pop("policy_dir", None)
    if pol is None:
        pol = tmp_path / "policy"
        pol.mkdir(exist_ok=True)
        (pol / "best_model.zip").write_bytes(b"fake")
    settings = _settings(model_toml, **kw)
    return run(
        settings,
        policy_dir=pol,
        baseline_dir=tmp_path / "baseline",
        out_dir=tmp_path / "out",
        progress=False,
        simulator=SIM,
    )


def _md(res: Any) -> str:
    return (res.out_dir / "report.md").read_text(encoding="utf-8")


@pytest.mark.slow  # a whole comparison study each
@pytest.mark.parametrize(
    ("policy_cls", "beats"),
    [pytest.param(StateReadingPolicy, True, id="reads-the-state"), (ClockPolicy, False)],
)
def test_the_report_says_whether_the_policy_beats_its_random_control(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, policy_cls: type, beats: bool
) -> None:
    """A policy that reads the state beats its random state-blind control and its close time
    follows distance; a clock does neither.  Either way the controls run on the policy's own
    close times, on the same runs."""
    res = _study(tmp_path, monkeypatch, policy_cls)
    md = _md(res)
    c = res.comparisons["doe"]["policy_vs_random_close"]
    assert c.n == 40
    random_rule = res.summary["controls"]["random_close_rule_id"]
    assert res.estimates["doe"]["random_close"].rule_id == random_rule
    policy_times = sorted(r["close_time_s"] for r in res.estimates["doe"]["policy"].records)
    median = res.summary["controls"]["median_close_time_s"]
    assert median == policy_times[19]  # the lower median of 40 observed close times
    ctrl_times = [r["close_time_s"] for r in res.estimates["doe"]["random_close"].records]
    assert set(ctrl_times) <= set(policy_times)
    # close time against the scenario, in the report and its summary
    dep = res.dependence
    assert dep["random_close"].result.r2 < 0.3
    assert "What the policy learned" in md and "dependence.png" in md
    assert (res.out_dir / "figures" / "dependence.png").stat().st_size > 1000
    assert res.summary["state_dependence"]["policy"]["r2"] == dep["policy"].result.r2
    if beats:
        assert c.n_a_only > c.n_b_only
        assert res.holm["doe"]["policy_vs_random_close"] < 0.05
        assert "beats the random state-blind control" in md
        assert dep["policy"].result.r2 > 0.9  # the policy follows distance
        assert dep["policy"].result.coef["distance_m"] == pytest.approx(0.6, abs=0.1)
    else:
        assert res.holm["doe"]["policy_vs_random_close"] >= 0.05
        assert "does not beat the random state-blind control" in md
        assert dep["policy"].result.r2 < 0.3


@pytest.mark.slow  # a whole comparison study
def test_holm_adjusted_across_the_reports_family_and_both_modes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    res = _study(tmp_path, monkeypatch, StateReadingPolicy, policy_actions="stochastic")
    md = _md(res)
    names = [(s, n) for s in ("scenario", "doe") for n in res.comparisons[s]]
    assert len(names) == 14  # 6 on the baseline scenario, 8 over the DoE
    raw = [res.comparisons[s][n].mcnemar_pvalue for s, n in names]
    want = holm(raw)
    got = [res.holm[s][n] for s, n in names]
    assert got == list(want)
    # Holm by hand: the smallest p times 14, the adjusted values never below the raw ones
    assert min(got) == pytest.approx(min(1.0, 14 * min(raw)))
    assert all(g >= r for g, r in zip(got, raw, strict=True))
    assert "Holm-adjusted across the 14 comparisons of this report" in md
    summary = json.loads((res.out_dir / "summary.json").read_text())
    assert summary["holm"]["n_comparisons"] == 14
    for s, n in names:
        assert summary["sections"][s]["comparisons"][n]["mcnemar_pvalue_holm"] == res.holm[s][n]
    # both action modes, on the same runs, in both sections
    for section in ("scenario", "doe"):
        assert {"policy", "policy_deterministic"} <= set(res.estimates[section])
    assert "| PPO policy (stochastic actions) |" in md
    assert "| PPO policy (deterministic actions) |" in md
    assert "ΔP [95% Newcombe]" in md and "paired-bootstrap 95% intervals of ΔP" not in md
    # the command's console summary names every rule and the controls' paired tests
    from studies.cli.report import _console_summary

    text = _console_summary(res)
    assert "PPO policy (deterministic actions)" in text and "random state-blind" in text
    assert "policy vs random close control: ΔP = " in text and "Holm-adjusted" in text


@pytest.mark.slow  # a whole comparison study
def test_a_second_policy_runs_on_the_same_runs_with_its_own_controls(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``--second-policy``: the state-reading policy first, a clock second (loaded from its
    own folder, labelled with its objective)."""
    model_toml = write_capture_toml(tmp_path / "model.toml")
    config = CaptureConfig.from_toml(model_toml, preset("small"))

    def load(path: Path, actions: str = "deterministic") -> Any:
        if Path(path).name == "second":
            clock = ClockPolicy(config, actions)
            clock.meta = {"env": {"objective": "reliability"}}  # type: ignore[attr-defined]
            return clock
        return StateReadingPolicy(config, actions)

    patch_compare_loaders(monkeypatch, load)
    _baseline_dir(tmp_path, model_toml)
    for name in ("policy", "second"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "best_model.zip").write_bytes(b"fake")
    kw: dict[str, Any] = {
        "policy_dir": tmp_path / "policy",
        "baseline_dir": tmp_path / "baseline",
        "out_dir": tmp_path / "out",
        "progress": False,
        "simulator": SIM,
    }
    res = run(_settings(model_toml), second_policy_dir=tmp_path / "second", **kw)
    doe = res.estimates["doe"]
    assert {"second_policy", "second_policy_random_close", "second_policy_median_close"} <= set(doe)
    assert "second_policy" in res.estimates["scenario"]
    # the same runs: every rule's records are the same (seed, index) scenarios
    scen = [r["scenario"] for r in doe["policy"].records]
    assert [r["scenario"] for r in doe["second_policy"].records] == scen
    # its controls come from its own close times, not the first policy's
    second_times = {r["close_time_s"] for r in doe["second_policy"].records}
    ctrl_times = {r["close_time_s"] for r in doe["second_policy_random_close"].records}
    assert ctrl_times <= second_times
    assert res.summary["second_policy"]["controls"]["from_rule_id"] == doe["second_policy"].rule_id
    names = set(res.comparisons["doe"])
    want = {
        "second_policy_vs_fixed",
        "second_policy_vs_scenario_aware",
        "second_policy_vs_second_policy_random_close",
        "second_policy_vs_second_policy_median_close",
        "policy_vs_second_policy",
    }
    assert want <= names
    # 8 + 5 over the DoE, 6 + 3 on the baseline scenario: all in one Holm family
    n = sum(len(v) for v in res.comparisons.values())
    assert n == 22 and res.summary["holm"]["n_comparisons"] == n
    c = res.comparisons["doe"]["policy_vs_second_policy"]
    assert c.n_a_only > c.n_b_only  # reading the state beats the clock on the same runs
    md = _md(res)
    assert "second PPO policy (reliability objective, deterministic actions)" in md
    assert "does not beat the random state-blind control of the second policy" in md
    assert "second_policy" in res.dependence
    # the same model twice is refused before anything runs
    with pytest.raises(ReportInputError, match="same model as --policy"):
        run(_settings(model_toml), second_policy_dir=tmp_path / "policy", **kw)


def test_beats_sentence_verdicts_in_words() -> None:
    from reliability.compare import Comparison, paired_difference_ci

    ci = paired_difference_ci(96, 4, 0, 0)
    c = Comparison("a", "b", 100, 96, 4, 0, 0, 1.0, 0.96, 0.04, ci, 0.125, 100, -0.1, (-0.2, -0.01))
    text = beats_sentence("policy", "random state-blind control", c, 0.125)
    assert text.startswith("The policy does not beat the random state-blind control")
    assert "lower (better) by 0.100" in text
    worse = Comparison("a", "b", 10, 0, 0, 9, 1, 0.0, 0.9, -0.9, (-1, -0.5), 0.004, 10, 1, (0.5, 2))
    assert beats_sentence("policy", "x", worse, 0.01).startswith("The policy does worse than the x")


@pytest.mark.slow  # a whole comparison study
def test_a_multi_seed_policy_folder_shows_every_seed_and_their_spread(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from reliability import SuccessEstimate
    from reliability.synthetic import synthetic_outcome

    root = tmp_path / "seeds"
    for seed, succ, cqi in ((3, [1, 0, 1, 0], 2.0), (4, [1, 1, 1, 0], 1.5), (5, [1, 1, 1, 0], 1.0)):
        d = root / f"seed_{seed}"
        d.mkdir(parents=True)
        (d / "best_model.zip").write_bytes(b"fake")
        outs = [synthetic_outcome(0, i, success=bool(s), cqi=cqi) for i, s in enumerate(succ)]
        conf = SuccessEstimate.from_outcomes(outs, f"policy:s{seed}", n_bootstrap=0)
        (d / "selection.json").write_text(json.dumps({"confirmation": conf.to_dict()}))
    res = _study(tmp_path, monkeypatch, StateReadingPolicy, policy_dir=root)
    assert res.seeds is not None and [o.seed for o in res.seeds.seeds] == [3, 4, 5]
    assert [o.p_success for o in res.seeds.seeds] == [0.5, 0.75, 0.75]
    assert res.seeds.p_success_mean == pytest.approx(2.0 / 3.0)
    summary = json.loads((res.out_dir / "summary.json").read_text())
    # seeds 4 and 5 tie on P; seed 5 has the lower mean CQI: it is the one evaluated
    assert summary["seeds"]["chosen_seed"] == 5
    assert summary["policy"]["path"].endswith("seed_5")
    md = _md(res)
    assert "3 independent training seeds" in md
    assert "| 5 | 0.750 [0.194, 0.994] (n = 4) | 1.000 | yes |" in md
    assert "| 3 | 0.500 [0.068, 0.932] (n = 4) | 2.000 |  |" in md
    # a seed without its selection is refused before any run
    (root / "seed_4" / "selection.json").unlink()
    from studies.compare import ReportInputError

    (tmp_path / "again").mkdir()
    with pytest.raises(ReportInputError, match=r"seed_4 has no readable selection\.json"):
        _study(tmp_path / "again", monkeypatch, StateReadingPolicy, policy_dir=root)


@pytest.mark.slow  # a whole comparison study
def test_policy_seeds_trains_and_selects_every_seed_then_reuses_them(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import policy.seeds as seeds_mod
    from reliability import SuccessEstimate
    from reliability.synthetic import synthetic_outcome

    calls: dict[str, list[Any]] = {"train": [], "select": []}
    succ = {0: [1, 0, 0, 0], 1: [1, 1, 1, 0]}

    def fake_train_seeds(config: Any, run_dir: Path, n_seeds: int, **kw: Any) -> tuple[()]:
        calls["train"].append((n_seeds, kw))
        for s in range(config.train.seed, config.train.seed + n_seeds):
            (Path(run_dir) / f"seed_{s}").mkdir(parents=True, exist_ok=True)
        return ()

    def fake_select_seeds(run_dir: Path, **kw: Any) -> dict[int, Any]:
        calls["select"].append(kw)
        for s, ok in succ.items():
            d = Path(run_dir) / f"seed_{s}"
            (d / "best_model.zip").write_bytes(b"best")
            outs = [synthetic_outcome(0, i, success=bool(v), cqi=1.0) for i, v in enumerate(ok)]
            conf = SuccessEstimate.from_outcomes(outs, f"policy:s{s}", n_bootstrap=0)
            (d / "selection.json").write_text(json.dumps({"confirmation": conf.to_dict()}))
        return {}

    monkeypatch.setattr(seeds_mod, "train_seeds", fake_train_seeds)
    monkeypatch.setattr(seeds_mod, "select_seeds", fake_select_seeds)
    model_toml = write_capture_toml(tmp_path / "model.toml")
    _patch_policy(monkeypatch, ClockPolicy, model_toml)
    _baseline_dir(tmp_path, model_toml)
    settings = _settings(
        model_toml, scenario_n=2, doe_n=4, policy_seeds=2, policy_total_steps=256, n_bootstrap=0
    )
    kw: dict[str, Any] = dict(
        baseline_dir=tmp_path / "baseline", out_dir=tmp_path / "out", progress=False, simulator=SIM
    )
    res = run(settings, **kw)
    assert calls["train"][0][0] == 2 and calls["train"][0][1]["resume"] is True
    assert calls["select"][0]["n_eval"] == settings.select_n_eval
    assert res.summary["seeds"]["chosen_seed"] == 1 and res.summary["policy"]["chosen_seed"] == 1
    assert [o["p_success"] for o in res.summary["seeds"]["seeds"]] == [0.25, 0.75]
    assert "2 independent training seeds" in _md(res)
    run(settings, **kw)  # rerun: every seed selected already, nothing trained again
    assert len(calls["train"]) == 1 and len(calls["select"]) == 1


def test_paired_section_says_where_the_interval_and_mcnemar_disagree(tmp_path: Path) -> None:
    from reliability.compare import Comparison, paired_difference_ci
    from reliability.rules import RulePair, make_rule
    from studies.report.sections import ReportContext, _paired
    from tests.studies.typed_results import typed_result

    # 4 vs 0 discordant pairs: Tango's interval excludes 0, exact McNemar p = 0.125
    ci = paired_difference_ci(96, 4, 0, 0, method="tango")
    assert ci[0] > 0
    c = Comparison("a", "b", 100, 96, 4, 0, 0, 1.0, 0.96, 0.04, ci, 0.125, 100, 0.0, (-1, 1))
    agree = Comparison(
        "a", "b", 100, 96, 0, 0, 4, 0.96, 0.96, 0.0, (-0.05, 0.05), 1.0, 100, 0, (-1, 1)
    )
    policy = make_rule("fixed", {"close_time_s": 14.0}, key="policy", label="policy")
    fixed = make_rule("fixed", {"close_time_s": 20.0}, label="fixed")
    pair = RulePair(policy, fixed)
    result = typed_result(
        tmp_path,
        {"policy": policy, "fixed": fixed},
        {"scenario": {pair.name: (pair, agree, 1.0)}, "doe": {pair.name: (pair, c, 0.25)}},
    )
    labels = {"policy": "policy", "fixed": "fixed"}
    blocks = _paired(ReportContext(result, labels, 2.0, tmp_path, None))
    text = " ".join(b.text for b in blocks)
    assert "Holm-adjusted across the 2 comparisons of this report" in text
    assert "disagree about 0 for doe: policy vs fixed:" in text
    assert "scenario: policy vs fixed" not in text
    table = next(b for b in blocks if b.kind == "table")
    assert table.rows[1][4:6] == ("0.125", "0.25")


@dataclass(frozen=True)
class WindowSimulator(ScenarioBumpSimulator):
    """SIM's verdicts with a one-sample final-window series that re-scores to the same verdict
    under the default convention: a perfect wrap (CQI 0, target inside) for a success, a net
    10 target lengths off for a failure; the target's centre is never inside the hull, so the
    'centre-guard' convention fails every run."""

    def simulate_run(self, run: Any) -> Any:
        import dataclasses

        from capture.cqi import TargetProperties

        out = super().simulate_run(run)
        if out.close_time_s is None:
            return out
        r_m, l_m = 0.5, 2.0
        target = TargetProperties.cylinder(r_m, l_m)
        off = 0.0 if out.success else 10.0 * l_m
        sample = {
            "time_s": out.end_time_s,
            "net_volume_m3": target.volume_m3,
            "net_area_m2": target.area_m2,
            "hull_degenerate": False,
            "q_mass_m": [off, 0.0, 30.0],
            "q_node_mean_m": [off, 0.0, 30.0],
            "q_hull_centroid_m": [off, 0.0, 30.0],
            "q_target_m": [0.0, 0.0, 30.0],
            "contained_fraction": 1.0 if out.success else 0.0,
            "centre_contained": False,
            "n_locked": 12,
        }
        window = {
            "samples": [sample],
            "target_radius_m": r_m,
            "target_length_m": l_m,
            "weights": [1.0, 1.0, 1.0],
        }
        return dataclasses.replace(out, window=window)


@dataclass(frozen=True)
class RaisingSimulator(ScenarioBumpSimulator):
    """Same id as the simulator that made the stored runs; simulating anything is an error."""

    def simulate_run(self, run: Any) -> Any:
        raise AssertionError(f"run {run} was simulated again")


@pytest.mark.slow  # a whole comparison study
def test_conventions_table_rescores_the_stored_runs_without_simulating(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    params = dict(peak_at_30m_s=16.0, slope_s_per_m=0.6, width_s=1.0)
    monkeypatch.setattr(sys.modules[__name__], "SIM", WindowSimulator(**params))  # type: ignore[arg-type]
    res = _study(tmp_path, monkeypatch, StateReadingPolicy)
    conv = res.summary["conventions"]
    for section, ests in res.estimates.items():
        for key, est in ests.items():
            # the default convention gives back every stored verdict; centre-guard none
            assert conv[section]["default"][key] == {"k": est.k, "n": est.n, "p_hat": est.p_hat}
            assert conv[section]["centre-guard"][key]["k"] == 0
    md = _md(res)
    assert "## Under other success conventions" in md
    k, n = res.estimates["doe"]["policy"].k, res.estimates["doe"]["policy"].n
    assert f"| default | {k / n:.3f} ({k}/{n}) |" in md
    # a second report from the same store: every run (and its series) loaded, none simulated
    monkeypatch.setattr(sys.modules[__name__], "SIM", RaisingSimulator(**params))  # type: ignore[arg-type]
    again = _study(tmp_path, monkeypatch, StateReadingPolicy)
    assert again.summary["conventions"] == conv


@pytest.mark.slow  # a whole comparison study
def test_runs_without_a_final_window_series_show_n_a(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    res = _study(tmp_path, monkeypatch, StateReadingPolicy, doe_n=4)
    cells = res.summary["conventions"]["doe"]["default"]
    assert all("no final-window series" in c["skipped"] for c in cells.values())
    assert "| default | n/a |" in _md(res)


@dataclass
class NeverClosingPolicy(StateReadingPolicy):
    """Never closes (as the seed-objective policy's most probable action did)."""

    def __call__(self, obs: Any) -> bool:
        return False


@pytest.mark.slow  # a whole comparison study
def test_a_policy_that_never_closes_has_no_controls_and_says_so(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    res = _study(tmp_path, monkeypatch, NeverClosingPolicy, doe_n=4)
    assert "random_close" not in res.estimates["doe"]
    assert "policy_vs_random_close" not in res.comparisons["doe"]
    assert "no run closed" in res.summary["controls"]["skipped"]
    md = _md(res)
    assert "its state-blind controls were not evaluated" in md
    assert "Not evaluated: no control: no run closed" in md
    assert "not fitted: close_time_dependence needs >= 2 runs that closed, got 0" in md
    assert sum(len(v) for v in res.holm.values()) == 6 + 6  # no control comparisons
