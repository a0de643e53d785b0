"""The 9 rules of the full reference on DoE runs: simulated one by one against through
counterfactual flights (issue 32, item 2), in CPU time, with every outcome checked.

The rules are those of `docs/results/full/report` (its DoE study: seed 100), rebuilt from the
committed files: the BO's fixed 24.15 s, the scenario-aware rule
(`baseline/scenario_aware.json`), the reliability-objective policy with median and sampled
actions and the seed-objective policy with median actions (their `best_model` files), and the
four state-blind controls (each policy's median close time as a fixed time, and a close time
drawn per run from the policy's close times over the report's 100 DoE runs, read from its
store).  Each rebuilt rule's id must equal the one in the report's store.

For each DoE run (alternating which way goes first), the 9 rules are simulated directly
(`capture.simulate`, one capture each) and evaluated on one `capture.flights.FlightRecord`;
every outcome must be bit-identical between the two and to the one in the report's store.
Prints thread-CPU seconds of both ways and their ratio; writes JSON
(`benchmarks/results/flights.json` by default)::

    python benchmarks/bench_flights.py [--n 20]

Each run's numbers are appended to a JSON-lines log as it finishes (``--runs-log``), and a
rerun skips the runs the log holds.
"""

from __future__ import annotations

import argparse
import json
import lzma
import sqlite3
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from benchmark_machine import describe_machine  # benchmarks/ is on sys.path as the script's dir

from capture import DoESampler, simulate
from capture.flights import FlightRecord, evaluate_rules
from capture.records import physics_record
from policy.rule import PolicyClosingRule
from reliability.controls import state_blind_controls
from surrogates.scenario_aware import ScenarioAwareCloseTime

FULL = Path(__file__).resolve().parent.parent / "docs" / "results" / "full"


def _report_store(tmp: Path) -> sqlite3.Connection:
    db = tmp / "report.sqlite"
    db.write_bytes(lzma.decompress((FULL / "report" / "runs.sqlite.xz").read_bytes()))
    return sqlite3.connect(db)


def rules_of_the_reference(conn: sqlite3.Connection) -> tuple[str, int, list[Any], list[str]]:
    """(study id, seed, the 9 rules, their stored ids) of the report's DoE study."""
    sid, desc = conn.execute(
        "SELECT study_id, config_json FROM studies WHERE name = 'compare:doe'"
    ).fetchone()
    seed = int(json.loads(desc)["seed"])

    def close_times(rule_id: str) -> list[float]:
        rows = conn.execute(
            "SELECT outcome_json FROM runs WHERE study_id = ? AND rule_id = ? "
            "ORDER BY sample_index",
            (sid, rule_id),
        )
        return [json.loads(r[0])["close_time_s"] for r in rows]

    policies = {}
    for folder in ("policy_reliability", "policy_seed"):
        for model in sorted((FULL / folder).glob("seed_*/best_model.safetensors")):
            rule = PolicyClosingRule(model, "median")
            policies[rule.rule_id] = model
    rules: list[Any] = [
        24.15,
        ScenarioAwareCloseTime.load(FULL / "baseline" / "scenario_aware.json"),
    ]
    for rule_id in ("policy:bec898d1e4f2:median", "policy:10738e27eccd:median"):
        median_rule = PolicyClosingRule(policies[rule_id], "median")
        times = close_times(rule_id)
        random_control, median_time = state_blind_controls(times)
        rules += [median_rule, random_control, median_time]
    rules.append(PolicyClosingRule(policies["policy:bec898d1e4f2:median"], "stochastic"))
    ids = [
        r if isinstance(r, str) else f"fixed:{r!r}" if isinstance(r, float) else r.rule_id
        for r in rules
    ]
    stored = {
        r[0] for r in conn.execute("SELECT DISTINCT rule_id FROM runs WHERE study_id = ?", (sid,))
    }
    missing = [i for i in ids if i not in stored]
    if missing:
        raise SystemExit(f"bench_flights: rebuilt rules not in the report's store: {missing}")
    return sid, seed, rules, ids


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument(
        "--n", type=int, default=20, help="DoE runs (sample indices 0 .. n-1; default 20)"
    )
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/flights.json"))
    p.add_argument(
        "--runs-log",
        type=Path,
        default=None,
        help="JSON-lines file of the runs measured so far (default OUT with .runs.jsonl): a "
        "rerun skips the runs it holds, so a long benchmark survives an interruption",
    )
    args = p.parse_args(argv)
    log = args.runs_log or args.out.with_suffix(".runs.jsonl")
    done: dict[int, dict[str, Any]] = {}
    if log.is_file():
        for line in log.read_text().splitlines():
            if line.strip():
                row = json.loads(line)
                done[int(row["run"])] = row
    log.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        conn = _report_store(Path(tmp))
        sid, seed, rules, ids = rules_of_the_reference(conn)
        for i in range(args.n):
            if i in done:
                continue
            scenario = DoESampler().scenario_for_run(seed, i)

            timed: dict[str, tuple[float, list[Any]]] = {}
            for way in ("direct", "flights") if i % 2 == 0 else ("flights", "direct"):
                c0 = time.thread_time()
                if way == "direct":
                    outs = [simulate(scenario, rule, seed, i) for rule in rules]
                else:
                    outs = evaluate_rules(FlightRecord(scenario, seed, i), rules)
                timed[way] = (time.thread_time() - c0, outs)
            identical = matches_store = 0
            for rid, a, b in zip(ids, timed["direct"][1], timed["flights"][1], strict=True):
                identical += a.physics_fields() == b.physics_fields()
                stored = json.loads(
                    conn.execute(
                        "SELECT outcome_json FROM runs WHERE study_id = ? AND rule_id = ? "
                        "AND sample_index = ?",
                        (sid, rid, i),
                    ).fetchone()[0]
                )
                fresh = json.loads(json.dumps(b.to_dict(), allow_nan=True))
                matches_store += physics_record(fresh) == physics_record(stored)
            row = {
                "run": i,
                "direct_cpu_s": timed["direct"][0],
                "flights_cpu_s": timed["flights"][0],
                "distinct_close_instants": len({o.close_time_s for o in timed["flights"][1]}),
                "identical": identical,
                "matches_store": matches_store,
            }
            with log.open("a") as f:
                f.write(json.dumps(row) + "\n")
            done[i] = row
            print(
                f"run {i}: direct {row['direct_cpu_s']:.1f} s, flights {row['flights_cpu_s']:.1f} "
                f"s CPU ({row['distinct_close_instants']} distinct close instants)",
                file=sys.stderr,
                flush=True,
            )
        conn.close()
    rows = [done[i] for i in range(args.n)]
    direct_cpu = sum(r["direct_cpu_s"] for r in rows)
    flights_cpu = sum(r["flights_cpu_s"] for r in rows)
    identical = sum(r["identical"] for r in rows)
    matches_store = sum(r["matches_store"] for r in rows)
    distinct = [r["distinct_close_instants"] for r in rows]
    result = {
        "machine": describe_machine(),
        "rules": ids,
        "doe_seed": seed,
        "runs": args.n,
        "direct_cpu_s": direct_cpu,
        "flights_cpu_s": flights_cpu,
        "ratio_flights_to_direct": flights_cpu / direct_cpu,
        "mean_distinct_close_instants": float(np.mean(distinct)),
        "outcomes_bit_identical": f"{identical}/{len(ids) * args.n}",
        "outcomes_equal_to_the_report_store": f"{matches_store}/{len(ids) * args.n}",
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
