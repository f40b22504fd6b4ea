"""The ``onboard`` command: argparse subcommands. The cli package is the only place that prints.

Each command family lives in its own module here and exposes ``register(subparsers)``, which adds
its parsers and sets ``handler`` (a function ``(args) -> int``). Exit codes: 0 ok, 1 the job
failed, 2 bad input (config, files, arguments) with a message saying what to fix.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from onboard import __version__
from onboard.cli.args import number_list_values
from onboard.cli.family import register_modules
from onboard.cli.output import end_status
from onboard.errors import OnboardError, UserInputError

DESCRIPTION = """\
Image-based mapping and navigation for small indoor robots (Erinc & Carpin, IROS 2009): build one
visual map from a webcam, share it between robots with different cameras, and drive to a place
given as a photo. Start with 'onboard demo' (a simulated two-robot mission); on a robot, check the
config with 'onboard config check', probe the devices with 'onboard doctor', then 'onboard run'.
Every command has --help. Exit codes: 0 ok, 1 the job failed, 2 bad input (the message says what
to fix)."""

#: exit code when the reader of stdout went away (``onboard map info m.sqlite | head``): the
#: shell's code for a process ended by SIGPIPE, which is what a C tool would have died of
EXIT_PIPE_CLOSED = 128 + 13

#: command modules, each with register(subparsers); imported when the parser is built
COMMAND_MODULES = (
    "onboard.cli.demo_cmd",
    "onboard.cli.config_cmd",
    "onboard.cli.geometry_cmd",
    "onboard.cli.map_cmd",
    "onboard.cli.sim_cmd",
    "onboard.cli.device_cmd",
    "onboard.cli.run_cmd",
    "onboard.cli.plot_cmd",
    "onboard.cli.snap_cmd",
    "onboard.cli.bench_cmd",
    "onboard.cli.calibrate_cmd",
    "onboard.cli.view_cmd",
    "onboard.cli.team_cmd",
)


class _Parser(argparse.ArgumentParser):
    """argparse with exit code 2 and a one-line hint on bad arguments (argparse's own contract)."""


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="onboard", description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"onboard {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    register_modules(sub, COMMAND_MODULES)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(number_list_values(sys.argv[1:] if argv is None else argv))
    handler = getattr(args, "handler", None)
    if handler is None:
        parser.print_help()
        return 2
    try:
        return int(handler(args))
    except UserInputError as err:
        end_status()
        print(f"onboard: error: {err}", file=sys.stderr)
        return 2
    except OnboardError as err:
        end_status()
        print(f"onboard: failed: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        end_status()
        print("onboard: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return _stdout_closed()


def _stdout_closed() -> int:
    """The reader of stdout is gone: write nothing more there, and no traceback at exit."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())  # Python's final flush of stdout must not fail again
    os.close(devnull)
    return EXIT_PIPE_CLOSED


def run() -> None:
    """Console-script entry point."""
    code = main()
    try:
        sys.stdout.flush()  # a short report is still in the buffer here when stdout is a pipe
    except BrokenPipeError:
        code = _stdout_closed()
    sys.exit(code)
