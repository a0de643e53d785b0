"""`tethernet reliability` and `tethernet sensitivity`: output, store resumption, one-line
user errors (exit 2).  Tiny runs: small net, close at 0.3 s, 0.5 s capture window."""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from studies.cli import DEFAULT_CLOSE_TIME_S, build_parser, main
from tests.helpers import cli_error


def _tiny(toml: Path, *extra: str) -> list[str]:
    return ["--preset", "small", "--config", str(toml), "--close-time-s", "0.3", *extra]


def test_reliability_json_and_text(tiny_toml: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["reliability", *_tiny(tiny_toml, "--n", "3", "--doe", "--seed", "4", "--workers", "2")]
    assert main([*argv, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["n"] == 3 and out["rule_id"] == "fixed:0.3" and "records" not in out
    for key in ("p_hat", "ci_exact", "ci_wilson", "p_cqi_only", "cqi", "n_locked_hist"):
        assert key in out
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "Clopper-Pearson" in text and "Wilson" in text and "mean" in text
    assert "small 9x9 preset" in text


def test_reliability_store_resumes(
    tmp_path: Path, tiny_toml: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    store = tmp_path / "r.sqlite"
    base = ["reliability", *_tiny(tiny_toml, "--backend", "serial", "--store", str(store))]
    assert main([*base, "--n", "2", "--json", "--records"]) == 0
    first = json.loads(capsys.readouterr().out)
    assert main([*base, "--n", "4", "--json", "--records"]) == 0
    second = json.loads(capsys.readouterr().out)
    # The two stored runs were reused as they are (wall time included), two more were added.
    assert second["records"][:2] == first["records"]
    con = sqlite3.connect(store)
    assert con.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == 4
    con.close()
    # Another seed under the same study name: refused, store unchanged.
    msg = cli_error(capsys, [*base, "--n", "2", "--seed", "1"])
    assert "study 'default'" in msg and "seed: 0 -> 1" in msg and "nothing was written" in msg
    con = sqlite3.connect(store)
    assert con.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == 4
    con.close()


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (["--n", "0"], "--n = 0 must be >= 1"),
        (["--n", "-5"], "--n = -5 must be >= 1"),
        (["--backend", "spark"], "--backend = 'spark' is not a known runner; allowed backends: "),
        (["--workers", "0"], "--workers = 0 must be >= 1"),
        (["--backend", "loky", "--scheduler", "tcp://h:1"], "only used with backend 'dask'"),
        (["--max-n", "50"], "--max-n = 50 only applies with --target-halfwidth"),
        (["--target-halfwidth", "0.6"], "--target-halfwidth = 0.6 is outside the allowed range"),
        (["--close-time-s", "70"], "--close-time-s = 70.0 is outside the allowed range [0, 60] s"),
        (
            ["--doe", "--distance-m", "30"],
            "--doe draws the scenarios; do not also give --distance-m",
        ),
        (["--distance-m", "40"], "distance_m = 40.0 is outside seed Table 4's range"),
        (["--store", "/nonexistent/dir/r.sqlite"], "its folder /nonexistent/dir does not exist"),
    ],
)
def test_reliability_user_errors(
    tiny_toml: Path, capsys: pytest.CaptureFixture[str], extra: list[str], match: str
) -> None:
    argv = ["reliability", "--preset", "small", "--config", str(tiny_toml), "--n", "2", *extra]
    assert match in cli_error(capsys, argv)


@pytest.mark.slow  # a tethernet process that imports Dask
def test_unreachable_scheduler_is_one_line_in_a_subprocess(tiny_toml: Path) -> None:
    pytest.importorskip("distributed")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "studies.cli",
            "reliability",
            *_tiny(tiny_toml, "--n", "2", "--backend", "dask"),
            "--scheduler",
            "tcp://127.0.0.1:1",
            "--scheduler-timeout-s",
            "1",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    assert "cannot reach the Dask scheduler at 'tcp://127.0.0.1:1' within 1 s" in lines[0]


def test_sensitivity_morris_json(tiny_toml: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("SALib")
    argv = [
        "sensitivity",
        *_tiny(tiny_toml),
        "--method",
        "morris",
        "--n-base",
        "2",
        "--factors",
        "distance_m,noise.launch_velocity",
        "--backend",
        "serial",
        "--json",
    ]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["n_runs"] == 6 and [f["name"] for f in out["factors"]] == [
        "distance_m",
        "noise.launch_velocity",
    ]
    assert len(out["indices"]["cqi"]["mu_star"]) == 2


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (["--n-base", "48"], "n_base = 48 must be a power of two"),
        (["--n-base", "64", "--max-runs", "100"], "needs 64 x (D+2 = 12) = 768 runs"),
        (["--factors", "distance_m,mass"], "--factors: unknown factor(s) ['mass']"),
        (["--factors", "distance_m", "--distance-m", "30"], "vary over seed Table 4"),
        (["--no-noise"], "--no-noise makes the noise factors"),
    ],
)
def test_sensitivity_user_errors(
    tiny_toml: Path, capsys: pytest.CaptureFixture[str], extra: list[str], match: str
) -> None:
    pytest.importorskip("SALib")
    assert match in cli_error(capsys, ["sensitivity", *_tiny(tiny_toml), *extra])


def test_help_lists_the_study_options(capsys: pytest.CaptureFixture[str]) -> None:
    parser = build_parser()
    sub = parser._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    rel = sub["reliability"].format_help()
    for opt in (
        "--close-time-s",
        "--distance-m",
        "--n",
        "--doe",
        "--seed",
        "--workers",
        "--backend",
        "--scheduler",
        "--store",
        "--target-halfwidth",
        "--max-n",
        "--preset",
        "--config",
        "--json",
    ):
        assert opt in rel
    assert f"(default: {DEFAULT_CLOSE_TIME_S})" in rel
    sens = sub["sensitivity"].format_help()
    for opt in ("--method", "--n-base", "--max-runs", "--factors", "--backend", "--second-order"):
        assert opt in sens


def test_ctrl_c_keeps_the_stored_runs_and_names_the_command_that_continues(
    tmp_path: Path,
    tiny_toml: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import reliability.runners as runners

    store = tmp_path / "r.sqlite"
    argv = ["reliability", *_tiny(tiny_toml, "--backend", "serial", "--store", str(store))]
    argv += ["--n", "4", "--json"]
    real = runners.run_task
    calls: list[int] = []

    def interrupted_at_the_third(task: object, simulator: object) -> object:
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(task, simulator)  # type: ignore[arg-type]

    monkeypatch.setattr(runners, "run_task", interrupted_at_the_third)
    assert main(argv) == 130
    err = capsys.readouterr().err.strip()
    rerun = "tethernet " + " ".join(argv)
    kept = "the runs that finished are stored"
    assert err == f"tethernet: interrupted; {kept}: continue with {rerun}"
    con = sqlite3.connect(store)
    assert con.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == 2
    con.close()
    # The same command continues: only the two missing runs are simulated.
    calls.clear()
    assert main(argv) == 0
    assert len(calls) == 2 and json.loads(capsys.readouterr().out)["n"] == 4
    # Without a store nothing is kept, and the line does not pretend otherwise.
    calls.clear()
    no_store = ["reliability", *_tiny(tiny_toml, "--backend", "serial"), "--n", "4"]
    assert main(no_store) == 130
    assert capsys.readouterr().err.strip() == "tethernet: interrupted"


def test_which_commands_say_that_a_rerun_continues(tmp_path: Path) -> None:
    """``keeps_runs``: the commands that store every run (always, or with these options)."""
    model = tmp_path / "model.safetensors"
    model.touch()
    cases = [
        (["simulate"], None),
        (["reliability"], False),
        (["reliability", "--store", str(tmp_path / "r.sqlite")], True),
        (["evaluate", str(model)], False),
        (["evaluate", str(tmp_path)], True),  # RUN_DIR/evaluation.sqlite
        (["evaluate", str(model), "--store", str(tmp_path / "e.sqlite")], True),
        (["baseline"], True),
        (["design"], True),
        (["report"], True),
    ]
    parser = build_parser()
    for argv, keeps in cases:
        args = parser.parse_args(argv)
        got = None if args.keeps_runs is None else args.keeps_runs(args)
        assert got is keeps, argv
