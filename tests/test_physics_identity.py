"""Model changes that claim to keep the bits keep them (issue 30, item 3).

The stages ``capture.model.build_model`` disables (passive springs and dampers, gravity,
limits, friction loss, sensors, control clamping, parent filtering) each add exactly zero in
this model: runs with and without them are bit-identical.  And a committed full-net run of the
published reference recomputes bit for bit under today's model and MuJoCo, so a change that
moves the physics cannot land without a new model schema (``capture.model.MODEL_SCHEMA``).
"""

from __future__ import annotations

import copy
import json
import lzma
import sqlite3
from pathlib import Path

import mujoco
import pytest

import capture.sim
from capture import DoESampler, simulate
from capture.config import CaptureConfig
from capture.model import LEGACY_PHYSICS, physics_version
from capture.records import physics_record

REPO = Path(__file__).resolve().parent.parent
BASELINE_STORE = REPO / "docs" / "results" / "full" / "baseline" / "runs.sqlite.xz"


def test_the_disabled_stages_change_no_bit(
    small_config: CaptureConfig, monkeypatch: pytest.MonkeyPatch
) -> None:
    scenario = DoESampler().scenario_for_run(11, 3)
    # close early: the 3 s window is spent in contact, pulling and locking
    with_flags = simulate(scenario, 1.0, 11, 3, config=small_config)
    model, index = capture.sim.compiled_model(small_config)
    assert model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_SPRING
    every_stage = copy.copy(model)
    every_stage.opt.disableflags = 0
    monkeypatch.setattr(capture.sim, "compiled_model", lambda config: (every_stage, index))
    assert capture.sim.CaptureSim(small_config).model.opt.disableflags == 0  # the patch holds
    without = simulate(scenario, 1.0, 11, 3, config=small_config)
    assert without.n_locked > 0  # the check covers the closing and the locks
    assert with_flags.physics_fields() == without.physics_fields()


@pytest.mark.slow  # one full-net capture (~25 s of CPU)
def test_a_published_full_net_run_recomputes_bit_for_bit(tmp_path: Path) -> None:
    if physics_version() != LEGACY_PHYSICS:
        pytest.skip(f"the published runs are {LEGACY_PHYSICS}, this is {physics_version()}")
    db = tmp_path / "baseline.sqlite"
    db.write_bytes(lzma.decompress(BASELINE_STORE.read_bytes()))
    conn = sqlite3.connect(db)
    sid, desc = conn.execute(
        "SELECT study_id, config_json FROM studies WHERE name = 'baseline:doe'"
    ).fetchone()
    stored = json.loads(
        conn.execute(
            "SELECT outcome_json FROM runs WHERE study_id = ? AND rule_id = 'fixed:24.15' "
            "AND sample_index = 0",
            (sid,),
        ).fetchone()[0]
    )
    conn.close()
    seed = json.loads(desc)["seed"]
    out = simulate(DoESampler().scenario_for_run(seed, 0), 24.15, seed, 0, config=CaptureConfig())
    fresh = json.loads(json.dumps(out.to_dict(), allow_nan=True))
    assert physics_record(fresh) == physics_record(stored)
