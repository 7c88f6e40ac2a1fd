"""`pa-bicoop sim ...`: the MuJoCo twin of the cell.

    sim tasks                                   the task names, one a line
    sim expert --task T --episodes N --seed S   run the scripted expert on N seeded episodes, print
                                                each episode and the success rate
    sim snapshots --out DIR --seed S            first and last frame PNGs of each task's expert episode
    sim grid --out DIR --seeds N                each task's first frame on seeds 0..N-1, as one grid PNG
    sim record --task T --episodes N --seed S --out DIR [--camera-width W --camera-height H]
                                                expert demonstrations through sim_node, trajectory_node
                                                and the recorder, one rosbag2 per episode
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from pa_bicoop_ros.cell import load_cell
from pa_bicoop_ros.cli.cell import add_cell_argument
from pa_bicoop_ros.cli.task_names import TaskNames


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("sim", help="the simulated cell: tasks, scripted experts, snapshots")
    actions = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    tasks = actions.add_parser("tasks", help="list the simulated tasks, one a line")
    tasks.set_defaults(handler=run_tasks)

    expert = actions.add_parser("expert", help="run the scripted expert and report its success rate")
    add_cell_argument(expert)
    expert.add_argument("--task", required=True, choices=TaskNames("all"), metavar="TASK",
                        help="one of %(choices)s")
    expert.add_argument("--episodes", type=_positive_int, default=10, help="episodes per task (default 10)")
    expert.add_argument("--seed", type=int, default=0, help="seed of the first episode; the others follow it")
    expert.add_argument("--json", action="store_true", help="print one JSON object per task instead of text")
    expert.set_defaults(handler=run_expert)

    snapshots = actions.add_parser("snapshots", help="write first/last frame PNGs of each task's expert episode")
    add_cell_argument(snapshots)
    snapshots.add_argument("--out", type=Path, default=Path("docs/sim"), help="output folder (default docs/sim)")
    snapshots.add_argument("--seed", type=int, default=0)
    snapshots.set_defaults(handler=run_snapshots)

    grid = actions.add_parser("grid", help="write each task's first frames of several seeds as one grid PNG")
    add_cell_argument(grid)
    grid.add_argument("--out", type=Path, default=Path("docs/sim"), help="output folder (default docs/sim)")
    grid.add_argument("--seeds", type=_positive_int, default=9, help="seeds 0..N-1 (default 9)")
    grid.set_defaults(handler=run_grid)

    record = actions.add_parser("record", help="record expert episodes through the ROS stack, one rosbag2 each")
    add_cell_argument(record)
    record.add_argument("--task", required=True, choices=TaskNames(), metavar="TASK",
                        help="one of %(choices)s")
    record.add_argument("--episodes", type=_positive_int, default=1)
    record.add_argument("--seed", type=int, default=0, help="seed of the first episode; the others follow it")
    record.add_argument("--out", type=Path, required=True, help="folder of the episodes (numbering resumes)")
    record.add_argument("--camera-width", type=_positive_int, default=640)
    record.add_argument("--camera-height", type=_positive_int, default=360)
    record.add_argument("--camera-rate", type=float, default=10.0, metavar="HZ")
    record.add_argument("--rate-factor", type=float, default=1.0,
                        help="simulated seconds per wall second at most (default 1); above 1 the simulator slows "
                             "down to real time while the nodes it drives lag")
    record.add_argument("--compression", choices=("lz4", "zstd"), help="MCAP chunk compression of the bags")
    record.add_argument("--detour-share", type=float, default=0.0, metavar="P",
                        help="probability that the expert first goes astray before a keyframe, to show how it "
                             "recovers (sim/recovery_detours.py; default 0: none)")
    record.add_argument("--detour-cm", type=float, default=2.0, help="a detour's median position error (default 2)")
    record.add_argument("--detour-deg", type=float, default=5.0, help="a detour's median rotation error (default 5)")
    record.set_defaults(handler=run_record)


def run_tasks(args: argparse.Namespace) -> int:
    print("\n".join(TaskNames()))
    return 0


def run_expert(args: argparse.Namespace) -> int:
    from pa_bicoop_ros.kinematics.cell_model import CellKinematics
    from pa_bicoop_ros.sim.controller import KeyframeController
    from pa_bicoop_ros.sim.episode import run_episode
    from pa_bicoop_ros.sim.experts import make_expert
    from pa_bicoop_ros.sim.simulation import CellSimulation, compile_cell_model
    from pa_bicoop_ros.sim.task_registry import TASKS, make_task

    cell = load_cell(args.cell)
    kinematics = CellKinematics(cell)
    controller = KeyframeController(cell, kinematics)
    tasks = [make_task(name) for name in (TASKS if args.task == "all" else [args.task])]
    for task in tasks:
        name = task.name
        sim = CellSimulation(cell, compile_cell_model(cell, task), task.graspables)
        successes, failures, started = 0, [], time.perf_counter()
        for seed in range(args.seed, args.seed + args.episodes):
            result = run_episode(task, sim, controller, seed, lambda s, _: make_expert(task, s, kinematics))
            successes += result.success
            if not result.success:
                failures.append({"seed": seed, "failure": result.failure or "success condition not met"})
            if not args.json:
                status = "success" if result.success else f"FAILED: {result.failure or 'success condition not met'}"
                print(f"{name} seed {seed}: {status} ({len(result.keyframes)} keyframes, {result.duration_s:.1f} "
                      "s simulated)")
        summary = {
            "task": name,
            "episodes": args.episodes,
            "successes": successes,
            "success_rate": successes / args.episodes,
            "wall_s": round(time.perf_counter() - started, 2),
            "failures": failures,
        }
        if args.json:
            print(json.dumps(summary))
        else:
            print(f"{name}: {successes}/{args.episodes} = {summary['success_rate']:.0%} expert success")
    return 0


def run_snapshots(args: argparse.Namespace) -> int:
    from pa_bicoop_ros.sim.snapshots import write_snapshots

    cell = load_cell(args.cell)
    for name in TaskNames():
        result, paths = write_snapshots(cell, name, args.seed, args.out)
        status = "success" if result.success else f"FAILED: {result.failure}"
        print(f"{name} seed {args.seed}: {status}; wrote {', '.join(str(p) for p in paths)}")
    return 0


def run_grid(args: argparse.Namespace) -> int:
    from pa_bicoop_ros.sim.snapshots import write_seed_grid

    cell = load_cell(args.cell)
    for name in TaskNames():
        print(f"{name}: wrote {write_seed_grid(cell, name, list(range(args.seeds)), args.out)}")
    return 0


def run_record(args: argparse.Namespace) -> int:
    from pa_bicoop_ros.orchestration.expert_recording import RecordSettings, record_expert_episodes
    from pa_bicoop_ros.orchestration.node_processes import SessionFailed
    from pa_bicoop_ros.sim.baselines import Noise
    from pa_bicoop_ros.sim.recovery_detours import DetourSettings
    try:
        detours = DetourSettings(args.detour_share, Noise(args.detour_cm, args.detour_deg))
    except ValueError as error:
        print(f"sim record: {error}", file=sys.stderr)
        return 2
    settings = RecordSettings(
        task=args.task, episodes=args.episodes, seed=args.seed, out=args.out, camera_width=args.camera_width,
        camera_height=args.camera_height, camera_rate_hz=args.camera_rate, rate_factor=args.rate_factor,
        cell=args.cell or "", compression=args.compression or "", detours=detours,
    )
    started = time.perf_counter()
    try:
        episodes = record_expert_episodes(settings)
    except SessionFailed as error:
        print(f"sim record: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("sim record: interrupted; the processes are stopped, an open episode's bag is closed", file=sys.stderr)
        return 130
    successes = sum(episode.success for episode in episodes)
    megabytes = sum(episode.bag_bytes for episode in episodes) / 1e6
    print(f"{args.task}: {successes}/{len(episodes)} successful episodes, {megabytes:.1f} MB in {args.out}, "
          f"{time.perf_counter() - started:.1f} s")
    return 0


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value
