"""`pa-bicoop record`: record topics to one rosbag2 per episode until Ctrl-C / SIGTERM / ~/stop."""

from __future__ import annotations

import argparse
from pathlib import Path

from pa_bicoop_ros.cli.bag import offer_recovery
from pa_bicoop_ros.errors import InputError


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "record",
        help="record topics to rosbag2 (MCAP), one bag per episode",
        description="Record raw messages of the given topics. Episodes are started and ended through "
        "the ~/start, ~/stop (SetBool: success) and ~/discard services, or with --autostart "
        "for one episode that ends at Ctrl-C or SIGTERM with a complete, readable bag. An episode "
        "left unfinished in --out by a recorder that died is offered for recovery first.",
    )
    parser.add_argument("--out", required=True, help="folder of the episodes (numbering resumes)")
    parser.add_argument(
        "--topic", action="append", required=True, dest="topics", metavar="NAME[:pkg/msg/Type]",
        help="a topic to record (repeat); without a type it is taken from the publishers",
    )
    parser.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap",
                        help="mcap (default) is crash-safe: a killed recording loses at most its last "
                        "fraction of a second after `pa-bicoop bag recover`; sqlite3 is written at stop")
    parser.add_argument("--compression", choices=("none", "lz4", "zstd"), default="none",
                        help="MCAP chunk compression, done in the writer thread (default none)")
    parser.add_argument("--max-rate", action="append", default=[], dest="max_rates", metavar="TOPIC:HZ",
                        help="keep at most HZ messages a second of TOPIC (repeat); what it leaves out is counted")
    parser.add_argument("--depth-mm", action="store_true", dest="depth_millimetres",
                        help="store 32FC1 depth images (metres) as 16UC1 millimetres, half the bytes, as a "
                        "RealSense driver publishes them; NaN, inf and out-of-range depth become 0 (no reading); "
                        "the episode metadata records it")
    recovery = parser.add_mutually_exclusive_group()
    recovery.add_argument("--recover", action="store_const", const=True, dest="recover",
                          help="recover unfinished episodes in --out before recording, without asking")
    recovery.add_argument("--no-recover", action="store_const", const=False, dest="recover",
                          help="leave unfinished episodes in --out as they are")
    parser.add_argument("--task", default="")
    parser.add_argument("--instruction", default="")
    parser.add_argument("--seed", type=int, default=-1)
    parser.add_argument("--autostart", action="store_true", help="start the first episode at once")
    parser.add_argument("--status-period", type=float, default=2.0, metavar="S")
    parser.set_defaults(handler=run_record)


def run_record(args: argparse.Namespace) -> int:
    # rclpy is imported only when a ROS command runs: the other subcommands start faster without it.
    from pa_bicoop_ros.nodes.recorder_node import RecorderNode, RecorderSettings, parse_max_rates, start_recorder

    try:
        parse_max_rates(args.max_rates)
    except InputError as error:
        raise SystemExit(f"pa-bicoop record: --max-rate: {error}") from None
    offer_recovery(Path(args.out), args.recover)
    from pa_bicoop_ros.nodes.ros_io import run_node

    settings = RecorderSettings(
        output_dir=args.out,
        topics=args.topics,
        storage=args.storage,
        compression="" if args.compression == "none" else args.compression,
        max_rates=args.max_rates,
        depth_millimetres=args.depth_millimetres,
        task=args.task,
        instruction=args.instruction,
        seed=args.seed,
        autostart=args.autostart,
        status_period_s=args.status_period,
    )
    run_node(lambda: start_recorder(settings), on_exit=RecorderNode.close)
    return 0
