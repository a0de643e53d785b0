"""The comparison report (studies.compare, studies.report): files, numbers from the store,
resumption, headless-browser rendering and bad input.  Synthetic simulators and fake rules
keep every test to seconds."""

from __future__ import annotations

import dataclasses
import json
import re
import shutil
import subprocess
import sys
import types
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from capture.config import CaptureConfig, preset
from capture.runspec import RunSpec
from capture.validation import InputError
from reliability import ResultStore, SuccessEstimate, compare
from reliability.synthetic import BernoulliSimulator
from studies.cli import main as cli_main
from studies.compare import (
    CompareResult,
    CompareSettings,
    ReportInputError,
    inputs,
    load_settings,
    phases,
    run,
)
from studies.outputs import dumps
from tests.helpers import FIXED_S, FakePolicy, compare_settings, patch_compare_loaders
from tests.helpers import write_baseline_dir as _baseline_dir


@dataclass
class CountingSimulator:
    """Wraps a synthetic simulator and counts its calls (one per run)."""

    inner: Any
    calls: int = 0

    @property
    def simulator_id(self) -> str:
        return str(self.inner.simulator_id)

    def __call__(
        self,
        scenario: Any,
        closing_rule: Any,
        seed: int = 0,
        sample_index: int = 0,
        *,
        config: Any = None,
        uncertainty: Any = None,
    ) -> Any:
        self.calls += 1
        return self.inner(
            scenario, closing_rule, seed, sample_index, config=config, uncertainty=uncertainty
        )


@pytest.fixture()
def config(model_toml: Path, small_config: CaptureConfig) -> CaptureConfig:
    cfg = CaptureConfig.from_toml(model_toml, preset("small"))
    assert cfg == small_config
    return cfg


def _settings(model_toml: Path, **kw: Any) -> CompareSettings:
    return compare_settings(model_toml, **{"seed": 3, "doe_n": 8, **kw})


def _policy_dir(root: Path, episodes: int = 30) -> Path:
    d = root / "policy"
    d.mkdir(parents=True, exist_ok=True)
    (d / "best_model.zip").write_bytes(b"not a real model")
    rng = np.random.default_rng(0)
    lines = [
        "episode,global_step,reward_stage,episode_reward,episode_mean_reward,mean10,length,success"
    ]
    rewards: list[float] = []
    for i in range(episodes):
        rewards.append(float(i + rng.normal()) / 10)
        lines.append(
            f"{i},{(i + 1) * 160},0,{160 * rewards[-1]:.3f},{rewards[-1]:.4f},"
            f"{np.mean(rewards[-10:]):.4f},160,True"
        )
    (d / "progress.csv").write_text("\n".join(lines) + "\n")
    return d


@pytest.fixture()
def fakes(monkeypatch: pytest.MonkeyPatch, config: CaptureConfig) -> dict[str, Any]:
    """policy.load_rule and ScenarioAwareCloseTime.load replaced by fakes."""
    loaded: dict[str, Any] = {"policy": 0}

    def load_policy(path: Path, actions: str = "deterministic") -> FakePolicy:
        loaded["policy"] += 1
        return FakePolicy(config, actions, rule_id=f"policy:fake:{actions}")

    patch_compare_loaders(monkeypatch, load_policy)
    return loaded


@pytest.fixture()
def study(tmp_path: Path, model_toml: Path, fakes: dict[str, Any]) -> dict[str, Any]:
    """``fakes``, and the finished baseline and the policy folder a study reads in tmp_path."""
    _baseline_dir(tmp_path, model_toml)
    _policy_dir(tmp_path)
    return fakes


def _sim() -> CountingSimulator:
    return CountingSimulator(BernoulliSimulator(p=0.7, p_by_rule=((FIXED_S, 0.85),)))


def _run(tmp_path: Path, model_toml: Path, sim: Any, out: str = "out", **kw: Any) -> Any:
    return run(
        _settings(model_toml, **kw),
        policy_dir=tmp_path / "policy",
        baseline_dir=tmp_path / "baseline",
        out_dir=tmp_path / out,
        progress=False,
        simulator=sim,
    )


@pytest.mark.slow  # a whole comparison study
def test_report_files_and_numbers_come_from_the_store(
    tmp_path: Path, model_toml: Path, config: CaptureConfig, study: dict[str, Any]
) -> None:
    sim = _sim()
    res = _run(tmp_path, model_toml, sim)
    out = tmp_path / "out"
    # policy (both action modes), fixed and scenario-aware on 4 + 8 runs; the random control on
    # the 8 DoE runs; the median control closes at 16 s, the fixed time: its runs are reused
    assert sim.calls == 4 * (4 + 8) + 8
    assert res.summary["rules"]["median_close"]["rule_id"] == f"fixed:{FIXED_S!r}"
    for name in ("report.html", "report.md", "summary.json", "runs.sqlite"):
        assert (out / name).is_file(), name
    md = (out / "report.md").read_text()
    figures = re.findall(r"!\[[^]]*\]\((figures/[^)]+)\)", md)
    expected = {"headline", "success_map", "training", "cqi", "close_times"}
    assert {Path(f).stem for f in figures} >= expected
    for f in figures:
        assert (out / f).stat().st_size > 1000, f
    page = (out / "report.html").read_text()
    assert page.count('src="data:image/png;base64,') == len(figures)
    assert 'src="figures/' not in page  # self-contained
    # REDUCED (small preset) in every output
    text = (out / "summary.json").read_text()
    summary = json.loads(text)
    assert summary["reduced"] is True and "REDUCED" in summary["note"]
    # summary.json is the serialisation of the typed result, and parses back to it
    assert summary == res.to_json()
    back = CompareResult.read(out)
    assert dumps(back.to_json(), indent=2) + "\n" == text
    assert back.estimates["doe"]["policy"].ci_exact == res.estimates["doe"]["policy"].ci_exact
    pair, again = res.pairs["policy_vs_fixed"], back.pairs["policy_vs_fixed"]
    assert (again.a.rule_id, again.b.kind) == (pair.a.rule_id, pair.b.kind)
    assert "REDUCED" in md.splitlines()[0] and 'class="banner"' in page
    assert summary["sections"]["doe"]["n"] == 8

    # Every headline number equals reliability's estimate recomputed from the stored records.
    with ResultStore(out / "runs.sqlite") as store:
        ids = {s["name"]: s["study_id"] for s in store.studies()}
        for section, study in (("scenario", "compare:scenario"), ("doe", "compare:doe")):
            sec = summary["sections"][section]
            recomputed = {}
            assert set(sec["estimates"]) <= set(summary["rules"])
            for key in sec["estimates"]:
                info = summary["rules"][key]
                records = store.load(ids[study], info["rule_id"])
                est = SuccessEstimate.from_outcomes(
                    records, info["rule_id"], n_bootstrap=200, bootstrap_seed=3
                )
                recomputed[key] = est
                got = sec["estimates"][key]
                assert got["k"] == est.k and got["n"] == est.n
                assert got["p_hat"] == est.p_hat
                assert got["ci_exact"] == list(est.ci_exact)
                assert got["ci_wilson"] == list(est.ci_wilson)
                assert got["cqi"]["mean"] == est.cqi["mean"].to_dict()
                assert got["n_locked_hist"] == list(est.n_locked_hist)
                # the table shows exactly these intervals
                assert f"[{est.ci_exact[0]:.3f}, {est.ci_exact[1]:.3f}] ({est.k}/{est.n})" in md
                assert res.estimates[section][key].ci_exact == est.ci_exact
            c = compare(recomputed["policy"], recomputed["fixed"], n_bootstrap=200, seed=3)
            got_c = dict(sec["comparisons"]["policy_vs_fixed"])
            assert 0.0 <= got_c.pop("mcnemar_pvalue_holm") <= 1.0
            assert got_c == json.loads(json.dumps(c.to_dict()))
            both = {
                "policy_vs_fixed",
                "policy_vs_scenario_aware",
                "scenario_aware_vs_fixed",
                "policy_stochastic_vs_fixed",
                "policy_stochastic_vs_scenario_aware",
                "policy_stochastic_vs_policy",
            }
            controls = {"policy_vs_random_close", "policy_vs_median_close"}
            assert set(sec["comparisons"]) == (both | controls if section == "doe" else both)
    # fixed time's success rate follows its synthetic p (paired u: fixed >= policy run by run)
    doe = res.estimates["doe"]
    assert np.all(doe["fixed"].successes() >= doe["policy"].successes())
    # regions partition the DoE runs
    cells = summary["regions"]["cells"]
    assert len(cells) == 4 and sum(c["n"] for c in cells) == 8
    for key in ("policy", "fixed", "scenario_aware"):
        assert sum(c["estimates"][key]["k"] for c in cells if c["n"]) == doe[key].k
    assert summary["sensitivity"] == {"skipped": "skipped in this REDUCED run"}


#: The parts of a comparison's summary.json that say when and how long it ran, not what it found.
RUN_STAMPS = ("wall_time_s",)
PROVENANCE_STAMPS = ("created", "command", "git")


def _without_run_stamps(summary: dict[str, Any]) -> dict[str, Any]:
    out = {k: v for k, v in summary.items() if k not in RUN_STAMPS}
    out["provenance"] = {
        k: v for k, v in summary["provenance"].items() if k not in PROVENANCE_STAMPS
    }
    return out


@pytest.mark.slow  # a whole comparison study
def test_rerun_reuses_stored_runs_and_gives_identical_numbers(
    tmp_path: Path, model_toml: Path, study: dict[str, Any]
) -> None:
    kw: dict[str, Any] = {"sensitivity": True, "sensitivity_n_base": 2}
    first = _sim()
    _run(tmp_path, model_toml, first, **kw)
    morris = 2 * (10 + 1)
    assert first.calls == 4 * 12 + 8 + morris  # 4 rules x 12 runs, the random control x 8
    s1 = json.loads((tmp_path / "out" / "summary.json").read_text())
    again = _sim()
    _run(tmp_path, model_toml, again, **kw)
    assert again.calls == 0  # every run (and the sensitivity study) came from the out dir
    s2 = json.loads((tmp_path / "out" / "summary.json").read_text())
    # the whole summary is reproduced, bar when and how long it ran (issue 14: regenerating the
    # report from the committed stores reproduces summary.json exactly)
    assert _without_run_stamps(s1) == _without_run_stamps(s2)
    assert s1["sensitivity"]["method"] == "morris" and s1["sensitivity"]["n_runs"] == morris
    assert "sensitivity.png" in (tmp_path / "out" / "report.md").read_text()
    # more runs per rule: only the new indices are simulated
    more = _sim()
    _run(tmp_path, model_toml, more, doe_n=10, **kw)
    # 4 rules x 2 new indices; the random control draws from the policy's 10 close times now,
    # a new distribution: all its 10 runs are new
    assert more.calls == 4 * 2 + 10


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


@pytest.mark.slow
@pytest.mark.skipif(
    _chromium() is None,
    reason="headless Chromium is not installed (.ci/run installs the Debian 'chromium' package)",
)
def test_html_renders_in_headless_chromium_with_every_image(
    tmp_path: Path, model_toml: Path, study: dict[str, Any]
) -> None:
    _run(tmp_path, model_toml, _sim())
    page = tmp_path / "out" / "report.html"
    n_img = page.read_text().count("<img ")
    assert n_img >= 5
    chromium = _chromium()
    assert chromium is not None
    proc = subprocess.run(
        [
            chromium,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-dev-shm-usage",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--no-first-run",
            f"--user-data-dir={tmp_path / 'chromium-profile'}",
            "--virtual-time-budget=10000",
            "--dump-dom",
            page.resolve().as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    dom = proc.stdout
    m = re.search(r'id="image-check"[^>]*>', dom)
    assert m is not None, f"no image check in the DOM (rc {proc.returncode}): {proc.stderr[-500:]}"
    tag = m.group(0)
    loaded = re.search(r'data-loaded="(\d+)"', tag)
    broken = re.search(r'data-broken="(\d+)"', tag)
    assert loaded is not None and broken is not None, tag
    assert int(broken.group(1)) == 0
    assert int(loaded.group(1)) == n_img


def test_bad_input_fails_before_any_simulation(
    tmp_path: Path,
    model_toml: Path,
    config: CaptureConfig,
    study: dict[str, Any],
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    sim = _sim()
    settings = _settings(model_toml)

    def go(**kw: Any) -> None:
        args: dict[str, Any] = dict(
            policy_dir=tmp_path / "policy",
            baseline_dir=tmp_path / "baseline",
            out_dir=tmp_path / "out",
            progress=False,
            simulator=sim,
        )
        args.update(kw)
        run(settings, **args)

    empty = tmp_path / "empty-run"
    empty.mkdir()
    with pytest.raises(ReportInputError, match=r"empty-run has no model: no best_model\.safe"):
        go(policy_dir=empty)
    with pytest.raises(ReportInputError, match="does not exist"):
        go(policy_dir=tmp_path / "missing")

    other = _baseline_dir(tmp_path / "other", model_toml, distance_m=27.0)
    with pytest.raises(ReportInputError, match="another scenario definition"):
        go(baseline_dir=other)
    full = _baseline_dir(tmp_path / "full", model_toml, preset_name="full")
    with pytest.raises(ReportInputError, match=r"optimised on preset 'full'.*net\.nodes_per_side"):
        go(baseline_dir=full)
    with pytest.raises(ReportInputError, match=r"no readable summary\.json"):
        go(baseline_dir=empty)

    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    with pytest.raises(ReportInputError, match="cannot write to output directory"):
        go(out_dir=blocker / "out")
    with pytest.raises(ReportInputError, match="exists and is not a directory"):
        go(out_dir=blocker)

    # a policy trained on another capture model than the report evaluates on
    monkeypatch.setattr(
        inputs, "_load_policy_rule", lambda path, actions="": FakePolicy(preset("full"))
    )
    with pytest.raises(
        ReportInputError, match=r"trained on preset 'full'.*evaluates every rule on preset 'small'"
    ):
        go()
    assert sim.calls == 0

    # the command line: one line on stderr, exit status 2, nothing simulated
    code = cli_main(
        ["report", "--quick", "--policy", str(empty), "--out", str(tmp_path / "cli-out")]
    )
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "has no model" in err


@pytest.mark.slow  # a whole comparison study
def test_store_from_another_configuration_is_refused_up_front(
    tmp_path: Path, model_toml: Path, study: dict[str, Any]
) -> None:
    _run(tmp_path, model_toml, _sim())
    other = CountingSimulator(BernoulliSimulator(p=0.2))
    with pytest.raises(ReportInputError, match="different configuration"):
        _run(tmp_path, model_toml, other)
    assert other.calls == 0


def test_settings_files_full_and_quick() -> None:
    full = load_settings()
    assert not full.reduced and full.preset == "full"
    assert full.doe_n >= 100 and full.scenario_n == 100
    assert full.policy_total_steps == 1_500_000 and full.sensitivity
    quick = load_settings(quick=True)
    assert quick.reduced and quick.preset == "small" and not quick.sensitivity
    assert quick.doe_n == 20 and quick.policy_total_steps is not None
    assert quick.policy_total_steps <= 10_000
    bq = inputs._baseline_settings(quick)
    assert bq.reduced and bq.preset == "small" and bq.budget_runs == 36 and bq.sa_n_scenarios == 3
    # the quick budgets fit the optimisers' initial designs; a smaller one is refused at once
    with pytest.raises(InputError, match="budget_runs = 20 is smaller than the initial"):
        replace(bq, budget_runs=20)
    bf = inputs._baseline_settings(full)
    assert not bf.reduced and bf.preset == "full" and bf.budget_runs == 400
    pq = inputs._policy_config(quick)
    assert pq.env.preset == "small" and pq.train.total_steps == quick.policy_total_steps
    # a small preset alone marks the settings reduced
    assert replace(full, preset="small").reduced


def test_settings_errors(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[study]\nruns = 3\n")
    with pytest.raises(
        InputError, match=r"unknown key 'runs' in .*bad\.toml \[study\]; allowed keys: "
    ):
        load_settings(bad)
    bad.write_text("[baseline.overrides]\nbudget = 3\n")
    with pytest.raises(ReportInputError, match="unknown baseline setting 'budget'"):
        load_settings(bad)
    bad.write_text("[study]\ndoe_n = 1\n")
    with pytest.raises(InputError, match=r"\[study\] doe_n = 1: expected an integer in \[2, "):
        load_settings(bad)
    with pytest.raises(InputError, match="cannot read config file"):
        load_settings(tmp_path / "nope.toml")


@pytest.mark.slow  # a whole comparison study
def test_produces_missing_baseline_and_policy_then_reuses_them(
    tmp_path: Path,
    model_toml: Path,
    config: CaptureConfig,
    fakes: dict[str, Any],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import policy as policy_pkg
    import studies.baseline as baseline_mod

    calls: dict[str, Any] = {"baseline": 0, "train": [], "select": []}

    def fake_baseline(settings: Any, out_dir: Path, **kw: Any) -> dict[str, Any]:
        calls["baseline"] += 1
        out_dir.mkdir(parents=True, exist_ok=True)
        summary = {
            "reduced": settings.reduced,
            "best_close_time_s": FIXED_S,
            "settings": settings.to_dict(),
        }
        (out_dir / "summary.json").write_text(json.dumps(summary))
        return summary

    def fake_train(config: Any, run_dir: Path, **kw: Any) -> Any:
        calls["train"].append((config, kw))
        run_dir.mkdir(parents=True, exist_ok=True)
        _policy_dir(run_dir.parent)
        (run_dir / "best_model.zip").unlink()
        return types.SimpleNamespace(global_step=config.train.total_steps, checkpoints=())

    def fake_select(run_dir: Path, **kw: Any) -> Any:
        calls["select"].append(kw)
        (run_dir / "best_model.zip").write_bytes(b"best")
        (run_dir / "selection.json").write_text(json.dumps({"best": "step_1.zip"}))
        return types.SimpleNamespace(to_dict=lambda: {"best": "step_1.zip"})

    monkeypatch.setattr(baseline_mod, "run_baseline", fake_baseline)
    monkeypatch.setattr("policy.train.train", fake_train)
    monkeypatch.setattr(policy_pkg, "select_checkpoint", fake_select, raising=False)
    settings = _settings(model_toml, policy_total_steps=512, select_n_eval=3, select_n_confirm=5)
    out = tmp_path / "out"
    sim = _sim()
    res = run(settings, out_dir=out, progress=False, simulator=sim)
    assert calls["baseline"] == 1 and len(calls["train"]) == 1 and len(calls["select"]) == 1
    pconfig, kw = calls["train"][0]
    assert pconfig.train.total_steps == 512 and pconfig.env.preset == "small"
    assert kw["resume"] is False
    assert calls["select"][0]["n_eval"] == 3 and calls["select"][0]["n_confirm"] == 5
    assert "scenario_aware" not in res.estimates["doe"]  # the fake baseline has none
    assert "no scenario_aware.json" in res.summary["scenario_aware_note"]
    assert res.summary["policy"]["produced"] is True
    assert sim.calls == 3 * (4 + 8) + 8  # policy in both modes, fixed; the random control
    # rerun: the baseline, the policy and every run are reused
    sim2 = _sim()
    run(settings, out_dir=out, progress=False, simulator=sim2)
    assert calls["baseline"] == 1 and len(calls["train"]) == 1 and sim2.calls == 0
    # a baseline made there with other settings is refused, not silently reused
    with pytest.raises(ReportInputError, match="baseline made with other settings"):
        run(
            replace(settings, baseline_overrides={"budget_runs": 240}),
            out_dir=out,
            progress=False,
            simulator=sim2,
        )


def test_render_hook_uses_capture_render(
    tmp_path: Path, config: CaptureConfig, monkeypatch: pytest.MonkeyPatch
) -> None:
    from capture.scenario import Scenario

    seen: dict[str, Any] = {}

    def render_frames(run: RunSpec, **kw: Any) -> Any:
        seen.update(kw, run=run)
        width, height = kw["size_px"]
        frames = [np.full((height, width, 3), 200, np.uint8)] * kw["n_frames"]
        outcome = types.SimpleNamespace(success=True, cqi=1.25)
        return types.SimpleNamespace(
            frames=frames, times_s=[0.0, 5.0, 10.0], backend="matplotlib", outcome=outcome
        )

    def save_filmstrip(frames: Any, times_s: Any, path: Path) -> Path:
        Path(path).write_bytes(b"\x89PNG fake")
        return Path(path)

    fake = types.ModuleType("capture.render")
    fake.render_frames = render_frames  # type: ignore[attr-defined]
    fake.save_filmstrip = save_filmstrip  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "capture.render", fake)
    import capture

    monkeypatch.setattr(capture, "render", fake, raising=False)
    settings = dataclasses.replace(
        CompareSettings(preset="small"), render_frames=3, render_width=40, render_height=30
    )
    plan = types.SimpleNamespace(
        settings=settings, scenario=Scenario(), config=config, out_dir=tmp_path
    )
    fig_dir = tmp_path / "figures"
    fig_dir.mkdir()
    info = phases.render(plan, FakePolicy(config), None, fig_dir)  # type: ignore[arg-type]
    assert seen["n_frames"] == 3 and seen["size_px"] == (40, 30)
    assert seen["run"].config == config and seen["run"].seed == settings.seed
    assert seen["run"].sample_index == 0
    assert info.backend == "matplotlib" and info.success is True and info.cqi == 1.25
    assert (fig_dir / "frames.png").is_file()
    # cached: a second call does not render again
    seen.clear()
    assert phases.render(plan, FakePolicy(config), None, fig_dir) == info  # type: ignore[arg-type]
    assert not seen


@pytest.mark.slow  # renders a physics run
def test_fallback_filmstrip_draws_one_recorded_run(
    tmp_path: Path, small_config: CaptureConfig
) -> None:
    from capture.scenario import Scenario
    from studies.report import fallback_filmstrip

    path = tmp_path / "frames.png"
    info = fallback_filmstrip(Scenario(), 8.0, 0, 0, config=small_config, n_frames=3, path=path)
    assert path.stat().st_size > 5000
    assert len(info.times_s) == 3 and info.times_s[0] == 0.0
    assert info.times_s[-1] == pytest.approx(8.0 + 3.0, abs=0.3)  # close + capture window
    assert isinstance(info.success, bool)


PUBLISHED = Path(__file__).parents[2] / "docs" / "results" / "full" / "report" / "summary.json"


@pytest.mark.skipif(not PUBLISHED.is_file(), reason="the full-model report is not committed")
def test_the_published_summary_parses_into_the_typed_result_and_back_exactly() -> None:
    """``summary.json`` is one serialisation of the typed result: the published full-model
    report's file parses into a CompareResult whose serialisation is the same text."""
    text = PUBLISHED.read_text(encoding="utf-8")
    result = CompareResult.from_json(json.loads(text), out_dir=PUBLISHED.parent)
    assert dumps(result.to_json(), indent=2) + "\n" == text
    doe = result.sections["doe"]
    assert doe.estimates["policy"].k == 83 and doe.estimates["policy"].records == ()
    test = doe.tests["second_policy_vs_second_policy_random_close"]
    assert test.pair.b.kind == "random_close" and test.holm_pvalue < 0.05
    assert result.second_policy is not None and result.second_policy.controls is not None
    assert result.policy.produced is False and result.seeds is not None


@pytest.mark.skipif(not PUBLISHED.is_file(), reason="the full-model report is not committed")
def test_a_bad_summary_is_refused_naming_the_entry(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"summary\.json has no entry 'rules'"):
        CompareResult.from_json({"reduced": False}, out_dir=tmp_path)
    data = json.loads(PUBLISHED.read_text(encoding="utf-8"))
    data["sections"]["doe"]["n"] = "100"
    with pytest.raises(ValueError, match=r"sections\.doe\.n = '100' must be an integer"):
        CompareResult.from_json(data, out_dir=tmp_path)
