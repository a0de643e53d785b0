"""The capture verdict: containment by volume, the final-window series, conventions and
re-scoring stored runs without simulating, and the store's outcome schema."""

from __future__ import annotations

import dataclasses
import json
import math
import sqlite3
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import ConvexHull

import capture.sim
from capture.config import CaptureConfig
from capture.cqi import (
    CONVENTIONS,
    Convention,
    NotRescorableError,
    contained_fraction,
    conventions_table,
    cylinder_interior_points,
    hull_centroid,
    rescore,
)
from capture.scenario import Scenario
from capture.sim import FINAL_WINDOW_S, WINDOW_SAMPLE_S, CaptureOutcome, simulate
from capture.uncertainty import UncertaintyModel
from reliability.estimate import scenario_source
from reliability.store import OUTCOME_SCHEMA, ResultStore


def _box(lo: list[float], hi: list[float]) -> ConvexHull:
    corners = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    return ConvexHull(corners)


def test_interior_points_are_fixed_and_fill_the_cylinder_uniformly() -> None:
    pts = cylinder_interior_points(2.0, 10.0)
    assert pts.shape == (1024, 3)
    assert np.array_equal(pts, cylinder_interior_points(2.0, 10.0))
    assert np.all(np.hypot(pts[:, 0], pts[:, 1]) <= 2.0) and np.all(np.abs(pts[:, 2]) <= 5.0)
    # Uniform in volume: the fraction within radius r is (r / R)^2, above z is linear.
    assert np.mean(np.hypot(pts[:, 0], pts[:, 1]) <= 1.0) == pytest.approx(0.25, abs=0.01)
    assert np.mean(pts[:, 2] > 2.5) == pytest.approx(0.25, abs=0.01)


def test_contained_fraction_of_a_half_covered_cylinder() -> None:
    pts = cylinder_interior_points(2.0, 10.0)
    assert contained_fraction(_box([-3, -3, -6], [3, 3, 6]), pts) == 1.0
    assert contained_fraction(_box([-3, -3, 0], [3, 3, 6]), pts) == pytest.approx(0.5, abs=0.01)
    assert contained_fraction(_box([0, -3, -6], [3, 3, 6]), pts) == pytest.approx(0.5, abs=0.01)
    assert contained_fraction(None, pts) == 0.0


def test_hull_centroid_is_the_solid_centroid() -> None:
    # A box with extra surface points crowded on one face: node mean moves, centroid does not.
    box = _box([0, 0, 0], [2, 4, 6])
    crowd = np.column_stack([np.full(50, 2.0), np.linspace(0, 4, 50), np.linspace(0, 6, 50)])
    hull = ConvexHull(np.vstack([box.points, crowd]))
    assert hull_centroid(hull) == pytest.approx([1.0, 2.0, 3.0], abs=1e-9)


@pytest.fixture(scope="module")
def small_runs(small_config: CaptureConfig) -> list[CaptureOutcome]:
    """Two short 9x9 runs (close 16 s / 22 s, 3 s capture window), noise off."""
    return [
        simulate(Scenario(), t, 0, config=small_config, uncertainty=UncertaintyModel.none())
        for t in (16.0, 22.0)
    ]


@pytest.mark.slow  # two 20-25 s physics runs (small_runs)
def test_outcome_keeps_the_final_window(small_runs: list[CaptureOutcome]) -> None:
    out = small_runs[0]
    samples = out.window["samples"]
    times = np.array([s["time_s"] for s in samples])
    assert times[-1] == pytest.approx(out.end_time_s)
    # The last FINAL_WINDOW_S, or (a 3 s capture window here) from the close command on.
    assert out.close_time_s is not None
    first = max(out.end_time_s - FINAL_WINDOW_S, out.close_time_s)
    assert times[0] == pytest.approx(first, abs=WINDOW_SAMPLE_S)
    assert np.diff(times) == pytest.approx(WINDOW_SAMPLE_S)
    assert samples[-1]["contained_fraction"] == out.contained_fraction
    assert samples[-1]["n_locked"] == out.n_locked
    assert json.loads(json.dumps(out.to_dict()))["window"] == out.window


@pytest.mark.slow  # two 20-25 s physics runs (small_runs)
def test_default_rescoring_reproduces_the_live_verdict(small_runs: list[CaptureOutcome]) -> None:
    for out in small_runs:
        v = rescore(out.to_dict(), Convention())
        assert v.success == out.success
        assert v.cqi == pytest.approx(out.cqi, rel=1e-12)
        assert v.contained_fraction == out.contained_fraction
        old = rescore(out.to_dict(), CONVENTIONS["centre-guard"])
        assert old.success == (out.cqi_only_success and out.target_contained)


@pytest.mark.slow  # two 20-25 s physics runs (small_runs)
def test_conventions_change_the_score_as_their_definition_says(
    small_runs: list[CaptureOutcome],
) -> None:
    rec = small_runs[0].to_dict()
    base = rescore(rec, Convention())
    r, length = rec["window"]["target_radius_m"], rec["window"]["target_length_m"]
    diameter = rescore(rec, Convention(characteristic_length="diameter"))
    # Only the position term changes, by the ratio of the lengths.
    assert diameter.cqi - base.cqi == pytest.approx(
        small_runs[0].position_term * (length / (2 * r) - 1.0), rel=1e-9
    )
    worst = rescore(rec, Convention(snapshot="worst_final_2s"))
    mean = rescore(rec, Convention(snapshot="mean_final_2s"))
    assert worst.cqi >= mean.cqi - 1e-12
    assert not worst.success or base.success


@pytest.mark.slow  # two 20-25 s physics runs (small_runs)
def test_rescoring_a_stored_study_simulates_nothing(
    tmp_path: Path, small_config: CaptureConfig, small_runs: list[CaptureOutcome], monkeypatch
) -> None:
    path = tmp_path / "s.sqlite"
    with ResultStore(path) as store:
        sid = store.open_study(
            config=small_config,
            uncertainty=small_config.uncertainty,
            seed=0,
            scenario_source=scenario_source(Scenario()),
        )
        store.add(sid, "fixed:16", [small_runs[0]])
        store.add(sid, "fixed:22", [dataclasses.replace(small_runs[1], sample_index=0)])

    def boom(*args: object, **kwargs: object) -> None:
        raise AssertionError("re-scoring must not simulate")

    monkeypatch.setattr(capture.sim.CaptureRun, "__init__", boom)
    monkeypatch.setattr(capture.sim.mujoco, "mj_step", boom)
    with ResultStore(path) as store:
        records = {rule: store.load(sid, rule) for rule in store.rules(sid)}
    table = conventions_table(records)
    assert table.splitlines()[0].split() == ["convention", "fixed:16", "fixed:22"]
    assert len(table.splitlines()) == len(CONVENTIONS) + 2
    expect = "1.000 (1/1)" if small_runs[0].success else "0.000 (0/1)"
    assert table.splitlines()[2].split()[1:3] == expect.split()


@pytest.mark.slow  # two 20-25 s physics runs (small_runs)
def test_schema_1_store_is_migrated_and_its_runs_say_they_cannot_be_rescored(
    tmp_path: Path, small_runs: list[CaptureOutcome]
) -> None:
    path = tmp_path / "old.sqlite"
    old = small_runs[0].to_dict()
    del old["window"], old["contained_fraction"]
    con = sqlite3.connect(path)
    con.executescript(
        "CREATE TABLE studies (study_id TEXT PRIMARY KEY, name TEXT NOT NULL UNIQUE, "
        "config_json TEXT NOT NULL, package_version TEXT NOT NULL, created TEXT NOT NULL);"
        "CREATE TABLE runs (study_id TEXT NOT NULL, rule_id TEXT NOT NULL, sample_index "
        "INTEGER NOT NULL, outcome_json TEXT NOT NULL, PRIMARY KEY (study_id, rule_id, "
        "sample_index));"
    )
    con.execute("INSERT INTO studies VALUES ('abc', 'default', '{}', '0', 'then')")
    con.execute("INSERT INTO runs VALUES ('abc', 'fixed:16', 0, ?)", (json.dumps(old),))
    con.commit()
    con.close()
    with pytest.warns(UserWarning, match="migrated from outcome schema 1"):
        store = ResultStore(path)
    with store:
        records = store.load("abc", "fixed:16")
    with pytest.raises(NotRescorableError, match="has no final-window series"):
        rescore(records[0], Convention())
    assert "n/a" in conventions_table({"fixed:16": records})
    con = sqlite3.connect(path)
    assert con.execute("SELECT value FROM meta WHERE key='outcome_schema'").fetchone()[0] == str(
        OUTCOME_SCHEMA
    )
    con.execute("UPDATE meta SET value = '99' WHERE key = 'outcome_schema'")
    con.commit()
    con.close()
    with pytest.raises(ValueError, match="outcome schema 99, newer"):
        ResultStore(path)


def test_bad_convention_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match=r"Convention\.snapshot = 'median'"):
        Convention(snapshot="median")
    with pytest.raises(ValueError, match=r"min_contained_fraction = 1\.5"):
        Convention(min_contained_fraction=1.5)
    with pytest.raises(ValueError, match=r"cqi\.position = 'centre'"):
        CaptureConfig.from_dict({"cqi": {"position": "centre"}})
    assert math.isnan(rescore({"close_time_s": None}, Convention()).cqi)


def test_a_full_window_is_51_samples_every_tenth_second(small_config: CaptureConfig) -> None:
    config = dataclasses.replace(
        small_config, closing=dataclasses.replace(small_config.closing, capture_window_s=6.0)
    )
    out = simulate(Scenario(), 1.0, 0, config=config, uncertainty=UncertaintyModel.none())
    times = np.array([s["time_s"] for s in out.window["samples"]])
    assert len(times) == round(FINAL_WINDOW_S / WINDOW_SAMPLE_S) + 1 == 51
    assert times[0] == pytest.approx(out.end_time_s - FINAL_WINDOW_S)
