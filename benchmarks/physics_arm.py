"""One arm of a physics-equivalence study: N full-net DoE flights, each branched at fixed close
times, written as JSON lines (resumable).

Run it with the interpreter whose MuJoCo is the physics under test, with the repository (or a
checkout of another revision) on ``PYTHONPATH``; only :mod:`capture` (numpy, scipy, mujoco) is
imported, so a bare virtual environment with the pinned ``mujoco`` is enough::

    PYTHONPATH=. .venv/bin/python benchmarks/physics_arm.py --seed 3030 --n 100 \
        --close-times-s 20,24 --out docs/results/physics/mujoco-4.0.1.jsonl

Run ``i`` is ``(seed, i)``: its scenario is ``DoESampler().scenario_for_run(seed, i)`` and its
noise the default Table 5 model, so two arms of the same seed fly the same runs; each line is one
run: the MuJoCo version, the close times and, per close time, CQI, success, diverged and the
capture's CPU seconds (its shared flight included).  ``--perturb-target-m`` moves the target's
initial position along x by that many metres: a physically meaningless change that measures how
far the verdicts of this chaotic system move under round-off alone.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import mujoco

from capture.branching import SharedFlight
from capture.config import CaptureConfig
from capture.scenario import DoESampler


def run_one(seed: int, index: int, close_times_s: list[float], perturb_m: float) -> dict:
    """Fly run ``(seed, index)`` once and branch it at every close time (ascending)."""
    config = CaptureConfig()
    scenario = DoESampler().scenario_for_run(seed, index)
    t0 = time.thread_time()
    flight = SharedFlight(scenario, seed, index, config=config)
    if perturb_m:
        adr = flight._sim.index.target_qpos_adr
        flight._physics.qpos[adr] += perturb_m
    branches = []
    for close in sorted(close_times_s):
        out = flight.branch(close)
        branches.append(
            {
                "close_time_s": close,
                "cqi": None if not math.isfinite(out.cqi) else out.cqi,
                "success": bool(out.success),
                "diverged": bool(out.diverged),
                "end_time_s": out.end_time_s,
            }
        )
    return {
        "seed": seed,
        "sample_index": index,
        "mujoco": mujoco.__version__,
        "perturb_target_m": perturb_m,
        "scenario": scenario.to_dict(),
        "cpu_s": time.thread_time() - t0,
        "branches": branches,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--seed", type=int, required=True, help="study seed (a fresh one)")
    p.add_argument("--n", type=int, default=100, help="number of DoE runs (default 100)")
    p.add_argument("--start", type=int, default=0, help="first sample index (default 0)")
    p.add_argument(
        "--stride",
        type=int,
        default=1,
        help="take every STRIDE-th index (split an arm over processes)",
    )
    p.add_argument("--close-times-s", default="20,24", help="comma-separated close times, s")
    p.add_argument(
        "--perturb-target-m", type=float, default=0.0, help="shift of the target's initial x, m"
    )
    p.add_argument(
        "--out", type=Path, required=True, help="JSON-lines file, appended; done runs are skipped"
    )
    args = p.parse_args(argv)
    close = [float(x) for x in args.close_times_s.split(",")]
    done: set[int] = set()
    if args.out.exists():
        for line in args.out.read_text().splitlines():
            if line.strip():
                done.add(int(json.loads(line)["sample_index"]))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    for i in range(args.start, args.n, args.stride):
        if i in done:
            continue
        rec = run_one(args.seed, i, close, args.perturb_target_m)
        with args.out.open("a") as f:
            f.write(json.dumps(rec) + "\n")
        print(f"run {i}: cpu {rec['cpu_s']:.1f} s", file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
