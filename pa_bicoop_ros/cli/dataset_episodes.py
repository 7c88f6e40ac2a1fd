"""`pa-bicoop dataset episodes | edit | show`: a folder of episodes listed, curated and looked at.

    dataset episodes DIR                 one line per episode: task, instruction, success, duration,
                                         keyframes found, message counts
    dataset edit DIR --delete 3,7 | --mark-failure 4 | --merge OTHER_DIR
                                         validated whole first: a bad index changes nothing
    dataset show EPISODE --out PNG [--plot PNG]
                                         contact sheet of the keyframes, and the joint plot
    dataset export-lerobot DIR --out OUT [--include-failures]
                                         the episodes as a LeRobot dataset (v2.1: parquet + mp4)
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pa_bicoop_ros.errors import InputError


def add_actions(actions: argparse._SubParsersAction) -> None:
    listing = actions.add_parser("episodes", help="list the episodes of a folder",
                                 description="Per episode: task, instruction, success, duration, keyframes "
                                 "found (as dataset build finds them) and message counts per topic.")
    listing.add_argument("directory", metavar="DIR")
    listing.add_argument("--cell", help="cell file (default: the shipped config/cell.yaml)")
    listing.add_argument("--no-keyframes", action="store_true", help="do not read the bags to count keyframes")
    listing.set_defaults(handler=run_episodes)

    edit = actions.add_parser("edit", help="delete episodes, mark failures, merge another folder",
                              description="Indices are episode numbers (episode_0003 is 3). The whole edit is "
                              "checked first; anything wrong and nothing is changed.")
    edit.add_argument("directory", metavar="DIR")
    edit.add_argument("--delete", default="", metavar="I,J", help="delete these episodes")
    edit.add_argument("--mark-failure", default="", metavar="I,J", help="mark these episodes as failures")
    edit.add_argument("--merge", metavar="OTHER_DIR", help="copy OTHER_DIR's episodes in, numbered after ours")
    edit.set_defaults(handler=run_edit)

    show = actions.add_parser("show", help="a contact sheet of an episode's keyframes and its joint plot (PNG)")
    show.add_argument("episode", metavar="EPISODE", help="an episode's bag folder")
    show.add_argument("--out", required=True, metavar="PNG", help="the contact sheet")
    show.add_argument("--plot", metavar="PNG", help="the joint plot (default: OUT with _joints before .png)")
    show.add_argument("--cell", help="cell file (default: the shipped config/cell.yaml)")
    show.set_defaults(handler=run_show)

    export = actions.add_parser("export-lerobot", help="the episodes as a LeRobot dataset (parquet + mp4)",
                                description="LeRobot dataset format v2.1, one row per aligned frame: both arms' "
                                "joint positions as observation.state, the next frame's as action, each camera's "
                                "colour as an mp4, the instruction as the task (data/lerobot_export.py). Needs "
                                "pyarrow and av (the extra `lerobot`).")
    export.add_argument("directory", metavar="DIR", help="a folder of episodes")
    export.add_argument("--out", required=True, metavar="OUT", help="the dataset folder (new or empty)")
    export.add_argument("--include-failures", action="store_true", help="export episodes marked as failures too")
    export.add_argument("--cell", help="cell file (default: the shipped config/cell.yaml)")
    export.set_defaults(handler=run_export)


def run_episodes(args: argparse.Namespace) -> int:
    from pa_bicoop_ros.cell import load_cell
    from pa_bicoop_ros.data.bag_observations import ObservationTopics, read_timeline
    from pa_bicoop_ros.data.episode_folder import episode_summary
    from pa_bicoop_ros.data.episodes import list_episodes
    from pa_bicoop_ros.data.keyframe_discovery import discover_keyframes

    directory = Path(args.directory)
    if not directory.is_dir():
        raise InputError(f"{directory} is not a folder of episodes")
    cell = load_cell(args.cell)
    topics = ObservationTopics.from_cell(cell)
    bags = list_episodes(directory)
    print(f"{'#':>4}  {'task':<14} {'success':<10} {'seconds':>7} {'keyframes':>9}  instruction | messages")
    for bag in bags:
        summary = episode_summary(bag)
        keyframes = "-"
        if not args.no_keyframes:
            try:
                timeline = read_timeline(bag, cell, topics)
                keyframes = str(len(discover_keyframes(timeline.times_s, timeline.joint_positions,
                                                       velocities=timeline.joint_velocities)))
            except (InputError, ValueError) as error:
                keyframes = f"? ({error})"
        metadata = summary.metadata
        success = {True: "success", False: "failure", None: "-"}[metadata.success]
        counts = ", ".join(f"{topic} {count}" for topic, count in sorted(summary.message_counts.items()))
        print(f"{summary.number:>4}  {metadata.task or '-':<14} {success:<10} {summary.duration_s:>7.1f} "
              f"{keyframes:>9}  {metadata.instruction or '-'} | {counts or 'no messages'}")
    print(f"{len(bags)} episode(s) in {directory}")
    return 0


def run_edit(args: argparse.Namespace) -> int:
    from pa_bicoop_ros.data.episode_folder import EpisodeEdit, edit_episodes, parse_indices

    edit = EpisodeEdit(delete=parse_indices(args.delete) if args.delete else [],
                       mark_failure=parse_indices(args.mark_failure) if args.mark_failure else [],
                       merge=Path(args.merge) if args.merge else None)
    if not (edit.delete or edit.mark_failure or edit.merge):
        raise InputError("dataset edit: nothing to do: give --delete, --mark-failure or --merge")
    for line in edit_episodes(Path(args.directory), edit):
        print(line)
    return 0


def run_show(args: argparse.Namespace) -> int:
    from pa_bicoop_ros.cell import load_cell
    from pa_bicoop_ros.data.bag_observations import ObservationTopics
    from pa_bicoop_ros.data.episode_view import contact_sheet, joint_plot, read_episode_view, write_png

    cell = load_cell(args.cell)
    topics = ObservationTopics.from_cell(cell)
    view = read_episode_view(Path(args.episode), cell, topics)
    out = Path(args.out)
    plot = Path(args.plot) if args.plot else out.with_name(out.stem + "_joints.png")
    write_png(out, contact_sheet(view, cell, topics))
    write_png(plot, joint_plot(view))
    print(f"{view.bag.name}: {len(view.keyframes)} keyframes; contact sheet {out}, joint plot {plot}")
    return 0


def run_export(args: argparse.Namespace) -> int:
    from pa_bicoop_ros.cell import load_cell
    from pa_bicoop_ros.data.bag_observations import ObservationTopics
    from pa_bicoop_ros.data.lerobot_export import export_lerobot

    cell = load_cell(args.cell)
    summary = export_lerobot(Path(args.directory), Path(args.out), cell, ObservationTopics.from_cell(cell),
                             include_failures=args.include_failures)
    for bag, frames in summary.exported:
        print(f"exported   {bag.name}: {frames} frames")
    for bag, why in summary.left_out:
        print(f"left out   {bag.name}: {why}")
    print(f"dataset    {summary.out}: {len(summary.exported)} episode(s), {summary.frames} frames at "
          f"{summary.fps} frames/s, {len(summary.tasks)} task(s), video {summary.codec}")
    return 0
