"""Process workers end with their parent (issue 13): a ``kill -9`` of a study using the loky
runner leaves no worker behind, busy or idle."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

pytest.importorskip("joblib")

pytestmark = pytest.mark.slow  # loky worker processes, and a parent process that is killed

_PARENT = textwrap.dedent(
    """
    import os, sys, time
    from pathlib import Path
    from capture.scenario import Scenario
    from reliability.runners import LokyRunner, RunSpec
    from reliability.synthetic import BernoulliSimulator

    folder, busy = Path(sys.argv[1]), sys.argv[2] == "busy"

    class PidSimulator(BernoulliSimulator):
        def __call__(self, *args, **kwargs):
            (folder / f"worker-{os.getpid()}").touch()
            time.sleep(60.0 if busy else 0.5)
            return super().__call__(*args, **kwargs)

    runner = LokyRunner(2)
    tasks = [RunSpec(Scenario(), 16.0, 0, i) for i in range(4)]
    runner.run(tasks, simulator=PidSimulator())
    (folder / "idle").touch()  # done: the workers now sit idle in loky's reusable pool
    time.sleep(600)
    """
)


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] not in ("Z", "X")
    except FileNotFoundError:
        return False


def _wait(predicate, timeout_s: float) -> bool:  # type: ignore[no-untyped-def]
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.1)
    return predicate()


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc (Linux)")
@pytest.mark.parametrize("state", ["busy", "idle"])
def test_loky_workers_exit_when_their_parent_is_killed(tmp_path: Path, state: str) -> None:
    script = tmp_path / "parent.py"
    script.write_text(_PARENT)
    parent = subprocess.Popen([sys.executable, str(script), str(tmp_path), state])
    try:

        def workers() -> list[int]:
            return [int(p.name.split("-")[1]) for p in tmp_path.glob("worker-*")]

        ready = (lambda: len(workers()) >= 2) if state == "busy" else (tmp_path / "idle").exists
        assert _wait(ready, 120.0), "the workers never started"
        pids = workers()
        assert all(_alive(pid) for pid in pids)
        parent.send_signal(signal.SIGKILL)
        parent.wait(10)
        assert _wait(lambda: not any(_alive(pid) for pid in pids), 10.0), (
            f"loky workers {[p for p in pids if _alive(p)]} outlived their parent"
        )
    finally:
        parent.kill()
        for p in tmp_path.glob("worker-*"):
            try:
                os.kill(int(p.name.split("-")[1]), signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
