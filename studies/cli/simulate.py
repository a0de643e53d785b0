"""``tethernet simulate``: one capture, its outcome, optionally its trajectory and a rendering."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from studies.cli import options
from studies.cli.options import UserError

if TYPE_CHECKING:
    from capture.records import CaptureOutcome

__all__ = ["COMMAND"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``tethernet simulate``."""
    options.add_scenario_options(p, doe=False)
    p.add_argument(
        "--allow-extrapolation",
        action="store_true",
        help="accept a scenario outside seed Table 4's ranges",
    )
    close = p.add_mutually_exclusive_group()
    options.add_close_time_option(close)
    close.add_argument(
        "--never-close", action="store_true", help="never command closing (always a failure)"
    )
    options.add_seed_option(p)
    p.add_argument(
        "--sample-index",
        type=int,
        default=0,
        help="index of this run in its study; with --seed it fixes every noise draw",
    )
    options.add_model_options(p)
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
    p.add_argument(
        "--render",
        type=Path,
        default=None,
        metavar="FILE",
        help="also draw the run: FILE.gif or FILE.mp4 (animation; .mp4 needs imageio and "
        "imageio-ffmpeg) or FILE.png (filmstrip of frames side by side with time labels)",
    )
    p.add_argument(
        "--render-frames",
        type=int,
        default=None,
        metavar="N",
        help="number of frames, evenly spaced from launch to the end of the run "
        "(default: 48 for an animation, 6 for a filmstrip)",
    )
    p.add_argument(
        "--render-backend",
        choices=("auto", "mujoco", "matplotlib"),
        default="auto",
        help="'mujoco' = MuJoCo offscreen OpenGL (EGL/OSMesa), 'matplotlib' = no GL needed, "
        "'auto' = mujoco if an offscreen GL context can be made, else matplotlib",
    )
    p.add_argument(
        "--render-size",
        type=int,
        nargs=2,
        metavar=("W", "H"),
        default=(640, 480),
        help="frame size in pixels",
    )
    p.add_argument(
        "--render-view",
        choices=("side", "behind"),
        default="side",
        help="camera: three-quarter side view of the flight, or from behind the chaser",
    )
    p.add_argument("--render-fps", type=float, default=12.0, help="playback rate of an animation")


def _summary(outcome: CaptureOutcome) -> str:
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


def run(args: argparse.Namespace) -> int:
    """``tethernet simulate``: one capture; returns the exit status."""
    from capture.render import RenderError, check_output_path, render_frames, save_render
    from capture.runspec import RunSpec
    from capture.sim import compiled_model, simulate_recorded

    if args.seed < 0 or args.sample_index < 0:
        raise UserError(
            f"--seed = {args.seed} and --sample-index = {args.sample_index} must be >= 0"
        )
    if not (math.isfinite(args.record_interval_s) and args.record_interval_s > 0):
        raise UserError(f"--record-interval-s = {args.record_interval_s} must be > 0")
    config, uncertainty = options.load_model(args)
    scenario = options.fixed_scenario(args, allow_extrapolation=args.allow_extrapolation)
    rule = None if args.never_close else args.close_time_s
    if rule is not None:
        options.check_close_time(rule, config)
    if args.save_trajectory is not None:
        # numpy adds .npz to a name without it: name (and later print) the file it writes
        traj = args.save_trajectory
        if traj.suffix != ".npz":
            args.save_trajectory = traj.with_name(traj.name + ".npz")
        parent = args.save_trajectory.parent
        if not parent.is_dir():
            raise UserError(f"--save-trajectory: directory {parent} does not exist")
        if args.save_trajectory.is_symlink() or args.save_trajectory.is_dir():
            raise UserError(
                f"--save-trajectory: {args.save_trajectory} is a symbolic link or a folder"
            )
    render_suffix: str | None = None
    if args.render is None:
        if args.render_frames is not None:
            raise UserError("--render-frames only applies with --render")
    else:
        try:
            render_suffix = check_output_path(args.render)
        except RenderError as err:
            raise UserError(f"--render: {err}") from err
        if args.render_frames is not None and not 1 <= args.render_frames <= 10_000:
            raise UserError(f"--render-frames = {args.render_frames} must be in 1-10000")
        w, h = args.render_size
        if not (8 <= w <= 8192 and 8 <= h <= 8192):
            raise UserError(f"--render-size = {w} {h} must be 8-8192 px each")
        if not (math.isfinite(args.render_fps) and args.render_fps > 0):
            raise UserError(f"--render-fps = {args.render_fps} must be > 0")
    record_interval_s = args.record_interval_s if args.save_trajectory else None
    rendered = None
    if render_suffix is None:
        outcome, trajectory, index = simulate_recorded(
            scenario,
            rule,
            args.seed,
            args.sample_index,
            config=config,
            uncertainty=uncertainty,
            record_interval_s=record_interval_s,
        )
    else:
        default_frames = 6 if render_suffix == ".png" else 48
        try:
            # The same run as simulate_recorded (same seed, same outcome), drawn as it goes.
            rendered = render_frames(
                RunSpec(scenario, rule, args.seed, args.sample_index, config, uncertainty),
                n_frames=args.render_frames or default_frames,
                size_px=(args.render_size[0], args.render_size[1]),
                backend=args.render_backend,
                view=args.render_view,
                record_interval_s=record_interval_s,
            )
        except RenderError as err:
            raise UserError(f"--render: {err}") from err
        outcome, trajectory = rendered.outcome, rendered.trajectory
        index = compiled_model(config)[1]
    if args.save_trajectory is not None and trajectory is not None:
        try:
            trajectory.save_npz(args.save_trajectory, index.node_masses_kg, config)
        except OSError as err:
            raise UserError(f"cannot write {args.save_trajectory}: {err.strerror}") from err
    if rendered is not None:
        try:
            save_render(rendered, args.render, fps=args.render_fps)
        except (RenderError, OSError) as err:
            raise UserError(f"cannot write {args.render}: {err}") from err
    if args.json:
        options.print_json(outcome.to_dict())
    else:
        print(_summary(outcome))
        if args.save_trajectory is not None:
            print(f"  trajectory       : {args.save_trajectory}")
    if rendered is not None:
        what = "filmstrip" if render_suffix == ".png" else "animation"
        note = (
            f"  render           : {args.render} ({what}, {len(rendered.frames)} frames, "
            f"{rendered.backend}{' ' + rendered.gl_platform if rendered.gl_platform else ''})"
        )
        print(note, file=sys.stderr if args.json else sys.stdout)
    return 0


#: ``tethernet simulate``.
COMMAND = options.Command(
    "simulate",
    help="run one capture and print its outcome",
    description=(
        "Run one tether-net capture: launch the net at a target on the +z axis, command "
        "closing at a fixed time (or never), and report the Capture Quality Index (CQI) "
        "20 s after closing starts. Success = CQI < 2 with at least 90% of the "
        "target's volume inside the net's convex hull."
    ),
    add_arguments=add_arguments,
    run=run,
)
