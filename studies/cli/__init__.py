"""The ``tethernet`` command line: one module per command, each declaring its
:class:`studies.cli.options.Command` (``COMMAND``: name, ``--help`` texts, options, ``run``,
whether it stores its runs), all registered from the table :data:`COMMANDS` by
:meth:`~studies.cli.options.Command.register`; shared options in :mod:`studies.cli.options`.

User errors (:class:`capture.validation.InputError` and its subclasses: bad values, unreadable
or malformed settings files) end with a one-line ``tethernet: error: ...`` on stderr and exit
status 2; Ctrl-C ends with one line and status 130, naming the command that continues where a
command stores its runs (its ``keeps_runs``); any other exception keeps its
traceback.  SIGTERM is handled as Ctrl-C (SIGINT): the same line and status 130.  When a
command ends (also on an error or an interrupt), the files it created in its output folders
are added to their marker's manifest (:func:`capture.outputs.record_outputs`).  Every option
is described in ``--help``.
"""

from __future__ import annotations

import argparse
import shlex
import signal
import sys
from collections.abc import Callable, Sequence
from types import FrameType

from capture.outputs import record_outputs
from capture.validation import InputError
from studies.cli import (
    baseline,
    design,
    evaluate,
    export,
    flights,
    reliability,
    report,
    sensitivity,
    simulate,
    train,
)
from studies.cli.options import Command, UserError
from studies.defaults import DEFAULT_CLOSE_TIME_S

__all__ = ["COMMANDS", "DEFAULT_CLOSE_TIME_S", "UserError", "build_parser", "main"]

#: The commands by name, in ``--help`` order.
COMMANDS: dict[str, Command] = {
    module.COMMAND.name: module.COMMAND
    for module in (
        simulate,
        reliability,
        sensitivity,
        baseline,
        flights,
        train,
        evaluate,
        report,
        export,
        design,
    )
}


def build_parser() -> argparse.ArgumentParser:
    """The ``tethernet`` argument parser with every command."""
    parser = argparse.ArgumentParser(
        prog="tethernet",
        description=(
            "tethernet: reliability of tether-net capture of tumbling debris. "
            "Simulates a chaser shooting a net at a target in MuJoCo and measures the capture."
        ),
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for command in COMMANDS.values():
        command.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``tethernet`` console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    previous = _sigterm_as_interrupt()
    try:
        return int(args.func(args))
    except InputError as err:
        print(f"tethernet: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        if args.keeps_runs is not None and args.keeps_runs(args):
            rerun = shlex.join(["tethernet", *(sys.argv[1:] if argv is None else argv)])
            print(
                f"tethernet: interrupted; the runs that finished are stored: continue with {rerun}",
                file=sys.stderr,
            )
        else:
            print("tethernet: interrupted", file=sys.stderr)
        return 130
    finally:
        record_outputs()
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _interrupt(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt


def _sigterm_as_interrupt() -> Callable[[int, FrameType | None], object] | int | None:
    """Make SIGTERM raise KeyboardInterrupt in the main thread (as SIGINT does); returns the
    previous handler (None when not installed: not the main thread)."""
    try:
        return signal.signal(signal.SIGTERM, _interrupt)
    except ValueError:  # not the main thread of the interpreter
        return None
