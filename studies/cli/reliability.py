"""``tethernet reliability``: Monte Carlo estimate of P[success] of a fixed close time."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from capture.validation import MAX_RUNS
from studies.cli import options
from studies.cli.options import UserError

__all__ = ["COMMAND"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``tethernet reliability``."""
    options.add_close_time_option(p)
    options.add_scenario_options(p, doe=True)
    options.add_runs_option(p, 100, "number of runs (first checkpoint with --target-halfwidth)")
    options.add_seed_option(p)
    options.add_runner_options(p)
    p.add_argument(
        "--store",
        type=Path,
        default=None,
        metavar="FILE.sqlite",
        help="SQLite result store: skip runs already stored, save runs as they finish",
    )
    p.add_argument(
        "--study",
        default="default",
        help="study name in the store (a name stored with another configuration is refused)",
    )
    p.add_argument(
        "--target-halfwidth",
        type=float,
        default=None,
        help="sequential: add batches until the 95%% Wilson half-width is at most this",
    )
    p.add_argument(
        "--max-n",
        type=int,
        default=None,
        help="most runs of a sequential study (default: enough for the target at any p)",
    )
    p.add_argument(
        "--batch-size",
        type=int,
        default=None,
        help="runs per runner call without a store; sequential checkpoint step; default 20",
    )
    options.add_model_options(p)
    p.add_argument("--json", action="store_true", help="print the estimate as JSON")
    p.add_argument(
        "--records", action="store_true", help="with --json, include every run's outcome"
    )
    options.add_progress_option(p)


def keeps_runs(args: argparse.Namespace) -> bool:
    """With --store, every run is stored as it finishes: a rerun continues."""
    return args.store is not None


#: The smallest --target-halfwidth: its worst case (p = 1/2, 95%) needs ~960,000 runs, just
#: under MAX_RUNS, so the sequential study's limit never passes MAX_RUNS without --max-n.
MIN_HALFWIDTH = 1e-3


def run(args: argparse.Namespace) -> int:
    """``tethernet reliability``: a Monte Carlo estimate; returns the exit status."""
    from capture.config import PRESET_NODES_PER_SIDE, is_reduced_preset
    from capture.scenario import DoESampler
    from reliability.context import MonteCarlo
    from reliability.estimate import estimate

    options.check_count("--n", args.n)
    options.check_count("--seed", args.seed, minimum=0, maximum=2**63 - 1)
    if args.max_n is not None and args.target_halfwidth is None:
        raise UserError(
            f"--max-n = {args.max_n} only applies with --target-halfwidth (sequential estimation)"
        )
    h = args.target_halfwidth
    if h is not None and not (math.isfinite(h) and MIN_HALFWIDTH <= h < 0.5):
        raise UserError(
            f"--target-halfwidth = {h} is outside the allowed range [{MIN_HALFWIDTH:g}, 0.5) "
            f"(a smaller one can need more than MAX_RUNS = {MAX_RUNS:,} runs)"
        )
    if args.max_n is not None:
        options.check_count("--max-n", args.max_n, minimum=args.n)
    if args.batch_size is not None:
        options.check_count("--batch-size", args.batch_size)
    if args.study is not None and not args.study.strip():
        raise UserError(f"--study = {args.study!r} must be a non-empty name")
    options.check_runner_options(args)
    if args.records and not args.json:
        raise UserError("--records only applies with --json")
    given = options.given_scenario_options(args)
    if args.doe and given:
        raise UserError(f"--doe draws the scenarios; do not also give {', '.join(given)}")
    config, uncertainty = options.load_model(args, args.close_time_s)
    scenarios = DoESampler() if args.doe else options.fixed_scenario(args)
    if args.store is not None:
        from reliability.store import check_store_path

        check_store_path(args.store)
    with options.make_runner(args) as runner:
        est = estimate(
            args.close_time_s,
            scenarios,
            args.n,
            args.seed,
            mc=MonteCarlo(
                config=config,
                uncertainty=uncertainty,
                runner=runner,
                store=args.store,
                study=args.study,
            ),
            target_halfwidth=args.target_halfwidth,
            max_n=args.max_n,
            batch_size=args.batch_size,
            progress=options.show_progress(args),
        )
    if args.json:
        options.print_json(est.to_dict(include_records=args.records))
    else:
        print(est)
        if is_reduced_preset(args.preset):
            n = PRESET_NODES_PER_SIDE[args.preset]
            print(f"  ({args.preset} {n}x{n} preset: a reduced model, not the paper's)")
    return 0


#: ``tethernet reliability``.
COMMAND = options.Command(
    "reliability",
    help="estimate the capture success probability of a fixed close time",
    description=(
        "Monte Carlo estimate of P[success] (CQI < 2 with the target enclosed) of closing "
        "at a fixed time, with 95% Clopper-Pearson and Wilson intervals, the CQI-only "
        "rate, CQI statistics with bootstrap intervals and the locked-pair histogram. Run i "
        "uses sample index i: its noise (and with --doe its scenario) is fixed by (seed, i), "
        "so two close times with the same seed are evaluated on the same draws. With "
        "--store, finished runs are saved as they complete and a re-run resumes."
    ),
    add_arguments=add_arguments,
    run=run,
    keeps_runs=keeps_runs,
)
