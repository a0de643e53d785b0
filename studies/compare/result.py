"""The comparison study's typed result, :class:`CompareResult`, and its one serialisation,
``summary.json`` (:meth:`CompareResult.to_json`; :meth:`CompareResult.from_json` parses it
back, the run records aside: those are in the store).

The study's phases build the pieces (:mod:`studies.compare.study`), the report renders from
them (:mod:`studies.report`), and ``summary.json`` is :meth:`CompareResult.to_json` of them,
key for key what it was when it was a dict built in one place.  Its sections:

- per rule: :class:`~reliability.rules.Rule` (``rules``), and per run set (``sections``) a
  :class:`SectionResult`: each rule's :class:`reliability.SuccessEstimate` with its
  :class:`CloseTimeStats`, and each :class:`PairedTest` (a :class:`reliability.Comparison`
  with its Holm-adjusted p-value);
- the policy's controls (:class:`ControlsInfo`), close time against the scenario
  (:class:`~studies.compare.records.DependenceRow`), other success conventions
  (:class:`ConventionScore`), DoE regions (:class:`~studies.compare.records.RegionCell`);
- the inputs: :class:`BaselineInfo`, :class:`PolicyInfo` (with :class:`PolicyTraining` when the
  study trained it), the seeds (:class:`policy.seeds.SeedSummary`);
- the sensitivity study (:class:`SensitivityResult`), the frame strip (:class:`RenderInfo`),
  :class:`Provenance` and the phases' wall times.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

from capture.scenario import Scenario
from reliability.compare import Comparison
from reliability.dependence import CloseTimeDependence, DependenceCurve
from reliability.estimate import Statistic, SuccessEstimate
from reliability.rules import Rule, RulePair
from studies.compare.jsontypes import (
    JsonObject,
    as_bool,
    as_float,
    as_int,
    as_list,
    as_object,
    as_opt_bool,
    as_opt_float,
    as_opt_int,
    as_opt_str,
    as_pair,
    as_str,
)
from studies.compare.plan import BaselineReport
from studies.compare.records import (
    FIXED,
    POLICY,
    SCENARIO_AWARE,
    SECOND_POLICY,
    STUDY_DOE,
    STUDY_SCENARIO,
    CellEstimate,
    DependenceRow,
    RegionCell,
)
from studies.outputs import JSONValue, json_ready
from studies.seed_reference import (
    SEED_FIXED_MEAN_CQI,
    SEED_FIXED_P_SUCCESS,
    SEED_POLICY_MEAN_CQI,
    SEED_POLICY_P_SUCCESS,
)

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

    from policy.seeds import SeedSummary
    from reliability.outcomes import OutcomeTable

__all__ = [
    "HOLM_METHOD",
    "SEED_REFERENCE",
    "BaselineInfo",
    "CloseTimeStats",
    "CompareResult",
    "ControlsInfo",
    "ConventionScore",
    "GitState",
    "PairedTest",
    "PolicyInfo",
    "PolicyTraining",
    "Provenance",
    "RenderInfo",
    "SectionResult",
    "SeedFigure",
    "SensitivityResult",
    "StudySeeds",
]

#: How the report's p-values are adjusted (``summary.json`` ``holm.method``).
HOLM_METHOD = (
    "Holm (1979) step-down adjustment of the exact McNemar p-values across every paired "
    "comparison of sections (a) and (b)"
)


@dataclass(frozen=True)
class SeedFigure:
    """A figure of the seed paper (Vortex Studio) shown beside the report's.

    :ivar p_success: its P[success]; ``mean_cqi`` its mean CQI.
    :ivar where: over which runs.
    """

    p_success: float
    mean_cqi: float
    where: str

    def to_json(self) -> dict[str, JSONValue]:
        return asdict(self)


#: The seed's figures of its policy and of its fixed close time (``seed_reference``).
SEED_REFERENCE: Mapping[str, SeedFigure] = {
    POLICY: SeedFigure(SEED_POLICY_P_SUCCESS, SEED_POLICY_MEAN_CQI, "over the DoE, N = 100"),
    FIXED: SeedFigure(SEED_FIXED_P_SUCCESS, SEED_FIXED_MEAN_CQI, "on its own scenario, N = 100"),
}

#: The result store's study name of each section's runs.
_STUDY_OF = {"scenario": STUDY_SCENARIO, "doe": STUDY_DOE}


def _finite_or_none(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else x


def _floats(value: JSONValue, where: str) -> tuple[float, ...]:
    return tuple(as_float(x, where) for x in as_list(value, where))


def _ints(value: JSONValue, where: str) -> tuple[int, ...]:
    return tuple(as_int(x, where) for x in as_list(value, where))


def _strs(value: JSONValue, where: str) -> tuple[str, ...]:
    return tuple(as_str(x, where) for x in as_list(value, where))


#: How a field of a record is read back from ``summary.json``, by its annotated type.
_READERS: Mapping[str, Callable[[JSONValue, str], object]] = {
    "str": as_str,
    "str | None": as_opt_str,
    "int": as_int,
    "int | None": as_opt_int,
    "float": as_float,
    "float | None": as_opt_float,
    "bool | None": as_opt_bool,
    "tuple[float, float]": as_pair,
    "tuple[float, ...]": _floats,
    "tuple[int, ...]": _ints,
    "tuple[str, ...]": _strs,
}

_Record = TypeVar("_Record", bound="DataclassInstance")


def _record_from_json(
    cls: type[_Record],
    entry: JSONValue,
    where: str,
    *,
    may_lack: Collection[str] = (),
    **given: object,
) -> _Record:
    """A record whose ``summary.json`` entry is its fields (:func:`dataclasses.asdict`), each
    read back by its annotated type (``_READERS``) but those ``given`` (read by the
    caller); a field named in ``may_lack`` that the entry lacks takes its default."""
    d = as_object(entry, where)
    values = dict(given)
    for f in fields(cls):
        if f.name in given or (f.name in may_lack and f.name not in d):
            continue
        read = _READERS.get(str(f.type))
        if read is None:
            raise TypeError(f"{cls.__name__}.{f.name}: no reader of a {f.type} in summary.json")
        values[f.name] = read(d[f.name], f"{where}.{f.name}")
    return cls(**values)


# ---- per rule and section ---------------------------------------------------------------


@dataclass(frozen=True)
class CloseTimeStats:
    """A rule's close times and locked pairs in one section, from its runs.

    :ivar mean_close_time_s: mean commanded close time over the runs that closed (s; None:
        none closed); ``min_close_time_s``, ``max_close_time_s`` likewise.
    :ivar n_closed: runs that closed; ``n_never_closed`` the others.
    :ivar mean_n_locked: mean locked pairs N_L (None: no runs).
    """

    mean_close_time_s: float | None
    min_close_time_s: float | None
    max_close_time_s: float | None
    n_closed: int
    n_never_closed: int
    mean_n_locked: float | None

    @classmethod
    def of(cls, est: SuccessEstimate) -> CloseTimeStats:
        """From an estimate's records (close times) and its N_L histogram."""
        times = [float(r["close_time_s"]) for r in est.records if r.get("close_time_s") is not None]
        hist = list(est.n_locked_hist)
        n = sum(hist)
        return cls(
            mean_close_time_s=sum(times) / len(times) if times else None,
            min_close_time_s=min(times) if times else None,
            max_close_time_s=max(times) if times else None,
            n_closed=len(times),
            n_never_closed=est.n - len(times),
            mean_n_locked=sum(i * c for i, c in enumerate(hist)) / n if n else None,
        )

    def to_json(self) -> dict[str, JSONValue]:
        return asdict(self)

    @classmethod
    def from_json(cls, d: JsonObject, where: str) -> CloseTimeStats:
        return _record_from_json(cls, d, where)


@dataclass(frozen=True)
class PairedTest:
    """One paired comparison of the report and its place in the Holm family.

    :ivar pair: the two rules (differences are ``a - b``).
    :ivar comparison: :class:`reliability.Comparison` of their runs.
    :ivar holm_pvalue: the exact McNemar p-value, Holm-adjusted across every comparison of
        the report.
    """

    pair: RulePair
    comparison: Comparison
    holm_pvalue: float

    def to_json(self) -> dict[str, JSONValue]:
        return {**self.comparison.to_dict(), "mcnemar_pvalue_holm": self.holm_pvalue}


@dataclass(frozen=True)
class SectionResult:
    """Every rule on the same runs of one run set (``"scenario"``: the baseline's own
    scenario; ``"doe"``: over the seed Table 4 DoE).

    :ivar name: the section's name.
    :ivar n: runs per rule.
    :ivar seed: the study seed of its runs.
    :ivar estimates: rule key -> :class:`reliability.SuccessEstimate`, in table order.
    :ivar close_times: rule key -> :class:`CloseTimeStats`.
    :ivar tests: comparison name -> :class:`PairedTest`, in report order.
    """

    name: str
    n: int
    seed: int
    estimates: Mapping[str, SuccessEstimate]
    close_times: Mapping[str, CloseTimeStats]
    tests: Mapping[str, PairedTest]

    def to_json(self) -> dict[str, JSONValue]:
        return {
            "n": self.n,
            "seed": self.seed,
            "estimates": {
                k: {**e.to_dict(include_records=False), **self.close_times[k].to_json()}
                for k, e in self.estimates.items()
            },
            "comparisons": {k: t.to_json() for k, t in self.tests.items()},
        }


@dataclass(frozen=True)
class ControlsInfo:
    """The state-blind controls of a policy, built from its DoE close times.

    :ivar from_rule_id: the policy's stored-run id.
    :ivar n_close_times: its DoE runs; ``n_never_closed`` of them never closed.
    :ivar random_close_rule_id: the random control's id (None: no controls).
    :ivar median_close_time_s: the median control's close time (s; None: no controls).
    :ivar skipped: why there are no controls (empty: there are).
    """

    from_rule_id: str
    n_close_times: int
    n_never_closed: int
    random_close_rule_id: str | None = None
    median_close_time_s: float | None = None
    skipped: str = ""

    def to_json(self) -> dict[str, JSONValue]:
        out: dict[str, JSONValue] = {
            "from_rule_id": self.from_rule_id,
            "n_close_times": self.n_close_times,
            "n_never_closed": self.n_never_closed,
        }
        if self.skipped:
            out["skipped"] = self.skipped
        else:
            out["random_close_rule_id"] = self.random_close_rule_id
            out["median_close_time_s"] = self.median_close_time_s
        return out

    @classmethod
    def from_json(cls, d: JsonObject, where: str) -> ControlsInfo:
        optional = ("random_close_rule_id", "median_close_time_s", "skipped")
        return _record_from_json(cls, d, where, may_lack=optional)


@dataclass(frozen=True)
class ConventionScore:
    """A rule's runs re-scored under one success convention (:data:`capture.cqi.CONVENTIONS`).

    :ivar k: successes (None: not re-scorable); ``n`` runs; ``p_hat`` = k / n.
    :ivar skipped: why the runs could not be re-scored (empty: they were).
    """

    k: int | None
    n: int | None
    p_hat: float | None
    skipped: str = ""

    def to_json(self) -> dict[str, JSONValue]:
        if self.skipped:
            return {"skipped": self.skipped}
        return {"k": self.k, "n": self.n, "p_hat": self.p_hat}

    @classmethod
    def from_json(cls, d: JsonObject, where: str) -> ConventionScore:
        if "skipped" in d:
            return cls(None, None, None, as_str(d["skipped"], f"{where}.skipped"))
        return cls(
            as_int(d["k"], f"{where}.k"),
            as_int(d["n"], f"{where}.n"),
            as_float(d["p_hat"], f"{where}.p_hat"),
        )


# ---- the inputs -------------------------------------------------------------------------


@dataclass(frozen=True)
class BaselineInfo:
    """The baseline report the fixed and scenario-aware rules come from.

    :ivar dir: its folder.
    :ivar given: given (``--baseline``), not produced by the study.
    :ivar report: what its ``summary.json`` says.
    """

    dir: str
    given: bool
    report: BaselineReport

    def to_json(self) -> dict[str, JSONValue]:
        return {
            "dir": self.dir,
            "given": self.given,
            "best_close_time_s": self.report.best_close_time_s,
            "reduced": self.report.reduced,
            "runs": self.report.runs,
            "settings": self.report.settings,
        }

    @classmethod
    def from_json(cls, d: JsonObject, where: str) -> BaselineInfo:
        report = BaselineReport(
            best_close_time_s=as_float(d["best_close_time_s"], f"{where}.best_close_time_s"),
            reduced=as_bool(d["reduced"], f"{where}.reduced"),
            runs=d.get("runs"),
            settings=as_object(d["settings"], f"{where}.settings"),
        )
        return cls(as_str(d["dir"], f"{where}.dir"), as_bool(d["given"], f"{where}.given"), report)


@dataclass(frozen=True)
class PolicyTraining:
    """How the study trained and selected a policy it was not given.

    :ivar run_dir: the training folder.
    :ivar train_wall_time_s: wall time of the training (s); ``select_wall_time_s`` of the
        checkpoint selection.
    :ivar global_step: environment steps trained (one seed; None: not said).
    :ivar checkpoints: the checkpoints written (one seed).
    :ivar n_seeds: independent training seeds (None: one training run).
    :ivar chosen_seed: the seed evaluated (several seeds).
    """

    run_dir: str
    train_wall_time_s: float
    select_wall_time_s: float
    global_step: int | None = None
    checkpoints: tuple[str, ...] = ()
    n_seeds: int | None = None
    chosen_seed: int | None = None


@dataclass(frozen=True)
class PolicyInfo:
    """A policy the report evaluates.

    :ivar path: its run folder or model file.
    :ivar selection: its ``selection.json`` (the checkpoint selection, as written there;
        ``"unreadable"``; None: there is none).
    :ivar produced: the study trained it (None: the second policy, always given).
    :ivar training: how it was trained (None: given).
    :ivar controls: the second policy's state-blind controls (None: the first policy's are
        :attr:`CompareResult.controls`).
    """

    path: str
    selection: JSONValue = None
    produced: bool | None = False
    training: PolicyTraining | None = None
    controls: ControlsInfo | None = None

    def to_json(self) -> dict[str, JSONValue]:
        out: dict[str, JSONValue] = {}
        if self.produced is not None:
            out["produced"] = self.produced
        t = self.training
        if t is not None:
            out["run_dir"] = t.run_dir
            if t.n_seeds is not None:
                out.update(
                    seeds=t.n_seeds,
                    train_wall_time_s=t.train_wall_time_s,
                    select_wall_time_s=t.select_wall_time_s,
                    chosen_seed=t.chosen_seed,
                )
            else:
                out.update(
                    train_wall_time_s=t.train_wall_time_s,
                    global_step=t.global_step,
                    checkpoints=list(t.checkpoints),
                    select_wall_time_s=t.select_wall_time_s,
                    selection=self.selection,
                )
        out["path"] = self.path
        if self.selection is not None and "selection" not in out:
            out["selection"] = self.selection
        if self.controls is not None:
            out["controls"] = self.controls.to_json()
        return out

    @classmethod
    def from_json(cls, d: JsonObject, where: str) -> PolicyInfo:
        produced = None if "produced" not in d else as_bool(d["produced"], f"{where}.produced")
        training = None
        if produced:
            checkpoints = as_list(d.get("checkpoints", []), f"{where}.checkpoints")
            training = PolicyTraining(
                run_dir=as_str(d["run_dir"], f"{where}.run_dir"),
                train_wall_time_s=as_float(d["train_wall_time_s"], f"{where}.train_wall_time_s"),
                select_wall_time_s=as_float(d["select_wall_time_s"], f"{where}.select_wall_time_s"),
                global_step=as_opt_int(d.get("global_step"), f"{where}.global_step"),
                checkpoints=tuple(as_str(c, f"{where}.checkpoints") for c in checkpoints),
                n_seeds=as_opt_int(d.get("seeds"), f"{where}.seeds"),
                chosen_seed=as_opt_int(d.get("chosen_seed"), f"{where}.chosen_seed"),
            )
        controls = d.get("controls")
        return cls(
            path=as_str(d["path"], f"{where}.path"),
            selection=d.get("selection"),
            produced=produced,
            training=training,
            controls=None
            if controls is None
            else ControlsInfo.from_json(as_object(controls, f"{where}.controls"), where),
        )


# ---- the phases after the evaluation ----------------------------------------------------


@dataclass(frozen=True)
class SensitivityResult:
    """The SALib sensitivity study of the policy (:func:`reliability.sensitivity`).

    :ivar result: its ``to_dict()`` as cached in ``OUT/sensitivity.json`` (method, factors,
        indices, run counts); empty when skipped.
    :ivar skipped: why it did not run (empty: it ran).
    """

    result: JsonObject = field(default_factory=dict)
    skipped: str = ""

    @property
    def method(self) -> str:
        return str(self.result.get("method"))

    @property
    def n_runs(self) -> JSONValue:
        return self.result.get("n_runs")

    @property
    def n_base(self) -> JSONValue:
        return self.result.get("n_base")

    @property
    def factor_names(self) -> list[str]:
        """The factors' names, in index order."""
        factors = self.result.get("factors")
        if not isinstance(factors, Sequence):
            return []
        return [str(f["name"]) for f in factors if isinstance(f, Mapping)]

    @property
    def indices(self) -> Mapping[str, Mapping[str, Sequence[float | None]]]:
        """Output name -> index name (``mu_star``, ``S1``, ...) -> one value per factor."""
        idx = self.result.get("indices")
        out: dict[str, dict[str, Sequence[float | None]]] = {}
        if not isinstance(idx, Mapping):
            return out
        for output, table in idx.items():
            if isinstance(table, Mapping):
                out[output] = {
                    name: [v if isinstance(v, int | float) else None for v in values]
                    for name, values in table.items()
                    if isinstance(values, Sequence) and not isinstance(values, str)
                }
        return out

    def to_json(self) -> dict[str, JSONValue]:
        return {"skipped": self.skipped} if self.skipped else dict(self.result)

    @classmethod
    def from_json(cls, d: JsonObject, where: str) -> SensitivityResult:
        if "skipped" in d:
            return cls(skipped=as_str(d["skipped"], f"{where}.skipped"))
        return cls(result=dict(d))


@dataclass(frozen=True)
class RenderInfo:
    """The frame strip of one capture (``figures/frames.png``).

    :ivar path: the figure, relative to the report folder.
    :ivar rule: the rule flown (``"policy"``).
    :ivar seed: the run's study seed; ``sample_index`` its index.
    :ivar backend: what rendered it.
    :ivar times_s: the frames' times (s).
    :ivar success: the run's verdict (None: not known); ``cqi`` its CQI.
    :ivar skipped: why there is no strip (empty: there is).
    """

    path: str = ""
    rule: str = ""
    seed: int = 0
    sample_index: int = 0
    backend: str = ""
    times_s: tuple[float, ...] = ()
    success: bool | None = None
    cqi: float | None = None
    skipped: str = ""

    def to_json(self) -> dict[str, JSONValue]:
        if self.skipped:
            return {"skipped": self.skipped}
        return {
            "path": self.path,
            "rule": self.rule,
            "seed": self.seed,
            "sample_index": self.sample_index,
            "backend": self.backend,
            "times_s": list(self.times_s),
            "success": self.success,
            "cqi": self.cqi,
        }

    @classmethod
    def from_json(cls, d: JsonObject, where: str) -> RenderInfo:
        if "skipped" in d:
            return cls(skipped=as_str(d["skipped"], f"{where}.skipped"))
        return _record_from_json(cls, d, where, may_lack=("success", "cqi", "skipped"))


# ---- provenance -------------------------------------------------------------------------


@dataclass(frozen=True)
class StudySeeds:
    """The seeds of every stage: the comparison runs, the baseline's search, the policy's
    checkpoint selection, the sensitivity study."""

    comparison: int
    baseline_search: int
    policy_selection: int
    sensitivity: int

    def to_json(self) -> dict[str, JSONValue]:
        return asdict(self)


@dataclass(frozen=True)
class GitState:
    """The source tree's commit and whether tracked files differ from it (None: no git)."""

    commit: str | None
    dirty: bool | None

    def to_json(self) -> dict[str, JSONValue]:
        return asdict(self)


@dataclass(frozen=True)
class Provenance:
    """How the report was produced (:func:`studies.compare.provenance.collect`).

    :ivar settings: the effective compare settings (:meth:`CompareSettings.to_dict`).
    :ivar config_file: the settings file (None: built in Python); ``config_text`` its text.
    :ivar baseline_settings: the baseline study's settings.
    :ivar policy_config: the policy training config (None: the policy was given).
    :ivar seeds: every stage's seed.
    :ivar runs_per_rule: section -> runs per rule.
    :ivar simulator: what simulated the runs.
    :ivar packages: package -> installed version (None: not installed).
    :ivar python: Python version; ``platform``, ``cpu_count`` the machine.
    :ivar git: the source tree's state.
    :ivar command: the command line (None: not run from one).
    :ivar created: when (local time with offset).
    """

    settings: JsonObject
    config_file: str | None
    config_text: str | None
    baseline_settings: JsonObject
    policy_config: JsonObject | None
    seeds: StudySeeds
    runs_per_rule: Mapping[str, int]
    simulator: str
    packages: Mapping[str, str | None]
    python: str
    platform: str
    cpu_count: int | None
    git: GitState
    command: str | None
    created: str

    def to_json(self) -> dict[str, JSONValue]:
        return asdict(self)

    @classmethod
    def from_json(cls, d: JsonObject, where: str) -> Provenance:
        git = as_object(d["git"], f"{where}.git")
        runs = as_object(d["runs_per_rule"], f"{where}.runs_per_rule")
        packages = as_object(d["packages"], f"{where}.packages")
        policy_config = d.get("policy_config")
        dirty = git.get("dirty")
        return cls(
            settings=as_object(d["settings"], f"{where}.settings"),
            config_file=as_opt_str(d.get("config_file"), f"{where}.config_file"),
            config_text=as_opt_str(d.get("config_text"), f"{where}.config_text"),
            baseline_settings=as_object(d["baseline_settings"], f"{where}.baseline_settings"),
            policy_config=None
            if policy_config is None
            else as_object(policy_config, f"{where}.policy_config"),
            seeds=_record_from_json(StudySeeds, d["seeds"], f"{where}.seeds"),
            runs_per_rule={k: as_int(v, f"{where}.runs_per_rule.{k}") for k, v in runs.items()},
            simulator=as_str(d["simulator"], f"{where}.simulator"),
            packages={k: as_opt_str(v, f"{where}.packages.{k}") for k, v in packages.items()},
            python=as_str(d["python"], f"{where}.python"),
            platform=as_str(d["platform"], f"{where}.platform"),
            cpu_count=as_opt_int(d.get("cpu_count"), f"{where}.cpu_count"),
            git=GitState(
                as_opt_str(git.get("commit"), f"{where}.git.commit"),
                None if dirty is None else as_bool(dirty, f"{where}.git.dirty"),
            ),
            command=as_opt_str(d.get("command"), f"{where}.command"),
            created=as_str(d["created"], f"{where}.created"),
        )


# ---- the result -------------------------------------------------------------------------


@dataclass(frozen=True)
class CompareResult:
    """What :func:`studies.compare.run` produced: the typed result the report renders from,
    ``summary.json`` its serialisation (:meth:`to_json`).

    :ivar out_dir: the report directory.
    :ivar reduced: REDUCED settings (``--quick`` or a small preset).
    :ivar rules: rule key -> :class:`reliability.rules.Rule` (kind, label, stored-run id,
        parameters), in table order.
    :ivar settings_rules: the keys of the rules from the settings file's ``[[rules]]``.
    :ivar scenario_aware_note: why the scenario-aware rule was not evaluated (empty: it was).
    :ivar scenario: the baseline's scenario (section (a)).
    :ivar capture_model: the capture model of every run, in words.
    :ivar sections: section name (``"scenario"``, ``"doe"``) -> :class:`SectionResult`.
    :ivar controls: the first policy's state-blind controls.
    :ivar dependence: rule key -> :class:`~studies.compare.records.DependenceRow`.
    :ivar conventions: section -> convention name -> rule key -> :class:`ConventionScore`.
    :ivar region_edges: the DoE regions' distance (m) and ``|angular velocity|`` (rad/s) edges.
    :ivar regions: per DoE region, a :class:`~studies.compare.records.RegionCell`.
    :ivar baseline: the baseline report.
    :ivar policy: the (first) policy.
    :ivar second_policy: the second policy (None: none).
    :ivar seeds: :class:`policy.seeds.SeedSummary` of a multi-seed policy (None: one seed).
    :ivar chosen_seed: the seed evaluated (None: one seed).
    :ivar training_log: the policy's ``progress.csv`` (None: none found).
    :ivar sensitivity: the sensitivity study.
    :ivar render: the frame strip.
    :ivar provenance: how it was produced.
    :ivar wall_time_s: wall time per phase (s).
    """

    out_dir: Path
    reduced: bool
    rules: Mapping[str, Rule]
    settings_rules: tuple[str, ...]
    scenario_aware_note: str
    scenario: Scenario
    capture_model: str
    sections: Mapping[str, SectionResult]
    controls: ControlsInfo
    dependence: Mapping[str, DependenceRow]
    conventions: Mapping[str, Mapping[str, Mapping[str, ConventionScore]]]
    region_edges: tuple[tuple[float, ...], tuple[float, ...]]
    regions: tuple[RegionCell, ...]
    baseline: BaselineInfo
    policy: PolicyInfo
    second_policy: PolicyInfo | None
    seeds: SeedSummary | None
    chosen_seed: int | None
    training_log: str | None
    sensitivity: SensitivityResult
    render: RenderInfo
    provenance: Provenance
    wall_time_s: Mapping[str, float]

    # ---- views ----------------------------------------------------------------------------
    @property
    def estimates(self) -> dict[str, Mapping[str, SuccessEstimate]]:
        """Section -> rule key -> :class:`reliability.SuccessEstimate` (the scenario-aware rule
        only when available, the controls over the DoE only)."""
        return {name: s.estimates for name, s in self.sections.items()}

    @property
    def comparisons(self) -> dict[str, dict[str, Comparison]]:
        """Section -> comparison name -> :class:`reliability.Comparison`."""
        return {
            name: {k: t.comparison for k, t in s.tests.items()} for name, s in self.sections.items()
        }

    @property
    def holm(self) -> dict[str, dict[str, float]]:
        """Section -> comparison name -> Holm-adjusted McNemar p-value (adjusted across every
        comparison of both sections: the report's family)."""
        return {
            name: {k: t.holm_pvalue for k, t in s.tests.items()}
            for name, s in self.sections.items()
        }

    @property
    def pairs(self) -> dict[str, RulePair]:
        """Comparison name (:attr:`~reliability.rules.RulePair.name`) -> the
        :class:`~reliability.rules.RulePair` it compares."""
        return {k: t.pair for s in self.sections.values() for k, t in s.tests.items()}

    @property
    def n_comparisons(self) -> int:
        """Comparisons in the report's Holm family."""
        return sum(len(s.tests) for s in self.sections.values())

    @property
    def rule_ids(self) -> dict[str, str]:
        """Rule key -> the id its runs are stored under."""
        return {key: rule.rule_id for key, rule in self.rules.items()}

    @property
    def fixed_close_time_s(self) -> float:
        """The baseline's fixed close time (s)."""
        return self.baseline.report.best_close_time_s

    @property
    def summary(self) -> dict[str, JSONValue]:
        """The content of ``summary.json`` (:meth:`to_json`)."""
        return self.to_json()

    def outcomes(self) -> OutcomeTable:
        """Every run of the study, one row each (:class:`reliability.outcomes.OutcomeTable`):
        the section's study name (:data:`~studies.compare.records.STUDY_SCENARIO`,
        :data:`~studies.compare.records.STUDY_DOE`), the rule's key, kind and stored id, the
        run's identity, scenario and outcome."""
        from reliability.outcomes import OutcomeTable

        return OutcomeTable.concat(
            OutcomeTable.from_records(
                est.records,
                rule_id=est.rule_id,
                study=_STUDY_OF.get(section, section),
                rule_key=key,
                rule_kind=self.rules[key].kind,
            )
            for section, ests in self.estimates.items()
            for key, est in ests.items()
        )

    @property
    def report_html(self) -> Path:
        return self.out_dir / "report.html"

    @property
    def report_md(self) -> Path:
        return self.out_dir / "report.md"

    @property
    def summary_json(self) -> Path:
        return self.out_dir / "summary.json"

    # ---- summary.json ---------------------------------------------------------------------
    def to_json(self) -> dict[str, JSONValue]:
        """The content of ``summary.json``: strict JSON (NaN as null), every key in the order
        it has always had."""
        out: dict[str, JSONValue] = {
            "reduced": self.reduced,
            "note": (
                "REDUCED settings (--quick or a small net): few runs and a short training; "
                "not comparable with the seed's figures"
                if self.reduced
                else "full settings"
            ),
            "rules": {key: self._rule_json(rule) for key, rule in self.rules.items()},
            "scenario_aware_note": self.scenario_aware_note or None,
            "scenario": self.scenario.to_dict(),
            "capture_config": self.capture_model,
            "sections": {name: s.to_json() for name, s in self.sections.items()},
            "holm": {"n_comparisons": self.n_comparisons, "method": HOLM_METHOD},
            "controls": self.controls.to_json(),
            "state_dependence": {k: row.to_json() for k, row in self.dependence.items()},
            "conventions": {
                section: {
                    name: {key: score.to_json() for key, score in scores.items()}
                    for name, scores in table.items()
                }
                for section, table in self.conventions.items()
            },
            "regions": {
                "distance_edges_m": list(self.region_edges[0]),
                "omega_edges_rad_s": list(self.region_edges[1]),
                "cells": [c.to_json() for c in self.regions],
            },
            "seed_reference": {k: ref.to_json() for k, ref in SEED_REFERENCE.items()},
            "baseline": self.baseline.to_json(),
            "policy": self.policy.to_json(),
            "second_policy": None if self.second_policy is None else self.second_policy.to_json(),
            "seeds": None
            if self.seeds is None
            else {**self.seeds.to_dict(), "chosen_seed": self.chosen_seed},
            "training_log": self.training_log,
            "sensitivity": self.sensitivity.to_json(),
            "render": self.render.to_json(),
            "provenance": self.provenance.to_json(),
            "wall_time_s": dict(self.wall_time_s),
        }
        ready: dict[str, JSONValue] = json_ready(out)
        return ready

    def _rule_json(self, rule: Rule) -> dict[str, JSONValue]:
        """A rule's entry: label, stored-run id and, for the fixed time and the first policy's
        median control, the close time (the second policy's median control has none: the
        published summaries keep their keys); a rule of the settings' ``[[rules]]`` also has
        its kind and parameters."""
        entry: dict[str, JSONValue] = {"label": rule.label, "rule_id": rule.rule_id}
        if rule.key in (FIXED, "median_close"):
            entry["close_time_s"] = rule.parameters["close_time_s"]
        if rule.key in self.settings_rules:
            entry.update(kind=rule.kind, parameters=dict(rule.parameters))
        return entry

    @classmethod
    def from_json(cls, data: JSONValue, *, out_dir: Path) -> CompareResult:
        """The result a ``summary.json`` holds (parsed with :func:`json.loads`), without the
        run records (each estimate's ``records`` is empty: the runs are in the store) and with
        the report's own rules' parameters only where ``summary.json`` writes them (a close
        time, the other action mode); :meth:`to_json` of it gives ``data`` back.

        :raises ValueError: naming the first entry that is missing or of the wrong type.
        """
        try:
            return _result_from_json(as_object(data, "summary.json"), Path(out_dir))
        except KeyError as err:
            raise ValueError(f"summary.json has no entry {err}") from None

    @classmethod
    def read(cls, out_dir: str | Path) -> CompareResult:
        """:meth:`from_json` of ``out_dir/summary.json``."""
        path = Path(out_dir) / "summary.json"
        return cls.from_json(json.loads(path.read_text(encoding="utf-8")), out_dir=Path(out_dir))


# ---- reading summary.json -----------------------------------------------------------------


def _own_kind(key: str) -> str:
    """The kind of one of the report's own rules, from its key (``summary.json`` writes the
    kind of the settings file's rules only)."""
    if key in (POLICY, SECOND_POLICY) or key.startswith(f"{POLICY}_"):
        return "policy"
    for kind in ("random_close", "median_close"):
        if key == kind or key.endswith(f"_{kind}"):
            return kind
    if key in (FIXED, SCENARIO_AWARE):
        return key
    raise ValueError(f"summary.json rules.{key}: no kind, and not a rule of the report's own")


def _rule_from_json(key: str, d: JsonObject) -> Rule:
    where = f"summary.json rules.{key}"
    if "kind" in d:
        kind = as_str(d["kind"], f"{where}.kind")
        parameters: dict[str, JSONValue] = dict(as_object(d["parameters"], f"{where}.parameters"))
    else:
        kind = _own_kind(key)
        parameters = {}
        if "close_time_s" in d:
            parameters["close_time_s"] = as_float(d["close_time_s"], f"{where}.close_time_s")
        if key.startswith(f"{POLICY}_"):  # the policy's other action mode
            parameters["actions"] = key.removeprefix(f"{POLICY}_")
    label = as_str(d["label"], f"{where}.label")
    return Rule(key, kind, label, as_str(d["rule_id"], f"{where}.rule_id"), parameters)


def _estimate_from_json(d: JsonObject, where: str) -> SuccessEstimate:
    cqi = {
        name: _record_from_json(Statistic, stat, f"{where}.cqi.{name}")
        for name, stat in as_object(d["cqi"], f"{where}.cqi").items()
    }
    return _record_from_json(SuccessEstimate, d, where, cqi=cqi, records=())


def _pair_of(name: str, d: JsonObject, rules: Mapping[str, Rule], where: str) -> RulePair:
    """The pair of rules a comparison entry compares: the rules whose ids are its ``rule_a``
    and ``rule_b`` (where two rules share an id, the pair whose :attr:`RulePair.key` is the
    entry's name)."""
    ids = as_str(d["rule_a"], f"{where}.rule_a"), as_str(d["rule_b"], f"{where}.rule_b")
    pairs = [
        RulePair(a, b)
        for a in rules.values()
        for b in rules.values()
        if (a.rule_id, b.rule_id) == ids and a.key != b.key
    ]
    if len(pairs) > 1:
        pairs = [p for p in pairs if p.name == name]
    if len(pairs) != 1:
        raise ValueError(
            f"{where}: rule_a {ids[0]!r} and rule_b {ids[1]!r} are not one pair of the "
            "summary's rules"
        )
    return pairs[0]


def _section_from_json(name: str, d: JsonObject, rules: Mapping[str, Rule]) -> SectionResult:
    where = f"summary.json sections.{name}"
    estimates: dict[str, SuccessEstimate] = {}
    close_times: dict[str, CloseTimeStats] = {}
    for key, e in as_object(d["estimates"], f"{where}.estimates").items():
        obj = as_object(e, f"{where}.estimates.{key}")
        estimates[key] = _estimate_from_json(obj, f"{where}.estimates.{key}")
        close_times[key] = CloseTimeStats.from_json(obj, f"{where}.estimates.{key}")
    tests: dict[str, PairedTest] = {}
    for cname, c in as_object(d["comparisons"], f"{where}.comparisons").items():
        at = f"{where}.comparisons.{cname}"
        obj = as_object(c, at)
        tests[cname] = PairedTest(
            _pair_of(cname, obj, rules, at),
            _record_from_json(Comparison, obj, at),
            as_float(obj["mcnemar_pvalue_holm"], f"{at}.mcnemar_pvalue_holm"),
        )
    return SectionResult(
        name,
        as_int(d["n"], f"{where}.n"),
        as_int(d["seed"], f"{where}.seed"),
        estimates,
        close_times,
        tests,
    )


def _dependence_from_json(key: str, d: JsonObject) -> DependenceRow:
    where = f"summary.json state_dependence.{key}"
    if "skipped" in d:
        return DependenceRow(key, None, as_str(d["skipped"], f"{where}.skipped"))
    curves = {
        name: _record_from_json(DependenceCurve, c, f"{where}.curves.{name}")
        for name, c in as_object(d["curves"], f"{where}.curves").items()
    }
    coef = as_object(d["coef"], f"{where}.coef")
    result = _record_from_json(
        CloseTimeDependence,
        d,
        where,
        coef={k: as_float(v, f"{where}.coef.{k}") for k, v in coef.items()},
        curves=curves,
    )
    return DependenceRow(key, result)


def _cell_from_json(d: JsonObject, where: str) -> RegionCell:
    estimates = {
        key: _record_from_json(CellEstimate, e, f"{where}.estimates.{key}")
        for key, e in as_object(d["estimates"], f"{where}.estimates").items()
    }
    comparisons = {
        name: _record_from_json(Comparison, c, f"{where}.comparisons.{name}")
        for name, c in as_object(d["comparisons"], f"{where}.comparisons").items()
    }
    return _record_from_json(RegionCell, d, where, estimates=estimates, comparisons=comparisons)


def _seeds_from_json(d: JsonObject) -> SeedSummary:
    from policy.seeds import SeedOutcome, SeedSummary

    where = "summary.json seeds"
    outcomes = tuple(
        _record_from_json(SeedOutcome, o, f"{where}.seeds[{i}]")
        for i, o in enumerate(as_list(d["seeds"], f"{where}.seeds"))
    )
    return _record_from_json(SeedSummary, d, where, seeds=outcomes)


def _result_from_json(s: JsonObject, out_dir: Path) -> CompareResult:
    rules_json = as_object(s["rules"], "summary.json rules")
    rules = {
        key: _rule_from_json(key, as_object(d, f"summary.json rules.{key}"))
        for key, d in rules_json.items()
    }
    settings_rules = tuple(
        key for key, d in rules_json.items() if isinstance(d, Mapping) and "kind" in d
    )
    sections = {
        name: _section_from_json(name, as_object(d, f"summary.json sections.{name}"), rules)
        for name, d in as_object(s["sections"], "summary.json sections").items()
    }
    conventions = {
        section: {
            name: {
                key: ConventionScore.from_json(
                    as_object(score, f"summary.json conventions.{section}.{name}.{key}"),
                    f"summary.json conventions.{section}.{name}.{key}",
                )
                for key, score in as_object(scores, f"summary.json conventions.{section}").items()
            }
            for name, scores in as_object(table, f"summary.json conventions.{section}").items()
        }
        for section, table in as_object(s["conventions"], "summary.json conventions").items()
    }
    regions = as_object(s["regions"], "summary.json regions")
    cells = as_list(regions["cells"], "summary.json regions.cells")
    edges = (
        tuple(as_float(x, "regions") for x in as_list(regions["distance_edges_m"], "regions")),
        tuple(as_float(x, "regions") for x in as_list(regions["omega_edges_rad_s"], "regions")),
    )
    second = s.get("second_policy")
    seeds = s.get("seeds")
    note = s.get("scenario_aware_note")
    wall = as_object(s["wall_time_s"], "summary.json wall_time_s")
    return CompareResult(
        out_dir=out_dir,
        reduced=as_bool(s["reduced"], "summary.json reduced"),
        rules=rules,
        settings_rules=settings_rules,
        scenario_aware_note="" if note is None else as_str(note, "scenario_aware_note"),
        scenario=Scenario.from_dict(as_object(s["scenario"], "summary.json scenario")),
        capture_model=as_str(s["capture_config"], "summary.json capture_config"),
        sections=sections,
        controls=ControlsInfo.from_json(
            as_object(s["controls"], "summary.json controls"), "summary.json controls"
        ),
        dependence={
            key: _dependence_from_json(key, as_object(d, f"summary.json state_dependence.{key}"))
            for key, d in as_object(s["state_dependence"], "summary.json state_dependence").items()
        },
        conventions=conventions,
        region_edges=edges,
        regions=tuple(
            _cell_from_json(as_object(c, f"summary.json regions.cells[{i}]"), f"cells[{i}]")
            for i, c in enumerate(cells)
        ),
        baseline=BaselineInfo.from_json(
            as_object(s["baseline"], "summary.json baseline"), "summary.json baseline"
        ),
        policy=PolicyInfo.from_json(
            as_object(s["policy"], "summary.json policy"), "summary.json policy"
        ),
        second_policy=None
        if second is None
        else PolicyInfo.from_json(
            as_object(second, "summary.json second_policy"), "summary.json second_policy"
        ),
        seeds=None if seeds is None else _seeds_from_json(as_object(seeds, "summary.json seeds")),
        chosen_seed=None
        if seeds is None
        else as_opt_int(as_object(seeds, "seeds").get("chosen_seed"), "seeds.chosen_seed"),
        training_log=as_opt_str(s.get("training_log"), "summary.json training_log"),
        sensitivity=SensitivityResult.from_json(
            as_object(s["sensitivity"], "summary.json sensitivity"), "summary.json sensitivity"
        ),
        render=RenderInfo.from_json(
            as_object(s["render"], "summary.json render"), "summary.json render"
        ),
        provenance=Provenance.from_json(
            as_object(s["provenance"], "summary.json provenance"), "summary.json provenance"
        ),
        wall_time_s={k: as_float(v, f"summary.json wall_time_s.{k}") for k, v in wall.items()},
    )
