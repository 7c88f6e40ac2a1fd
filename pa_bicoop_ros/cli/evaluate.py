"""`pa-bicoop eval --checkpoint CKPT [--tasks ...] --episodes N --seed-base S [--json] [--failure-strips DIR]`.

Closed-loop episodes of a trained policy in the simulated cell (pa_bicoop_ros.evaluation). One
line per episode on stderr; the last line of stdout is one JSON object:
{"tasks": {NAME: {"success_rate", "episodes", "ci95", "seeds", "failures"}}, "average_success", ...}.
Seeds the checkpoint was trained on are refused.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from pa_bicoop_ros.cli.cell import add_cell_argument


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("eval", help="closed-loop success rates of a checkpoint in the simulated cell")
    add_cell_argument(parser)
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--tasks", nargs="+", help="task names (default: every task)")
    parser.add_argument("--episodes", type=int, default=25, help="episodes per task (default 25)")
    parser.add_argument("--seed-base", type=int, default=100_000, help="seed of each task's first episode")
    parser.add_argument("--camera-width", type=int, default=640)
    parser.add_argument("--camera-height", type=int, default=360)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--json", action="store_true", help="only the JSON object on stdout")
    parser.add_argument("--failure-strips", type=Path, metavar="DIR",
                        help="write a PNG strip of the camera (each keyframe, then the end) of every failed episode here")
    parser.set_defaults(handler=run_eval)


def run_eval(args: argparse.Namespace) -> int:
    from pa_bicoop_ros.cell import load_cell
    from pa_bicoop_ros.evaluation import check_disjoint_seeds, evaluate, evaluation_report
    from pa_bicoop_ros.model.checkpoint import load_checkpoint
    from pa_bicoop_ros.policy import Policy
    from pa_bicoop_ros.sim.tasks import TASKS

    cell = load_cell(args.cell)
    tasks = args.tasks or list(TASKS)
    unknown = [task for task in tasks if task not in TASKS]
    if unknown:
        print(f"pa-bicoop eval: unknown task(s) {unknown}; the tasks are {', '.join(TASKS)}", file=sys.stderr)
        return 2
    trained_on = load_checkpoint(args.checkpoint, cell).provenance.get("episode_seeds", {})
    seeds = list(range(args.seed_base, args.seed_base + args.episodes))
    check_disjoint_seeds({task: seeds for task in tasks}, trained_on)
    policy = Policy.from_checkpoint(args.checkpoint, cell, args.device)

    def report(result, wall_s: float) -> None:
        status = "success" if result.success else f"failure: {result.failure or 'success condition not met'}"
        print(f"{result.task} seed {result.seed}: {status} ({len(result.keyframes)} keyframes, {wall_s:.1f} s)",
              file=sys.stderr)

    scores = evaluate(policy, cell, tasks, args.episodes, args.seed_base, (args.camera_width, args.camera_height),
                      report, args.failure_strips)
    summary = evaluation_report(scores, args.checkpoint, args.seed_base)
    if not args.json:
        for name, task in summary["tasks"].items():
            low, high = task["ci95"]
            print(f"{name}: {task['success_rate']:.0%} of {task['episodes']} (95 % CI {low:.0%}..{high:.0%})")
        print(f"average success: {summary['average_success']:.0%}")
    print(json.dumps(summary))
    return 0
