"""``tethernet report``: the policy comparison study and its report (issue 6).

Three closing rules are judged on the same common-random-number runs (run ``i`` has the same
scenario and noise for every rule, :mod:`reliability.estimate`): the learned PPO policy, the
single fixed close time optimised by reliability-based BO for one scenario (a ``tethernet
baseline`` report's ``best_close_time_s``) and that report's scenario-aware close time, (a) on the
baseline's own scenario, (b) over the seed Table 4 DoE and (c) per region of the DoE.  Every
run goes through one :class:`reliability.ResultStore` in the output directory, so a rerun
reuses the stored runs and gives identical numbers.  A policy or baseline that is not given is
produced first inside the output directory.

The pieces, in the order the study uses them:

- :mod:`studies.compare.settings`: :class:`CompareSettings`, :func:`load_settings`;
- :mod:`studies.compare.inputs`: every input checked before any long work (each problem is a
  one-line :class:`ReportInputError`);
- :mod:`studies.compare.phases`: producing a missing baseline / policy, the sensitivity study
  and the frame strip;
- :mod:`studies.compare.analysis`: DoE regions and closing-time figures;
- :mod:`studies.compare.provenance`: capture model description, versions, git state;
- :mod:`studies.compare.records`, :mod:`studies.compare.plan`: the typed records passed
  between them (the rules, the checked inputs, the collaborators of one run);
- :mod:`studies.compare.result`: the typed result, :class:`CompareResult`; ``summary.json``
  is its :meth:`~CompareResult.to_json` (:meth:`~CompareResult.read` parses one back);
- :mod:`studies.compare.study`: :func:`run`, end to end; the report files are rendered from
  the result by :mod:`studies.report`.

Example::

    from studies.compare import run

    result = run("studies/compare.toml", quick=True, out_dir="report-quick")
    print(result.report_html)                      # report-quick/report.html
    print(result.estimates["doe"]["policy"])       # a reliability.SuccessEstimate
    print(result.sections["doe"].tests["policy_vs_fixed"].holm_pvalue)
"""

from __future__ import annotations

from studies.compare.analysis import close_time_stats, region_edges, scenario_coordinates
from studies.compare.inputs import find_policy_model
from studies.compare.phases import find_progress_csv, read_progress
from studies.compare.provenance import (
    PACKAGES,
    config_difference,
    describe_config,
    git_state,
    package_versions,
)
from studies.compare.records import (
    RULE_KEYS,
    STUDY_DOE,
    STUDY_SCENARIO,
    RegionCell,
    ReportInputError,
)
from studies.compare.result import CompareResult
from studies.compare.settings import CompareSettings, apply_quick, load_settings
from studies.compare.study import run
from studies.seed_reference import SEED_POLICY_MEAN_CQI, SEED_POLICY_P_SUCCESS

__all__ = [
    "PACKAGES",
    "RULE_KEYS",
    "SEED_POLICY_MEAN_CQI",
    "SEED_POLICY_P_SUCCESS",
    "STUDY_DOE",
    "STUDY_SCENARIO",
    "CompareResult",
    "CompareSettings",
    "RegionCell",
    "ReportInputError",
    "apply_quick",
    "close_time_stats",
    "config_difference",
    "describe_config",
    "find_policy_model",
    "find_progress_csv",
    "git_state",
    "load_settings",
    "package_versions",
    "read_progress",
    "region_edges",
    "run",
    "scenario_coordinates",
]
