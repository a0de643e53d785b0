"""Options shared by the ``tethernet`` commands, and the one way a command is declared.

Every command module ends with its :class:`Command` (``COMMAND``: name, ``--help`` texts,
options, what it does, whether it stores its runs); :data:`studies.cli.COMMANDS` registers
them all with :meth:`Command.register`.  Every study command gets the same runner options from
:func:`add_runner_options`; the commands that read a settings file (``baseline``, ``design``,
``report``) take their defaults from its ``[runner]`` section (:func:`runner_overrides`), and
the two that only run a settings-file study into a report folder are
:func:`settings_study_command`.
"""

from __future__ import annotations

import argparse
import importlib
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Protocol, TypeVar

from capture.config import PRESETS
from capture.validation import MAX_RUNS, InputError
from studies.defaults import DEFAULT_CLOSE_TIME_S

if TYPE_CHECKING:
    from capture.config import CaptureConfig
    from capture.scenario import Scenario
    from capture.uncertainty import UncertaintyModel
    from reliability.runners import Runner

__all__ = [
    "MAX_SEED",
    "Command",
    "Options",
    "StudyHelpFormatter",
    "UserError",
    "add_model_options",
    "add_output_options",
    "add_runner_options",
    "add_runs_option",
    "add_scenario_options",
    "add_seed_option",
    "add_settings_options",
    "add_settings_study_options",
    "check_close_time",
    "check_count",
    "check_doe_options",
    "check_seed",
    "check_study_name",
    "fixed_scenario",
    "given_scenario_options",
    "load_config",
    "load_model",
    "make_runner",
    "print_json",
    "print_result",
    "run_settings_study",
    "runner_overrides",
    "settings_study_command",
    "show_progress",
]

#: Where options are added: a parser, or one of its (mutually exclusive) groups.
Options = argparse._ActionsContainer

#: The largest study seed (``numpy.random.SeedSequence`` takes any non-negative integer; a
#: seed past a signed 64-bit integer is a typo, and the stores keep it in one).
MAX_SEED = 2**63 - 1


class UserError(InputError):
    """An error in what the user asked for on the command line; reported in one line."""


class _Reducible(Protocol):
    """A study's settings: ``reduced`` when they are a cut-down (``--quick``) run."""

    @property
    def reduced(self) -> bool: ...


S = TypeVar("S", bound=_Reducible)
S_co = TypeVar("S_co", bound=_Reducible, covariant=True)
S_contra = TypeVar("S_contra", bound=_Reducible, contravariant=True)


class SettingsLoader(Protocol[S_co]):
    """A study's ``load_settings(path, quick=...)``: its TOML file (None: the default one)."""

    def __call__(self, path: Path | None = None, *, quick: bool = False) -> S_co: ...


class SettingsStudy(Protocol[S_contra]):
    """A settings-file study: ``run(settings, out_dir, force=...)`` writes its report folder."""

    def __call__(self, settings: S_contra, out_dir: Path, *, force: bool = False) -> object: ...


@dataclass(frozen=True)
class Command:
    """One ``tethernet`` command: what :data:`studies.cli.COMMANDS` registers.

    :param name: ``tethernet NAME``.
    :param help: one line, shown in ``tethernet --help``.
    :param description: the paragraph at the top of ``tethernet NAME --help``.
    :param add_arguments: adds the command's options to its parser.
    :param run: carries out the command with the parsed options; returns the exit status.
        User errors are :class:`capture.validation.InputError` (one line, status 2, by
        :func:`studies.cli.main`, as Ctrl-C is status 130).
    :param keeps_runs: whether with these options the command stores every run as it
        finishes, so that rerun unchanged it continues after Ctrl-C (the ``tethernet:
        interrupted`` line then says so): True (always), a function of the parsed options, or
        None (the command stores no runs).
    """

    name: str
    help: str
    description: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]
    keeps_runs: bool | Callable[[argparse.Namespace], bool] | None = None

    def register(
        self, sub: argparse._SubParsersAction[argparse.ArgumentParser]
    ) -> argparse.ArgumentParser:
        """Add ``tethernet NAME`` to the subparsers ``sub``: its ``--help`` texts (defaults
        shown, :class:`StudyHelpFormatter`), its options, and ``func`` (``run``) and
        ``keeps_runs`` (a function of the options, or None) in the parsed options."""
        p: argparse.ArgumentParser = sub.add_parser(
            self.name,
            help=self.help,
            description=self.description,
            formatter_class=StudyHelpFormatter,
        )
        self.add_arguments(p)
        keeps = _always if self.keeps_runs is True else self.keeps_runs or None
        p.set_defaults(func=self.run, keeps_runs=keeps)
        return p


def _always(args: argparse.Namespace) -> bool:
    """Every run is stored as it finishes: a rerun continues."""
    return True


def check_count(option: str, value: int, minimum: int = 1, maximum: int = MAX_RUNS) -> int:
    """A run count / seed option in range (``--n 10000000000`` is refused, not allocated)."""
    if value < minimum:
        raise UserError(f"{option} = {value} must be >= {minimum}")
    if value > maximum:
        cap = " (MAX_RUNS)" if maximum == MAX_RUNS else ""
        raise UserError(f"{option} = {value} must be <= {maximum:,}{cap}")
    return value


def check_seed(args: argparse.Namespace) -> int:
    """``--seed`` in [0, :data:`MAX_SEED`]."""
    return check_count("--seed", args.seed, minimum=0, maximum=MAX_SEED)


def check_study_name(args: argparse.Namespace) -> None:
    """``--study``, when given, is a non-empty name."""
    if args.study is not None and not args.study.strip():
        raise UserError(f"--study = {args.study!r} must be a non-empty name")


def check_doe_options(args: argparse.Namespace) -> list[str]:
    """The scenario options given (:func:`given_scenario_options`), refused with ``--doe``
    (which draws the scenarios)."""
    given = given_scenario_options(args)
    if args.doe and given:
        raise UserError(f"--doe draws the scenarios; do not also give {', '.join(given)}")
    return given


class _Printable(Protocol):
    """A result that prints itself and has a JSON form (``to_dict()``)."""

    def to_dict(self) -> object: ...


def print_json(obj: object) -> None:
    """Print ``obj`` as strict JSON (``null`` for NaN and infinities)."""
    from studies.outputs import dumps

    print(dumps(obj))


def print_result(args: argparse.Namespace, result: _Printable) -> None:
    """``result`` as JSON with ``--json`` (its ``to_dict()``), else its text."""
    if args.json:
        print_json(result.to_dict())
    else:
        print(result)


def runner_overrides(args: argparse.Namespace) -> dict[str, str | int | float]:
    """The runner fields the command line sets (options left at None keep the config's)."""
    names = ("backend", "workers", "scheduler", "scheduler_timeout_s")
    return {n: getattr(args, n) for n in names if getattr(args, n) is not None}


def study_settings(load: SettingsLoader[S], args: argparse.Namespace) -> S:
    """A study's settings: ``load(args.config, quick=args.quick)`` with the runner fields the
    command line sets (:func:`runner_overrides`) replaced."""
    settings = load(args.config, quick=args.quick)
    over = runner_overrides(args)
    return replace(settings, **over) if over else settings  # type: ignore[type-var]


def output_dir(args: argparse.Namespace, name: str, reduced: bool) -> Path:
    """``--out``, else ``./NAME`` (``./NAME-quick`` for reduced settings)."""
    if args.out is not None:
        return Path(args.out)
    return Path(f"{name}-quick" if reduced else name)


def add_output_options(p: Options, what: str, default: str) -> None:
    """--out DIR and --force (:mod:`capture.outputs`: a non-empty folder that is not a
    previous output is refused; --force removes only the files a tethernet marker lists)."""
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help=f"{what} directory (default: {default}); a non-empty folder that is not a "
        "previous output of this command is refused",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="take over an --out folder another tethernet command wrote (or start afresh in "
        "this one's): the files its marker lists as written by tethernet are removed first, "
        "nothing else (never a link, never a folder tethernet did not write)",
    )


class StudyHelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows defaults, except None ("not given"; the help text says what that means)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.default is None:
            return action.help
        return super()._get_help_string(action)


def add_settings_options(p: argparse.ArgumentParser, config_help: str, quick_help: str) -> None:
    """--config FILE and --quick of a study that reads a settings file (:func:`study_settings`).

    Its ``--help`` leaves defaults out: most of them come from the settings file, and
    argparse's placeholders would mislead."""
    p.formatter_class = argparse.HelpFormatter
    p.add_argument("--config", type=Path, default=None, help=config_help)
    p.add_argument("--quick", action="store_true", help=quick_help)


def add_settings_study_options(
    p: argparse.ArgumentParser, config_help: str, quick_help: str, out_default: str
) -> None:
    """The options of a study that reads a settings file and writes a report folder
    (``baseline``, ``design``): :func:`add_settings_options`, :func:`add_output_options` and
    :func:`add_runner_options` with the file's ``[runner]`` defaults."""
    add_settings_options(p, config_help, quick_help)
    add_output_options(p, "report", out_default)
    add_runner_options(p, from_config=True)


def run_settings_study(
    args: argparse.Namespace, name: str, load: SettingsLoader[S], run: SettingsStudy[S]
) -> int:
    """Run a settings-file study: ``run(settings, out_dir, force=args.force)`` with the
    settings of :func:`study_settings` and the folder of :func:`output_dir`; exit status 0."""
    settings = study_settings(load, args)
    run(settings, output_dir(args, name, settings.reduced), force=args.force)
    return 0


def settings_study_command(
    name: str, study: str, help: str, description: str, quick_help: str
) -> Command:
    """``tethernet NAME``: the settings-file study of module ``studies.NAME`` (imported when
    the command runs), its function ``study`` (``study(settings, out_dir, force=...)``) on
    its ``load_settings(--config, quick=--quick)`` with the runner options' overrides, into
    ``--out`` (default ``./NAME``, ``./NAME-quick`` for reduced settings).  Its runs are
    stored in OUT/runs.sqlite as they finish, so a rerun continues."""

    def add_arguments(p: argparse.ArgumentParser) -> None:
        add_settings_study_options(
            p,
            f"{name} TOML file (default: studies/{name}.toml)",
            quick_help,
            f"./{name}, or ./{name}-quick with --quick",
        )

    def run(args: argparse.Namespace) -> int:
        module = importlib.import_module(f"studies.{name}")
        return run_settings_study(args, name, module.load_settings, getattr(module, study))

    add_arguments.__doc__ = f"The options of ``tethernet {name}``."
    run.__doc__ = f"``tethernet {name}``: :func:`studies.{name}.{study}`; the exit status."
    return Command(name, help, description, add_arguments, run, keeps_runs=True)


def add_runner_options(
    p: Options, default_backend: str | None = "batch", *, from_config: bool = False
) -> None:
    """--backend, --workers, --scheduler, --scheduler-timeout-s: the same four options on every
    study command.  ``from_config``: every default is the settings file's ``[runner]``
    section (:func:`runner_overrides` gives what the command line changes)."""
    default_help = (
        " (default: the config's [runner] section)"
        if from_config
        else ""
        if default_backend is not None
        else " (default: 'serial' with 1 worker, else 'loky': every run has its own noise "
        "model, which mujoco.batch threads cannot share)"
    )
    if from_config:
        default_backend = None
    p.add_argument(
        "--backend",
        default=default_backend,
        metavar="NAME",
        help="where runs execute: 'batch' (mujoco.batch threads in this process), 'loky' "
        "(worker processes), 'dask' (a dask.distributed cluster; a local one without "
        "--scheduler) or 'serial'" + default_help,
    )
    from_file = " (default: the config's)" if from_config else ""
    p.add_argument(
        "--workers",
        type=int,
        default=None if from_config else 1,
        help="threads (batch), processes (loky) or local Dask workers; 1 for serial" + from_file,
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="Dask scheduler address, e.g. tcp://10.0.0.5:8786 (backend dask only)",
    )
    p.add_argument(
        "--scheduler-timeout-s",
        type=float,
        default=None if from_config else 10.0,
        help="how long to try to reach the Dask scheduler, in s"
        + (" (default: the config's, else 10)" if from_config else ""),
    )


def add_close_time_option(p: Options) -> None:
    """--close-time-s: one fixed close time (default the seed's nominal one)."""
    p.add_argument(
        "--close-time-s",
        type=float,
        default=DEFAULT_CLOSE_TIME_S,
        help="time at which closing is commanded, in s after launch (0-60)",
    )


def add_runs_option(p: Options, default: int, help: str, option: str = "--n") -> None:
    """``option`` (--n): how many runs (:func:`check_count` checks it is in [1, MAX_RUNS])."""
    p.add_argument(option, type=int, default=default, help=help)


def add_seed_option(
    p: Options, default: int = 0, help: str = "study seed (non-negative integer)"
) -> None:
    """--seed: the study seed (:func:`check_seed` checks it is in [0, :data:`MAX_SEED`])."""
    p.add_argument("--seed", type=int, default=default, help=help)


def add_progress_option(p: Options) -> None:
    """--no-progress (read by :func:`show_progress`)."""
    p.add_argument(
        "--no-progress",
        action="store_true",
        help="no progress bar (one is drawn on stderr when it is a terminal)",
    )


def add_model_options(p: Options) -> None:
    """--config, --preset, --no-noise (as in `simulate`)."""
    p.add_argument(
        "--config",
        type=Path,
        default=None,
        help="TOML file overriding the model configuration (sections net, tether, chaser, "
        "target, closing, sim, cqi, uncertainty)",
    )
    p.add_argument(
        "--preset",
        choices=PRESETS,
        default="full",
        help="model preset the config file starts from: 'full' = seed Table 1 17x17 net, "
        "'small' = 9x9 net for tests and quick checks, 'tiny' = 7x7 net (the cheap fidelity "
        "of `design --quick`); both reduced models, not the paper's",
    )
    p.add_argument(
        "--no-noise",
        action="store_true",
        help="switch off the seed Table 5 sensing/actuation noise and the closing delay",
    )


def add_scenario_options(p: Options, doe: bool) -> None:
    p.add_argument(
        "--distance-m",
        type=float,
        default=None,
        help="chaser-to-target centre-of-mass distance in m (seed Table 4: 25-35; default 30)",
    )
    for option, help_text in (
        (
            "--orientation-rad",
            "target Euler angles in rad, scipy 'xyz' (seed Table 4: [0,0,0]-[pi/2,0,0]; "
            "default 0 0 0)",
        ),
        (
            "--angular-velocity-rad-s",
            "target world-frame angular velocity in rad/s "
            "(seed Table 4: [0,-pi/18,-pi/18]-[0,pi/18,pi/18]; default 0 0 0)",
        ),
    ):
        p.add_argument(
            option, type=float, nargs=3, metavar=("X", "Y", "Z"), default=None, help=help_text
        )
    if doe:
        p.add_argument(
            "--doe",
            action="store_true",
            help="draw run i's scenario uniformly from seed Table 4's ranges by (seed, i) "
            "instead of one fixed scenario (the scenario options above are then not allowed)",
        )


def load_config(path: Path | None, preset_name: str) -> CaptureConfig:
    """The capture model of ``--preset`` with the ``--config`` file's values over it."""
    from capture.config import CaptureConfig, preset

    base = preset(preset_name)
    return base if path is None else CaptureConfig.from_toml(path, base)


def load_model(
    args: argparse.Namespace, close_time_s: float | None = None
) -> tuple[CaptureConfig, UncertaintyModel]:
    """The capture model of :func:`add_model_options`: ``(config, uncertainty)``, the
    uncertainty model none with --no-noise.  ``close_time_s``, when given, is checked against
    the config's close deadline (:func:`check_close_time`)."""
    from capture.uncertainty import UncertaintyModel

    config = load_config(args.config, args.preset)
    if close_time_s is not None:
        check_close_time(close_time_s, config)
    return config, UncertaintyModel.none() if args.no_noise else config.uncertainty


def make_runner(args: argparse.Namespace) -> Runner:
    """The runner the options ask for; connection and missing-extra errors become UserErrors."""
    from reliability.runners import make_runner
    from studies.runner import MAX_WORKERS

    check_runner_options(args)
    if not (math.isfinite(args.scheduler_timeout_s) and args.scheduler_timeout_s > 0):
        raise UserError(f"--scheduler-timeout-s = {args.scheduler_timeout_s} must be > 0")
    check_count("--workers", args.workers, 1, MAX_WORKERS)
    backend = args.backend
    if backend is None:
        backend = "serial" if args.workers == 1 else "loky"
    try:
        return make_runner(
            backend,
            args.workers,
            args.scheduler,
            timeout_s=args.scheduler_timeout_s,
        )
    except ValueError as err:
        raise UserError(
            str(err)
            .replace("backend = ", "--backend = ", 1)
            .replace("workers = ", "--workers = ", 1)
            .replace("scheduler = ", "--scheduler = ", 1)
        ) from err
    except (ConnectionError, ImportError) as err:
        raise UserError(str(err)) from err


#: The longest wait for a Dask scheduler, in s (as a settings file's [runner] allows).
MAX_SCHEDULER_TIMEOUT_S = 3600.0


def check_runner_options(args: argparse.Namespace) -> None:
    """The runner options' values, before anything is started: ``--workers`` in
    [1, MAX_WORKERS] and ``--scheduler-timeout-s`` in (0, a day]."""
    from studies.runner import MAX_WORKERS

    if args.workers is not None:
        check_count("--workers", args.workers, 1, MAX_WORKERS)
    t = args.scheduler_timeout_s
    if t is not None and not (math.isfinite(t) and 0 < t <= MAX_SCHEDULER_TIMEOUT_S):
        raise UserError(
            f"--scheduler-timeout-s = {t} is outside the allowed range (0, "
            f"{MAX_SCHEDULER_TIMEOUT_S:g}] s"
        )


def fixed_scenario(args: argparse.Namespace, *, allow_extrapolation: bool = False) -> Scenario:
    """The scenario of :func:`add_scenario_options` (defaults: 30 m, no rotation, no spin)."""
    from capture.scenario import Scenario

    try:
        return Scenario(
            distance_m=30.0 if args.distance_m is None else args.distance_m,
            orientation_rad=tuple(args.orientation_rad or (0.0, 0.0, 0.0)),
            angular_velocity_rad_s=tuple(args.angular_velocity_rad_s or (0.0, 0.0, 0.0)),
            allow_extrapolation=allow_extrapolation,
        )
    except ValueError as err:  # capture.scenario's range checks (a user's values)
        raise UserError(str(err)) from err


def given_scenario_options(args: argparse.Namespace) -> list[str]:
    """The options of :func:`add_scenario_options` that the command line gives (not None)."""
    return [
        option
        for option, value in (
            ("--distance-m", args.distance_m),
            ("--orientation-rad", args.orientation_rad),
            ("--angular-velocity-rad-s", args.angular_velocity_rad_s),
        )
        if value is not None
    ]


def check_close_time(rule: float, config: CaptureConfig) -> None:
    """``--close-time-s`` in [0, the config's close deadline] s."""
    deadline = config.closing.close_deadline_s
    if not (math.isfinite(rule) and 0.0 <= rule <= deadline):
        raise UserError(f"--close-time-s = {rule} is outside the allowed range [0, {deadline:g}] s")


def show_progress(args: argparse.Namespace) -> bool:
    """A progress bar on stderr: unless --no-progress or --json, when stderr is a terminal."""
    return not args.no_progress and not args.json and sys.stderr.isatty()
