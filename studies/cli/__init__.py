"""The ``tethernet`` command line: one module per command (its ``HELP``, ``DESCRIPTION``,
``add_arguments`` and ``run``: :class:`studies.cli.options.Command`), registered from the table
:data:`COMMANDS`; shared options in :mod:`studies.cli.options`.

User errors (:class:`capture.validation.InputError` and its subclasses: bad values, unreadable
or malformed settings files) end with a one-line ``tethernet: error: ...`` on stderr and exit
status 2; Ctrl-C ends with one line and status 130, naming the command that continues where a
command stores its runs (its optional ``keeps_runs``); any other exception keeps its
traceback.  Every option is described in ``--help``.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from collections.abc import Sequence

from capture.validation import InputError
from studies.cli import (
    baseline,
    design,
    evaluate,
    reliability,
    report,
    sensitivity,
    simulate,
    train,
)
from studies.cli.options import Command, UserError, add_command
from studies.defaults import DEFAULT_CLOSE_TIME_S

__all__ = ["COMMANDS", "DEFAULT_CLOSE_TIME_S", "UserError", "build_parser", "main"]

#: The commands by name, in ``--help`` order.
COMMANDS: dict[str, Command] = {
    "simulate": simulate,
    "reliability": reliability,
    "sensitivity": sensitivity,
    "baseline": baseline,
    "train": train,
    "evaluate": evaluate,
    "report": report,
    "design": design,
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
    for name, command in COMMANDS.items():
        add_command(sub, name, command)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``tethernet`` console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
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
