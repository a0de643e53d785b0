"""Environment steps/s of the batch VecEnv (``mujoco.batch`` threads) vs SubprocVecEnv.

For the same ``--envs`` copies of :class:`policy.env.CaptureEnv`, the same seeds and the same
scripted policy (close when the observed time reaches ``--close-at`` seconds, so episodes
have the seed's few hundred decisions and a 20 s capture window), it measures env steps/s of

- ``dummy``: SB3 ``DummyVecEnv`` (all copies serially in this process), the 1-core baseline;
- ``subproc_1`` / ``subproc_2``: SB3 ``SubprocVecEnv`` restricted to 1 / 2 cores
  (``os.sched_setaffinity`` of the workers), started before timing;
- ``batch_1`` / ``batch_2``: :class:`policy.vec_env.BatchVecEnv` on 1 / 2 ``mujoco.batch``
  threads;

and the projected wall time of the seed's 1.5M steps at each rate (environment stepping only,
no PPO updates; seed: 41.2 h on 16 cores).  Prints and writes JSON
(``benchmarks/results/vecenv.json`` by default).  Run it on an otherwise idle machine:

    python benchmarks/bench_vecenv.py [--quick] [--preset full|small] [--envs K] [--steps N]
        [--out FILE]

``--quick`` uses the small 9x9 net, a 2 s capture window and few steps: a smoke test of the
benchmark, not numbers to quote.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import os
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

from capture.config import CaptureConfig, ClosingConfig, preset
from policy.env import CaptureEnv
from policy.vec_env import BatchVecEnv

SEED_STEPS = 1_500_000


def _run(venv: Any, steps: int, close_at_s: float, seed: int) -> float:
    """Env steps/s of ``steps`` vectorised steps under the scripted closing policy."""
    venv.seed(seed)
    obs = venv.reset()
    t0 = time.perf_counter()
    n = 0
    while n < steps:
        actions = (obs[:, 0] >= close_at_s).astype(np.int64)
        obs, *_ = venv.step(actions)
        n += venv.num_envs
    return n / (time.perf_counter() - t0)


def _pin_workers(venv: Any, cores: int) -> None:
    allowed = sorted(os.sched_getaffinity(0))[:cores]
    for p in venv.processes:
        os.sched_setaffinity(p.pid, allowed)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="small net, 2 s window (smoke test)")
    ap.add_argument(
        "--preset", choices=("full", "small"), default="full", help="capture model (default full)"
    )
    ap.add_argument("--envs", type=int, default=4, help="environment copies (default 4)")
    ap.add_argument("--steps", type=int, default=None, help="env steps per measurement")
    ap.add_argument("--close-at", type=float, default=18.0, help="scripted close time (s)")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "vecenv.json")
    args = ap.parse_args(argv)
    if args.envs < 1:
        ap.error(f"--envs = {args.envs} must be >= 1")
    config: CaptureConfig = preset("small") if args.quick else preset(args.preset)
    if args.quick:
        config = dataclasses.replace(config, closing=ClosingConfig(capture_window_s=2.0))
    steps = args.steps if args.steps is not None else (200 if args.quick else 2000)
    if steps < 1:
        ap.error(f"--steps = {steps} must be >= 1")
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    fns = [functools.partial(CaptureEnv, config) for _ in range(args.envs)]
    rates: dict[str, float] = {}
    rates["dummy"] = _run(DummyVecEnv(fns), steps, args.close_at, 0)
    for cores in (1, 2):
        venv = SubprocVecEnv(fns)
        try:
            _pin_workers(venv, cores)
            rates[f"subproc_{cores}"] = _run(venv, steps, args.close_at, 0)
        finally:
            venv.close()
    for nthread in (1, 2):
        rates[f"batch_{nthread}"] = _run(
            BatchVecEnv(args.envs, config, nthread=nthread), steps, args.close_at, 0
        )
    result: dict[str, Any] = {
        "preset": "small (quick)" if args.quick else args.preset,
        "envs": args.envs,
        "steps": steps,
        "close_at_s": args.close_at,
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform()},
        "env_steps_per_s": rates,
        "projected_hours_1p5M_steps": {k: SEED_STEPS / v / 3600.0 for k, v in rates.items()},
        "note": "environment stepping only (no PPO updates); seed: 41.2 h on 16 cores",
    }
    text = json.dumps(result, indent=2)
    print(text)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
