"""`pa-bicoop replay BAG`: publish a bag's raw messages with their original timing.

With --clock it also publishes /clock from the bag's timestamps: nodes started with
`use_sim_time:=true` then run on the bag's time (inference_node's trigger and timeouts included).
"""

from __future__ import annotations

import argparse
import sys

from pa_bicoop_ros.data.player import BagPlayer, PlaybackOptions, PlaybackProgress


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "replay", help="publish a rosbag2 with its original timing",
        description="Play any rosbag2 bag (MCAP or sqlite3). Latched topics, and topics the bag has no QoS for, "
        "are published reliable + transient local. The bag's /joint_states is not played while a live node "
        "publishes /joint_states, unless named with --topic /joint_states (or remapped).")
    parser.add_argument("bag", help="the bag folder")
    parser.add_argument("--rate", type=float, default=1.0, help="playback speed factor")
    parser.add_argument("--loop", action="store_true")
    parser.add_argument("--topic", action="append", default=[], dest="topics", help="play only these (repeat)")
    parser.add_argument("--remap", action="append", default=[], metavar="FROM:=TO", help="rename a topic (repeat)")
    parser.add_argument("--start-offset", type=float, default=0.0, metavar="S", help="skip the first S seconds")
    parser.add_argument("--clock", action="store_true",
                        help="also publish /clock from the bag's timestamps (run the nodes with use_sim_time:=true)")
    parser.add_argument("--wait-for-subscribers", type=float, default=2.0, metavar="S",
                        help="wait up to S seconds for a subscriber on every topic before playing")
    parser.set_defaults(handler=run_replay)


def parse_remaps(entries: list[str]) -> dict[str, str]:
    remap = {}
    for entry in entries:
        source, separator, target = entry.partition(":=")
        if not separator or not source or not target:
            raise SystemExit(f"pa-bicoop replay: --remap expects FROM:=TO, got {entry!r}")
        remap[source] = target
    return remap


def run_replay(args: argparse.Namespace) -> int:
    options = PlaybackOptions(
        rate=args.rate,
        loop=args.loop,
        topics=tuple(args.topics),
        remap=parse_remaps(args.remap),
        start_offset_s=args.start_offset,
    )
    player = BagPlayer(args.bag, options)
    # rclpy is imported only when a ROS command runs: the other subcommands start faster without it.
    import rclpy

    from pa_bicoop_ros.nodes.player_node import PlayerNode

    rclpy.init()
    node = PlayerNode(player, publish_clock=args.clock)
    try:
        for topic in node.wait_for_subscribers(args.wait_for_subscribers):
            print(f"pa-bicoop replay: warning: no subscriber on {topic} after {args.wait_for_subscribers:g} s: "
                  "nothing will receive it (check the name, or --remap it)", file=sys.stderr)
        played = player.play(node.publish, on_progress=_print_progress, should_stop=lambda: not rclpy.ok())
        if not node.wait_until_delivered():
            print("pa-bicoop replay: warning: not every subscriber acknowledged the last messages", file=sys.stderr)
        print(f"\nreplayed {played} messages from {args.bag}", file=sys.stderr)
    except KeyboardInterrupt:
        print("\ninterrupted", file=sys.stderr)
    finally:
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0


def _print_progress(progress: PlaybackProgress) -> None:
    if progress.played % 50 == 0 or progress.played == progress.total:
        print(f"\r{progress.played}/{progress.total} messages, bag time {progress.bag_time_s:.2f} s",
              end="", file=sys.stderr, flush=True)
