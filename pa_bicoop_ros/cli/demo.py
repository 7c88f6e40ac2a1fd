"""`pa-bicoop demo`: the main job on the embedded default, one closed-loop episode in the simulated cell.

The cell is loaded and its kinematics checked, then the package's real nodes run as processes on
this host (DDS on localhost): sim_node (the MuJoCo twin standing in for the two DoFbots and the
camera), inference_node (the shipped PA-BiCoop checkpoint) and trajectory_node (IK, one
synchronised trajectory, the safety layer), all on the simulator's clock. The episode's success
or failure is printed as the task's own success test reports it, with the inference latency, and
a PNG strip of the camera at each keyframe is written.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from pa_bicoop_ros.cell import ARM_SIDES, load_cell
from pa_bicoop_ros.cli.cell import add_cell_argument
from pa_bicoop_ros.cli.task_names import TaskNames
from pa_bicoop_ros.resources import default_checkpoint_file

_WALL_TIME_FACTOR = 4.0  # a loaded CPU runs the simulated clock slower than real time


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("demo", help="one closed-loop episode of the shipped policy in the simulated cell")
    add_cell_argument(parser)
    parser.add_argument("--task", default="handover_item", choices=TaskNames(), metavar="TASK",
                        help="one of %(choices)s (default: %(default)s, the role-switching handover)")
    parser.add_argument("--seed", type=int, default=100_000, help="episode seed (default: an evaluation seed)")
    parser.add_argument("--checkpoint", help="policy checkpoint (default: the shipped models/pa_bicoop_cpu.pt)")
    parser.add_argument("--out", type=Path, default=Path("demo_output"), help="folder for the PNG strip and logs")
    parser.add_argument("--camera-width", type=int, default=320)
    parser.add_argument("--camera-height", type=int, default=180)
    parser.set_defaults(handler=run_demo)


def run_demo(args: argparse.Namespace) -> int:
    from pa_bicoop_ros.kinematics.cell_model import CellKinematics
    from pa_bicoop_ros.orchestration.demo_session import DemoSession
    from pa_bicoop_ros.orchestration.node_processes import NodeProcesses, SessionFailed
    from pa_bicoop_ros.sim.snapshots import write_strip
    from pa_bicoop_ros.sim.task_registry import make_task

    cell = load_cell(args.cell)
    task = make_task(args.task)
    poses = CellKinematics(cell).home_tool_poses()
    print(f"cell {cell.name!r}: arms {', '.join(ARM_SIDES)}, cameras {', '.join(cell.cameras)}; home tool points "
          + ", ".join(f"{side} {np.round(poses[side][:3, 3], 4).tolist()}" for side in ARM_SIDES))
    checkpoint = Path(args.checkpoint) if args.checkpoint else default_checkpoint_file()
    if not checkpoint.is_file():
        print(f"pa-bicoop demo: no checkpoint at {checkpoint}", file=sys.stderr)
        return 2
    common = {"cell": str(cell.source), "use_sim_time": "true"}
    processes = NodeProcesses(args.out / "logs")
    session = None
    try:
        processes.start_node("sim_node", {"cell": str(cell.source), "task": args.task, "seed": args.seed,
                                          "camera_width": args.camera_width, "camera_height": args.camera_height})
        processes.start_node("trajectory_node", common)
        processes.start_node("inference_node", {**common, "checkpoint": str(checkpoint)})
        session = DemoSession(processes, next(iter(cell.cameras.values())).topics.color)
        session.wait_for(lambda: session.inference_ready is not None, 120.0, "inference_node to load its checkpoint")
        if not session.inference_ready:
            print(f"pa-bicoop demo: inference_node refused to start: {session.inference_message}", file=sys.stderr)
            return 1
        started = time.monotonic()
        session.reset_simulation()
        session.wait_for(lambda: session.task_status.get("episode") == "1"
                         and session.task_status.get("done") == "true",
                         task.time_limit_s * _WALL_TIME_FACTOR + 30.0, "the episode to end")
        with session.lock:
            status, latencies = dict(session.task_status), list(session.latencies_ms)
            frames = list(session.keyframe_images)
    except SessionFailed as error:
        print(f"pa-bicoop demo: {error}", file=sys.stderr)
        return 1
    finally:
        if session is not None:
            session.close()
        processes.stop_all()
    success = status["success"] == "true"
    print(f"{args.task} seed {args.seed} ({status['instruction']!r}): {'SUCCESS' if success else 'FAILURE'} "
          f"- {status['reason']}; {status['keyframes']} keyframes, {float(status['sim_time']):.1f} s simulated "
          f"in {time.monotonic() - started:.1f} s")
    if latencies:
        print("inference latency per keyframe (cloud + render + network + decode): median "
              f"{np.median(latencies):.1f} ms, "
              f"max {np.max(latencies):.1f} ms over {len(latencies)} keyframes")
    strip = write_strip(frames, args.out / f"demo_{args.task}_{args.seed}.png")
    if strip is not None:
        print(f"camera at each keyframe: {strip}")
    print(f"node logs: {args.out / 'logs'}")
    return 0
