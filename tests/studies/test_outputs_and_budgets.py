"""Issue 13 (studies/ parts): settings refused before any work, bounded budgets, output
folders that are not overwritten by surprise, strict JSON."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from studies.cli import main
from studies.outputs import MARKER, claim_output_dir, dumps
from tests.helpers import cli_error


@pytest.mark.parametrize(
    ("section", "match"),
    [
        ("[grid]\nn = -1\n", r"[grid] n = -1: expected an integer"),
        ("[doe]\nn = 0\n", r"[doe] n = 0: expected an integer"),
        ("[optimiser]\nbudget_runs = 10000000000\n", "[optimiser] budget_runs = 10000000000"),
        ("[runner]\nbackend = 'spark'\n", "[runner] backend = 'spark'"),
        ("[runner]\nnodes = 3\n", "unknown key 'nodes'"),
    ],
)
def test_baseline_settings_refused_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], section: str, match: str
) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(section)
    out = tmp_path / "out"
    msg = cli_error(capsys, ["baseline", "--config", str(bad), "--out", str(out)])
    assert match in msg and str(bad) in msg
    assert not out.exists()  # nothing was started


def test_quick_without_a_quick_section_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plain = tmp_path / "plain.toml"
    plain.write_text("[grid]\nn = 5\n")
    for command in ("baseline", "report", "design", "train"):
        argv = [command, "--quick", "--config", str(plain), "--out", str(tmp_path)]
        msg = cli_error(capsys, argv)
        assert "has no [quick] section" in msg


def test_huge_run_counts_are_refused_in_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    msg = cli_error(capsys, ["reliability", "--preset", "small", "--n", "10000000000"])
    assert "--n = 10000000000 must be <= 1,000,000" in msg
    msg = cli_error(capsys, ["evaluate", "nowhere.zip", "--n", "10000000000"])
    assert "--n = 10000000000" in msg


def test_output_folder_claimed_with_a_marker(tmp_path: Path) -> None:
    out = tmp_path / "rep"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    # a folder tethernet did not write is refused, --force or not (--force removes only
    # what a marker's manifest lists, and there is none)
    for force in (False, True):
        with pytest.raises(ValueError, match=f"holds no {MARKER}"):
            claim_output_dir(out, "tethernet baseline", force=force)
    assert (out / "notes.txt").read_text() == "mine" and not (out / MARKER).exists()
    new = tmp_path / "new"
    claim_output_dir(new, "tethernet baseline")
    marker = json.loads((new / MARKER).read_text())
    assert marker["command"] == "tethernet baseline" and marker["files"] == []
    claim_output_dir(new, "tethernet baseline")  # a previous output of the same command
    with pytest.raises(ValueError, match="written by `tethernet baseline`"):
        claim_output_dir(new, "tethernet report")


def test_report_and_baseline_refuse_a_foreign_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "thesis"
    out.mkdir()
    (out / "chapter1.tex").write_text("precious")
    for command in ("baseline", "report"):
        for force in ([], ["--force"]):
            msg = cli_error(capsys, [command, "--quick", "--out", str(out), *force])
            assert f"is not empty and holds no {MARKER}" in msg
    assert (out / "chapter1.tex").read_text() == "precious"
    assert sorted(p.name for p in out.iterdir()) == ["chapter1.tex"]


def test_writes_never_follow_a_symlink_in_the_folder(tmp_path: Path) -> None:
    from studies.outputs import write_text

    victim = tmp_path / "victim.txt"
    victim.write_text("keep")
    out = claim_output_dir(tmp_path / "rep", "tethernet report")
    (out / "summary.json").symlink_to(victim)
    with pytest.raises(ValueError, match="symbolic link"):
        write_text(out / "summary.json", "{}\n")
    assert victim.read_text() == "keep" and (out / "summary.json").is_symlink()
    # a rerun of the command refuses a folder holding links (and removes none of them)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (out / "figures").symlink_to(elsewhere, target_is_directory=True)
    with pytest.raises(ValueError, match="holds a symbolic link"):
        claim_output_dir(out, "tethernet report")
    assert (out / "figures").is_symlink() and (out / "summary.json").is_symlink()
    assert victim.read_text() == "keep" and elsewhere.is_dir()


@pytest.mark.slow  # a 60 s physics run (never closing)
def test_strict_json(tiny_toml: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert json.loads(dumps({"a": math.nan, "b": [math.inf, 1.5]})) == {"a": None, "b": [None, 1.5]}
    # never closing: no run has a finite CQI mean -> null, not a bare NaN
    argv = ["reliability", "--preset", "small", "--config", str(tiny_toml), "--close-time-s", "60"]
    assert main([*argv, "--n", "1", "--backend", "serial", "--json"]) == 0
    text = capsys.readouterr().out
    assert "NaN" not in text
    json.loads(text, parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}"))


def test_every_study_command_takes_the_same_runner_options() -> None:
    from studies.cli import build_parser

    parser = build_parser()
    sub = parser._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    for command in ("reliability", "sensitivity", "baseline", "evaluate", "report", "design"):
        text = sub[command].format_help()
        for opt in ("--backend", "--workers", "--scheduler", "--scheduler-timeout-s"):
            assert opt in text, (command, opt)


def test_runner_section_has_the_same_fields_in_every_study_file(tmp_path: Path) -> None:
    from studies.baseline import load_settings as load_baseline
    from studies.compare import load_settings as load_compare
    from studies.design import load_settings as load_design

    good = "[runner]\nbackend = 'dask'\nworkers = 3\nscheduler = 'tcp://h:8786'\n"
    good += "scheduler_timeout_s = 30.0\n"
    path = tmp_path / "r.toml"
    path.write_text(good)
    for load in (load_baseline, load_compare, load_design):
        s = load(path)
        assert (s.backend, s.workers, s.scheduler, s.scheduler_timeout_s) == (
            "dask",
            3,
            "tcp://h:8786",
            30.0,
        )
        assert s.runner.to_dict()["scheduler"] == "tcp://h:8786"
    path.write_text("[runner]\nbackend = 'batch'\nscheduler = 'tcp://h:8786'\n")
    for load in (load_baseline, load_compare, load_design):
        with pytest.raises(ValueError, match="only used with backend 'dask'"):
            load(path)


def test_only_user_errors_become_one_line(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A bug (any exception that is not an InputError, ValueError included) keeps its
    traceback; an InputError is one line and exit status 2."""
    from dataclasses import replace

    from capture.validation import InputError
    from studies.cli import COMMANDS

    def boom(args: object) -> int:
        raise ValueError("an internal bug")

    monkeypatch.setitem(COMMANDS, "reliability", replace(COMMANDS["reliability"], run=boom))
    with pytest.raises(ValueError, match="an internal bug"):
        main(["reliability"])

    def user(args: object) -> int:
        raise InputError("--n = 0 must be >= 1")

    monkeypatch.setitem(COMMANDS, "reliability", replace(COMMANDS["reliability"], run=user))
    assert "--n = 0" in cli_error(capsys, ["reliability"])
