"""`pa-bicoop bag recover DIR`: make the bags of a recorder that died (SIGKILL, OOM, power cut) readable."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pa_bicoop_ros.data.bag_recovery import RecoveryError, recover_bag, unfinished_bags


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("bag", help="bag maintenance: recover an unfinished recording")
    commands = parser.add_subparsers(dest="bag_command", metavar="COMMAND", required=True)
    recover = commands.add_parser(
        "recover", help="rebuild the summary, metadata.yaml and episode metadata of unfinished MCAP bags",
        description="DIR is one bag folder or a folder of episodes (every unfinished one is recovered). "
        "Every intact chunk is kept; only a chunk cut off mid-write is lost.")
    recover.add_argument("directory", metavar="DIR")
    recover.set_defaults(handler=run_recover)


def run_recover(args: argparse.Namespace) -> int:
    directory = Path(args.directory)
    bags = unfinished_bags(directory)
    if not bags:
        raise RecoveryError(f"{directory}: no unfinished bag (one has a .mcap file and no metadata.yaml)")
    recover_all(bags)
    return 0


def recover_all(bags: list[Path]) -> None:
    for bag in bags:
        print(recover_bag(bag).summary(), file=sys.stderr)


def offer_recovery(directory: Path, recover: bool | None) -> None:
    """Before recording into `directory`: recover its unfinished episodes (recover True), leave them
    (False), or ask when run from a terminal (None); a pipe without a choice is told the command."""
    bags = unfinished_bags(directory)
    if not bags:
        return
    names = ", ".join(bag.name for bag in bags)
    if recover is None and sys.stdin.isatty():
        answer = input(f"{directory} has {len(bags)} unfinished episode(s) ({names}), left by a recorder that "
                       "died. Recover them now? [Y/n] ")
        recover = answer.strip().lower() in ("", "y", "yes")
    if recover:
        recover_all(bags)
    else:
        print(f"warning: {directory} has unfinished episode(s) {names}: `pa-bicoop bag recover {directory}` "
              "makes them readable", file=sys.stderr)
