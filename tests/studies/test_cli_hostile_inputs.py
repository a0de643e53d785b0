"""Issue 35 (hardening v3): each numbered case of its *Why*, as the hostile or careless user of
fbf2274 found it.  Every test here fails on fbf2274 (checked in a worktree of that commit) and
passes now.

1. ``--force`` removes only the files a marker's manifest lists, never a link, never a link's
   target, and nothing before the inputs validate;
2. ``train --out`` refuses a folder tethernet did not write;
3. ``evaluate --select`` never writes through a link in a run folder;
4. SIGINT / SIGTERM to the trainer's own process exits 130 within seconds;
5. a policy file must carry its SHA-256, and its tensors the dtypes and shapes the
   architecture expects;
6. one-line errors for a tampered policy JSON, every bad store and bad values;
7. values checked before any run (``--compare-fixed``, noise margins, Morris with
   ``--second-order``, a resume point's counters);
8. ``--workers`` capped at 1024 on every command;
9. FIFOs and devices refused as config / store, ``--save-trajectory`` names the file it wrote,
   docs/cluster.md cites what exists.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import sqlite3
import stat
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from studies.cli import main
from tests.helpers import cli_error, small_policy_config, write_capture_toml

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

ROOT = Path(__file__).resolve().parents[2]

#: capture.outputs.MARKER (spelled out: the module is new, and these tests also run on fbf2274)
MARKER = ".tethernet-output.json"


def _tree(root: Path) -> dict[str, Any]:
    """Everything below ``root`` as it is on disk: links as their targets (never followed),
    files as their bytes, folders as such."""
    out: dict[str, Any] = {}
    for dirpath, dirnames, filenames in os.walk(root, followlinks=False):
        for name in [*dirnames, *filenames]:
            p = Path(dirpath) / name
            rel = str(p.relative_to(root))
            st = p.lstat()
            if stat.S_ISLNK(st.st_mode):
                out[rel] = ("link", os.readlink(p))
            elif stat.S_ISDIR(st.st_mode):
                out[rel] = ("dir",)
            else:
                out[rel] = ("file", p.read_bytes())
    return out


def _child_env() -> dict[str, str]:
    """The environment of a child Python: this checkout first on its path, no warnings."""
    path = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    return {**os.environ, "PYTHONPATH": path, "PYTHONWARNINGS": "ignore"}


def _tethernet(
    args: list[str], cwd: Path, timeout: float = 120.0
) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "studies.cli", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=_child_env(),
    )


def _start_tethernet(args: list[str]) -> subprocess.Popen[str]:
    """``tethernet ARGS`` started in its own session (a signal can go to it alone), its
    stdout and stderr piped."""
    return subprocess.Popen(
        [sys.executable, "-m", "studies.cli", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        env=_child_env(),
    )


def _one_line_exit_2(proc: subprocess.CompletedProcess[str]) -> str:
    err = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    assert len(err) == 1 and err[0].startswith("tethernet: error: "), err
    return err[0]


# ------------------------------------------------------------------ 1. --force and links
def test_1_force_never_removes_links_or_anything_when_the_command_fails(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    proj = tmp_path / "userproj"
    (proj / ".venv" / "bin").mkdir(parents=True)
    (proj / "sub" / "deep").mkdir(parents=True)
    (proj / ".venv" / "bin" / "python3.11").write_text("interpreter")
    (proj / ".venv" / "bin" / "python").symlink_to("python3.11")
    (proj / "data.csv").write_text("1,2,3\n")
    (proj / "datalink").symlink_to(tmp_path / "elsewhere")  # dangling
    (proj / "sub" / "deep" / "link.txt").symlink_to("../../data.csv")
    before = _tree(proj)
    argv = ["baseline", "--quick", "--out", str(proj), "--force", "--backend", "dask"]
    argv += ["--scheduler", "tcp://127.0.0.1:1", "--scheduler-timeout-s", "1"]
    assert main(argv) == 2
    assert _tree(proj) == before  # (fbf2274: the three links were gone)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"holds no {MARKER}" in err[0], err


def test_1_force_removes_exactly_the_listed_regular_files(tmp_path: Path) -> None:
    from capture.outputs import claim_output_dir, record_outputs, write_text

    out = tmp_path / "rep"
    claim_output_dir(out, "tethernet report")
    write_text(out / "summary.json", "{}")
    (out / "figures").mkdir()
    write_text(out / "figures" / "a.png", "png")
    record_outputs()
    listed = json.loads((out / MARKER).read_text())["files"]
    assert listed == ["figures/a.png", "summary.json"]
    # a file the user put there later, and a manifest forged to list more than it should
    (out / "notes.txt").write_text("mine")
    outside = tmp_path / "outside.txt"
    outside.write_text("keep")
    forged = json.loads((out / MARKER).read_text())
    forged["files"] += ["../outside.txt", str(outside), "figures", "notes-missing.txt"]
    (out / MARKER).write_text(json.dumps(forged))
    claim_output_dir(out, "tethernet baseline", force=True)
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "notes.txt"]
    assert outside.read_text() == "keep" and (out / "notes.txt").read_text() == "mine"
    assert json.loads((out / MARKER).read_text())["command"] == "tethernet baseline"


@pytest.mark.parametrize("command", ["baseline", "report", "design"])
def test_1_force_checks_inputs_before_removing_anything(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], command: str
) -> None:
    from capture.outputs import claim_output_dir, record_outputs, write_text

    out = tmp_path / "rep"
    claim_output_dir(out, "tethernet train")
    write_text(out / "summary.json", "{}")
    record_outputs()
    argv = [command, "--quick", "--out", str(out), "--force", "--backend", "dask"]
    argv += ["--scheduler", "tcp://127.0.0.1:1", "--scheduler-timeout-s", "1"]
    assert main(argv) == 2
    capsys.readouterr()
    assert (out / "summary.json").read_text() == "{}"  # the runner failed: nothing removed


# ------------------------------------------------------------------ 2. train --out
def test_2_train_out_refuses_a_folder_tethernet_did_not_write(tmp_path: Path) -> None:
    proj = tmp_path / "project"
    proj.mkdir()
    (proj / "config.toml").write_text("# my project's config\n")
    (proj / "progress.csv").write_text("week,done\n1,3\n")
    before = _tree(proj)
    argv = ["train", "--quick", "--out", str(proj), "--total-steps", "1", "--envs", "1"]
    proc = _tethernet([*argv, "--no-progress"], tmp_path, timeout=300)
    assert _tree(proj) == before  # (fbf2274: config.toml replaced, progress.csv appended to)
    assert f"holds no {MARKER}" in _one_line_exit_2(proc)


# ------------------------------------------------------------------ 3. evaluate, links
def _run_folder(tmp_path: Path) -> Path:
    """A run folder with one checkpoint (an untrained [4, 4] policy that closes at once)."""
    import torch

    from policy.serialization import save_policy
    from policy.train import _model_meta
    from tests.helpers import zeroed_policy

    cfg = small_policy_config(tmp_path, {"n_steps": 64}, {"n_envs": 1, "vec_env": "dummy"})
    model = zeroed_policy(cfg)
    with torch.no_grad():
        model.policy.action_net.bias[1] = 20.0  # close at the first decision
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    save_policy(model.policy, run / "checkpoints" / "step_000000064", _model_meta(cfg, 64))
    return run


@pytest.mark.slow  # builds a PPO policy; on fbf2274 it simulated the selection's runs
def test_3_evaluate_select_never_writes_through_links(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = _run_folder(tmp_path)
    victims = tmp_path / "victims"
    victims.mkdir()
    (victims / "v2.txt").write_text("precious")
    (run / "selection.json").symlink_to("../victims/v2.txt")
    (run / "evaluation.sqlite").symlink_to("../victims/made.sqlite")  # dangling
    argv = ["evaluate", str(run), "--select", "--n", "2", "--n-eval", "2"]
    code = main([*argv, "--backend", "serial"])
    assert (victims / "v2.txt").read_text() == "precious"  # (fbf2274: overwritten)
    assert sorted(p.name for p in victims.iterdir()) == ["v2.txt"]  # (fbf2274: made.sqlite)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "symbolic link" in err[0], err
    # without --select the default store alone is checked (and refused) before any run
    (run / "selection.json").unlink()
    msg = cli_error(capsys, ["evaluate", str(run), "--n", "1", "--backend", "serial"])
    assert "evaluation.sqlite" in msg and "symbolic link" in msg
    assert sorted(p.name for p in victims.iterdir()) == ["v2.txt"]


# ------------------------------------------------------------------ 4. signals
@pytest.mark.slow  # a training process with two worker processes, signalled, then resumed
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_4_a_signal_to_the_trainer_alone_exits_130_within_seconds(
    tmp_path: Path, signum: int
) -> None:
    import tomli_w

    train = {
        "total_steps": 100_000,
        "n_envs": 2,
        "vec_env": "subproc",
        "checkpoint_interval": 100_000,
        "stage_boundaries": [128, 300, 400],
    }
    cfg = small_policy_config(tmp_path, {"n_steps": 64, "initial_close_probability": 0.03}, train)
    (tmp_path / "c.toml").write_text(tomli_w.dumps(cfg.to_dict()))
    run = tmp_path / "run"
    argv = ["train", "--config", str(tmp_path / "c.toml"), "--out", str(run), "--no-progress"]
    proc = _start_tethernet(argv)
    try:
        resume = run / "resume.json"
        deadline = time.monotonic() + 300.0
        while time.monotonic() < deadline and proc.poll() is None:
            if resume.exists() and json.loads(resume.read_text())["counters"]["num_timesteps"]:
                break
            time.sleep(0.2)
        assert resume.exists(), "no resume point written"
        time.sleep(1.0)  # inside the next rollout: a step is in flight in the workers
        t0 = time.monotonic()
        os.kill(proc.pid, signum)  # the main process only, not its group
        try:
            _, err = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            pytest.fail("the trainer did not stop within 60 s of the signal")
        assert time.monotonic() - t0 < 30.0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, err[-2000:]
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert f"tethernet train --resume {run}" in err
    step = json.loads(resume.read_text())["counters"]["num_timesteps"]
    if signum == signal.SIGTERM:  # the kept resume point continues
        more = ["--total-steps", str(step + 128), "--no-progress"]
        assert main(["train", "--resume", str(run), *more]) == 0
        assert json.loads(resume.read_text())["counters"]["num_timesteps"] == step + 128


_MID_STEP = """
import sys
from stable_baselines3.common.callbacks import BaseCallback
from policy.config import PolicyConfig
from policy.train import train


class InterruptMidStep(BaseCallback):
    # At the second rollout's start: the next wait on the second worker's answer raises
    # KeyboardInterrupt after the first worker's answer was read, which is where a SIGINT to
    # the trainer alone lands while the workers step (the hang of issue 35, made certain).
    def _on_rollout_start(self):
        if self.num_timesteps:
            remote = self.training_env.remotes[1]
            real = remote.recv

            def recv():
                remote.recv = real
                raise KeyboardInterrupt

            remote.recv = recv

    def _on_step(self):
        return True


try:
    train(PolicyConfig.from_toml(sys.argv[1]), sys.argv[2], progress_bar=False,
          callbacks=[InterruptMidStep()])
except KeyboardInterrupt:
    sys.exit(130)
"""


@pytest.mark.slow  # a training process with two worker processes
def test_4_an_interrupt_between_two_workers_answers_does_not_hang(tmp_path: Path) -> None:
    import tomli_w

    train = {"total_steps": 100_000, "n_envs": 2, "vec_env": "subproc"}
    cfg = small_policy_config(tmp_path, {"n_steps": 64}, train)
    (tmp_path / "c.toml").write_text(tomli_w.dumps(cfg.to_dict()))
    argv = [sys.executable, "-c", _MID_STEP, str(tmp_path / "c.toml"), str(tmp_path / "run")]
    proc = subprocess.Popen(argv, env=_child_env(), start_new_session=True, stderr=subprocess.PIPE)
    try:
        _, err = proc.communicate(timeout=180)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        pytest.fail("training hung in SubprocVecEnv.close after the interrupt")
    assert proc.returncode == 130, err[-2000:]


@pytest.mark.slow  # a study with two loky worker processes, signalled
def test_4_sigterm_to_a_study_stops_its_workers_and_exits_130(tmp_path: Path) -> None:
    toml = write_capture_toml(tmp_path / "cap.toml", 3.0)
    store = tmp_path / "runs.sqlite"
    argv = ["reliability", "--preset", "small", "--config", str(toml), "--n", "400"]
    argv += ["--backend", "loky", "--workers", "2", "--store", str(store), "--no-progress"]
    proc = _start_tethernet(argv)
    try:
        deadline = time.monotonic() + 240.0
        while time.monotonic() < deadline and proc.poll() is None:
            if store.exists() and _stored_runs(store) >= 1:
                break
            time.sleep(0.5)
        assert proc.poll() is None, "the study ended before it was signalled"
        os.kill(proc.pid, signal.SIGTERM)
        try:
            _, err = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            pytest.fail("the study did not stop within 60 s of SIGTERM")
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, err[-2000:]
    assert "continue with tethernet reliability" in err and "Traceback" not in err, err


def _stored_runs(store: Path) -> int:
    try:
        with sqlite3.connect(f"file:{store}?mode=ro", uri=True) as conn:
            return int(conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0])
    except sqlite3.Error:
        return 0


# ------------------------------------------------------------------ 5. verified policy files
@pytest.fixture()
def model_file(tmp_path: Path) -> Path:
    return next((_run_folder(tmp_path) / "checkpoints").glob("*.safetensors"))


def _rehash(path: Path) -> None:
    meta_path = path.with_suffix(".json")
    meta = json.loads(meta_path.read_text())
    meta["weights"]["sha256"] = hashlib.sha256(path.read_bytes()).hexdigest()
    meta_path.write_text(json.dumps(meta))


@pytest.mark.slow  # builds a PPO policy
def test_5_a_policy_without_its_hash_or_with_other_dtypes_is_refused(model_file: Path) -> None:
    import torch
    from safetensors.torch import load_file, save_file

    from policy.config import PolicyConfigError
    from policy.rule import load_rule

    meta_path = model_file.with_suffix(".json")
    original = meta_path.read_text()
    tensors = load_file(str(model_file))
    # zeroed weights, and the hash deleted so that nothing would notice
    save_file({k: torch.zeros_like(v) for k, v in tensors.items()}, str(model_file))
    meta = json.loads(original)
    del meta["weights"]["sha256"]
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(PolicyConfigError, match=r"weights\.sha256 = None: a SHA-256"):
        load_rule(model_file)
    # int8 weights, with the hash updated to match them
    meta_path.write_text(original)
    save_file({k: v.to(torch.int8) for k, v in tensors.items()}, str(model_file))
    _rehash(model_file)
    with pytest.raises(PolicyConfigError, match=r"is int8 \[.*\], expected float32"):
        load_rule(model_file)
    # an extra tensor, hash updated
    save_file({**tensors, "extra": torch.zeros(3)}, str(model_file))
    _rehash(model_file)
    with pytest.raises(PolicyConfigError, match=r"unexpected \['extra'\]"):
        load_rule(model_file)


# ------------------------------------------------------------------ 6. one-line errors
@pytest.mark.slow  # builds a PPO policy
@pytest.mark.parametrize(
    ("edit", "expect"),
    [
        (lambda m: m.update(observation_size="abc"), "observation_size = 'abc'"),
        (lambda m: m.update(observation_size=1e400), "observation_size = inf"),
        (lambda m: m["env"].update(close_window_s=5), "env.close_window_s = 5"),
        (lambda m: m["env"].update(close_window_s=[]), "env.close_window_s = []"),
        (lambda m: m["env"].update(decision_interval_s="x"), "env.decision_interval_s = 'x'"),
        (lambda m: m.update(global_step=-1), "global_step = -1"),
        (lambda m: m.update(capture_config={"net": []}), "capture_config"),
    ],
)
def test_6_a_tampered_policy_json_is_one_line(
    model_file: Path, capsys: pytest.CaptureFixture[str], edit: Any, expect: str
) -> None:
    meta_path = model_file.with_suffix(".json")
    meta = json.loads(meta_path.read_text())
    edit(meta)
    meta_path.write_text(json.dumps(meta).replace("Infinity", "1e400"))
    msg = cli_error(capsys, ["evaluate", str(model_file), "--n", "1", "--distance-m", "30"])
    assert expect in msg and meta_path.name in msg


@pytest.fixture(scope="module")
def good_store(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[str]]:
    """A store holding one cheap run (capture window 0.5 s, close at 0.3 s) and the
    ``reliability`` arguments that made it."""
    folder = tmp_path_factory.mktemp("store")
    toml = write_capture_toml(folder / "cap.toml", 0.5)
    argv = ["reliability", "--preset", "small", "--config", str(toml), "--close-time-s", "0.3"]
    argv += ["--n", "1", "--backend", "serial", "--no-noise"]
    assert main([*argv, "--store", str(folder / "good.sqlite")]) == 0
    return folder / "good.sqlite", argv


def _bad_store(kind: str, tmp_path: Path, good: Path) -> Path:
    path = tmp_path / f"{kind}.sqlite"
    if kind == "directory":
        path.mkdir()
    elif kind == "text":
        path.write_text("this is not a database\n")
    elif kind == "truncated-xz":
        path = tmp_path / "runs.sqlite.xz"
        path.write_bytes(b"\xfd7zXZ\x00\x00\x04\xe6\xd6\xb4F\x02\x00!\x01")
    elif kind == "other-sqlite":
        with sqlite3.connect(path) as conn:
            conn.execute("CREATE TABLE accounts (name TEXT, balance REAL)")
    elif kind == "malformed-sqlite":
        path.write_bytes(good.read_bytes()[:100] + b"\x00garbage" * 200)
    elif kind in ("wrong-types", "wrong-index"):
        path.write_bytes(good.read_bytes())
        with sqlite3.connect(path) as conn:
            (text,) = conn.execute("SELECT outcome_json FROM runs").fetchone()
            record = json.loads(text)
            if kind == "wrong-types":
                record["success"] = "yes"
            else:
                record["sample_index"] = 7
            conn.execute("UPDATE runs SET outcome_json = ?", (json.dumps(record),))
            conn.commit()
            conn.execute("PRAGMA journal_mode=DELETE")  # one file: what is compared below
    elif kind == "missing-folder":
        path = tmp_path / "nowhere" / "x.sqlite"
    return path


@pytest.mark.slow  # one cheap capture run (the module's store)
@pytest.mark.parametrize(
    ("kind", "expect"),
    [
        ("directory", "is a directory"),
        ("text", "is not a tethernet result store"),
        ("truncated-xz", "is not a tethernet result store"),
        ("other-sqlite", "is an SQLite database but not a tethernet result store"),
        ("malformed-sqlite", "is not a tethernet result store"),
        ("wrong-types", "success = 'yes' is not true or false"),
        ("wrong-index", "sample_index = 7 is not the row's key 0"),
        ("missing-folder", "does not exist"),
    ],
)
def test_6_every_bad_store_is_one_line_and_left_as_it_was(
    good_store: tuple[Path, list[str]],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    kind: str,
    expect: str,
) -> None:
    good, argv = good_store
    path = _bad_store(kind, tmp_path, good)
    before = _tree(tmp_path)
    msg = cli_error(capsys, [*argv, "--store", str(path)])
    assert expect in msg and str(path) in msg, msg
    assert _tree(tmp_path) == before  # nothing created or modified


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads and writes whatever the mode says")
def test_6_unreadable_store_and_read_only_folder_are_named_so(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["reliability", "--preset", "small", "--n", "1", "--backend", "serial"]
    locked = tmp_path / "locked.sqlite"
    locked.write_bytes(b"")
    locked.chmod(0)
    assert "cannot be read" in cli_error(capsys, [*argv, "--store", str(locked)])
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    msg = cli_error(capsys, [*argv, "--store", str(ro / "new.sqlite")])
    assert "cannot be written" in msg and not (ro / "new.sqlite").exists()


@pytest.mark.parametrize(
    ("argv", "expect"),
    [
        (["reliability", "--target-halfwidth", "1e-300"], "--target-halfwidth = 1e-300"),
        (["reliability", "--target-halfwidth", "0.0001"], "more than MAX_RUNS"),
        (["reliability", "--study", "", "--store", "s.sqlite"], "--study = ''"),
        (["sensitivity", "--factors", "distance_m,distance_m"], "distance_m given more than once"),
        (["evaluate", "RUN", "--store", "/nonexistent/x.sqlite"], "/nonexistent does not exist"),
    ],
)
def test_6_bad_values_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], expect: str
) -> None:
    if argv[0] == "evaluate":  # a policy that loads, so the store is what is refused
        pytest.importorskip("stable_baselines3")
        argv = [str(_saved_model(tmp_path)) if a == "RUN" else a for a in argv]
    argv = [str(tmp_path / a) if a == "s.sqlite" else a for a in argv]
    msg = cli_error(capsys, [*argv, "--preset", "small"] if argv[0] != "evaluate" else argv)
    assert expect in msg, msg


def _saved_model(tmp_path: Path) -> Path:
    return next((_run_folder(tmp_path) / "checkpoints").glob("*.safetensors"))


def test_6_a_huge_network_is_refused_before_anything_is_allocated(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    toml = tmp_path / "big.toml"
    toml.write_text("[ppo]\nnet_arch = [100000, 100000, 100000]\n")
    msg = cli_error(capsys, ["train", "--config", str(toml), "--out", str(tmp_path / "run")])
    assert "ppo.net_arch[0] = 100000" in msg and "1024" in msg
    assert not (tmp_path / "run").exists()


# ------------------------------------------------------------------ 7. checked before runs
@pytest.mark.slow  # builds a PPO policy
@pytest.mark.parametrize("value", ["nan", "1e9", "-1"])
def test_7_compare_fixed_is_checked_before_the_policy_runs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], value: str
) -> None:
    run = _run_folder(tmp_path)
    argv = ["evaluate", str(run), "--n", "1", "--compare-fixed", value, "--backend", "serial"]
    code = main(argv)
    assert not (run / "evaluation.sqlite").exists()  # no run was simulated (or stored)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and f"--compare-fixed = {float(value)}" in err[0], err


@pytest.mark.parametrize(
    ("argv", "expect"),
    [
        (["sensitivity", "--noise-scale-max", "1e300"], "--noise-scale-max = 1e+300"),
        (["sensitivity", "--method", "morris", "--second-order"], "--second-order applies"),
        (["reliability", "--config", "CLOSE"], "close_delay_margin_s = 1e+300"),
        (["reliability", "--config", "LAUNCH"], "launch_velocity_margin_m_s = [1e+300"),
    ],
)
def test_7_values_are_checked_before_any_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], expect: str
) -> None:
    (tmp_path / "CLOSE").write_text("[uncertainty]\nclose_delay_margin_s = 1e300\n")
    (tmp_path / "LAUNCH").write_text("[uncertainty]\nlaunch_velocity_margin_m_s = [1e300, 0, 0]\n")
    argv = [str(tmp_path / a) if a in ("CLOSE", "LAUNCH") else a for a in argv]
    t0 = time.monotonic()
    msg = cli_error(
        capsys, [*argv, "--preset", "small", "--n-base" if "sens" in argv[0] else "--n", "2"]
    )
    assert expect in msg, msg
    assert time.monotonic() - t0 < 10.0  # refused, not run


@pytest.mark.slow  # trains PPO for one rollout
def test_7_a_resume_point_with_impossible_counters_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from policy.train import train

    train_kw = {"total_steps": 64, "n_envs": 1, "vec_env": "dummy"}
    cfg = small_policy_config(tmp_path, {"n_steps": 64}, train_kw)
    run = tmp_path / "run"
    train(cfg, run, progress_bar=False)
    resume = run / "resume.json"
    good = resume.read_text()
    for steps in (10**30, 10**9):
        data = json.loads(good)
        data["counters"]["num_timesteps"] = steps
        resume.write_text(json.dumps(data))
        before = _tree(run)
        msg = cli_error(capsys, ["train", "--resume", str(run), "--total-steps", "128"])
        assert f"num_timesteps = {steps}" in msg, msg
        assert _tree(run) == before


# ------------------------------------------------------------------ 8. worker caps
@pytest.mark.parametrize("command", ["reliability", "sensitivity", "evaluate"])
def test_8_workers_are_capped_at_1024(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], command: str
) -> None:
    argv = [command, *(["nowhere.safetensors"] if command == "evaluate" else ["--preset", "small"])]
    argv += ["--backend", "dask", "--scheduler", "tcp://127.0.0.1:1", "--scheduler-timeout-s", "1"]
    msg = cli_error(capsys, [*argv, "--workers", "2000"])
    assert "--workers = 2000 must be <= 1,024" in msg


# ------------------------------------------------------------------ 9. special files, small
@pytest.mark.parametrize("option", ["--config", "--store"])
def test_9_a_fifo_or_device_is_refused_not_read(tmp_path: Path, option: str) -> None:
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    argv = ["reliability", "--preset", "small", "--n", "1", "--backend", "serial"]
    for special in (fifo, Path("/dev/zero")):
        try:
            proc = _tethernet([*argv, option, str(special)], tmp_path, timeout=60)
        except subprocess.TimeoutExpired:
            pytest.fail(f"{option} {special} was read (blocked or unbounded)")
        assert "not a regular file" in _one_line_exit_2(proc)


def test_9_a_big_config_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    big = tmp_path / "big.toml"
    big.write_text("# padding\n" * 200_000)
    msg = cli_error(capsys, ["reliability", "--preset", "small", "--config", str(big)])
    assert "over the 1,048,576 allowed" in msg


@pytest.mark.slow  # one capture run
def test_9_save_trajectory_prints_the_file_it_wrote(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from tests.helpers import simulate_argv

    toml = write_capture_toml(tmp_path / "cap.toml", 0.5)
    target = tmp_path / "traj"
    assert main(simulate_argv(toml, 0.3, "--no-noise", "--save-trajectory", str(target))) == 0
    out = capsys.readouterr().out
    assert (tmp_path / "traj.npz").is_file() and not target.exists()
    assert f"trajectory       : {tmp_path / 'traj.npz'}" in out


def test_9_docs_cluster_cites_what_exists_and_every_runner_command() -> None:
    import re

    text = (ROOT / "docs" / "cluster.md").read_text()
    assert "have no scheduler setting" not in text and "studies/cli.py" not in text
    for cited in set(
        re.findall(r"`((?:capture|reliability|studies|policy|tests)/[\w/]+\.py)", text)
    ):
        assert (ROOT / cited).is_file(), cited
    for command in ("reliability", "sensitivity", "evaluate", "baseline", "report", "design"):
        assert f"`tethernet {command}`" in text, command
