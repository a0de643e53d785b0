"""The physics version in a study's key: a store never mixes runs of two physics.

A study stored under another MuJoCo version or model schema (or before the key recorded the
physics) serves its runs, so its reports regenerate, and refuses new runs with one line naming
both physics versions, before anything is simulated.
"""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import pytest

import reliability.store as store_module
from capture import DoESampler
from capture.config import CaptureConfig
from capture.model import LEGACY_PHYSICS, MODEL_SCHEMA, physics_version
from reliability import MonteCarlo, estimate
from reliability.store import PhysicsMismatchError, ResultStore, study_key

OTHER_PHYSICS = {"mujoco": "0.0.0-other", "model_schema": MODEL_SCHEMA}


def _count_simulations(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Sample indices simulated from now on (capture.simulate runs through simulate_recorded;
    the simulator's id, part of the study key, stays capture.sim.simulate)."""
    import capture.sim

    calls: list[int] = []
    real = capture.sim.simulate_recorded

    def counted(*args, **kwargs):  # type: ignore[no-untyped-def]
        calls.append(args[3] if len(args) > 3 else kwargs.get("sample_index", 0))
        return real(*args, **kwargs)

    monkeypatch.setattr(capture.sim, "simulate_recorded", counted)
    return calls


def _study(path: Path, config: CaptureConfig, n: int, monkeypatch: pytest.MonkeyPatch, physics):  # type: ignore[no-untyped-def]
    """Runs 0..n-1 of a fixed close time stored as if simulated under ``physics``."""
    with monkeypatch.context() as m:
        m.setattr(store_module, "physics_version", lambda: dict(physics))
        est = estimate(0.3, DoESampler(), n, 5, mc=MonteCarlo(config=config, store=path))
    return est


def test_the_study_key_changes_with_the_physics(tiny_config: CaptureConfig) -> None:
    args = dict(
        config=tiny_config, uncertainty=tiny_config.uncertainty, seed=0, scenario_source={"k": 1}
    )
    sid_here, desc = study_key(**args)
    sid_other, _ = study_key(**args, physics=OTHER_PHYSICS)
    assert desc["physics"] == physics_version()
    assert desc["physics"]["mujoco"] == __import__("mujoco").__version__
    assert sid_here != sid_other


def test_a_store_of_another_physics_serves_reads_and_refuses_new_runs(
    tmp_path: Path, tiny_config: CaptureConfig, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "old.sqlite"
    old = _study(path, tiny_config, 3, monkeypatch, OTHER_PHYSICS)

    calls = _count_simulations(monkeypatch)
    mc = MonteCarlo(config=tiny_config, store=path)
    again = estimate(0.3, DoESampler(), 3, 5, mc=mc)  # every run stored: a regeneration
    assert calls == []
    assert again.n == 3 and [r["cqi"] for r in again.records] == [r["cqi"] for r in old.records]

    with pytest.raises(PhysicsMismatchError) as err:
        estimate(0.3, DoESampler(), 4, 5, mc=mc)
    message = str(err.value)
    assert "\n" not in message
    assert "MuJoCo 0.0.0-other" in message and f"MuJoCo {physics_version()['mujoco']}" in message
    assert calls == []  # refused before anything was simulated
    with ResultStore(path) as db:
        assert db.count() == 3


def test_a_legacy_store_is_the_legacy_physics(
    tmp_path: Path, tiny_config: CaptureConfig, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A study stored before the key recorded the physics keeps its id and is taken as
    LEGACY_PHYSICS: runnable under that physics, read-only under any other."""
    path = tmp_path / "legacy.sqlite"
    _study(path, tiny_config, 2, monkeypatch, LEGACY_PHYSICS)
    # rewrite the study row as fbf2274 wrote it: no physics in the description or the id
    conn = sqlite3.connect(path)
    sid, desc_json = conn.execute("SELECT study_id, config_json FROM studies").fetchone()
    desc = json.loads(desc_json)
    del desc["physics"]
    legacy_sid = store_module._hash_description(desc)
    conn.execute("UPDATE runs SET study_id = ?", (legacy_sid,))
    conn.execute(
        "UPDATE studies SET study_id = ?, config_json = ?",
        (legacy_sid, json.dumps(desc, sort_keys=True)),
    )
    conn.commit()
    conn.close()

    with monkeypatch.context() as m:  # the legacy physics: resumes in place, same id
        m.setattr(store_module, "physics_version", lambda: dict(LEGACY_PHYSICS))
        est = estimate(0.3, DoESampler(), 3, 5, mc=MonteCarlo(config=tiny_config, store=path))
        assert est.n == 3
        with ResultStore(path) as db:
            assert [s["study_id"] for s in db.studies()] == [legacy_sid]
            assert db.count(legacy_sid) == 3
    with monkeypatch.context() as m:  # another physics: read-only
        m.setattr(store_module, "physics_version", lambda: dict(OTHER_PHYSICS))
        assert (
            estimate(0.3, DoESampler(), 3, 5, mc=MonteCarlo(config=tiny_config, store=path)).n == 3
        )
        with pytest.raises(PhysicsMismatchError, match=r"MuJoCo 4\.0\.1, model schema 1"):
            estimate(0.3, DoESampler(), 4, 5, mc=MonteCarlo(config=tiny_config, store=path))
    assert sid != legacy_sid


def test_the_cli_refuses_new_runs_on_another_physics_with_one_line(
    tmp_path: Path,
    tiny_toml: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    from studies.cli import main
    from tests.helpers import cli_error

    store = tmp_path / "r.sqlite"
    argv = ["reliability", "--preset", "small", "--config", str(tiny_toml)]
    argv += ["--close-time-s", "0.3", "--backend", "serial", "--store", str(store), "--json"]
    with monkeypatch.context() as m:
        m.setattr(store_module, "physics_version", lambda: dict(OTHER_PHYSICS))
        assert main([*argv, "--n", "2"]) == 0
    first = json.loads(capsys.readouterr().out)
    assert main([*argv, "--n", "2"]) == 0  # every run stored: served as they are
    assert json.loads(capsys.readouterr().out)["p_hat"] == first["p_hat"]
    message = cli_error(capsys, [*argv, "--n", "3"])
    assert "MuJoCo 0.0.0-other" in message and "mix two physics" in message
    with ResultStore(store) as db:
        assert db.count() == 2
