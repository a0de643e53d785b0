"""``tethernet train``: PPO training of the closing policy (seed Table 6), resumable."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING, TypedDict

from studies.cli import options
from studies.cli.options import UserError

if TYPE_CHECKING:
    from policy.config import PolicyConfig

__all__ = ["COMMAND"]


def run(args: argparse.Namespace) -> int:
    """``tethernet train``; returns the exit status."""
    from policy.config import PolicyConfig

    if args.resume is not None and args.out is not None:
        raise UserError("give either --resume RUN_DIR or --out RUN_DIR, not both")
    if args.force and args.resume is not None:
        raise UserError("--force starts a run afresh: give it with --out, not --resume")
    for opt, value, most in (
        ("--total-steps", args.total_steps, MAX_TOTAL_STEPS),
        ("--envs", args.envs, MAX_ENVS),
        ("--seeds", args.seeds, MAX_SEEDS),
    ):
        if value is not None:
            options.check_count(opt, value, 1, most)
    config: PolicyConfig | None = None
    if args.config is not None or args.quick:  # --quick: the file's [quick] (policy/default.toml)
        config = PolicyConfig.from_toml(args.config, quick=args.quick)
    run_dir = args.resume if args.resume is not None else (args.out or Path("runs/policy"))
    _claim_run_dir(args, run_dir)
    try:
        return _train(args, config, run_dir)
    except KeyboardInterrupt:
        from policy.seeds import seed_dirs
        from policy.serialization import RESUME_JSON

        runs = [run_dir, *seed_dirs(run_dir).values()]
        if not any((r / RESUME_JSON).exists() for r in runs):
            raise  # interrupted before the first rollout: nothing to resume
        seeds = "" if args.seeds is None else f" --seeds {args.seeds}"
        print(
            "tethernet: interrupted; the last finished rollout's resume point is kept: "
            f"continue with tethernet train --resume {run_dir}{seeds}",
            file=sys.stderr,
        )
        return 130


#: Bounds of the command line's counts (a budget beyond them is a typo, not a study).
MAX_TOTAL_STEPS = 10**10
MAX_ENVS = 256
MAX_SEEDS = 100


def _claim_run_dir(args: argparse.Namespace, run_dir: Path) -> None:
    """The run folder, by the output-folder rules of every command
    (:mod:`capture.outputs`): a new run needs a new or empty folder or one a previous
    ``tethernet train`` wrote (``--force``: its files are removed first); a resumed run's
    folder is recorded in its marker when it has one."""
    from capture.outputs import check_output_dir, claim_output_dir, marker_command

    command = "tethernet train"
    if args.resume is None:
        claim_output_dir(check_output_dir(run_dir, command, force=args.force))
    elif run_dir.is_dir() and marker_command(run_dir) == command:
        claim_output_dir(check_output_dir(run_dir, command))


class _Budget(TypedDict):
    """The keywords that :func:`policy.train.train` and :func:`policy.seeds.train_seeds` take
    alike from the command line."""

    total_steps: int | None
    n_envs: int | None
    resume: bool
    progress_bar: bool


def _train(args: argparse.Namespace, config: PolicyConfig | None, run_dir: Path) -> int:
    from policy.train import train

    budget = _Budget(
        total_steps=args.total_steps,
        n_envs=args.envs,
        resume=args.resume is not None,
        progress_bar=not args.no_progress and sys.stderr.isatty(),
    )
    if args.seeds is not None:  # RUN_DIR/seed_<s> even for K = 1, so K can grow later
        from policy.seeds import train_seeds

        results = train_seeds(config, run_dir, args.seeds, **budget)
        for r in results:
            print(f"{r.run_dir}: {r.global_step:,} steps, {r.episodes:,} episodes")
        print("  select each seed: tethernet evaluate --select RUN_DIR/seed_<s>")
        return 0
    result = train(config, run_dir, **budget)
    print(f"run directory : {result.run_dir}")
    print(f"steps         : {result.global_step:,}  (reward stage {result.reward_stage})")
    print(f"episodes      : {result.episodes:,}")
    print(f"wall time     : {result.wall_time_s / 3600:.2f} h")
    print(f"checkpoints   : {len(result.checkpoints)} (last {result.checkpoints[-1].name})")
    if args.quick:
        print("  (--quick: small 9x9 net, compressed reward stages: a reduced run)")
    return 0


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``tethernet train``."""
    p.add_argument(
        "--config",
        type=Path,
        default=None,
        help="policy TOML ([env], [ppo], [train]); default policy/default.toml (seed Table 6)",
    )
    p.add_argument(
        "--total-steps",
        type=int,
        default=None,
        help="environment steps over all environments (default from the config: 1.5M, seed)",
    )
    p.add_argument(
        "--envs", type=int, default=None, help="parallel environments (default from config: 2)"
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="new run directory (default runs/policy): a new or empty folder, or one a "
        "previous `tethernet train` wrote (refused if it already holds a run); any other "
        "folder is refused",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="start afresh in a folder a previous tethernet command wrote: the files its "
        "marker lists as written by tethernet are removed first (nothing else)",
    )
    p.add_argument(
        "--resume",
        type=Path,
        default=None,
        metavar="RUN_DIR",
        help="continue the run in RUN_DIR from its last resume point (uses its config.toml; "
        "--total-steps may raise the budget)",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="a reduced run: the config's [quick] section over the rest (policy/default.toml: "
        "small 9x9 net, 8,192 steps, reward stages compressed to 1,024 / 2,048 / 4,096 steps)",
    )
    p.add_argument(
        "--seeds",
        type=int,
        default=None,
        metavar="K",
        help="train K independent seeds (train.seed, +1, ...) of the config, one after "
        "another, each in RUN_DIR/seed_<s> (policy.seeds); with --resume RUN_DIR the seeds "
        "there continue and any missing ones start with the first seed's stored config, so "
        "K can be raised later",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


#: ``tethernet train``.
COMMAND = options.Command(
    "train",
    help="train the closing policy with PPO (seed Table 6), resumable",
    description=(
        "Train the PPO closing policy on the capture environment (tethernet/Capture-v0) "
        "with the seed's staged reward. Writes a run directory with checkpoints (at every "
        "reward-stage boundary and every checkpoint_interval steps), progress.csv (one row "
        "per episode), TensorBoard logs (RUN_DIR/tb) and a resume point rewritten every "
        "rollout, so an interrupted run continues with --resume."
    ),
    add_arguments=add_arguments,
    run=run,
)
