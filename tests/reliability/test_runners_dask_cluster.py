"""A study through a real Dask cluster started the way a user would (issue 10): a
``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1, then ``tethernet
reliability --backend dask --scheduler tcp://...``; the numbers equal a serial run's."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from capture.records import physics_record

pytestmark = pytest.mark.slow


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _dask() -> list[str]:
    exe = Path(sys.executable).with_name("dask")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "dask"]


def _tethernet(*args: str) -> dict:
    proc = subprocess.run(
        [sys.executable, "-m", "studies.cli", *args], capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout)


def test_reliability_on_a_real_cluster_equals_serial(tiny_toml: Path) -> None:
    pytest.importorskip("distributed")
    study = ["reliability", "--preset", "small", "--config", str(tiny_toml)]
    study += ["--close-time-s", "0.3"]
    study += ["--n", "4", "--doe", "--seed", "7", "--json", "--records"]
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    procs: list[subprocess.Popen[bytes]] = []
    try:
        procs.append(
            subprocess.Popen(
                [*_dask(), "scheduler", "--host", "127.0.0.1", "--port", str(port),
                 "--no-dashboard"],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
            )
        )  # fmt: skip
        deadline = time.monotonic() + 60
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                assert time.monotonic() < deadline, "the scheduler did not start"
                time.sleep(0.5)
        for _ in range(2):
            procs.append(
                subprocess.Popen(
                    [*_dask(), "worker", address, "--nthreads", "1", "--no-dashboard"],
                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
                )
            )  # fmt: skip
        on_cluster = _tethernet(
            *study, "--backend", "dask", "--scheduler", address, "--scheduler-timeout-s", "60"
        )
    finally:
        for p in reversed(procs):
            p.send_signal(signal.SIGINT)
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=10)
    serial = _tethernet(*study, "--backend", "serial")
    strip = lambda recs: [physics_record(r) for r in recs]  # noqa: E731
    assert strip(on_cluster.pop("records")) == strip(serial.pop("records"))
    for key in ("n", "k", "p_hat", "ci_exact", "ci_wilson", "n_locked_hist"):
        assert on_cluster[key] == serial[key], key
