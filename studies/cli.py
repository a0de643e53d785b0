"""The ``tethernet`` command line.

User errors (bad values, unreadable or malformed config files) end with a one-line message on
stderr and exit status 2; no traceback.  Every option is described in ``--help``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["DEFAULT_CLOSE_TIME_S", "build_parser", "main"]

#: The fixed close time the quick start uses: the centre of the window of close times that
#: captured the nominal target in the calibration sweep (docs/model.md).  The Bayesian
#: optimisation study replaces this with an optimised value.
DEFAULT_CLOSE_TIME_S = 16.0


class UserError(Exception):
    """An error in what the user asked for; reported in one line."""


def _add_simulate(sub: Any) -> None:
    p = sub.add_parser(
        "simulate",
        help="run one capture and print its outcome",
        description=(
            "Run one tether-net capture: launch the net at a target on the +z axis, command "
            "closing at a fixed time (or never), and report the Capture Quality Index (CQI) "
            "20 s after closing starts. Success = CQI < 2 with the target's centre of mass "
            "inside the net's convex hull."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument(
        "--distance-m",
        type=float,
        default=30.0,
        help="chaser-to-target centre-of-mass distance in m (seed Table 4: 25-35)",
    )
    p.add_argument(
        "--orientation-rad",
        type=float,
        nargs=3,
        metavar=("X", "Y", "Z"),
        default=(0.0, 0.0, 0.0),
        help="target Euler angles in rad, scipy 'xyz' (seed Table 4: [0,0,0]-[pi/2,0,0])",
    )
    p.add_argument(
        "--angular-velocity-rad-s",
        type=float,
        nargs=3,
        metavar=("X", "Y", "Z"),
        default=(0.0, 0.0, 0.0),
        help="target world-frame angular velocity in rad/s "
        "(seed Table 4: [0,-pi/18,-pi/18]-[0,pi/18,pi/18])",
    )
    p.add_argument(
        "--allow-extrapolation",
        action="store_true",
        help="accept a scenario outside seed Table 4's ranges",
    )
    close = p.add_mutually_exclusive_group()
    close.add_argument(
        "--close-time-s",
        type=float,
        default=DEFAULT_CLOSE_TIME_S,
        help="time at which closing is commanded, in s after launch (0-60)",
    )
    close.add_argument(
        "--never-close", action="store_true", help="never command closing (always a failure)"
    )
    p.add_argument("--seed", type=int, default=0, help="study seed (non-negative integer)")
    p.add_argument(
        "--sample-index",
        type=int,
        default=0,
        help="index of this run in its study; with --seed it fixes every noise draw",
    )
    p.add_argument(
        "--no-noise",
        action="store_true",
        help="switch off the seed Table 5 sensing/actuation noise and the closing delay",
    )
    p.add_argument(
        "--config",
        type=Path,
        default=None,
        help="TOML file overriding the model configuration (sections net, tether, chaser, "
        "target, closing, sim, cqi, uncertainty)",
    )
    p.add_argument(
        "--preset",
        choices=("full", "small"),
        default="full",
        help="model preset the config file starts from: 'full' = seed Table 1 17x17 net, "
        "'small' = 9x9 net for quick checks (not the paper's model)",
    )
    p.add_argument("--json", action="store_true", help="print the outcome as JSON")
    p.add_argument(
        "--save-trajectory",
        type=Path,
        default=None,
        metavar="FILE.npz",
        help="save time, node positions (T x nodes x 3), target pose and dimensions",
    )
    p.add_argument(
        "--record-interval-s",
        type=float,
        default=0.1,
        help="sampling interval of the saved trajectory in s",
    )
    p.set_defaults(func=_cmd_simulate)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tethernet",
        description=(
            "tethernet: reliability of tether-net capture of tumbling debris. "
            "Simulates a chaser shooting a net at a target in MuJoCo and measures the capture."
        ),
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    _add_simulate(sub)
    return parser


def _load_config(path: Path | None, preset_name: str) -> Any:
    from capture.config import CaptureConfig, preset

    base = preset(preset_name)
    return base if path is None else CaptureConfig.from_toml(path, base)


def _summary(outcome: Any) -> str:
    verdict = "SUCCESS" if outcome.success else "FAILURE"
    lines = [f"{verdict}  (success = CQI < 2 with the target enclosed by the net)"]
    close = (
        "never commanded"
        if outcome.close_time_s is None
        else f"commanded at {outcome.close_time_s:.3f} s, started at "
        f"{outcome.close_start_time_s:.3f} s"
    )
    lines.append(f"  closing          : {close}")
    if outcome.diverged:
        lines.append(f"  DIVERGED         : {outcome.diverged_reason}")
    else:
        lines.append(
            f"  CQI              : {outcome.cqi:.3f}  (volume {outcome.volume_term:.3f}"
            f" + area {outcome.area_term:.3f} + position {outcome.position_term:.3f})"
        )
        lines.append(f"  target enclosed  : {'yes' if outcome.target_contained else 'no'}")
        lines.append(f"  CQI-only verdict : {'success' if outcome.cqi_only_success else 'failure'}")
    lines.append(f"  locked pairs N_L : {outcome.n_locked} / 12")
    if outcome.premature:
        lines.append("  premature closing (seed Eq. 2): yes")
    lines.append(
        f"  simulated        : {outcome.end_time_s:.2f} s in {outcome.wall_time_s:.1f} s wall"
        f" ({outcome.end_time_s / max(outcome.wall_time_s, 1e-9):.2f}x real time)"
    )
    return "\n".join(lines)


def _cmd_simulate(args: argparse.Namespace) -> int:
    from capture.scenario import Scenario
    from capture.sim import simulate_recorded
    from capture.uncertainty import UncertaintyModel

    if args.seed < 0 or args.sample_index < 0:
        raise UserError(
            f"--seed = {args.seed} and --sample-index = {args.sample_index} must be >= 0"
        )
    if not (math.isfinite(args.record_interval_s) and args.record_interval_s > 0):
        raise UserError(f"--record-interval-s = {args.record_interval_s} must be > 0")
    config = _load_config(args.config, args.preset)
    scenario = Scenario(
        distance_m=args.distance_m,
        orientation_rad=tuple(args.orientation_rad),
        angular_velocity_rad_s=tuple(args.angular_velocity_rad_s),
        allow_extrapolation=args.allow_extrapolation,
    )
    rule = None if args.never_close else args.close_time_s
    if rule is not None:
        deadline = config.closing.close_deadline_s
        if not (math.isfinite(rule) and 0.0 <= rule <= deadline):
            raise UserError(
                f"--close-time-s = {rule} is outside the allowed range [0, {deadline:g}] s"
            )
    if args.save_trajectory is not None:
        parent = args.save_trajectory.parent
        if not parent.is_dir():
            raise UserError(f"--save-trajectory: directory {parent} does not exist")
    uncertainty = UncertaintyModel.none() if args.no_noise else config.uncertainty
    outcome, trajectory, index = simulate_recorded(
        scenario,
        rule,
        args.seed,
        args.sample_index,
        config=config,
        uncertainty=uncertainty,
        record_interval_s=args.record_interval_s if args.save_trajectory else None,
    )
    if args.save_trajectory is not None and trajectory is not None:
        try:
            trajectory.save_npz(args.save_trajectory, index.node_masses_kg, config)
        except OSError as err:
            raise UserError(f"cannot write {args.save_trajectory}: {err.strerror}") from err
    if args.json:
        print(json.dumps(outcome.to_dict(), allow_nan=True))
    else:
        print(_summary(outcome))
        if args.save_trajectory is not None:
            print(f"  trajectory       : {args.save_trajectory}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``tethernet`` console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        return int(args.func(args))
    except (UserError, ValueError) as err:
        # ConfigError is a ValueError; scenario/uncertainty validation raise ValueError.
        print(f"tethernet: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("tethernet: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
