"""`pa-bicoop record`: record topics to one rosbag2 per episode until Ctrl-C / SIGTERM / ~/stop;
with --session, a keyboard-driven session of N demonstrations (data/record_session.py)."""

from __future__ import annotations

import argparse
import signal
from pathlib import Path
from typing import TYPE_CHECKING

from pa_bicoop_ros.cli.bag import offer_recovery
from pa_bicoop_ros.errors import InputError

if TYPE_CHECKING:
    from pa_bicoop_ros.nodes.recorder_node import RecorderSettings


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "record",
        help="record topics to rosbag2 (MCAP), one bag per episode",
        description="Record raw messages of the given topics. Episodes are started and ended through "
        "the ~/start, ~/stop (SetBool: success) and ~/discard services, or with --autostart "
        "for one episode that ends at Ctrl-C or SIGTERM with a complete, readable bag. An episode "
        "left unfinished in --out by a recorder that died is offered for recovery first. "
        "With --session: N demonstrations, each a warm-up, the episode (arms in teach mode) and a reset, "
        "driven by keys (Enter/right: save, f: failure, left: discard and record again, p: pause, "
        "Esc: end) in a terminal, or by the same commands one a line on stdin without one.",
    )
    parser.add_argument("--out", required=True, help="folder of the episodes (numbering resumes)")
    parser.add_argument(
        "--topic", action="append", default=[], dest="topics", metavar="NAME[:pkg/msg/Type]",
        help="a topic to record (repeat); without a type it is taken from the publishers. Required "
        "without --session; with it, recorded besides the cell's cameras, /joint_states and /instruction",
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
    session = parser.add_argument_group("session (--session)")
    session.add_argument("--session", action="store_true", help="record a session of --episodes demonstrations")
    session.add_argument("--episodes", type=int, default=1, metavar="N", help="episodes to save (default 1)")
    session.add_argument("--warmup", type=float, default=3.0, metavar="S", help="countdown before each episode")
    session.add_argument("--episode-time", type=float, default=0.0, metavar="S",
                         help="save an episode (success not judged) after S s; default 0: no limit")
    session.add_argument("--reset-time", type=float, default=10.0, metavar="S",
                         help="time to reset the scene between episodes (Enter: go on sooner)")
    session.add_argument("--cell", help="cell file: cameras and topics (default: the shipped config/cell.yaml)")
    session.add_argument("--driver", default="dofbot_driver", metavar="NODE",
                         help="the node whose ~/set_teach_mode frees the arms (sim_node over the simulator)")
    session.add_argument("--no-teach", action="store_false", dest="teach_mode",
                         help="leave the arms' torque as it is (e.g. a scripted or teleoperated demonstration)")
    session.add_argument("--reset-to-ready", action="store_true",
                         help="between episodes, move the arms to the cell's home pose through trajectory_node")
    parser.set_defaults(handler=run_record)


def run_record(args: argparse.Namespace) -> int:
    # rclpy is imported only when a ROS command runs: the other subcommands start faster without it.
    from pa_bicoop_ros.nodes.recorder_node import RecorderNode, RecorderSettings, parse_max_rates, start_recorder

    try:
        parse_max_rates(args.max_rates)
    except InputError as error:
        raise SystemExit(f"pa-bicoop record: --max-rate: {error}") from None
    if not args.session and not args.topics:
        raise SystemExit("pa-bicoop record: --topic is required (or --session, which records the cell's topics)")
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
    if args.session:
        return run_session(args, settings)
    run_node(lambda: start_recorder(settings), on_exit=RecorderNode.close)
    return 0


def run_session(args: argparse.Namespace, recorder: RecorderSettings) -> int:
    """The --session variant: the recorder runs in this process, driven by the session's keys."""
    from pa_bicoop_ros.cell import load_cell
    from pa_bicoop_ros.data.record_session import RecordingSession, SessionDisplay, SessionSettings, cell_topics
    from pa_bicoop_ros.data.session_keys import SessionKeys
    from pa_bicoop_ros.nodes.record_session_node import SessionCellError, start_session_cell, stop_session_cell
    from pa_bicoop_ros.resources import default_cell_file

    try:
        settings = SessionSettings(out=Path(args.out), episodes=args.episodes, task=args.task,
                                   instruction=args.instruction, warmup_s=args.warmup,
                                   episode_time_s=args.episode_time, reset_s=args.reset_time,
                                   teach_mode=args.teach_mode, reset_to_ready=args.reset_to_ready)
    except ValueError as error:
        raise InputError(f"record --session: {error}") from None
    cell_file = Path(args.cell) if args.cell else default_cell_file()
    cell = load_cell(cell_file)
    recorder.topics = cell_topics(cell) + [t for t in recorder.topics if t not in cell_topics(cell)]
    recorder.autostart = False
    recorder.status_period_s = 3600.0  # the session's own status line says it
    display = SessionDisplay()
    keys = SessionKeys(warn=display.say)
    session_cell = None
    # SIGINT and SIGTERM end the session, the episode kept. SIGINT explicitly too: a process
    # started in the background by a non-interactive shell inherits it ignored, and Python then
    # installs no handler of its own (rclpy's, which `record` uses, is installed regardless).
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, _interrupt)
    try:
        session_cell = start_session_cell(cell, cell_file, recorder, args.driver)
        RecordingSession(settings, session_cell, keys, display).run()
    except (SessionCellError, KeyboardInterrupt) as error:
        display.say(f"session ended: {error}" if str(error) else "session interrupted: an open episode is kept")
        return 1
    finally:
        keys.close()
        if session_cell is not None:
            stop_session_cell(session_cell)
    return 0


def _interrupt(signum: int, _frame) -> None:
    signal.signal(signum, signal.SIG_IGN)  # a second one (e.g. sent to the process group too) waits for the first
    raise KeyboardInterrupt
