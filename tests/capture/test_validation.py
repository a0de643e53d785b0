"""The shared validators (capture.validation) and settings loading (capture.settings)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from capture.config import CaptureConfig, ConfigError
from capture.settings import check_keys, load_toml
from capture.validation import MAX_RUNS, InputError, check_choice, check_float, check_int
from policy.config import PolicyConfig, PolicyConfigError
from reliability.store import StudyMismatchError


def test_check_int_accepts_python_and_numpy_integers() -> None:
    assert check_int("n", 5, minimum=1) == 5
    value = check_int("n", np.int64(7), minimum=1, maximum=10)
    assert value == 7 and type(value) is int
    assert check_int("n", MAX_RUNS, minimum=1, maximum=MAX_RUNS) == MAX_RUNS


@pytest.mark.parametrize(
    ("value", "kwargs", "message"),
    [
        (-1, {"minimum": 1}, "[grid] n = -1: expected an integer >= 1"),
        (0, {"minimum": 1, "maximum": 100_000}, "[grid] n = 0: expected an integer in [1, 100000]"),
        (11, {"maximum": 10}, "[grid] n = 11: expected an integer <= 10"),
        (2.5, {"minimum": 1}, "[grid] n = 2.5: expected an integer >= 1"),
        (3.0, {}, "[grid] n = 3.0: expected an integer"),
        (True, {"minimum": 0}, "[grid] n = True: expected an integer >= 0"),
        ("4", {"minimum": 0}, "[grid] n = '4': expected an integer >= 0"),
        (MAX_RUNS + 1, {"minimum": 1, "maximum": MAX_RUNS}, "in [1, 1000000]"),
    ],
)
def test_check_int_refuses_with_one_line(value: object, kwargs: dict, message: str) -> None:
    with pytest.raises(InputError) as info:
        check_int("[grid] n", value, **kwargs)
    assert message in str(info.value) and "\n" not in str(info.value)


def test_check_float() -> None:
    assert check_float("t_s", 3, minimum=0.0) == 3.0
    assert check_float("t_s", 0.0, minimum=0.0) == 0.0
    assert check_float("t_s", np.float32(0.5), maximum=1.0) == 0.5
    with pytest.raises(InputError, match=r"^t_s = 0\.0: expected a finite number > 0$"):
        check_float("t_s", 0.0, minimum=0.0, exclusive_minimum=True)
    with pytest.raises(InputError, match=r"t_s = 61\.0: expected a finite number in \(0, 60\]"):
        check_float("t_s", 61.0, minimum=0.0, maximum=60.0, exclusive_minimum=True)
    for bad in (math.nan, math.inf, -math.inf, True, "1.0", None):
        with pytest.raises(InputError, match=r"^t_s = "):
            check_float("t_s", bad)


def test_check_choice() -> None:
    assert check_choice("backend", "dask", ("serial", "dask")) == "dask"
    with pytest.raises(InputError, match=r"^backend = 'x': expected one of 'serial', 'dask'$"):
        check_choice("backend", "x", ("serial", "dask"))
    with pytest.raises(InputError, match="backend = 3"):
        check_choice("backend", 3, ("serial", "dask"))


def test_user_error_classes_are_input_errors() -> None:
    for cls in (ConfigError, PolicyConfigError, StudyMismatchError):
        assert issubclass(cls, InputError) and issubclass(cls, ValueError)


def test_load_toml(tmp_path: Path) -> None:
    good = tmp_path / "good.toml"
    good.write_text("[grid]\nn = 3\n", encoding="utf-8")
    assert load_toml(good) == {"grid": {"n": 3}}
    with pytest.raises(InputError, match=r"cannot read config file .*missing\.toml"):
        load_toml(tmp_path / "missing.toml")
    latin = tmp_path / "latin.toml"
    latin.write_bytes(b"name = '\xe9'\n")
    with pytest.raises(InputError, match=r"latin\.toml is not UTF-8 text"):
        load_toml(latin)
    broken = tmp_path / "broken.toml"
    broken.write_text("[grid]\nn = = 3\n", encoding="utf-8")
    with pytest.raises(InputError, match=r"malformed TOML in .*broken\.toml.*line 2"):
        load_toml(broken)


def test_check_keys() -> None:
    check_keys({"n": 1}, ("n", "step_s"), where="a.toml [grid]")
    with pytest.raises(
        InputError, match=r"^unknown key 'm' in a\.toml \[grid\]; allowed keys: n, step_s$"
    ):
        check_keys({"n": 1, "m": 2}, ("step_s", "n"), where="a.toml [grid]")


def test_config_files_are_checked_whole_and_name_the_file(tmp_path: Path) -> None:
    path = tmp_path / "cfg.toml"
    # a good first section does not hide a bad later one
    path.write_text("[net]\nnodes_per_side = 9\n[target]\nmass_kg = -1.0\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"cfg\.toml: target\.mass_kg = -1\.0 is outside"):
        CaptureConfig.from_toml(path)
    path.write_text("[ppo]\ngamma = 0.9\n[train]\nn_envs = 0\n", encoding="utf-8")
    with pytest.raises(PolicyConfigError, match=r"cfg\.toml: train\.n_envs = 0 is outside"):
        PolicyConfig.from_toml(path)
    path.write_bytes(b"[train]\nvec_env = '\xff'\n")
    with pytest.raises(PolicyConfigError, match="not UTF-8"):
        PolicyConfig.from_toml(path)
