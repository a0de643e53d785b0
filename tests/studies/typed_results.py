"""A :class:`studies.compare.CompareResult` of a few rules and paired tests, the rest empty: for
tests of one report section without running a study."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from capture.scenario import Scenario
from reliability.compare import Comparison
from reliability.rules import Rule, RulePair
from studies.compare.plan import BaselineReport
from studies.compare.result import (
    BaselineInfo,
    CompareResult,
    ControlsInfo,
    GitState,
    PairedTest,
    PolicyInfo,
    Provenance,
    RenderInfo,
    SectionResult,
    SensitivityResult,
    StudySeeds,
)


def typed_result(
    out_dir: Path,
    rules: Mapping[str, Rule],
    tests: Mapping[str, Mapping[str, tuple[RulePair, Comparison, float]]],
) -> CompareResult:
    """``rules`` and, per section, comparison name -> (pair, comparison, Holm-adjusted p); no
    estimates, regions or figures."""
    sections = {
        name: SectionResult(
            name, 0, 0, {}, {}, {k: PairedTest(p, c, holm) for k, (p, c, holm) in t.items()}
        )
        for name, t in tests.items()
    }
    provenance = Provenance(
        settings={},
        config_file=None,
        config_text=None,
        baseline_settings={},
        policy_config=None,
        seeds=StudySeeds(0, 0, 0, 0),
        runs_per_rule={},
        simulator="none",
        packages={},
        python="3",
        platform="none",
        cpu_count=1,
        git=GitState(None, None),
        command=None,
        created="never",
    )
    return CompareResult(
        out_dir=out_dir,
        reduced=False,
        rules=rules,
        settings_rules=(),
        scenario_aware_note="",
        scenario=Scenario(),
        capture_model="preset 'small'",
        sections=sections,
        controls=ControlsInfo("policy", 0, 0, skipped="not evaluated here"),
        dependence={},
        conventions={},
        region_edges=((), ()),
        regions=(),
        baseline=BaselineInfo("baseline", True, BaselineReport(20.0, False, None, {})),
        policy=PolicyInfo("policy"),
        second_policy=None,
        seeds=None,
        chosen_seed=None,
        training_log=None,
        sensitivity=SensitivityResult(skipped="not run here"),
        render=RenderInfo(skipped="not run here"),
        provenance=provenance,
        wall_time_s={},
    )
