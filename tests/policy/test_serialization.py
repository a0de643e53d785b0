"""Nothing a user loads runs code (issue 13): crafted stable-baselines3 zips and crafted resume
folders are refused on every load path (Python API and command line), and the code they carry
never runs (a marker file it would create stays absent); a failed resume changes nothing."""

from __future__ import annotations

import base64
import json
import os
import pickle
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from typing import Any

import pytest
import torch
from stable_baselines3 import PPO

from policy.config import PolicyConfig, PolicyConfigError
from policy.rule import load_rule
from policy.select import select_checkpoint
from policy.serialization import UnsafeFileError, load_policy
from policy.train import _model_meta, make_vec_env, train
from tests.helpers import small_policy_config, train_once

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


class _Payload:
    """Unpickling this creates ``marker`` (what a malicious file would do instead)."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self) -> tuple[Any, tuple[str]]:
        return (exec, (f"open({self.marker!r}, 'w').close()",))


def _config(tmp_path: Path) -> PolicyConfig:
    train_kw = {"total_steps": 256, "n_envs": 1, "vec_env": "dummy"}
    return small_policy_config(tmp_path, {"n_steps": 64}, train_kw)


def _legacy_meta(cfg: PolicyConfig) -> dict[str, Any]:
    return dict(_model_meta(cfg, 0), format="tethernet-policy/1")


def _crafted_zip(cfg: PolicyConfig, path: Path, marker: Path) -> Path:
    """A genuine SB3 model file of the capture environment with one extra ``":serialized:"``
    entry in its ``data``, and the v1 metadata beside it (as tethernet train wrote them)."""
    venv = make_vec_env(cfg, n_envs=1)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, device="cpu")
    venv.close()
    path.parent.mkdir(parents=True, exist_ok=True)
    clean = path.with_name("clean_" + path.name)
    model.save(clean)
    with zipfile.ZipFile(clean) as src:
        entries = {name: src.read(name) for name in src.namelist()}
    clean.unlink()
    data = json.loads(entries["data"])
    data["crafted"] = {
        ":type:": "<class 'object'>",
        ":serialized:": base64.b64encode(pickle.dumps(_Payload(marker))).decode(),
    }
    entries["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(path, "w") as dst:
        for name, blob in entries.items():
            dst.writestr(name, blob)
    path.with_suffix(".json").write_text(json.dumps(_legacy_meta(cfg)), encoding="utf-8")
    return path


def _crafted_resume_dir(cfg: PolicyConfig, run: Path, marker: Path) -> Path:
    """A run directory as the old train() left it, whose resume.zip and resume_rng.pkl each
    carry the payload."""
    import tomli_w

    run.mkdir(parents=True)
    (run / "config.toml").write_text(tomli_w.dumps(cfg.to_dict()), encoding="utf-8")
    state = {"global_step": 64, "checkpoints": [], "episodes": 0, "env_counters": [[0, 1]]}
    (run / "state.json").write_text(json.dumps(state), encoding="utf-8")
    _crafted_zip(cfg, run / "resume.zip", marker)
    (run / "resume_rng.pkl").write_bytes(pickle.dumps(_Payload(marker)))
    return run


def _snapshot(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in root.rglob("*") if p.is_file()}


# ---------------------------------------------------------------------------- Python API
@pytest.mark.slow  # builds and saves a PPO model of the capture environment
def test_crafted_zip_is_refused_by_load_rule_and_runs_nothing(tmp_path: Path) -> None:
    cfg = _config(tmp_path)
    marker = tmp_path / "pwned"
    run = tmp_path / "run"
    model = _crafted_zip(cfg, run / "best_model.zip", marker)
    for target in (run, model):
        with pytest.raises(UnsafeFileError, match="never loads one"):
            load_rule(target)
        with pytest.raises(UnsafeFileError):
            load_policy(model)
    assert not marker.exists()


def test_the_crafted_zip_really_runs_code_when_unpickled(tmp_path: Path) -> None:
    """The refusal is what keeps the code from running: stable-baselines3's own loader runs
    it; tethernet has no switch left to load such a file (no trust_pickle)."""
    import inspect

    from policy import load_rule as api_load_rule

    cfg = _config(tmp_path)
    marker = tmp_path / "pwned"
    model = _crafted_zip(cfg, tmp_path / "m.zip", marker)
    PPO.load(model, device="cpu")
    assert marker.exists()
    for f in (load_rule, api_load_rule, train, select_checkpoint, load_policy):
        assert "trust_pickle" not in inspect.signature(f).parameters, f


def test_crafted_checkpoint_is_refused_by_select_checkpoint(tmp_path: Path) -> None:
    cfg = _config(tmp_path)
    marker = tmp_path / "pwned"
    run = tmp_path / "run"
    _crafted_zip(cfg, run / "checkpoints" / "step_000000064.zip", marker)
    with pytest.raises(UnsafeFileError, match="never loads one"):
        select_checkpoint(run, n_eval=1, n_confirm=1)
    assert not marker.exists()
    assert not (run / "evaluation.sqlite").exists()


def test_crafted_resume_folder_is_refused_and_left_as_it_was(tmp_path: Path) -> None:
    cfg = _config(tmp_path)
    marker = tmp_path / "pwned"
    run = _crafted_resume_dir(cfg, tmp_path / "run", marker)
    before = _snapshot(run)
    with pytest.raises(UnsafeFileError, match="never loads one"):
        train(None, run, resume=True, total_steps=512, progress_bar=False)
    assert not marker.exists()
    assert _snapshot(run) == before


def test_a_safetensors_file_holding_a_pickle_is_refused(tmp_path: Path) -> None:
    """The new format's loader never unpickles, whatever the file holds."""
    from policy.serialization import save_policy

    cfg = _config(tmp_path)
    venv = make_vec_env(cfg, n_envs=1)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, device="cpu")
    venv.close()
    path = save_policy(model.policy, tmp_path / "p.safetensors", _model_meta(cfg, 0))
    meta = json.loads(path.with_suffix(".json").read_text())
    marker = tmp_path / "pwned"
    path.write_bytes(pickle.dumps(_Payload(marker)))
    meta["weights"]["sha256"] = __import__("hashlib").sha256(path.read_bytes()).hexdigest()
    path.with_suffix(".json").write_text(json.dumps(meta))  # the digest fits: the parser refuses
    with pytest.raises(PolicyConfigError, match="not a readable safetensors file"):
        load_rule(path)
    assert not marker.exists()


# ---------------------------------------------------------------------------- resume files
@pytest.fixture(scope="module")
def finished_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[PolicyConfig, Path]:
    return train_once(tmp_path_factory, "safe-run", _config)


@pytest.mark.slow  # trains PPO (finished_run)
def test_resume_point_holds_no_pickle(finished_run: tuple[PolicyConfig, Path]) -> None:
    _, run = finished_run
    names = sorted(p.name for p in run.iterdir())
    assert "resume_rng.pkl" not in names and "resume.zip" not in names
    assert not list(run.rglob("*.zip")) and not list(run.rglob("*.pkl"))
    data = json.loads((run / "resume.json").read_text())
    assert data["format"] == "tethernet-resume/1"
    assert len(data["numpy_rng"]["key"]) == 624
    assert data["counters"]["num_timesteps"] == 256


@pytest.mark.slow  # trains PPO (finished_run)
@pytest.mark.parametrize("damage", ["truncate", "delete", "json"])
def test_damaged_resume_point_is_refused_in_one_line_and_changes_nothing(
    finished_run: tuple[PolicyConfig, Path], tmp_path: Path, damage: str
) -> None:
    _, done = finished_run
    run = tmp_path / "run"
    shutil.copytree(done, run)
    weights = next(run.glob("resume_*.safetensors"))
    if damage == "truncate":
        weights.write_bytes(weights.read_bytes()[:100])
    elif damage == "delete":
        weights.unlink()
    else:
        (run / "resume.json").write_text('{"format": "tethernet-resume/1", "weights": ')
    before = _snapshot(run)
    with pytest.raises(PolicyConfigError) as err:
        # a raised budget would rewrite config.toml if anything were written before the check
        train(None, run, resume=True, total_steps=512, progress_bar=False)
    assert "\n" not in str(err.value)
    assert _snapshot(run) == before


@pytest.mark.slow  # trains PPO (finished_run)
def test_resume_restores_rng_state_and_optimiser(finished_run: tuple[PolicyConfig, Path]) -> None:
    """The JSON / safetensors resume point carries everything the pickled one did."""
    import numpy as np

    from policy.serialization import load_resume, read_resume
    from policy.train import _new_model

    cfg, run = finished_run
    point = read_resume(run)
    venv = make_vec_env(cfg)
    try:
        model = load_resume(point, _new_model(cfg, venv))
        torch_state = torch.get_rng_state()
        numpy_key = np.random.get_state(legacy=False)["state"]["key"]  # noqa: NPY002
    finally:
        venv.close()
    assert model.num_timesteps == 256
    assert torch.equal(torch_state, point.tensors["rng.torch"])
    assert numpy_key.tolist() == point.data["numpy_rng"]["key"]
    adam = model.policy.optimizer.state_dict()["state"]
    assert adam and all(float(s["step"]) > 0 for s in adam.values())


def test_legacy_model_converts_bit_for_bit(tmp_path: Path) -> None:
    """docs/convert_legacy_model.py (outside the packages: it unpickles) converts one's own
    old model; the packages then load the new files."""
    import importlib.util

    script = Path(__file__).resolve().parents[2] / "docs" / "convert_legacy_model.py"
    spec = importlib.util.spec_from_file_location("convert_legacy_model", script)
    assert spec is not None and spec.loader is not None
    convert = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(convert)
    cfg = _config(tmp_path)
    venv = make_vec_env(cfg, n_envs=1)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, device="cpu", seed=3)
    venv.close()
    old = tmp_path / "best_model.zip"
    model.save(old)
    old.with_suffix(".json").write_text(json.dumps(_legacy_meta(cfg)))
    with pytest.raises(UnsafeFileError):
        load_rule(tmp_path)
    new = convert.convert(old)
    rebuilt = load_policy(new)
    for key, value in model.policy.state_dict().items():
        assert torch.equal(rebuilt.state_dict()[key], value), key
    meta = json.loads(new.with_suffix(".json").read_text())
    assert meta["format"] == "tethernet-policy/2"
    assert meta["converted_from"]["file"] == "best_model.zip"
    old.unlink()
    assert load_rule(tmp_path).model_path == new


# ---------------------------------------------------------------------------- command line
def _tethernet(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    code = "import sys; from studies.cli import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.run(
        [sys.executable, "-c", code, *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "PYTHONWARNINGS": "ignore"},
    )


@pytest.mark.slow  # a tethernet process per command
def test_cli_refuses_crafted_files_on_every_command(tmp_path: Path) -> None:
    cfg = _config(tmp_path)
    marker = tmp_path / "pwned"
    run = tmp_path / "run"
    _crafted_zip(cfg, run / "best_model.zip", marker)
    resume_run = _crafted_resume_dir(cfg, tmp_path / "resume-run", marker)
    before = _snapshot(resume_run)
    commands = [
        ["evaluate", str(run), "--n", "1", "--distance-m", "30"],
        ["report", "--quick", "--policy", str(run), "--out", str(tmp_path / "rep")],
        ["train", "--resume", str(resume_run), "--no-progress"],
    ]
    for args in commands:
        proc = _tethernet(args, tmp_path)
        assert proc.returncode == 2, (args, proc.stderr[-2000:])
        err = proc.stderr.strip()
        assert err.count("\n") == 0 and "convert_legacy_model.py" in err, (args, err)
        assert not marker.exists(), args
    assert _snapshot(resume_run) == before


# ---------------------------------------------------------------------------- one-line errors
@pytest.mark.slow  # trains PPO (finished_run)
def test_user_file_errors_are_one_line(
    finished_run: tuple[PolicyConfig, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from studies.cli import main

    _, done = finished_run
    taken = tmp_path / "a-file"
    taken.write_text("not a directory")
    assert main(["train", "--quick", "--out", str(taken), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and f"{taken} exists and is not a directory" in err
    assert taken.read_text() == "not a directory"

    source = next((done / "checkpoints").glob("*.safetensors"))
    model = tmp_path / source.name
    shutil.copyfile(source, model)
    meta_path = model.with_suffix(".json")
    shutil.copyfile(source.with_suffix(".json"), meta_path)
    meta = json.loads(meta_path.read_text())
    for bad, expect in (
        (None, "capture_config must be a table"),
        ([1, 2], "capture_config must be a table"),
        ({"net": {"nodes_per_side": "many"}}, "capture_config"),
    ):
        broken = dict(meta)
        if bad is None:
            broken.pop("capture_config")
        else:
            broken["capture_config"] = bad
        meta_path.write_text(json.dumps(broken))
        assert main(["evaluate", str(model), "--n", "1", "--distance-m", "30"]) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and expect in err and meta_path.name in err, err
