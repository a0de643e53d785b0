"""The comparison study's checked inputs (:class:`Plan`, made by
:func:`studies.compare.inputs.prepare`) and the collaborators of one run of it
(:class:`StudyRun`), passed to its phases as one object.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from capture.records import ClosingRule
from studies.compare.jsontypes import JsonObject
from studies.outputs import JSONValue

if TYPE_CHECKING:
    from capture.config import CaptureConfig
    from capture.outputs import OutputDir
    from capture.scenario import Scenario
    from policy.config import PolicyConfig
    from policy.seeds import SeedSummary
    from reliability.runners import Runner, Simulator
    from reliability.store import ResultStore
    from studies.baseline import BaselineSettings
    from studies.compare.settings import CompareSettings

__all__ = ["BaselineReport", "Plan", "StudyRun"]


@dataclass(frozen=True)
class BaselineReport:
    """What the comparison reads from a ``tethernet baseline`` report's ``summary.json``.

    :ivar best_close_time_s: the BO's fixed close time (s).
    :ivar reduced: the baseline ran on REDUCED settings.
    :ivar runs: its run counts (as written there).
    :ivar settings: its settings (as written there).
    """

    best_close_time_s: float
    reduced: bool
    runs: JSONValue
    settings: JsonObject


@dataclass(frozen=True)
class Plan:
    """What the validation found: every input the study needs, checked.

    :ivar settings: the compare settings.
    :ivar config: the capture model of every run.
    :ivar out_dir: the report folder.
    :ivar scenario: the baseline's scenario (section (a)'s runs).
    :ivar baseline_settings: the baseline study's settings (used when it is produced).
    :ivar baseline_dir: the baseline report folder (given, or ``OUT/baseline``).
    :ivar baseline_given: it was given (``--baseline``).
    :ivar baseline_summary: its ``summary.json`` (None: produced by the study).
    :ivar policy_path: the policy's run folder or model (given, or ``OUT/policy``).
    :ivar policy_given: it was given (``--policy``).
    :ivar policy_rule: the loaded policy (None: trained and selected by the study).
    :ivar policy_config: the training config (None: the policy is given).
    :ivar seeds: the seeds' confirmed results of a multi-seed policy folder (None: one seed).
    :ivar chosen_seed: the seed evaluated (None: one seed).
    :ivar second_policy_path: a second policy (``--second-policy``; None: none).
    :ivar second_policy_rule: it, loaded.
    :ivar output: the checked output folder (:class:`capture.outputs.OutputDir`), claimed
        (``--force``'s removals) only once the runner is up too.
    """

    settings: CompareSettings
    config: CaptureConfig
    out_dir: Path
    scenario: Scenario
    baseline_settings: BaselineSettings
    baseline_dir: Path
    baseline_given: bool
    baseline_summary: BaselineReport | None
    policy_path: Path
    policy_given: bool
    policy_rule: ClosingRule
    policy_config: PolicyConfig | None
    seeds: SeedSummary | None = None
    chosen_seed: int | None = None
    second_policy_path: Path | None = None
    second_policy_rule: ClosingRule = None
    output: OutputDir | None = None


@dataclass(frozen=True)
class StudyRun:
    """The collaborators of one run of the study, passed to its phases as one object.

    :ivar plan: the checked inputs.
    :ivar runner: where the runs execute.
    :ivar store: where they are kept (``OUT/runs.sqlite``).
    :ivar simulator: a stand-in simulator (None: the MuJoCo physics).
    :ivar progress: progress bars.
    :ivar say: progress lines.
    """

    plan: Plan
    runner: Runner
    store: ResultStore
    simulator: Simulator | None
    progress: bool
    say: Callable[[str], None]
