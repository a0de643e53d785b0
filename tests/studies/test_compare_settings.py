"""A rule kind of the registry evaluated by ``tethernet report`` from a settings file alone: the
toy kind ``distance_below`` (reliability.rules.DistanceBelowKind) in a compare TOML's
``[[rules]]`` runs on the same runs as every rule, is stored under its own id, compared with
the fixed close time and the policy, and reported; bad ``[[rules]]`` entries are one line."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from capture.config import CaptureConfig, preset
from reliability.store import ResultStore
from studies.compare import ReportInputError, load_settings, run
from surrogates.synthetic import ScenarioBumpSimulator
from tests.helpers import FakePolicy, patch_compare_loaders, write_baseline_dir, write_capture_toml

TOY = """
[[rules]]
key = "near"
kind = "distance_below"
label = "close once the net is within 32 m of the target"
parameters = { distance_m = 32.0, min_time_s = 15.0 }
"""


def _toml(tmp_path: Path, rules: str = TOY) -> Path:
    model = write_capture_toml(tmp_path / "model.toml")
    text = f"""
[model]
preset = "small"
config = "{model.name}"

[study]
seed = 5
scenario_n = 4
doe_n = 30
distance_bins = 1
omega_bins = 1
n_bootstrap = 100

[sensitivity]
enabled = false

[render]
enabled = false

[runner]
backend = "serial"
workers = 1
{rules}"""
    path = tmp_path / "compare.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_rules_tables_are_checked_when_the_file_is_read(tmp_path: Path) -> None:
    settings = load_settings(_toml(tmp_path))
    assert settings.rules == (
        {
            "key": "near",
            "kind": "distance_below",
            "label": "close once the net is within 32 m of the target",
            "parameters": {"distance_m": 32.0, "min_time_s": 15.0},
        },
    )
    assert settings.to_dict()["rules"][0]["kind"] == "distance_below"
    assert "rules" not in load_settings(_toml(tmp_path, "")).to_dict()  # as before [[rules]]
    bad = {
        'key = "x"\nkind = "nope"': "rule kind = 'nope' is not registered; known kinds: ",
        'key = "fixed"\nkind = "fixed"': "key = 'fixed' is the report's own",
        'key = "x"\nkind = "distance_below"\nparameters = { distance_m = -3.0 }': (
            r"\[\[rules\]\] #1 \(x\): distance_m = -3.0 must be a finite distance > 0 m"
        ),
        'key = "x"\nkind = "fixed"\ncolour = 3': r"unknown field\(s\) colour",
        'key = "a b"\nkind = "fixed"': "key = 'a b' must be a name",
        'key = "p2"\nkind = "policy"\nparameters = { path = "nowhere" }': (
            r"\(p2\): rule kind 'policy': path = '.*nowhere' does not exist"
        ),
        'key = "p2"\nkind = "policy"\nparameters = { path = ".", action = "x" }': (
            r"unknown parameter\(s\) action"
        ),
    }
    for body, message in bad.items():
        with pytest.raises(ReportInputError, match=message):
            load_settings(_toml(tmp_path, f"\n[[rules]]\n{body}\n"))
    twice = TOY + TOY
    with pytest.raises(ReportInputError, match="key = 'near' is given twice"):
        load_settings(_toml(tmp_path, twice))


@pytest.mark.slow  # a whole (synthetic) comparison study
def test_a_toy_kind_is_evaluated_by_the_report_from_the_settings_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = _toml(tmp_path)
    config = CaptureConfig.from_toml(tmp_path / "model.toml", preset("small"))

    def policy(where: Path, actions: str = "deterministic") -> Any:
        return FakePolicy(config, actions, rule_id=f"policy:fake:{actions}")

    patch_compare_loaders(monkeypatch, policy)
    write_baseline_dir(tmp_path, tmp_path / "model.toml")
    (tmp_path / "policy").mkdir()
    (tmp_path / "policy" / "best_model.zip").write_bytes(b"fake")
    res = run(
        path,
        policy_dir=tmp_path / "policy",
        baseline_dir=tmp_path / "baseline",
        out_dir=tmp_path / "out",
        progress=False,
        simulator=ScenarioBumpSimulator(),
    )
    rid = "distance-below:32.0:after:15.0"
    near = res.rules["near"]
    assert (near.kind, near.rule_id) == ("distance_below", rid)
    for section in ("scenario", "doe"):
        est = res.estimates[section]["near"]
        assert est.rule_id == rid
        # the same runs as the fixed rule (common random numbers)
        fixed = res.estimates[section]["fixed"]
        assert [r["scenario"] for r in est.records] == [r["scenario"] for r in fixed.records]
        for r in est.records:  # the synthetic observations hold the target at its distance
            d = r["scenario"]["distance_m"]
            if d < 31.0:
                assert r["close_time_s"] == pytest.approx(15.0)
            elif d > 33.0:
                assert r["close_time_s"] is None
        pairs = {name: (p.a.key, p.b.key) for name, p in res.pairs.items()}
        for b in ("fixed", "policy"):
            name = f"near_vs_{b}"
            assert pairs[name] == ("near", b) and name in res.comparisons[section]
            c = res.comparisons[section][name]
            assert c.n == est.n and 0.0 <= res.holm[section][name] <= 1.0
    assert {r["close_time_s"] for r in res.estimates["doe"]["near"].records} == {15.0, None}
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["rules"]["near"] == {
        "label": "close once the net is within 32 m of the target",
        "rule_id": rid,
        "kind": "distance_below",
        "parameters": {"distance_m": 32.0, "min_time_s": 15.0},
    }
    md = (tmp_path / "out" / "report.md").read_text(encoding="utf-8")
    assert "| close once the net is within 32 m of the target |" in md  # headline rows
    assert "close once the net is within 32 m of the target vs fixed close time (BO)" in md
    assert f"(kind distance_below, {rid})" in md
    with ResultStore(tmp_path / "out" / "runs.sqlite") as db:
        assert all(rid in db.rules(s["study_id"]) for s in db.studies())
    table = res.outcomes()
    kinds = {(k, kd) for k, kd in zip(table["rule_key"], table["rule_kind"], strict=True)}
    assert ("near", "distance_below") in kinds and ("fixed", "fixed") in kinds
    assert len(table) == sum(e.n for ests in res.estimates.values() for e in ests.values())


def test_a_settings_policy_of_another_capture_model_is_refused_before_any_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import policy

    extra = tmp_path / "other_policy"
    extra.mkdir()
    entry = f'key = "p2"\nkind = "policy"\nparameters = {{ path = "{extra.name}" }}'
    path = _toml(tmp_path, f"\n[[rules]]\n{entry}\n")
    config = CaptureConfig.from_toml(tmp_path / "model.toml", preset("small"))
    patch_compare_loaders(monkeypatch, lambda where, actions="deterministic": FakePolicy(config))
    other = FakePolicy(preset("full"), rule_id="policy:other")
    monkeypatch.setattr(policy, "load_rule", lambda where, actions="deterministic": other)
    write_baseline_dir(tmp_path, tmp_path / "model.toml")
    (tmp_path / "policy").mkdir()
    (tmp_path / "policy" / "best_model.zip").write_bytes(b"fake")
    sim = ScenarioBumpSimulator()
    calls: list[Any] = []
    monkeypatch.setattr(sim.__class__, "simulate_run", lambda self, run: calls.append(run))
    with pytest.raises(ReportInputError, match=r"other_policy was trained on .*preset 'full'"):
        run(
            path,
            policy_dir=tmp_path / "policy",
            baseline_dir=tmp_path / "baseline",
            out_dir=tmp_path / "out",
            progress=False,
            simulator=sim,
        )
    assert calls == []


QUICK_RULES = """
[quick.study]
doe_n = 4

[[quick.rules]]
key = "far"
kind = "distance_below"
parameters = { distance_m = 2.0 }

[[quick.rules]]
key = "sa"
kind = "scenario_aware"
parameters = { path = "sa.json" }
"""


def test_quick_rules_replace_the_rules_with_paths_relative_to_the_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``[[quick.rules]]`` replaces the ``[[rules]]`` list (as any ``[quick]`` value replaces
    the full one); a relative ``path`` in it is the file's folder's, as in ``[[rules]]``."""
    from studies.compare import apply_quick

    sa = tmp_path / "sa.json"
    sa.write_text("{}", encoding="utf-8")  # the kind checks that the file exists
    path = _toml(tmp_path, TOY + QUICK_RULES)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    full = load_settings(path)
    assert [r["key"] for r in full.rules] == ["near"] and full.doe_n == 30
    reduced = load_settings(path, quick=True)
    assert reduced.reduced and reduced.doe_n == 4
    assert [r["key"] for r in reduced.rules] == ["far", "sa"]
    assert reduced.rules[0]["parameters"] == {"distance_m": 2.0, "min_time_s": 0.0}
    assert reduced.rules[1]["parameters"] == {"path": str(sa.resolve())}
    assert apply_quick(full).rules == reduced.rules  # run(settings, quick=True) applies it later
    # an empty list drops the rules in a quick run
    assert load_settings(_toml(tmp_path, TOY + "\n[quick]\nrules = []\n"), quick=True).rules == ()
    # a bad [[quick.rules]] entry is refused when the file is read, with or without --quick
    bad = _toml(tmp_path, TOY + '\n[[quick.rules]]\nkey = "fixed"\nkind = "fixed"\n')
    with pytest.raises(ReportInputError, match=r"\(with \[quick\]\).*key = 'fixed' is the report"):
        load_settings(bad)
