"""``tethernet sensitivity``: Sobol / Morris indices of CQI and success (SALib)."""

from __future__ import annotations

import argparse
import math

from studies.cli import options
from studies.cli.options import UserError

__all__ = ["COMMAND"]


#: The widest noise a sensitivity design may range over, in seed Table 5 margins.
MAX_NOISE_SCALE = 10.0


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``tethernet sensitivity``."""
    options.add_close_time_option(p)
    p.add_argument("--method", choices=("sobol", "morris"), default="sobol", help="SALib method")
    p.add_argument(
        "--n-base",
        type=int,
        default=64,
        help="Sobol base samples N (a power of two; runs N*(D+2), N*(2D+2) with "
        "--second-order) or Morris trajectories (runs N*(D+1))",
    )
    p.add_argument(
        "--max-runs", type=int, default=5000, help="refuse a design that needs more runs"
    )
    p.add_argument(
        "--factors",
        default=None,
        metavar="NAMES",
        help="comma-separated factors (default all): distance_m, orientation_rad[0], "
        "angular_velocity_rad_s[1], angular_velocity_rad_s[2], noise.target_orientation, "
        "noise.target_angular_velocity, noise.corner_position, noise.target_position, "
        "noise.launch_velocity, noise.close_delay",
    )
    p.add_argument(
        "--noise-scale-max",
        type=float,
        default=2.0,
        help="noise factors range over 0 to this times the seed Table 5 margin",
    )
    p.add_argument("--second-order", action="store_true", help="also second-order Sobol indices")
    options.add_scenario_options(p, doe=False)
    options.add_seed_option(p)
    options.add_runner_options(p, default_backend=None)
    options.add_model_options(p)
    p.add_argument("--json", action="store_true", help="print the indices as JSON")
    options.add_progress_option(p)


def run(args: argparse.Namespace) -> int:
    """``tethernet sensitivity``: SALib indices; returns the exit status."""
    import importlib.util

    from reliability.context import MonteCarlo
    from reliability.sensitivity import SensitivitySettings, default_factors, sensitivity

    if importlib.util.find_spec("SALib") is None:
        raise UserError("tethernet sensitivity needs SALib: pip install 'tethernet[sensitivity]'")
    if args.seed < 0:
        raise UserError(f"--seed = {args.seed} must be >= 0")
    if not (math.isfinite(args.noise_scale_max) and 0 < args.noise_scale_max <= MAX_NOISE_SCALE):
        raise UserError(
            f"--noise-scale-max = {args.noise_scale_max} is outside the allowed range "
            f"(0, {MAX_NOISE_SCALE:g}] (times the seed Table 5 margins)"
        )
    if args.second_order and args.method != "sobol":
        raise UserError(
            f"--second-order applies to --method sobol only (Morris has no second-order "
            f"indices), got --method {args.method}"
        )
    options.check_runner_options(args)
    config, uncertainty = options.load_model(args, args.close_time_s)
    try:  # the widest noise the design asks for is still a noise model
        uncertainty.scaled(args.noise_scale_max)
    except ValueError as err:
        raise UserError(f"--noise-scale-max = {args.noise_scale_max}: {err}") from None
    defaults = {f.name: f for f in default_factors(noise_scale=(0.0, args.noise_scale_max))}
    if args.factors is None:
        factors = tuple(defaults.values())
    else:
        names = [n.strip() for n in args.factors.split(",") if n.strip()]
        unknown = [n for n in names if n not in defaults]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise UserError(f"--factors: {', '.join(twice)} given more than once")
        if unknown or not names:
            raise UserError(
                f"--factors: unknown factor(s) {unknown}; allowed: {', '.join(defaults)}"
            )
        factors = tuple(defaults[n] for n in names)
    noise_factors = [f.name for f in factors if f.is_noise]
    if args.no_noise and noise_factors:
        raise UserError(
            f"--no-noise makes the noise factors {noise_factors} inert; leave it out or give "
            "scenario --factors only"
        )
    scenario_factors = {f.name for f in factors if not f.is_noise}
    fixed = {
        "distance_m": args.distance_m,
        "orientation_rad[0]": args.orientation_rad,
        "angular_velocity_rad_s[1]": args.angular_velocity_rad_s,
        "angular_velocity_rad_s[2]": args.angular_velocity_rad_s,
    }
    clash = sorted(n for n in scenario_factors if fixed[n] is not None)
    if clash:
        raise UserError(f"factor(s) {clash} vary over seed Table 4; do not also fix them")
    options.check_count("--max-runs", args.max_runs)
    options.check_count("--n-base", args.n_base, minimum=2)
    with options.make_runner(args) as runner:
        res = sensitivity(
            args.close_time_s,
            factors,
            SensitivitySettings(
                method=args.method,
                n_base=args.n_base,
                max_runs=args.max_runs,
                seed=args.seed,
                calc_second_order=args.second_order,
            ),
            mc=MonteCarlo(
                config=config,
                uncertainty=uncertainty,
                runner=runner,
            ),
            base_scenario=options.fixed_scenario(args),
            progress=options.show_progress(args),
        )
    options.print_result(args, res)
    return 0


#: ``tethernet sensitivity``.
COMMAND = options.Command(
    "sensitivity",
    help="Sobol / Morris sensitivity of CQI and success to noise and scenario",
    description=(
        "Global sensitivity (SALib) of the CQI and of success, for a fixed close time, to "
        "the seed Table 4 scenario variables (over their ranges) and the seed Table 5 noise "
        "margins (scale factors on each margin group). Sobol gives first- and total-order "
        "indices with 95% intervals; Morris is the cheap screen. The design's run count "
        "is checked against --max-runs before anything runs."
    ),
    add_arguments=add_arguments,
    run=run,
)
