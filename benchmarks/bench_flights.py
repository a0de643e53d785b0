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
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        conn = _report_store(Path(tmp))
        sid, seed, rules, ids = rules_of_the_reference(conn)
        direct_cpu = flights_cpu = 0.0
        identical = matches_store = 0
        distinct = []
        for i in range(args.n):
            scenario = DoESampler().scenario_for_run(seed, i)

            timed: dict[str, tuple[float, list[Any]]] = {}
            for way in ("direct", "flights") if i % 2 == 0 else ("flights", "direct"):
                c0 = time.thread_time()
                if way == "direct":
                    outs = [simulate(scenario, rule, seed, i) for rule in rules]
                else:
                    outs = evaluate_rules(FlightRecord(scenario, seed, i), rules)
                timed[way] = (time.thread_time() - c0, outs)
            direct_cpu += timed["direct"][0]
            flights_cpu += timed["flights"][0]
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
            distinct.append(len({o.close_time_s for o in timed["flights"][1]}))
            print(
                f"run {i}: direct {timed['direct'][0]:.1f} s, flights {timed['flights'][0]:.1f} s "
                f"CPU ({distinct[-1]} distinct close instants)",
                file=sys.stderr,
                flush=True,
            )
        conn.close()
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
