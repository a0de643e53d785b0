"""``tethernet design`` end to end on the synthetic two-fidelity simulators (cheap)."""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from studies import cli
from studies.design import load_settings, run_design_study
from surrogates.synthetic_design import DesignBumpSimulator
from tests.helpers import cli_error

TOML = """
[model]
high = "full"
low = "small"
[design]
speed_scale = [0.6, 1.4]
launch_angle_deg = 34.06
close_force_n = 50.0
close_time_s = [8.0, 25.0]
[problem]
form = "max_reliability"
[optimiser]
budget_runs = 90
runs_per_point = 10
confirm_n = 30
num_restarts = 2
raw_samples = 16
[runner]
backend = "serial"
workers = 1
[quick]
budget_runs = 60
confirm_n = 10
"""


@dataclass
class Counting:
    """A simulator wrapper that counts its runs (same store identity as the wrapped one)."""

    inner: DesignBumpSimulator
    calls: list[int] = field(default_factory=list)

    @property
    def simulator_id(self) -> str:
        return self.inner.simulator_id

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        self.calls.append(1)
        return self.inner(*args, **kwargs)


def _no_constant(name: str) -> None:
    raise AssertionError(f"summary.json is not strict JSON: {name}")


def _run(tmp_path: Path, quick: bool = False) -> tuple[dict[str, Any], Counting, Counting]:
    cfg = tmp_path / "design.toml"
    cfg.write_text(TOML)
    settings = load_settings(cfg, quick=quick)
    high = Counting(DesignBumpSimulator())
    low = Counting(DesignBumpSimulator().low_fidelity())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        summary = run_design_study(
            settings, tmp_path / "out", simulators={"full": high, "small": low}, verbose=False
        )
    return summary, high, low


@pytest.mark.slow  # a whole design study
def test_design_study_end_to_end_and_resume(tmp_path: Path) -> None:
    summary, high, low = _run(tmp_path)
    out = tmp_path / "out"
    for name in ("summary.json", "history.json", "convergence.png", "slice.png", "runs.sqlite"):
        assert (out / name).is_file(), name
    on_disk = json.loads((out / "summary.json").read_text(), parse_constant=_no_constant)
    assert on_disk["reduced"] is False
    mf, sf = on_disk["multi_fidelity"], on_disk["single_fidelity"]
    assert mf["runs"]["small"] > 0 and "small" not in sf["runs"]
    assert mf["spent_equivalent_runs"] <= 90 + 1e-9 and sf["spent_equivalent_runs"] <= 90 + 1e-9
    # Measured cost from the runs' CPU time: the synthetic runs declare 4 s and 1 s.
    assert mf["cost_per_run_s"] == {"full": 4.0, "small": 1.0}
    assert mf["runs_per_hour"] == {"full": 900.0, "small": 3600.0}
    assert mf["cost_basis"] == {"full": "cpu time", "small": "cpu time"}
    assert mf["confirmation"]["n"] == 30 and on_disk["seed_design"]["n"] == 30
    assert mf["confirmation"]["ci_exact"][0] <= mf["confirmation"]["p_success"]
    assert on_disk["seed_design"]["cost_j"] == pytest.approx(1493.744)
    # The chosen design against the seed's, paired on the same 30 confirmation runs.
    vs = mf["vs_seed_design"]
    assert vs["n"] == 30 and vs["p_a"] == mf["confirmation"]["p_success"]
    assert vs["p_b"] == on_disk["seed_design"]["p_success"]
    assert vs["n_a_only"] - vs["n_b_only"] == round(30 * vs["diff_success"])
    # Resume: a second run finds every run in the store and simulates nothing.
    n_high, n_low = len(high.calls), len(low.calls)
    assert n_high > 0 and n_low > 0
    again, high2, low2 = _run(tmp_path)
    assert high2.calls == [] and low2.calls == []
    assert again["multi_fidelity"]["design"] == summary["multi_fidelity"]["design"]


@pytest.mark.slow  # a whole design study
def test_quick_is_labelled_reduced(tmp_path: Path) -> None:
    summary, _, _ = _run(tmp_path, quick=True)
    assert summary["reduced"] is True and summary["note"].startswith("REDUCED")
    assert summary["multi_fidelity"]["confirmation"]["n"] == 10


def test_cli_registers_design_and_rejects_bad_config(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[design]\nspeed_scale = [1.4, 0.6]\n")
    assert cli.main(["design", "--config", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "design.speed_scale = [1.4, 0.6] must satisfy" in err
    assert "Traceback" not in err
    bad.write_text("[problem]\nform = 'cheapest'\n")
    assert cli.main(["design", "--config", str(bad)]) == 2
    assert "[problem] form = 'cheapest'" in capsys.readouterr().err


def test_default_config_loads() -> None:
    s = load_settings()
    assert s.form == "rbdo" and s.target == 0.9 and s.confirm_n == 100 and not s.reduced
    # new studies keep a full-net reserve; the committed study ran without one and says so,
    # and a study without one records none (its summary.json regenerates unchanged)
    assert s.high_reserve == 0.2 and s.bo_settings("multi_fidelity").high_reserve == 0.2
    assert s.to_dict()["high_reserve"] == 0.2
    committed = load_settings(Path(__file__).parents[2] / "docs/results/design/design.toml")
    assert committed.high_reserve == 0.0 and "high_reserve" not in committed.to_dict()
    q = load_settings(quick=True)
    assert q.reduced and q.budget_runs < s.budget_runs
    # --quick cannot afford the full net: the 9x9 net is its target, the 7x7 its cheap model,
    # and it searches two variables (the other two at the seed's values)
    assert (s.high, s.low, q.high, q.low) == ("full", "small", "small", "tiny")
    assert q.design["launch_angle_deg"] == pytest.approx(34.056, abs=1e-3)
    assert q.design["close_force_n"] == 50.0
    assert isinstance(q.design["speed_scale"], list) and isinstance(q.design["close_time_s"], list)


def test_given_costs_are_read_and_passed_to_the_fidelities(tmp_path: Path) -> None:
    from studies.design import _fidelities

    assert load_settings().cost_per_run_s is None  # default: measured from CPU time
    path = tmp_path / "d.toml"
    path.write_text("[optimiser]\ncost_per_run_s = { full = 36.0, small = 15.0 }\n")
    s = load_settings(path)
    assert s.cost_per_run_s == {"full": 36.0, "small": 15.0}
    high, low = _fidelities(s, None, s.cost_per_run_s)
    assert (high.cost_per_run_s, low.cost_per_run_s) == (36.0, 15.0)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "[optimiser]\nbudget_runs = 2000000\n",
            "[optimiser] budget_runs = 2000000: expected a finite number in (0, 1000000]",
        ),
        ("[optimiser]\nbudgets = 5\n", "unknown key 'budgets' in {path} [optimiser]"),
        ("[problem]\ntarget = 1.5\n", "[problem] target = 1.5: expected a finite number"),
        ("[runner]\nworkers = 0\n", "[runner] workers = 0: expected an integer in [1, 1024]"),
        ("[model]\nlow = 'full'\n", "[model] low = 'full': expected a model other than high"),
        (
            "[optimiser]\nruns_per_point = 50\nbudget_runs = 100\n",
            "[optimiser] budget_runs = 100 is smaller than the initial design's 6 x 50",
        ),
        ("[quick.optimiser]\nconfirm_n = -1\n", "(with [quick]) [optimiser] confirm_n = -1"),
        ("[optimiser]\nseed = 1\n", "{path} has no [quick] section"),
        (
            "[optimiser]\ncost_per_run_s = { full = 36.0, tiny = 9.0 }\n",
            "[optimiser] cost_per_run_s: unknown model 'tiny'; expected the study's models "
            "'full' (high) and 'small' (low)",
        ),
        (
            "[optimiser]\ncost_per_run_s = { full = -1.0 }\n",
            "[optimiser] cost_per_run_s.full = -1.0: expected a finite number in (0, 1000000]",
        ),
        ("[optimiser]\ncost_per_run_s = 36.0\n", "cost_per_run_s = 36.0: expected a table"),
        (
            "[optimiser]\nhigh_reserve = 1.0\n",
            "[optimiser] high_reserve = 1.0: expected a finite number in [0, 1)",
        ),
        (
            "[optimiser]\nbudget_runs = 130\nhigh_reserve = 0.8\n",
            "[optimiser] high_reserve = 0.8 keeps 120 full-net runs, which with the initial "
            "design's 2 x 20 exceed [optimiser] budget_runs = 130",
        ),
    ],
)
def test_bad_settings_are_refused_at_load_time(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, message: str
) -> None:
    """Whole-file validation before any run: one line naming file, section, key, value, range."""
    (tmp_path / "d.toml").write_text(text)
    quick = ["--quick"] if "quick" in text + message else []
    argv = ["design", "--config", str(tmp_path / "d.toml"), *quick, "--out", str(tmp_path / "o")]
    err = cli_error(capsys, argv)  # one line, exit status 2
    assert message.format(path=tmp_path / "d.toml") in err and str(tmp_path / "d.toml") in err
    assert not (tmp_path / "o").exists()


def test_cli_runner_options_and_output_folder_safety(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = tmp_path / "design.toml"
    cfg.write_text(TOML)
    assert cli.main(["design", "--config", str(cfg), "--workers", "0"]) == 2
    assert "[runner] workers = 0" in capsys.readouterr().err
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    assert cli.main(["design", "--config", str(cfg), "--out", str(foreign)]) == 2
    err = capsys.readouterr().err
    assert "is not empty and holds no .tethernet-output.json" in err  # --force cannot help
    assert "--force" in err and (foreign / "notes.txt").read_text() == "mine"
