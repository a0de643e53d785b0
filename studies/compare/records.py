"""Typed records of the comparison study: rule keys and labels, the checked inputs (:class:`Plan`),
a DoE region's result (:class:`RegionCell`) and the study's result (:class:`CompareResult`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from capture.validation import InputError

__all__ = [
    "COMPARISONS",
    "CONTROL_KEYS",
    "POLICY_ACTIONS",
    "RULE_KEYS",
    "RULE_LABELS",
    "SECOND_CONTROL_KEYS",
    "SECOND_POLICY",
    "STUDY_DOE",
    "STUDY_SCENARIO",
    "CompareResult",
    "DependenceRow",
    "Plan",
    "RegionCell",
    "ReportInputError",
    "family",
    "other_mode",
    "other_policy_key",
]

#: Closing rules of the report, in table order, and their display labels.
RULE_KEYS: tuple[str, ...] = ("policy", "fixed", "scenario_aware")
RULE_LABELS: dict[str, str] = {
    "policy": "PPO policy",
    "fixed": "fixed close time (BO)",
    "scenario_aware": "scenario-aware close time",
}

#: The state-blind controls of the policy (DoE runs only; :mod:`reliability.controls`), built
#: from the policy's own close times over the DoE: a close time drawn per run from them, and
#: their median as a fixed close time.
CONTROL_KEYS: tuple[str, ...] = ("random_close", "median_close")
RULE_LABELS.update(
    {
        "random_close": "random state-blind control (the policy's close times, drawn per run)",
        "median_close": "median state-blind control (the policy's median close time)",
    }
)

#: A second trained policy (``tethernet report --second-policy``, e.g. the other objective's),
#: evaluated on the same runs and with state-blind controls of its own (these keys).
SECOND_POLICY = "second_policy"
SECOND_CONTROL_KEYS: tuple[str, ...] = tuple(f"{SECOND_POLICY}_{k}" for k in CONTROL_KEYS)
RULE_LABELS.update(
    {
        SECOND_POLICY: "second PPO policy",
        f"{SECOND_POLICY}_random_close": "random state-blind control of the second policy",
        f"{SECOND_POLICY}_median_close": "median state-blind control of the second policy",
    }
)

#: Paired comparisons reported: (name, rule a, rule b); differences are a - b.
COMPARISONS: tuple[tuple[str, str, str], ...] = (
    ("policy_vs_fixed", "policy", "fixed"),
    ("policy_vs_scenario_aware", "policy", "scenario_aware"),
    ("scenario_aware_vs_fixed", "scenario_aware", "fixed"),
)


#: The policy action modes a report accepts: :data:`policy.rule.ACTION_MODES`, repeated here
#: so that reading a settings file does not import the policy package (torch); a test keeps
#: the two equal.
POLICY_ACTIONS: tuple[str, ...] = ("deterministic", "stochastic", "median")


def other_mode(actions: str) -> str:
    """The policy's other action mode, shown beside it: ``"deterministic"`` <->
    ``"stochastic"``, and ``"median"`` -> ``"stochastic"`` (the sampled policy whose close
    time it is the median of)."""
    return "deterministic" if actions == "stochastic" else "stochastic"


def other_policy_key(actions: str) -> str:
    """Rule key of the policy evaluated in its other action mode, e.g. ``policy_stochastic``."""
    return f"policy_{other_mode(actions)}"


def family(rule_keys: Any, actions: str) -> tuple[tuple[str, str, str], ...]:
    """Every paired comparison of a section whose rules are ``rule_keys``: :data:`COMPARISONS`,
    the policy against each state-blind control, the policy's other action mode against the
    fixed and scenario-aware rules and against the policy, and a second policy (when given)
    against the fixed and scenario-aware rules, its own controls and the policy."""
    alt = other_policy_key(actions)
    extra = (
        ("policy_vs_random_close", "policy", "random_close"),
        ("policy_vs_median_close", "policy", "median_close"),
        (f"{alt}_vs_fixed", alt, "fixed"),
        (f"{alt}_vs_scenario_aware", alt, "scenario_aware"),
        (f"{alt}_vs_policy", alt, "policy"),
        *(
            (f"{SECOND_POLICY}_vs_{b}", SECOND_POLICY, b)
            for b in ("fixed", "scenario_aware", *SECOND_CONTROL_KEYS)
        ),
        (f"policy_vs_{SECOND_POLICY}", "policy", SECOND_POLICY),
    )
    keys = set(rule_keys)
    return tuple(c for c in (*COMPARISONS, *extra) if c[1] in keys and c[2] in keys)


#: Study names of the comparison runs in the result store.
STUDY_SCENARIO = "compare:scenario"
STUDY_DOE = "compare:doe"


class ReportInputError(InputError):
    """Bad input to the report (paths, settings, mismatched policy/baseline); one line."""


@dataclass
class Plan:
    """What the validation found: every input the study needs, checked."""

    settings: Any
    config: Any
    out_dir: Path
    scenario: Any
    baseline_settings: Any
    baseline_dir: Path
    baseline_given: bool
    baseline_summary: dict[str, Any] | None
    policy_path: Path
    policy_given: bool
    policy_rule: Any
    policy_config: Any
    seeds: Any = None
    chosen_seed: int | None = None
    second_policy_path: Path | None = None
    second_policy_rule: Any = None
    #: the checked output folder (:class:`capture.outputs.OutputDir`), claimed (``--force``'s
    #: removals) only once the runner is up too
    output: Any = None


@dataclass
class RegionCell:
    """One DoE region (a distance bin x an ``|angular velocity|`` bin) and its rules' results.

    :ivar distance_m: the bin's (low, high) target distance (m).
    :ivar omega_rad_s: the bin's (low, high) ``|angular velocity|`` (rad/s).
    :ivar n: DoE runs in the cell.
    :ivar estimates: rule key -> :class:`reliability.SuccessEstimate` of the cell's runs.
    :ivar comparisons: comparison name -> :class:`reliability.Comparison`.
    """

    distance_m: list[float]
    omega_rad_s: list[float]
    n: int
    estimates: dict[str, Any] = field(default_factory=dict)
    comparisons: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The cell as written in ``summary.json``."""
        return {
            "distance_m": self.distance_m,
            "omega_rad_s": self.omega_rad_s,
            "n": self.n,
            "estimates": {
                k: {
                    "n": e.n,
                    "k": e.k,
                    "p_hat": e.p_hat,
                    "ci_exact": list(e.ci_exact),
                    "mean_cqi": e.cqi["mean"].value,
                }
                for k, e in self.estimates.items()
            },
            "comparisons": {k: v.to_dict() for k, v in self.comparisons.items()},
        }


@dataclass(frozen=True)
class DependenceRow:
    """One rule's close time against the scenario over the DoE runs.

    :ivar rule: rule key.
    :ivar result: :class:`reliability.dependence.CloseTimeDependence` (None: not computed).
    :ivar note: why not (empty when computed).
    """

    rule: str
    result: Any
    note: str = ""

    def to_dict(self) -> dict[str, Any]:
        """As written in ``summary.json``."""
        if self.result is None:
            return {"skipped": self.note}
        return dict(self.result.to_dict())


@dataclass
class CompareResult:
    """What :func:`run` produced.

    :ivar out_dir: the report directory.
    :ivar summary: the content of ``summary.json``.
    :ivar estimates: section (``"scenario"``, ``"doe"``) -> rule key (:data:`RULE_KEYS`) ->
        :class:`reliability.SuccessEstimate` (the scenario-aware rule only when available).
    :ivar comparisons: section -> comparison name -> :class:`reliability.Comparison`.
    :ivar regions: per DoE region, a :class:`RegionCell`.
    :ivar rule_ids: rule key -> the id its runs are stored under.
    :ivar reduced: REDUCED settings (``--quick`` or a small preset).
    :ivar wall_time_s: wall time per phase (s).
    :ivar holm: section -> comparison name -> Holm-adjusted McNemar p-value, adjusted across
        every comparison of both sections (the report's family).
    :ivar dependence: rule key -> :class:`DependenceRow` (close time against the scenario).
    :ivar seeds: :class:`policy.seeds.SeedSummary` of a multi-seed policy (None: one seed).
    """

    out_dir: Path
    summary: dict[str, Any]
    estimates: dict[str, dict[str, Any]]
    comparisons: dict[str, dict[str, Any]]
    regions: list[RegionCell]
    rule_ids: dict[str, str]
    reduced: bool
    wall_time_s: dict[str, float]
    holm: dict[str, dict[str, float]] = field(default_factory=dict)
    dependence: dict[str, DependenceRow] = field(default_factory=dict)
    seeds: Any = None

    @property
    def report_html(self) -> Path:
        return self.out_dir / "report.html"

    @property
    def report_md(self) -> Path:
        return self.out_dir / "report.md"

    @property
    def summary_json(self) -> Path:
        return self.out_dir / "summary.json"
