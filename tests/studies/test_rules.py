"""studies.rules: the kinds that need policy/ or surrogates/ (here the learned stopping rule of
issue 33, from its JSON + npz file) are one registry entry each: built from parameters, keyed
by their own rule id, refused on a capture model they cannot close on, usable from [[rules]]."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from capture.config import CaptureConfig, preset
from reliability.rules import make_rule, rule_kind, rule_kinds
from studies.compare import ReportInputError, load_settings
from surrogates.learned_rules import LearnedClosingRule, fit_threshold_rule
from tests.surrogates.test_learned_rules import synthetic_flights


@pytest.fixture(scope="module")
def rule_file(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    rule = fit_threshold_rule(synthetic_flights(40, 1))
    path = rule.save(tmp_path_factory.mktemp("learned") / "threshold")
    return path, rule.rule_id


def test_the_learned_kind_builds_the_rule_of_its_file(rule_file: tuple[Path, str]) -> None:
    path, rid = rule_file
    assert {"policy", "scenario_aware", "learned"} <= set(rule_kinds())
    rule = make_rule("learned", {"path": str(path)}, key="learned")
    assert (rule.kind, rule.rule_id) == ("learned", rid) and rid.startswith("learned:")
    assert isinstance(rule.closing, LearnedClosingRule)
    full = preset("full")
    rule_kind("learned").check_model(rule.closing, full)  # 10..30 s on the 0.1 s grid
    coarse = dataclasses.replace(full, sim=dataclasses.replace(full.sim, control_interval_s=0.3))
    with pytest.raises(ValueError, match="is not a decision instant"):
        rule_kind("learned").check_model(rule.closing, coarse)
    with pytest.raises(ValueError, match=r"rule kind 'learned': path = '.*nope' does not exist"):
        make_rule("learned", {"path": str(path.parent / "nope")})
    with pytest.raises(ValueError, match=r"unknown parameter\(s\) weights"):
        make_rule("learned", {"path": str(path), "weights": "x"})


def test_a_learned_rule_in_a_compare_toml(rule_file: tuple[Path, str], tmp_path: Path) -> None:
    path, _ = rule_file
    toml = tmp_path / "compare.toml"
    body = f'[[rules]]\nkey = "learned"\nkind = "learned"\nparameters = {{ path = "{path}" }}\n'
    toml.write_text('[model]\npreset = "small"\n\n' + body, encoding="utf-8")
    (entry,) = load_settings(toml).rules
    assert entry == {"key": "learned", "kind": "learned", "parameters": {"path": str(path)}}
    toml.write_text(body.replace(str(path), "missing.json"), encoding="utf-8")
    with pytest.raises(ReportInputError, match=r"\(learned\): rule kind 'learned': path = "):
        load_settings(toml)


def test_the_report_checks_a_settings_rule_on_its_capture_model_before_any_run(
    rule_file: tuple[Path, str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from studies.compare import run
    from studies.rules import LearnedKind
    from surrogates.synthetic import ScenarioBumpSimulator
    from tests.helpers import FakePolicy, patch_compare_loaders, write_baseline_dir
    from tests.studies.test_compare_settings import _toml

    path, _ = rule_file
    entry = f'key = "learned"\nkind = "learned"\nparameters = {{ path = "{path}" }}'
    toml = _toml(tmp_path, f"\n[[rules]]\n{entry}\n")
    model = CaptureConfig.from_toml(tmp_path / "model.toml", preset("small"))
    patch_compare_loaders(monkeypatch, lambda where, actions="deterministic": FakePolicy(model))
    seen: list[object] = []

    def refuse(cls: type, closing: object, config: object) -> None:
        seen.append(config)
        raise ValueError("grid time 10.0 s is not a decision instant")

    monkeypatch.setattr(LearnedKind, "check_model", classmethod(refuse))
    write_baseline_dir(tmp_path, tmp_path / "model.toml")
    (tmp_path / "policy").mkdir()
    (tmp_path / "policy" / "best_model.zip").write_bytes(b"fake")
    sim = ScenarioBumpSimulator()
    runs: list[object] = []
    monkeypatch.setattr(type(sim), "simulate_run", lambda self, spec: runs.append(spec))
    with pytest.raises(ReportInputError, match=r"^\[\[rules\]\] learned: grid time 10.0 s is"):
        run(toml, policy_dir=tmp_path / "policy", baseline_dir=tmp_path / "baseline",
            out_dir=tmp_path / "out", progress=False, simulator=sim)  # fmt: skip
    assert runs == [] and len(seen) == 1
