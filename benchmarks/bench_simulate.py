"""Throughput of capture runs, as ratios against baselines measured in the same process.

Prints and writes JSON (``benchmarks/results/simulate.json`` by default) with:

- ``simulate``: physics steps/s and real-time factor of a full :func:`capture.sim.simulate`
  run (nominal scenario, close at the default time, noise on) with the default model;
- ``bare_mj_step``: steps/s of a bare Python loop of ``mujoco.mj_step(model, data)`` over the
  same compiled model, from the same initial state, for the same number of steps, with the
  drawstring switched on at the same close time (no lock checks, no observations), and the
  ratio ``simulate / bare`` (>= 1 means our event loop costs nothing over raw MuJoCo);
- ``batch``: total steps/s of ``simulate_batch`` on 1 and 2 threads over the same runs, and
  the 2-vs-1 thread scaling.

Run it on an otherwise idle machine:

    python benchmarks/bench_simulate.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

from capture.batch import RunSpec, simulate_batch
from capture.config import CaptureConfig
from capture.scenario import Scenario
from capture.sim import CaptureSim, simulate
from capture.uncertainty import UncertaintyModel
from studies.cli import DEFAULT_CLOSE_TIME_S


def machine() -> dict[str, object]:
    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "logical_cpus": os.cpu_count(),
        "python": platform.python_version(),
        "mujoco": mujoco.__version__,
        "platform": platform.platform(),
    }


def bench_simulate(config: CaptureConfig, close_time_s: float) -> dict[str, float]:
    out = simulate(
        Scenario.nominal(), close_time_s, seed=0, config=config, uncertainty=UncertaintyModel.none()
    )
    steps = round(out.end_time_s / config.sim.timestep_s)
    return {
        "steps": steps,
        "wall_s": out.wall_time_s,
        "steps_per_s": steps / out.wall_time_s,
        "real_time_factor": out.end_time_s / out.wall_time_s,
    }


def bench_bare(config: CaptureConfig, close_time_s: float, steps: int) -> dict[str, float]:
    """The same model, initial state and drawstring trigger stepped by a bare mj_step loop."""
    sim = CaptureSim(config, UncertaintyModel.none())
    sim.reset(Scenario.nominal(), seed=0)
    model, data = sim._physics.model, sim._physics.data
    close_step = round(close_time_s / config.sim.timestep_s)
    pulls = sim.index.pair_actuator_ids
    t0 = time.perf_counter()
    for i in range(steps):
        if i == close_step:
            data.ctrl[pulls] = 1.0
        mujoco.mj_step(model, data)
    wall = time.perf_counter() - t0
    return {"steps": steps, "wall_s": wall, "steps_per_s": steps / wall}


def bench_batch(config: CaptureConfig, n_runs: int, close_time_s: float) -> dict[str, float]:
    runs = [
        RunSpec(Scenario.nominal(), close_time_s, seed=0, sample_index=i) for i in range(n_runs)
    ]
    res: dict[str, float] = {}
    for nthread in (1, 2):
        t0 = time.perf_counter()
        outs = simulate_batch(runs, config=config, nthread=nthread)
        wall = time.perf_counter() - t0
        steps = sum(round(o.end_time_s / config.sim.timestep_s) for o in outs)
        res[f"steps_per_s_{nthread}_thread"] = steps / wall
    res["scaling_2_vs_1"] = res["steps_per_s_2_thread"] / res["steps_per_s_1_thread"]
    return res


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="close at 2 s with a 3 s window (seconds, not minutes; less contact)",
    )
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/simulate.json"))
    args = p.parse_args(argv)
    config = CaptureConfig()
    close = DEFAULT_CLOSE_TIME_S
    if args.quick:
        from dataclasses import replace

        config = replace(config, closing=replace(config.closing, capture_window_s=3.0))
        close = 2.0
    sim = bench_simulate(config, close)
    bare = bench_bare(config, close, int(sim["steps"]))
    result = {
        "machine": machine(),
        "preset": "quick" if args.quick else "default (full net, nominal, close at default)",
        "simulate": sim,
        "bare_mj_step": bare,
        "ratio_simulate_to_bare": sim["steps_per_s"] / bare["steps_per_s"],
        "batch": bench_batch(config, 2, close),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    np.seterr(all="ignore")
    sys.exit(main())
