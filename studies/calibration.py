"""Calibration checks of the default model (docs/model.md quotes what this prints).

1. **Opening**: noise-free launch, no closing: the net's x/y extent over time, its peak, and
   when the net first touches a target at 25, 30 and 35 m.
2. **Close-time checks** at the nominal scenario with seed Table 5 noise, seeds 0..N-1 (the
   same runs as ``tethernet simulate --distance-m 30 --close-time-s T --seed S``): success
   rate with a 95% Wilson interval at the default close time, at 2 s, and never closing.

    python -m studies.calibration --seeds 20 --threads 2 --out docs/calibration.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy import stats

from capture.batch import simulate_batch
from capture.config import CaptureConfig
from capture.runspec import RunSpec
from capture.scenario import Scenario
from capture.sim import CaptureSim
from capture.uncertainty import UncertaintyModel
from studies.defaults import DEFAULT_CLOSE_TIME_S
from studies.outputs import JSONObject


def opening(config: CaptureConfig, duration_s: float = 20.0) -> JSONObject:
    """Noise-free opening of the net (target placed out of reach at 35 m + far)."""
    first_contact_s: JSONObject = {}
    out: JSONObject = {"first_contact_s": first_contact_s}
    for distance in (25.0, 30.0, 35.0):
        sim = CaptureSim(config, UncertaintyModel.none())
        sim.reset(Scenario(distance_m=distance), seed=0)
        times, extents, front = [], [], []
        contact_t = None
        while sim.time_s < duration_s:
            sim.advance(0.1)
            nodes = sim.run.node_positions_m()
            span = nodes[:, :2].max(0) - nodes[:, :2].min(0)
            times.append(sim.time_s)
            extents.append(float(span.mean()))
            front.append(float(nodes[:, 2].max()))
            if contact_t is None and sim._physics.data.ncon > 0:
                contact_t = sim.time_s
        first_contact_s[f"{distance:g}"] = contact_t
        if distance == 35.0:
            k = int(np.argmax(extents))
            out["peak_extent_m"] = extents[k]
            out["peak_time_s"] = times[k]
            out["extent_m_at_s"] = {
                f"{t:g}": round(e, 2) for t, e in zip(times, extents, strict=True) if t % 2 < 0.05
            }
    return out


def success_rate(config: CaptureConfig, rule: float | None, seeds: int, threads: int) -> JSONObject:
    """``seeds`` noisy runs of the nominal scenario closing at ``rule`` (s; None: never),
    run 0 of seeds 0 .. seeds-1: successes with the Wilson interval and every run's CQI."""
    t0 = time.perf_counter()
    runs = [RunSpec(Scenario.nominal(), rule, seed=s, sample_index=0) for s in range(seeds)]
    outcomes = simulate_batch(runs, config=config, nthread=threads)
    k = sum(o.success for o in outcomes)
    ci = stats.binomtest(k, seeds).proportion_ci(method="wilson")
    return {
        "close_time_s": rule,
        "n": seeds,
        "successes": k,
        "success_rate": k / seeds,
        "wilson95": [float(ci.low), float(ci.high)],
        "cqi_only_successes": sum(o.cqi_only_success for o in outcomes),
        "contained": sum(o.target_contained for o in outcomes),
        "diverged": sum(o.diverged for o in outcomes),
        "mean_cqi": float(np.nanmean([o.cqi for o in outcomes])),
        "cqi": [round(o.cqi, 4) for o in outcomes],
        "n_locked": [o.n_locked for o in outcomes],
        "wall_s": time.perf_counter() - t0,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m studies.calibration",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--seeds", type=int, default=20, help="noisy runs per close time")
    p.add_argument("--threads", type=int, default=2, help="mujoco.batch threads")
    p.add_argument("--close-time-s", type=float, default=DEFAULT_CLOSE_TIME_S)
    p.add_argument("--never-close-seeds", type=int, default=3)
    p.add_argument("--out", type=Path, default=Path("docs/calibration.json"))
    args = p.parse_args(argv)
    config = CaptureConfig()
    result: JSONObject = {"opening": opening(config)}
    print(json.dumps(result["opening"]), flush=True)
    for rule, n in (
        (args.close_time_s, args.seeds),
        (2.0, args.seeds),
        (None, args.never_close_seeds),
    ):
        r = success_rate(config, rule, n, args.threads)
        result[f"close_{rule}"] = r
        print(json.dumps({k: v for k, v in r.items() if k not in ("cqi", "n_locked")}), flush=True)
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
