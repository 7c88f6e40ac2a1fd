"""`pa-bicoop`: the project's command-line entry point.

Each subcommand group lives in its own module and registers itself through `add_parser(subparsers)`;
its handler returns the process exit code. Building the parser imports no framework (torch, rclpy,
MuJoCo, Pinocchio): a handler imports what its command runs, so a command starts in a fraction of
a second and pays only for what it uses. Errors the user can fix (a malformed cell file, a bad
argument) are printed as one line naming the problem, never as a traceback.
"""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

from pa_bicoop_ros import __version__
from pa_bicoop_ros.cli import bag, bench, calibrate, cell, dataset, demo, evaluate, record, replay, sim, train
from pa_bicoop_ros.errors import InputError

COMMAND_GROUPS = (cell, calibrate, demo, record, replay, bag, dataset, sim, train, evaluate, bench)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pa-bicoop",
        description="PA-BiCoop bimanual policy on two DoFbot arms: cell, data, training, control, simulation.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for group in COMMAND_GROUPS:
        group.add_parser(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not hasattr(args, "handler"):
        parser.print_help()
        return 2
    try:
        return args.handler(args)
    except InputError as error:
        print(f"pa-bicoop: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
