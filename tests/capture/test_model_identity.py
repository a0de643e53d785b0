"""The physics of the published runs is today's physics (issue 30, item 3).

A committed full-net DoE run of the published reference (Table 5 noise, contact, locks)
recomputes bit for bit under today's model and MuJoCo, so a change that moves the physics
cannot land silently: it needs a new model schema (``capture.model.MODEL_SCHEMA``) or MuJoCo
version, and then the published stores are another physics (``reliability.store``).
"""

from __future__ import annotations

import json
import lzma
import sqlite3
from pathlib import Path

import pytest

from capture import DoESampler, simulate
from capture.config import CaptureConfig
from capture.model import LEGACY_PHYSICS, physics_version
from capture.records import physics_record

REPO = Path(__file__).resolve().parents[2]
BASELINE_STORE = REPO / "docs" / "results" / "full" / "baseline" / "runs.sqlite.xz"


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
