"""Throughput of capture runs, as ratios against baselines measured in the same process.

Prints and writes JSON (``benchmarks/results/simulate.json`` by default) with:

- ``simulate``: physics steps/s and real-time factor of a full run through
  :class:`capture.sim.CaptureSim` (nominal scenario, noise off, close at the default time)
  with the default model;
- ``bare_mj_step``: steps/s of a bare Python loop of ``mujoco.mj_step(model, data)`` over the
  same compiled model and initial state, replaying the same drawstring trigger and pair locks
  at the same steps (so the physics is identical: ``same_final_state``), without our event
  logic, and the ratio ``simulate / bare`` (1 = our event loop costs nothing);
- ``batch``: total steps/s of ``simulate_batch`` on 1 and 2 threads over the same runs, and
  the 2-vs-1 thread scaling.

Run it on an otherwise idle machine:

    python benchmarks/bench_simulate.py [--quick]

**Against another revision** (``--against REF``, a git revision): times today's capture and
REF's, each in a worker process of its own physics (REF's ``capture/`` from ``git archive``
under ``benchmarks/.ref/<sha>/``, run with a virtual environment holding REF's pinned
``mujoco``, built once under ``benchmarks/.ref/`` when it differs from the installed one),
alternating the two capture by capture (ABBA order), and prints CPU-seconds per simulated
second for both on the nominal capture (no noise) and on ``--doe`` DoE captures (Table 5
noise), and their ratio new/old::

    python benchmarks/bench_simulate.py --against fbf2274 [--doe 10] [--close-time-s 24]
"""

from __future__ import annotations

import argparse
import io
import json
import os
import re
import subprocess
import sys
import tarfile
import time
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from benchmark_machine import describe_machine  # benchmarks/ is on sys.path as the script's dir

from capture.batch import simulate_batch
from capture.config import CaptureConfig, contact_preset
from capture.runspec import RunSpec
from capture.scenario import Scenario
from capture.sim import CaptureSim
from capture.uncertainty import UncertaintyModel
from studies.cli import DEFAULT_CLOSE_TIME_S


def bench_simulate(config: CaptureConfig, close_time_s: float) -> tuple[dict[str, float], Any]:
    """A full noise-free run through :class:`CaptureSim` (our event loop), timed."""
    sim = CaptureSim(config, UncertaintyModel.none())
    sim.reset(Scenario.nominal(), seed=0)
    t0 = time.perf_counter()
    sim.advance(close_time_s)
    sim.trigger_close()
    while not sim.done:
        sim.advance(1.0)
    wall = time.perf_counter() - t0
    steps = sim.run.step
    return (
        {
            "steps": steps,
            "wall_s": wall,
            "steps_per_s": steps / wall,
            "real_time_factor": sim.time_s / wall,
        },
        sim,
    )


def bench_bare(config: CaptureConfig, close_time_s: float, reference: Any) -> dict[str, Any]:
    """A bare ``mj_step`` loop over the same model and initial state, replaying the reference
    run's closing trigger and pair locks at the same steps (so the physics is the same), without
    any of our per-event Python (observations, lock checks, divergence checks)."""
    sim = CaptureSim(config, UncertaintyModel.none())
    sim.reset(Scenario.nominal(), seed=0)
    model, data = sim._physics.model, sim._physics.data
    dt = config.sim.timestep_s
    run = reference.run
    steps = int(run.step)
    close_step = round(close_time_s / dt)
    pulls = sim.index.pair_actuator_ids
    locks: dict[int, list[int]] = {}
    for p in range(len(run.locked)):
        if run.locked[p]:
            locks.setdefault(round(run.lock_time_s[p] / dt), []).append(p)
    eq_ids = sim.index.pair_equality_ids
    t0 = time.perf_counter()
    for i in range(steps):
        if i == close_step:
            data.ctrl[pulls] = 1.0
        for p in locks.get(i, ()):
            model.eq_data[eq_ids[p], 0:3] = 0.0
            model.eq_data[eq_ids[p], 3:6] = run.lock_gap_m[p]
            data.eq_active[eq_ids[p]] = 1
            data.ctrl[pulls[p]] = 0.0
        mujoco.mj_step(model, data)
    wall = time.perf_counter() - t0
    same = bool(np.array_equal(data.qpos, reference._physics.data.qpos))
    return {"steps": steps, "wall_s": wall, "steps_per_s": steps / wall, "same_final_state": same}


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


REPO = Path(__file__).resolve().parent.parent
REF_DIR = REPO / "benchmarks" / ".ref"
WORKER = Path(__file__).resolve().parent / "capture_cost_worker.py"


def ref_checkout(ref: str) -> tuple[Path, str]:
    """REF's ``capture/`` and ``pyproject.toml`` under ``benchmarks/.ref/<sha12>/`` (built once
    with ``git archive``); returns the folder and the full commit id."""
    sha = subprocess.run(
        ["git", "-C", str(REPO), "rev-parse", "--verify", f"{ref}^{{commit}}"],
        capture_output=True,
        text=True,
        check=False,
    )
    if sha.returncode != 0:
        raise SystemExit(f"bench_simulate: --against {ref!r} is not a git revision of {REPO}")
    commit = sha.stdout.strip()
    root = REF_DIR / commit[:12]
    if not (root / "capture" / "sim.py").is_file():
        archive = subprocess.run(
            [
                "git",
                "-C",
                str(REPO),
                "archive",
                "--format=tar",
                commit,
                "capture",
                "pyproject.toml",
            ],
            capture_output=True,
            check=True,
        ).stdout
        root.mkdir(parents=True, exist_ok=True)
        with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
            tar.extractall(root, filter="data")
    return root, commit


def mujoco_pin(pyproject: Path) -> str:
    """The exact ``mujoco==X`` a revision's pyproject pins."""
    found = re.search(r'"mujoco==([^"]+)"', pyproject.read_text())
    if found is None:
        raise SystemExit(f"bench_simulate: {pyproject} pins no exact mujoco version")
    return found.group(1)


def interpreter_for(mujoco_version: str) -> str:
    """A Python whose ``mujoco`` is ``mujoco_version``: this one, or a venv built once."""
    if mujoco_version == mujoco.__version__:
        return sys.executable
    venv = REF_DIR / f"venv-mujoco-{mujoco_version}"
    python = venv / "bin" / "python"
    if not python.exists():
        print(f"building {venv} (mujoco=={mujoco_version}, numpy, scipy)", file=sys.stderr)
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
        subprocess.run(
            [
                str(python),
                "-m",
                "pip",
                "install",
                "--quiet",
                f"mujoco=={mujoco_version}",
                f"numpy=={np.__version__}",
                "scipy",
            ],
            check=True,
        )
    return str(python)


class CostWorker:
    """A :mod:`capture_cost_worker` process over one tree (its physics)."""

    def __init__(self, python: str, tree: Path) -> None:
        env = dict(os.environ, PYTHONPATH=str(tree))
        self.proc = subprocess.Popen(
            [python, str(WORKER)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            env=env,
            text=True,
            cwd=str(tree),
        )

    def run(self, request: dict[str, Any]) -> dict[str, Any]:
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write(json.dumps(request) + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise SystemExit("bench_simulate: a capture worker died (see its error above)")
        return dict(json.loads(line))

    def close(self) -> None:
        if self.proc.stdin is not None:
            self.proc.stdin.close()
        self.proc.wait(timeout=60)


def _cost(replies: list[dict[str, Any]]) -> dict[str, float]:
    cpu = sum(r["cpu_s"] for r in replies)
    sim = sum(r["sim_s"] for r in replies)
    return {"captures": len(replies), "cpu_s": cpu, "sim_s": sim, "cpu_s_per_sim_s": cpu / sim}


def bench_against(ref: str, n_doe: int, close_time_s: float, doe_seed: int) -> dict[str, Any]:
    """Today's capture against REF's, alternated capture by capture (see the module doc)."""
    from capture.scenario import DoESampler

    tree, commit = ref_checkout(ref)
    old_python = interpreter_for(mujoco_pin(tree / "pyproject.toml"))
    sides = {"old": CostWorker(old_python, tree), "new": CostWorker(sys.executable, REPO)}
    cases: list[tuple[str, dict[str, Any]]] = [
        (
            "nominal",
            {
                "scenario": Scenario.nominal().to_dict(),
                "close_time_s": close_time_s,
                "seed": 0,
                "sample_index": 0,
                "noise": False,
            },
        )
    ]
    sampler = DoESampler()
    for i in range(n_doe):
        scenario = sampler.scenario_for_run(doe_seed, i)
        cases.append(
            (
                "doe",
                {
                    "scenario": scenario.to_dict(),
                    "close_time_s": close_time_s,
                    "seed": doe_seed,
                    "sample_index": i,
                    "noise": True,
                },
            )
        )
    replies: dict[str, dict[str, list[dict[str, Any]]]] = {
        side: {"nominal": [], "doe": []} for side in sides
    }
    try:
        for k, (kind, request) in enumerate(cases):
            order = ("old", "new") if k % 2 == 0 else ("new", "old")
            for side in order:
                replies[side][kind].append(sides[side].run(request))
            print(
                f"{kind} capture {k}: "
                + ", ".join(
                    f"{s} {replies[s][kind][-1]['cpu_s']:.1f} s CPU" for s in ("old", "new")
                ),
                file=sys.stderr,
                flush=True,
            )
    finally:
        for worker in sides.values():
            worker.close()
    out: dict[str, Any] = {"against": {"ref": ref, "commit": commit}, "close_time_s": close_time_s}
    for kind in ("nominal", "doe"):
        old, new = _cost(replies["old"][kind]), _cost(replies["new"][kind])
        same = [
            a["cqi"] == b["cqi"]
            for a, b in zip(replies["old"][kind], replies["new"][kind], strict=True)
        ]
        out[kind] = {
            "old": {**old, "mujoco": replies["old"][kind][0]["mujoco"]},
            "new": {**new, "mujoco": replies["new"][kind][0]["mujoco"]},
            "ratio_new_to_old": new["cpu_s_per_sim_s"] / old["cpu_s_per_sim_s"],
            "same_cqi": f"{sum(same)}/{len(same)}",
        }
    return out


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
    p.add_argument(
        "--contact",
        default="default",
        help="contact preset (capture.config.contact_preset); 'knots-only' is the model "
        "without thread collision, to price the thread skin",
    )
    p.add_argument(
        "--against",
        metavar="REF",
        help="time today's capture against git revision REF's, alternately (see above)",
    )
    p.add_argument("--doe", type=int, default=10, help="DoE captures with --against (default 10)")
    p.add_argument(
        "--close-time-s", type=float, default=24.0, help="close time with --against (default 24)"
    )
    p.add_argument("--doe-seed", type=int, default=7, help="DoE study seed with --against")
    args = p.parse_args(argv)
    if args.against:
        result = {
            "machine": describe_machine(),
            **bench_against(args.against, args.doe, args.close_time_s, args.doe_seed),
        }
        out = args.out if args.out != p.get_default("out") else args.out.with_name("against.json")
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(result, indent=1) + "\n")
        print(json.dumps(result, indent=1))
        return 0
    config = CaptureConfig(contact=contact_preset(args.contact))
    close = DEFAULT_CLOSE_TIME_S
    if args.quick:
        from dataclasses import replace

        config = replace(config, closing=replace(config.closing, capture_window_s=3.0))
        close = 2.0
    sim, reference = bench_simulate(config, close)
    bare = bench_bare(config, close, reference)
    result = {
        "machine": describe_machine(),
        "preset": "quick" if args.quick else "default (full net, nominal, close at default)",
        "contact": args.contact,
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
