"""Throughput of the reliability runners, and the cost of the runner and store over bare runs.

Prints and writes JSON (``benchmarks/results/runners.json`` by default) with, for the same
``--runs`` capture runs (DoE scenarios, fixed close time, noise on):

- ``direct``: a plain loop of :func:`capture.simulate` (the baseline), runs/hour;
- ``runners``: runs/hour of each local runner (serial, batch threads, loky processes) on 1
  and 2 workers, its speed-up over ``direct`` and its parallel efficiency
  ``runs/h(2 workers) / (2 x runs/h(1 worker))``; the loky pool is started before timing (its
  start-up, ~1-2 s, is reported separately);
- ``overhead``: :func:`reliability.estimate` with a :class:`SerialRunner` and a SQLite
  :class:`ResultStore` against the direct loop over the same runs, as a fraction per run;
- ``identical``: whether every runner gave the same outcomes as the direct loop.

Run it on an otherwise idle machine (the full model takes ~20 s a run on one core):

    python benchmarks/bench_runners.py [--quick] [--runs N] [--out FILE]

``--quick`` uses the small 9x9 net and a 2 s capture window: a smoke test of the benchmark,
not numbers to quote.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import mujoco
from benchmark_machine import describe_machine  # benchmarks/ is on sys.path as the script's dir

from capture.config import CaptureConfig, ClosingConfig, preset
from capture.records import physics_record
from capture.scenario import DoESampler, Scenario
from capture.sim import CaptureOutcome, ClosingRule, simulate
from capture.uncertainty import UncertaintyModel
from reliability.context import MonteCarlo
from reliability.estimate import SuccessEstimate, estimate
from reliability.runners import BatchRunner, LokyRunner, Runner, RunSpec, SerialRunner
from studies.cli import DEFAULT_CLOSE_TIME_S


def _tasks(config: CaptureConfig, close_s: float, runs: int, seed: int = 0) -> list[RunSpec]:
    sampler = DoESampler()
    return [
        RunSpec(sampler.scenario_for_run(seed, i), close_s, seed, i, config) for i in range(runs)
    ]


def _time_runner(runner: Runner, tasks: list[RunSpec]) -> tuple[float, list[dict[str, Any]]]:
    t0 = time.perf_counter()
    outs = runner.run(tasks)
    wall = time.perf_counter() - t0
    return wall, [o.physics_fields() for o in outs]


def _bare_steps_per_s(config: CaptureConfig, nstep: int = 6000) -> float:
    """Bare ``mj_step`` throughput of one process (the net in free flight)."""
    from capture.scenario import Scenario as _Scenario
    from capture.sim import CaptureSim

    sim = CaptureSim(config, UncertaintyModel.none())
    sim.reset(_Scenario())
    model, data = sim._physics.model, sim._physics.data
    t0 = time.perf_counter()
    mujoco.mj_step(model, data, nstep=nstep)
    return nstep / (time.perf_counter() - t0)


def machine_scaling(config: CaptureConfig) -> dict[str, float]:
    """How well this machine runs two CPU-bound MuJoCo processes at once: the ceiling for any
    2-worker runner (2 vCPUs that are hyperthreads or share a host give well under 2x)."""
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(2) as pool:
        list(pool.map(_bare_steps_per_s, [config, config], [600, 600]))  # warm up
        one = pool.submit(_bare_steps_per_s, config).result()
        two = sum(pool.map(_bare_steps_per_s, [config, config]))
    return {
        "one_process_steps_per_s": one,
        "two_process_steps_per_s": two,
        "two_process_efficiency": two / (2.0 * one),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="small net, 2 s window (smoke test)")
    ap.add_argument("--runs", type=int, default=None, help="runs per measurement (default 8/6)")
    ap.add_argument(
        "--out",
        type=Path,
        default=Path(__file__).parent / "results" / "runners.json",
        help="JSON output file",
    )
    args = ap.parse_args(argv)
    if args.quick:
        config = dataclasses.replace(preset("small"), closing=ClosingConfig(capture_window_s=2.0))
        close_s, runs = 1.0, args.runs or 8
        label = "quick: small 9x9 net, close at 1 s, 2 s capture window"
    else:
        config, close_s, runs = CaptureConfig(), DEFAULT_CLOSE_TIME_S, args.runs or 6
        label = f"full net, DoE scenarios, close at {DEFAULT_CLOSE_TIME_S} s"
    if runs < 2:
        ap.error(f"--runs = {runs} must be >= 2")
    tasks = _tasks(config, close_s, runs)
    simulate(tasks[0].scenario, close_s, 0, 0, config=config)  # compile the model once

    t0 = time.perf_counter()
    direct = [
        simulate(t.scenario, t.closing_rule, t.seed, t.sample_index, config=config).physics_fields()
        for t in tasks
    ]
    direct_wall = time.perf_counter() - t0
    per_hour = {"direct": runs / direct_wall * 3600.0}
    print(f"{label}; {runs} runs each")
    print(f"  direct simulate loop : {direct_wall:7.2f} s  {per_hour['direct']:9.0f} runs/h")

    results: dict[str, Any] = {}
    identical = True
    loky_startup: dict[int, float] = {}
    for name, workers in (("serial", 1), ("batch", 1), ("batch", 2), ("loky", 1), ("loky", 2)):
        runner: Runner
        if name == "serial":
            runner = SerialRunner()
        elif name == "batch":
            runner = BatchRunner(workers)
        else:
            runner = LokyRunner(workers)
            t_start = time.perf_counter()
            # Start the pool and compile the model in every worker (not timed below).
            runner.run(_tasks(config, close_s, workers, seed=99))
            loky_startup[workers] = time.perf_counter() - t_start
        wall, outs = _time_runner(runner, tasks)
        identical &= outs == direct
        key = f"{name}_{workers}"
        rate = runs / wall * 3600.0
        results[key] = {
            "workers": workers,
            "wall_s": wall,
            "runs_per_hour": rate,
            "speedup_vs_direct": direct_wall / wall,
        }
        print(f"  {key:20} : {wall:7.2f} s  {rate:9.0f} runs/h  x{direct_wall / wall:.2f}")
    efficiency = {
        name: results[f"{name}_2"]["runs_per_hour"] / (2.0 * results[f"{name}_1"]["runs_per_hour"])
        for name in ("batch", "loky")
    }
    ceiling = machine_scaling(config)
    for name, eff in efficiency.items():
        print(
            f"  parallel efficiency {name:5}: {eff:.2f}  "
            f"({eff / ceiling['two_process_efficiency']:.2f} of this machine's ceiling)"
        )
    print(
        f"  machine ceiling      : two bare mj_step processes at once run at "
        f"{ceiling['two_process_efficiency']:.2f} of 2x one"
    )

    def timed_estimate(simulator: Any = None) -> tuple[SuccessEstimate, float]:
        """The DoE estimate of ``runs`` runs through a serial runner and a fresh store, and
        its wall time (s)."""
        with tempfile.TemporaryDirectory() as tmp:
            mc = MonteCarlo(
                config=config,
                runner=SerialRunner(),
                store=Path(tmp) / "bench.sqlite",
                simulator=simulator,
            )
            t0 = time.perf_counter()
            est = estimate(
                close_s,
                DoESampler(),
                runs,
                0,
                mc=mc,
                n_bootstrap=2000,
                batch_size=max(1, runs // 2),
            )
            return est, time.perf_counter() - t0

    est, est_wall = timed_estimate()
    identical &= [physics_record(r) for r in est.records] == json.loads(
        json.dumps(direct, allow_nan=True)
    )
    overhead = (est_wall - direct_wall) / direct_wall
    print(
        f"  estimate + store     : {est_wall:7.2f} s  overhead vs direct {100 * overhead:+.1f}% "
        f"({(est_wall - direct_wall) / runs * 1e3:+.1f} ms/run; end to end, includes machine noise)"
    )
    # The machinery alone: replay the direct outcomes through estimate + store, so the physics
    # costs nothing and all that is timed is tasks, runner, store and the estimate itself.
    outcomes = {
        (t.seed, t.sample_index): simulate(
            t.scenario, t.closing_rule, t.seed, t.sample_index, config=config
        )
        for t in tasks
    }

    def replay(
        scenario: Scenario | None,
        closing_rule: ClosingRule,
        seed: int = 0,
        sample_index: int = 0,
        **model: Any,
    ) -> CaptureOutcome:
        """A simulator (:data:`reliability.runners.Simulator`) that returns the direct run's
        outcome; the model keywords (config, uncertainty) are those of the direct runs."""
        return outcomes[(seed, sample_index)]

    machinery_s = timed_estimate(replay)[1]
    machinery_fraction = machinery_s / direct_wall
    print(
        f"  machinery alone      : {machinery_s * 1e3:7.1f} ms for {runs} runs = "
        f"{100 * machinery_fraction:.2f}% of the direct loop"
    )
    print(f"  identical outcomes   : {identical}")

    report = {
        "machine": describe_machine(),
        "preset": label,
        "runs": runs,
        "direct": {"wall_s": direct_wall, "runs_per_hour": per_hour["direct"]},
        "runners": results,
        "parallel_efficiency_2_workers": efficiency,
        "machine_two_process_scaling": ceiling,
        "loky_pool_startup_s": loky_startup,
        "machinery_overhead_fraction": machinery_fraction,
        "overhead": {
            "estimate_with_store_wall_s": est_wall,
            "fraction_per_run": overhead,
            "ms_per_run": (est_wall - direct_wall) / runs * 1e3,
        },
        "identical": identical,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=1))
    print(f"wrote {args.out}")
    return 0 if identical else 1


if __name__ == "__main__":
    sys.exit(main())
