"""A small comparison study on the synthetic simulator whose summary.json is pinned.

:func:`make_summary` runs :func:`studies.compare.run` with a fake policy and a fake
scenario-aware rule (both driven through :class:`surrogates.synthetic.ScenarioBumpSimulator`)
and a given baseline report, with the Morris sensitivity study on.  ``tests/data/
compare_summary_12cd215.json`` is its output at commit 12cd215 (before studies/ was split),
made with::

    git worktree add /tmp/base-studies 12cd215
    cd /tmp && PYTHONPATH=/tmp/base-studies:$REPO $REPO/.venv/bin/python \
        -m tests.compare_regression OUT.json  # (outside the checkout: '' leads sys.path)

``tests/studies/test_compare_regression.py`` checks that today's code gives the same numbers.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path
from typing import Any

from tests.helpers import (
    FakePolicy,
    FakeScenarioAware,
    compare_settings,
    patch_compare_loaders,
    write_baseline_dir,
    write_capture_toml,
)

#: The parts of summary.json that are results (the rest is provenance: paths, times, versions).
RESULT_KEYS = (
    "reduced",
    "note",
    "rules",
    "scenario_aware_note",
    "scenario",
    "capture_config",
    "sections",
    "regions",
    "seed_reference",
    "sensitivity",
    "render",
)


def _patch_hooks(config: Any, monkeypatch: Any = None) -> None:
    """Replace the policy and scenario-aware loaders (old layout or new) by the fakes: the
    policy closes once the net has flown 14 s, the scenario-aware rule at 15 s, or 17 s when
    the observed target is beyond 30 m.  With pytest's ``monkeypatch`` the loaders come back
    after the test; without it (a script) they stay replaced."""
    try:
        from studies.compare import inputs as hooks  # type: ignore[no-redef]  # the split package
    except ImportError:
        from studies import compare as hooks  # type: ignore[no-redef]  # 12cd215
    patch_compare_loaders(
        monkeypatch,
        lambda path, actions="deterministic": FakePolicy(config, rule_id="policy:regression"),
        FakeScenarioAware("scenario-aware:regression", near_s=15.0, far_s=17.0),
        hooks,
    )


def make_summary(root: Path, monkeypatch: Any = None) -> dict[str, Any]:
    """Run the study in ``root`` (the fake rules set through ``monkeypatch`` if given); the
    result keys of its summary.json and the report's text before its provenance section
    (``report_md_head``)."""
    from capture.config import CaptureConfig, preset
    from studies.compare import run
    from surrogates.synthetic import ScenarioBumpSimulator

    model_toml = write_capture_toml(root / "model.toml")
    config = CaptureConfig.from_toml(model_toml, preset("small"))
    base = write_baseline_dir(root, model_toml)
    pol = root / "policy"
    pol.mkdir()
    (pol / "best_model.zip").write_bytes(b"not a real model")
    _patch_hooks(config, monkeypatch)
    settings = compare_settings(
        model_toml,
        seed=5,
        scenario_n=6,
        doe_n=24,
        n_bootstrap=300,
        sensitivity=True,
        sensitivity_n_base=2,
    )
    sim = ScenarioBumpSimulator(peak_at_30m_s=16.0, slope_s_per_m=0.6, width_s=2.0)
    run(
        settings,
        policy_dir=pol,
        baseline_dir=base,
        out_dir=root / "out",
        progress=False,
        simulator=sim,
    )
    summary = json.loads((root / "out" / "summary.json").read_text())
    out = {k: summary.get(k) for k in RESULT_KEYS}
    # The report's text up to its provenance section (which names paths, times, versions).
    md = (root / "out" / "report.md").read_text(encoding="utf-8")
    out["report_md_head"] = md.split("## How this was produced")[0]
    return out


if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as tmp:
        result = make_summary(Path(tmp))
    Path(sys.argv[1]).write_text(json.dumps(result, indent=1, sort_keys=True) + "\n")
