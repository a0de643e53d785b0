"""The one settings schema, loader and ``[quick]`` overlay (capture.settings, issue 31 item 3).

A toy settings class declared with :func:`capture.settings.setting` is read by
:func:`capture.settings.load_settings_file`: unknown sections and keys, wrong types and values
out of range are one line naming the file, the field, the value and the allowed range; the
``[quick]`` table (same schema, or the older flat field names) replaces the full values only
with ``quick``.  Every committed study settings file loads to the settings it loaded to before
the loaders were unified (``tests/data/study_settings_before_issue31.json``, written by the
hand-written loaders they replaced).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from capture.settings import (
    apply_quick,
    check_settings,
    load_settings_file,
    setting,
    setting_label,
    settings_keys,
    settings_reference,
)
from capture.validation import InputError

ROOT = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class Toy:
    """A settings class as every study declares one."""

    step_s: float = setting(
        1.0, toml="grid.step_s", unit="s", minimum=0.0, exclusive_minimum=True, doc="grid spacing"
    )
    n: int = setting(10, toml="grid.n", unit="runs", minimum=1, maximum=100)
    method: str = setting("a", toml="search.method", choices=("a", "b"))
    enabled: bool = setting(True, toml="search.enabled")
    bounds_s: tuple[float, float] = setting(
        (0.0, 5.0), toml="search.bounds_s", kind="numbers", size=2, unit="s"
    )
    model: str | None = setting(None, toml="model.config", kind="path", relative=True)
    space: dict[str, Any] = setting(toml="space", kind="table", default_factory=dict)  # noqa: RUF009
    reduced: bool = False
    quick: dict[str, Any] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        check_settings(self)
        if self.bounds_s[0] >= self.bounds_s[1]:
            raise InputError(f"{setting_label(Toy, 'bounds_s')} = {list(self.bounds_s)}: lo < hi")


def _load(tmp_path: Path, text: str, *, quick: bool = False) -> Toy:
    path = tmp_path / "toy.toml"
    path.write_text(text)
    return load_settings_file(Toy, path, quick=quick)


def _refused(tmp_path: Path, text: str, *, quick: bool = False) -> str:
    with pytest.raises(InputError) as info:
        _load(tmp_path, text, quick=quick)
    message = str(info.value)
    assert "\n" not in message and str(tmp_path / "toy.toml") in message
    return message.replace(str(tmp_path / "toy.toml"), "FILE")


def test_declared_fields_map_sections_and_keys() -> None:
    assert settings_keys(Toy) == {
        ("grid", "step_s"): "step_s",
        ("grid", "n"): "n",
        ("search", "method"): "method",
        ("search", "enabled"): "enabled",
        ("search", "bounds_s"): "bounds_s",
        ("model", "config"): "model",
        ("space", ""): "space",
    }
    assert setting_label(Toy, "n") == "[grid] n"
    meta = next(f.metadata for f in dataclasses.fields(Toy) if f.name == "step_s")
    (decl,) = meta.values()
    assert (decl.unit, decl.minimum, decl.exclusive_minimum, decl.kind) == ("s", 0.0, True, "float")


def test_the_reference_is_the_declarations() -> None:
    rows = settings_reference(Toy).splitlines()
    assert rows[0] == "| key | default | unit | allowed | meaning |"
    assert "| `[grid] step_s` | `1.0` | s | > 0 | grid spacing |" in rows
    assert "| `[grid] n` | `10` | runs | [1, 100] |  |" in rows
    assert "| `[search] method` | `'a'` |  | 'a', 'b' |  |" in rows
    assert "| `[search] bounds_s` | `(0.0, 5.0)` | s | 2 numbers |  |" in rows
    assert "| `[model] config` | `None` |  | path or unset |  |" in rows
    assert len(rows) == 2 + len(settings_keys(Toy))


def test_a_file_loads_into_the_fields(tmp_path: Path) -> None:
    (tmp_path / "m.toml").write_text("")
    s = _load(
        tmp_path,
        "[grid]\nn = 20\n[search]\nmethod = 'b'\nbounds_s = [1.0, 2.0]\n"
        "[model]\nconfig = 'm.toml'\n[space]\nx = [0, 1]\n",
    )
    assert (s.n, s.step_s, s.method, s.bounds_s) == (20, 1.0, "b", (1.0, 2.0))
    assert s.model == str(tmp_path / "m.toml")  # relative to the file, not the cwd
    assert s.space == {"x": [0, 1]} and not s.reduced and s.quick == {}
    assert _load(tmp_path, "") == Toy()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[gird]\nn = 3\n", "unknown section [gird] in FILE; allowed sections: [grid], [model]"),
        ("[grid]\nm = 3\n", "unknown key 'm' in FILE [grid]; allowed keys: n, step_s"),
        ("grid = 3\n", "FILE [grid] must be a table, got 3"),
        ("[grid]\nn = 0\n", "FILE [grid] n = 0: expected an integer in [1, 100]"),
        ("[grid]\nn = 101\n", "FILE [grid] n = 101: expected an integer in [1, 100]"),
        ("[grid]\nn = 2.5\n", "FILE [grid] n = 2.5: expected an integer in [1, 100]"),
        ("[grid]\nn = '3'\n", "FILE [grid] n = '3': expected an integer in [1, 100]"),
        ("[grid]\nstep_s = 0.0\n", "FILE [grid] step_s = 0.0: expected a finite number > 0"),
        ("[grid]\nstep_s = true\n", "FILE [grid] step_s = True: expected a finite number > 0"),
        ("[search]\nmethod = 'c'\n", "FILE [search] method = 'c': expected one of 'a', 'b'"),
        ("[search]\nenabled = 1\n", "FILE [search] enabled = 1: expected true or false"),
        ("[search]\nbounds_s = [1.0]\n", "FILE [search] bounds_s = (1.0,): expected 2 numbers"),
        ("[search]\nbounds_s = [3.0, 1.0]\n", "FILE [search] bounds_s = [3.0, 1.0]: lo < hi"),
        ("[model]\nconfig = 3\n", "FILE [model] config = 3: expected a path"),
        ("[space]\nx = 1\n[grid]\nn = 0\n", "FILE [grid] n = 0"),
    ],
)
def test_bad_files_are_one_line_naming_file_field_value_and_range(
    tmp_path: Path, text: str, message: str
) -> None:
    assert _refused(tmp_path, text).startswith(message)


def test_unknown_keys_list_the_known_ones(tmp_path: Path) -> None:
    msg = _refused(tmp_path, "[search]\nmethd = 'a'\n")
    assert msg == "unknown key 'methd' in FILE [search]; allowed keys: bounds_s, enabled, method"
    msg = _refused(tmp_path, "[quick.grid]\nsteps = 2\n")
    assert msg == "unknown key 'steps' in FILE [quick.grid]; allowed keys: n, step_s"
    msg = _refused(tmp_path, "[quick]\nsteps = 2\n")
    assert msg.startswith("unknown key 'steps' in FILE [quick]; allowed: [quick.<section>]")
    assert "the settings fields bounds_s, enabled, method, model, n, space, step_s" in msg


FULL = "[grid]\nn = 50\nstep_s = 2.0\n[space]\nx = [0, 1]\ny = 3\n"


@pytest.mark.parametrize(
    "quick_table",
    [
        "[quick.grid]\nn = 5\n[quick.space]\ny = 4\n",  # the file's own schema
        "[quick]\nn = 5\nspace = { y = 4 }\n",  # the older form: settings field names
    ],
)
def test_quick_replaces_the_full_values_only_when_asked(tmp_path: Path, quick_table: str) -> None:
    full = _load(tmp_path, FULL + quick_table)
    assert (full.n, full.step_s, full.space, full.reduced) == (
        50,
        2.0,
        {"x": [0, 1], "y": 3},
        False,
    )
    assert full.quick == {"n": 5, "space": {"y": 4}}  # kept, not applied
    quick = _load(tmp_path, FULL + quick_table, quick=True)
    # values replaced, the rest kept, a table merged key by key, and labelled reduced
    assert (quick.n, quick.step_s, quick.space, quick.reduced) == (
        5,
        2.0,
        {"x": [0, 1], "y": 4},
        True,
    )
    assert apply_quick(full) == quick  # the same overlay on settings built without it
    assert _load(tmp_path, FULL) == dataclasses.replace(full, quick={})


def test_quick_errors(tmp_path: Path) -> None:
    msg = _refused(tmp_path, FULL, quick=True)
    assert msg == "FILE has no [quick] section; add one with the reduced settings or drop --quick"
    msg = _refused(tmp_path, FULL + "[quick.grid]\nn = 0\n", quick=True)
    assert msg == "FILE (with [quick]) [grid] n = 0: expected an integer in [1, 100]"
    # the overlay is checked even when it is not applied: a file is validated whole
    msg = _refused(tmp_path, FULL + "[quick.grid]\nn = 0\n")
    assert msg == "FILE (with [quick]) [grid] n = 0: expected an integer in [1, 100]"
    assert _refused(tmp_path, "quick = 3\n") == "FILE: [quick] must be a table, got 3"
    assert _refused(tmp_path, "[quick.gird]\nn = 1\n").startswith(
        "unknown key 'gird' in FILE [quick]; allowed: [quick.<section>] tables (grid, model, "
    )


# --- the committed study files ---------------------------------------------------------------

STUDY_FILES = {
    "baseline": (
        "studies/baseline.toml",
        "docs/results/full/baseline.toml",
        "docs/results/appendix_9x9/baseline_small.toml",
    ),
    "compare": (
        "studies/compare.toml",
        "docs/results/full/compare.toml",
        "docs/results/appendix_9x9/compare_small.toml",
    ),
    "design": ("studies/design.toml", "docs/results/design/design.toml"),
}


def _loader(kind: str) -> Any:
    if kind == "baseline":
        from studies.baseline import load_settings
    elif kind == "compare":
        from studies.compare.settings import load_settings
    else:
        from studies.design import load_settings
    return load_settings


def _plain(value: Any) -> Any:
    return json.loads(json.dumps(value, default=list).replace(str(ROOT), "<repo>"))


def _snapshot(kind: str, rel: str, quick: bool) -> Any:
    """What the before-file records for one load (fields, ``to_dict`` and, for the comparison,
    the baseline settings it derives), or the one-line error."""
    try:
        s = _loader(kind)(ROOT / rel, quick=quick)
    except InputError as err:
        return f"ERR {type(err).__name__}: {err}".replace(str(ROOT / rel), rel)
    out = {f.name: getattr(s, f.name) for f in dataclasses.fields(s) if f.name != "quick"}
    out["to_dict"] = s.to_dict()
    if kind == "compare":
        from studies.compare import inputs

        out["baseline_settings"] = inputs._baseline_settings(s).to_dict()
    return _plain(out)


@pytest.mark.parametrize(
    ("kind", "rel", "quick"),
    [(k, f, q) for k, files in STUDY_FILES.items() for f in files for q in (False, True)],
)
def test_committed_study_files_load_to_the_settings_they_loaded_to_before(
    kind: str, rel: str, quick: bool
) -> None:
    before = json.loads((ROOT / "tests/data/study_settings_before_issue31.json").read_text())
    want = before[f"{rel}|{quick}"]
    got = _snapshot(kind, rel, quick)
    assert got == want  # an error then (--quick on a file without [quick]): the same one now


@pytest.mark.parametrize("kind", sorted(STUDY_FILES))
def test_every_study_field_read_from_a_file_is_declared(kind: str) -> None:
    """No hand-kept (section, key) -> field map: the keys are the fields' declarations."""
    import studies.baseline
    import studies.compare.settings
    import studies.design

    cls = {
        "baseline": studies.baseline.BaselineSettings,
        "compare": studies.compare.settings.CompareSettings,
        "design": studies.design.DesignStudySettings,
    }[kind]
    internal = {"reduced", "quick", "quick_applied", "source"}
    declared = set(settings_keys(cls).values())
    assert declared == {f.name for f in dataclasses.fields(cls)} - internal
    assert ("runner", "workers") in settings_keys(cls)


def test_compare_quick_baseline_overrides_old_and_new_form(tmp_path: Path) -> None:
    from studies.compare.settings import load_settings

    base = "[baseline.overrides]\nbudget_runs = 80\ngrid_n = 9\n"
    old = tmp_path / "old.toml"
    old.write_text(base + "[quick]\ndoe_n = 4\n[quick.baseline]\nbudget_runs = 36\n")
    new = tmp_path / "new.toml"
    new.write_text(
        base + "[quick.study]\ndoe_n = 4\n[quick.baseline.overrides]\nbudget_runs = 36\n"
    )
    for path in (old, new):
        s = load_settings(path, quick=True)
        assert s.baseline_overrides == {"budget_runs": 36, "grid_n": 9} and s.doe_n == 4
        assert s.reduced and s.quick_applied
        full = load_settings(path)
        assert full.baseline_overrides == {"budget_runs": 80, "grid_n": 9} and full.doe_n == 100
        assert not full.reduced and not full.quick_applied


@pytest.mark.parametrize("quick", [False, True])
def test_baseline_bo_settings_are_its_sections(quick: bool) -> None:
    """``[optimiser]`` and ``[scenario_aware]`` pass on as BOSettings by their keys: the same
    settings as the old hand map of ``sa_``-prefixed fields."""
    from studies.baseline import _bo_settings, load_settings
    from surrogates.optimise import BOSettings
    from surrogates.scenario_aware import SCENARIO_AWARE_BO

    s = load_settings(quick=quick)
    shared = {"batch_size": s.batch_size, "tolerance": s.tolerance, "rng_seed": s.rng_seed}
    assert _bo_settings(s) == BOSettings().replace(
        bounds_s=tuple(s.bounds_s), budget_runs=s.budget_runs, runs_per_point=s.runs_per_point,
        seed=s.seed, confirm_n=s.confirm_n, **shared,
    )  # fmt: skip
    assert _bo_settings(s, scenario_aware=True) == SCENARIO_AWARE_BO.replace(
        bounds_s=tuple(s.bounds_s), budget_runs=s.sa_budget_runs,
        runs_per_point=s.sa_runs_per_point, seed=s.sa_seed, n_initial=s.sa_n_initial, **shared,
    )  # fmt: skip


# --- the policy config: the same [quick] meaning --------------------------------------------


def test_policy_quick_is_the_files_quick_table(tmp_path: Path) -> None:
    from policy.config import PolicyConfig, PolicyConfigError

    full = PolicyConfig.from_toml()
    assert full == PolicyConfig()  # [quick] not applied without quick
    quick = PolicyConfig.from_toml(quick=True)
    # what `tethernet train --quick` trained with before: these overrides over the defaults
    before = {
        "env": {"preset": "small"},
        "train": {
            "total_steps": 8_192,
            "checkpoint_interval": 2_048,
            "stage_boundaries": [1_024, 2_048, 4_096],
        },
    }
    assert quick == PolicyConfig.from_dict(before, base=full)
    path = tmp_path / "p.toml"
    path.write_text("[train]\nn_envs = 4\n")
    with pytest.raises(PolicyConfigError, match=r"p\.toml: has no \[quick\] section"):
        PolicyConfig.from_toml(path, quick=True)
    path.write_text("[train]\nn_envs = 4\n[quick.train]\ntotal_steps = 0\nseed = 3\n")
    assert PolicyConfig.from_toml(path).train.seed == 0
    reduced = PolicyConfig.from_toml(path, quick=True)
    assert (reduced.train.seed, reduced.train.n_envs, reduced.train.total_steps) == (3, 4, 0)
    path.write_text("[quick.train]\ntotal_step = 5\n")
    with pytest.raises(PolicyConfigError, match=r"\(with \[quick\]\) unknown key 'total_step'"):
        PolicyConfig.from_toml(path)
    path.write_text("quick = 3\n")
    with pytest.raises(PolicyConfigError, match=r"\[quick\] must be a table"):
        PolicyConfig.from_toml(path)


@pytest.mark.parametrize("quick", [False, True])
def test_design_bo_settings_are_its_optimiser_section(quick: bool) -> None:
    """``[optimiser]`` passes on as DesignBOSettings by its keys, but for the study's own three:
    the same settings as the old hand list of fields."""
    from studies.design import load_settings
    from surrogates.design_settings import DesignBOSettings

    s = load_settings(quick=quick)
    old = "budget_runs runs_per_point batch_size seed confirm_n rng_seed acquisition"
    old += " num_fantasies num_restarts raw_samples high_reserve"
    for method in ("multi_fidelity", "single_fidelity"):
        assert s.bo_settings(method) == DesignBOSettings(
            problem=s.form,  # type: ignore[arg-type]
            target=s.target,
            method=method,  # type: ignore[arg-type]
            **{name: getattr(s, name) for name in old.split()},
        )
