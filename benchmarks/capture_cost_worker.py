"""A capture-cost worker for ``bench_simulate.py --against``: one process per physics.

Reads one JSON request a line from stdin, ``{"scenario": {...}, "close_time_s": t, "seed": s,
"sample_index": i, "noise": bool}``, simulates that capture with the :mod:`capture` package on
its ``PYTHONPATH`` (today's tree or a checkout of another revision) and writes one JSON line
back: the capture's CPU seconds (``time.thread_time``, so starting the process and compiling
the model are not counted), its simulated seconds, the MuJoCo version and the outcome.  Only
``capture.simulate``, ``Scenario.from_dict``, ``CaptureConfig`` and ``UncertaintyModel.none``
are used: APIs that every revision since fbf2274 has.
"""

from __future__ import annotations

import json
import math
import sys
import time

import mujoco

from capture.config import CaptureConfig
from capture.scenario import Scenario
from capture.sim import simulate
from capture.uncertainty import UncertaintyModel


def main() -> int:
    config = CaptureConfig()
    for line in sys.stdin:
        if not line.strip():
            continue
        req = json.loads(line)
        noise = None if req.get("noise", True) else UncertaintyModel.none()
        t0 = time.thread_time()
        out = simulate(
            Scenario.from_dict(req["scenario"]),
            float(req["close_time_s"]),
            int(req["seed"]),
            int(req["sample_index"]),
            config=config,
            uncertainty=noise,
        )
        cpu = time.thread_time() - t0
        cqi = float(out.cqi)
        reply = {
            "cpu_s": cpu,
            "sim_s": float(out.end_time_s),
            "mujoco": mujoco.__version__,
            "cqi": cqi if math.isfinite(cqi) else None,
            "success": bool(out.success),
            "diverged": bool(out.diverged),
        }
        sys.stdout.write(json.dumps(reply) + "\n")
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
