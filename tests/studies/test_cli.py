"""The command line: JSON output, trajectories, help, and one-line user errors."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from studies.cli import main
from tests.helpers import cli_error, simulate_argv, write_capture_toml


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "studies.cli", *args], capture_output=True, text=True, timeout=300
    )


@pytest.fixture()
def short_toml(tmp_path):
    return write_capture_toml(tmp_path / "short.toml", capture_window_s=2.0)


def test_simulate_json_and_trajectory(tmp_path, short_toml, capsys) -> None:
    traj = tmp_path / "t.npz"
    extra = ["--distance-m", "30", "--seed", "3", "--json", "--save-trajectory", str(traj)]
    code = main(simulate_argv(short_toml, 1.0, *extra))
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert out["seed"] == 3 and out["close_time_s"] == pytest.approx(1.0)
    assert out["scenario"]["distance_m"] == 30.0
    for key in (
        "cqi",
        "volume_term",
        "area_term",
        "position_term",
        "target_contained",
        "success",
        "cqi_only_success",
        "n_locked",
        "diverged",
        "wall_time_s",
        "cpu_time_s",
        "contained_fraction",
        "window",
    ):
        assert key in out
    assert 0.0 <= out["contained_fraction"] <= 1.0
    samples = out["window"]["samples"]
    assert samples[-1]["time_s"] == pytest.approx(out["end_time_s"])
    assert samples[-1]["contained_fraction"] == out["contained_fraction"]
    data = np.load(traj)
    assert data["node_positions_m"].shape[1:] == (81, 3)
    assert float(data["target_length_m"]) == 10.4


def test_readable_summary(short_toml, capsys) -> None:
    assert main(simulate_argv(short_toml, 0.5, "--no-noise")) == 0
    text = capsys.readouterr().out
    assert "CQI" in text and "target enclosed" in text and "locked pairs" in text


#: ``tethernet simulate`` arguments that are user errors, and a part of their one-line message
USER_ERRORS = [
    (["--distance-m", "40"], "distance_m = 40.0 is outside seed Table 4's range"),
    (["--distance-m", "nan"], "distance_m"),
    (["--close-time-s", "61"], "--close-time-s = 61.0 is outside the allowed range [0, 60] s"),
    (["--close-time-s", "-2"], "outside the allowed range"),
    (["--angular-velocity-rad-s", "0", "1", "0"], "angular_velocity_rad_s[1] = 1.0"),
    (["--config", "/nonexistent.toml"], "cannot read config file"),
    (["--seed", "-1"], "--seed = -1"),
]

#: every option ``tethernet simulate --help`` explains
SIMULATE_OPTIONS = (
    "--distance-m",
    "--orientation-rad",
    "--angular-velocity-rad-s",
    "--close-time-s",
    "--never-close",
    "--seed",
    "--no-noise",
    "--json",
    "--save-trajectory",
    "--config",
    "--preset",
    "--allow-extrapolation",
)


@pytest.mark.parametrize(("args", "match"), USER_ERRORS)
def test_user_errors_are_one_line_in_this_process(args: list[str], match: str, capsys) -> None:
    """The messages, in this process; the slow test below runs each in its own process."""
    assert match in cli_error(capsys, ["simulate", *args])


@pytest.mark.slow  # a tethernet process per case
@pytest.mark.parametrize(("args", "match"), USER_ERRORS)
def test_user_errors_are_one_line_and_exit_2(args: list[str], match: str) -> None:
    proc = _run("simulate", *args)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    assert lines[0].startswith("tethernet: error:") and match in lines[0]


def test_malformed_toml_is_one_line_in_this_process(tmp_path, capsys) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[net\n")
    assert "malformed TOML" in cli_error(capsys, ["simulate", "--config", str(bad)])


@pytest.mark.slow  # a tethernet process
def test_malformed_toml_is_one_line(tmp_path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[net\n")
    proc = _run("simulate", "--config", str(bad))
    assert proc.returncode == 2 and "malformed TOML" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_help_explains_every_option_in_this_process(capsys) -> None:
    for argv, wanted in ((["simulate", "--help"], SIMULATE_OPTIONS), (["--help"], ("simulate",))):
        with pytest.raises(SystemExit) as done:
            main(argv)
        assert done.value.code == 0
        text = capsys.readouterr().out
        assert all(opt in text for opt in wanted), argv


@pytest.mark.slow  # two tethernet processes
def test_help_explains_every_option() -> None:
    proc = _run("simulate", "--help")
    assert proc.returncode == 0
    for opt in SIMULATE_OPTIONS:
        assert opt in proc.stdout
    top = _run("--help")
    assert top.returncode == 0 and "simulate" in top.stdout
