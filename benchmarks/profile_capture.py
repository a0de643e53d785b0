"""Where a full-net capture's CPU goes, by phase, with MuJoCo's own stage timers.

One capture (nominal scenario, no noise unless ``--doe-seed``) is run through
:class:`capture.sim.CaptureSim` with ``mjcb_time`` set, so ``MjData.timer`` accumulates every
pipeline stage; the timers are read at the phase boundaries:

- **flight**: launch to the close command (the net opens and flies to the target; from about
  15 s on it reaches the target's bounding box and its thread skin is collision-tested);
- **closing**: the first ``--closing-s`` seconds after the command (drawstring pulling, pairs
  locking);
- **wrapped**: the rest of the 20 s capture window (net round the target, in contact).

Prints, per phase, steps/s and microseconds per step of each MuJoCo timer with its share of
the step, and writes JSON (``benchmarks/results/profile.json``).  The timer callback itself
costs a little (``time.thread_time`` is called at every stage boundary), so absolute
numbers are a few percent above an untimed run; the shares are what to read.

    python benchmarks/profile_capture.py [--close-time-s 24] [--doe-seed 7 --sample-index 0]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import mujoco
from benchmark_machine import describe_machine  # benchmarks/ is on sys.path as the script's dir

from capture.config import CaptureConfig
from capture.scenario import DoESampler, Scenario
from capture.sim import CaptureSim
from capture.uncertainty import UncertaintyModel

TIMERS = [mujoco.mjtTimer(i).name for i in range(mujoco.mjtTimer.mjNTIMER.value)]


def _snapshot(data: mujoco.MjData, step: int) -> dict[str, Any]:
    return {
        "t": time.perf_counter(),
        "cpu": time.thread_time(),
        "step": step,
        "timers": {n: float(data.timer[i].duration) for i, n in enumerate(TIMERS)},
    }


def _phase(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    steps = b["step"] - a["step"]
    step_s = b["timers"]["mjTIMER_STEP"] - a["timers"]["mjTIMER_STEP"]
    stages = {}
    for name in TIMERS:
        d = b["timers"][name] - a["timers"][name]
        if d > 0:
            stages[name.removeprefix("mjTIMER_").lower()] = {
                "us_per_step": 1e6 * d / steps,
                "share_of_step": d / step_s,
            }
    return {
        "steps": steps,
        "cpu_s": b["cpu"] - a["cpu"],
        "steps_per_cpu_s": steps / (b["cpu"] - a["cpu"]),
        "stages": stages,
    }


def profile(
    close_time_s: float, closing_s: float, doe_seed: int | None, sample_index: int
) -> dict[str, Any]:
    """The per-phase timer profile of one capture (see the module docstring)."""
    config = CaptureConfig()
    if doe_seed is None:
        scenario, noise, seed = Scenario.nominal(), UncertaintyModel.none(), 0
    else:
        scenario = DoESampler().scenario_for_run(doe_seed, sample_index)
        noise, seed = config.uncertainty, doe_seed
    # thread CPU time, not wall time: the shares stay right on a busy machine
    mujoco.set_mjcb_time(time.thread_time)
    try:
        sim = CaptureSim(config, noise)
        sim.reset(scenario, seed=seed, sample_index=sample_index)
        data = sim._physics.data
        marks = [_snapshot(data, sim.run.step)]
        sim.advance(close_time_s)
        sim.trigger_close()
        marks.append(_snapshot(data, sim.run.step))
        sim.advance(closing_s)
        marks.append(_snapshot(data, sim.run.step))
        while not sim.done:
            sim.advance(1.0)
        marks.append(_snapshot(data, sim.run.step))
    finally:
        mujoco.set_mjcb_time(None)
    out = sim.outcome()
    phases = dict(zip(("flight", "closing", "wrapped"), map(_phase, marks, marks[1:]), strict=True))
    total = _phase(marks[0], marks[-1])
    return {
        "mujoco": mujoco.__version__,
        "scenario": scenario.to_dict(),
        "close_time_s": close_time_s,
        "closing_phase_s": closing_s,
        "outcome": {"cqi": out.cqi, "success": out.success, "diverged": out.diverged},
        "phases": phases,
        "whole_capture": total,
    }


def print_table(result: dict[str, Any]) -> None:
    """Markdown table: one row per stage, columns per phase (us/step and share)."""
    phases = {**result["phases"], "whole": result["whole_capture"]}
    names = list(phases["whole"]["stages"])
    head = " | ".join(
        f"{p} ({v['steps']} steps, {v['steps_per_cpu_s']:.0f} steps/s)" for p, v in phases.items()
    )
    print(f"| stage | {head} |")
    print("|---|" + "---|" * len(phases))
    for name in names:
        cells = []
        for v in phases.values():
            st = v["stages"].get(name)
            cells.append(
                "–"
                if st is None
                else f"{st['us_per_step']:.0f} us ({100 * st['share_of_step']:.0f}%)"
            )
        print(f"| {name} | " + " | ".join(cells) + " |")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument(
        "--close-time-s", type=float, default=24.0, help="close command time, s (default 24)"
    )
    p.add_argument(
        "--closing-s", type=float, default=5.0, help="length of the closing phase, s (default 5)"
    )
    p.add_argument(
        "--doe-seed",
        type=int,
        default=None,
        help="profile DoE run (seed, --sample-index) with Table 5 noise instead of the "
        "noise-free nominal capture",
    )
    p.add_argument("--sample-index", type=int, default=0, help="DoE run index (default 0)")
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/profile.json"))
    args = p.parse_args(argv)
    result = {
        "machine": describe_machine(),
        **profile(args.close_time_s, args.closing_s, args.doe_seed, args.sample_index),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print_table(result)
    print(json.dumps(result["outcome"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
