"""Saving from reuse of shared flight (:mod:`capture.branching`), as runs per hour.

For one sample, evaluates a grid of fixed close times two ways in the same process and reports
runs/hour of each and their ratio:

- ``scratch``: one :func:`capture.simulate` per close time (flight from launch every time);
- ``branching``: :func:`capture.branching.simulate_close_times` (one flight, one capture
  window per close time), after checking both give identical ``physics_fields()``.

The expected ratio is about ``sum(T_i + W) / (max(T) + n W)`` for close times ``T_i`` and
capture window ``W`` (plus the closing delay): large for dense grids and long flights.  Prints
and writes JSON (``benchmarks/results/branching.json`` by default).  Run it on an otherwise
idle machine::

    python benchmarks/bench_branching.py [--preset small|full] [--quick]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from benchmark_machine import describe_machine  # benchmarks/ is on sys.path as the script's dir

from capture.branching import simulate_close_times
from capture.config import CaptureConfig, preset
from capture.scenario import Scenario
from capture.sim import simulate


def bench(config: CaptureConfig, close_times: list[float], seed: int = 0) -> dict[str, object]:
    scenario = Scenario.nominal()
    t0 = time.perf_counter()
    scratch = [simulate(scenario, t, seed, 0, config=config) for t in close_times]
    t_scratch = time.perf_counter() - t0
    t0 = time.perf_counter()
    branched = simulate_close_times(scenario, close_times, seed, 0, config=config)
    t_branch = time.perf_counter() - t0
    identical = all(
        json.dumps(a.physics_fields()) == json.dumps(b.physics_fields())
        for a, b in zip(scratch, branched, strict=True)
    )
    n = len(close_times)
    return {
        "close_times_s": close_times,
        "capture_window_s": config.closing.capture_window_s,
        "identical": identical,
        "scratch_wall_s": t_scratch,
        "branching_wall_s": t_branch,
        "scratch_runs_per_hour": 3600.0 * n / t_scratch,
        "branching_runs_per_hour": 3600.0 * n / t_branch,
        "speedup": t_scratch / t_branch,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", choices=("small", "full"), default="small")
    ap.add_argument("--quick", action="store_true", help="3 close times instead of 11")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/branching.json"))
    args = ap.parse_args()
    config = preset(args.preset)
    grid = np.arange(10.0, 20.5, 1.0) if not args.quick else np.array([12.0, 15.0, 18.0])
    result = {
        "preset": args.preset,
        "machine": describe_machine(),
        **bench(config, [float(t) for t in grid]),
    }
    print(json.dumps(result, indent=2))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
