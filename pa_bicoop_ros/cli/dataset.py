"""`pa-bicoop dataset build BAGS... --out DIR`: episode bags -> a keyframe dataset (data.dataset);
`dataset episodes | edit | show | export-lerobot` (cli/dataset_episodes.py): a folder of episodes listed,
curated, looked at, exported."""

from __future__ import annotations

import argparse

from pa_bicoop_ros.cell import load_cell
from pa_bicoop_ros.cli import dataset_episodes
from pa_bicoop_ros.errors import InputError


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("dataset", help="build keyframe datasets from episode bags")
    actions = parser.add_subparsers(dest="dataset_command", metavar="ACTION", required=True)
    build = actions.add_parser(
        "build",
        help="episode bags -> keyframe shards + manifest",
        description="Align each bag's RGB-D, camera info and joint states, find keyframes, label actions and "
        "roles (xi) and write compressed shards with a manifest. Unreadable bags are reported and skipped.",
    )
    build.add_argument("bags", nargs="+", metavar="BAG", help="episode bag folders, or folders of episodes")
    build.add_argument("--out", required=True, help="the dataset folder (new or empty)")
    build.add_argument("--cell", help="cell file (default: the shipped config/cell.yaml)")
    build.add_argument("--include-failed", action="store_true", help="keep episodes whose metadata says success: false")
    build.add_argument("--max-points", type=int, metavar="N",
                       help="points per cloud at most (default: the policy's budget at inference, 16384)")
    build.add_argument("--stride", type=int, default=1, metavar="N", help="lift every N-th pixel row and column only")
    build.add_argument("--shard-size", type=int, default=256, metavar="N", help="samples per shard")
    build.add_argument("--joint-states", default="/joint_states", metavar="TOPIC")
    build.add_argument("--instruction", default="/instruction", metavar="TOPIC")
    build.set_defaults(handler=run_build)
    dataset_episodes.add_actions(actions)


def run_build(args: argparse.Namespace) -> int:
    # Imported here: building needs torch (point-cloud fusion) and rclpy, the other commands do not.
    from pa_bicoop_ros.data.bag_observations import ObservationTopics
    from pa_bicoop_ros.data.dataset import DatasetSettings, build_dataset

    cell = load_cell(args.cell)
    try:
        budget = {} if args.max_points is None else {"max_points": args.max_points}
        settings = DatasetSettings(stride=args.stride, shard_size=args.shard_size, **budget)
    except ValueError as error:
        raise InputError(str(error)) from None
    topics = ObservationTopics.from_cell(cell, joint_states=args.joint_states, instruction=args.instruction)
    summary = build_dataset(args.bags, args.out, cell, settings, topics, include_failed=args.include_failed)
    keyframes = sum(len(episode.keyframes) for episode in summary.built)
    print(f"dataset    {summary.out}")
    print(f"episodes   {len(summary.built)} built, {len(summary.skipped)} skipped")
    print(f"keyframes  {keyframes}")
    print(f"samples    {summary.samples}")
    print(f"frames     {summary.frames} aligned, {summary.frames_per_s:.1f} frames/s ({summary.seconds:.1f} s)")
    for episode in summary.skipped:
        print(f"skipped    {episode.bag}: {episode.skipped}")
    return 0 if summary.built else 1
