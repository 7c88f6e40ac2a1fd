"""`pa-bicoop eval [--policy checkpoint|expert|mean-keyframes] ... --episodes N --seed-base S [--json]`.

Closed-loop episodes in the simulated cell (pa_bicoop_ros.evaluation) of a trained policy
(`--checkpoint CKPT`, the default kind) or of a reference: `--policy expert [--noise-cm X
--noise-deg Y]` (the scripted expert, its tool poses perturbed so that the median error is X cm
and Y deg per arm) or `--policy mean-keyframes --train-seeds 0-19` (the per-index mean of the
expert keyframes of those seeds, replayed blind). `--no-projection`: near-miss targets are
refused instead of projected. One line per episode on stderr; the last line of stdout is one JSON
object: {"tasks": {NAME: {"success_rate", "episodes", "ci95", "seeds", "failures", "refusals",
"projections", "roles"}}, "average_success", "policy": {"kind", ...}, "projection", "seed_base"}.
"roles": per episode, the primary arm of each proposed keyframe ("L"/"R"; lower case: refused).
Seeds the checkpoint was trained on (or the mean-keyframes' training seeds) are refused.
`--open-loop`: the clean expert drives and the policy only predicts, at each expert keyframe, from
the same state; each task then also has "open_loop": {"all", "first_keyframe", "later_keyframes"}
with the training log's per-role errors (primary_translation_cm, ..._rotation_deg,
..._gripper_accuracy, the same for auxiliary, xi_accuracy against the expert's role label).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from pa_bicoop_ros.cli.cell import add_cell_argument
from pa_bicoop_ros.cli.task_names import TaskNames


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("eval",
                                   help="closed-loop success rates of a checkpoint or a reference policy in the "
                                        "simulated cell")
    add_cell_argument(parser)
    parser.add_argument("--policy", choices=("checkpoint", "expert", "mean-keyframes"), default="checkpoint",
                        help="what runs: a checkpoint (default), the scripted expert, or the blind "
                             "mean-keyframes replay")
    parser.add_argument("--checkpoint", help="the checkpoint (--policy checkpoint)")
    parser.add_argument("--train-seeds", type=seed_list, default=(), metavar="A-B|A,B,...",
                        help="--policy mean-keyframes: the seeds whose expert keyframes are averaged")
    parser.add_argument("--noise-cm", type=float, default=0.0,
                        help="--policy expert: median position error per arm (cm)")
    parser.add_argument("--noise-deg", type=float, default=0.0,
                        help="--policy expert: median rotation error per arm (deg)")
    parser.add_argument("--no-projection", action="store_true",
                        help="refuse near-miss targets instead of projecting them")
    parser.add_argument("--open-loop", action="store_true",
                        help="the expert drives; score the policy's keyframe against the expert's at each of "
                             "its keyframes")
    parser.add_argument("--tasks", nargs="+", choices=TaskNames(), metavar="TASK",
                        help="task names (default: every task: %(choices)s)")
    parser.add_argument("--episodes", type=int, default=25, help="episodes per task (default 25)")
    parser.add_argument("--seed-base", type=int, default=100_000, help="seed of each task's first episode")
    parser.add_argument("--camera-width", type=int, default=640)
    parser.add_argument("--camera-height", type=int, default=360)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--json", action="store_true", help="only the JSON object on stdout")
    parser.add_argument("--failure-strips", type=Path, metavar="DIR",
                        help="write a PNG strip of the camera (each keyframe, then the end) of every failed "
                             "episode here")
    parser.set_defaults(handler=run_eval)


def seed_list(text: str) -> tuple[int, ...]:
    """'0-19' (inclusive) or '3,5,8'."""
    try:
        if "-" in text.strip("-"):
            first, last = (int(part) for part in text.split("-", 1))
            return tuple(range(first, last + 1))
        return tuple(int(part) for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"seeds are A-B or A,B,...; got {text!r}") from None


def run_eval(args: argparse.Namespace) -> int:
    from pa_bicoop_ros.cell import load_cell
    from pa_bicoop_ros.evaluation import PolicySpec, check_disjoint_seeds, evaluate, evaluation_report
    from pa_bicoop_ros.sim.baselines import Noise

    cell = load_cell(args.cell)
    tasks = args.tasks or list(TaskNames())
    seeds = list(range(args.seed_base, args.seed_base + args.episodes))
    if args.policy == "checkpoint":
        if not args.checkpoint:
            print("pa-bicoop eval: --policy checkpoint needs --checkpoint CKPT", file=sys.stderr)
            return 2
        from pa_bicoop_ros.model.checkpoint import load_checkpoint
        from pa_bicoop_ros.policy import Policy

        trained_on = load_checkpoint(args.checkpoint, cell).provenance.get("episode_seeds", {})
        check_disjoint_seeds({task: seeds for task in tasks}, trained_on)
        spec = PolicySpec("checkpoint", checkpoint=Policy.from_checkpoint(args.checkpoint, cell, args.device))
        described = {"kind": "checkpoint", "checkpoint": str(args.checkpoint)}
    else:
        if args.policy == "mean-keyframes":
            if not args.train_seeds:
                print("pa-bicoop eval: --policy mean-keyframes needs --train-seeds", file=sys.stderr)
                return 2
            check_disjoint_seeds({task: seeds for task in tasks}, {task: args.train_seeds for task in tasks})
        spec = PolicySpec(args.policy, noise=Noise(args.noise_cm, args.noise_deg), train_seeds=tuple(args.train_seeds))
        described = spec.describe()

    def report(result, wall_s: float) -> None:
        status = "success" if result.success else f"failure: {result.failure or 'success condition not met'}"
        print(f"{result.task} seed {result.seed}: {status} ({len(result.keyframes)} keyframes, "
              f"{len(result.refusals)} refused, {len(result.projections)} projected, roles {result.roles or '-'}, "
              f"{wall_s:.1f} s)", file=sys.stderr)

    projection = not args.no_projection
    scores = evaluate(spec, cell, tasks, args.episodes, args.seed_base, (args.camera_width, args.camera_height),
                      report, args.failure_strips, projection, args.open_loop)
    summary = evaluation_report(scores, described, args.seed_base, projection, args.open_loop)
    if not args.json and args.open_loop:
        for name, task in summary["tasks"].items():
            for group, figures in task["open_loop"].items():
                print(f"{name} {group}: " + ", ".join(
                    f"{role} {figures[role + '_translation_cm']:.2f} cm {figures[role + '_rotation_deg']:.1f} deg "
                    f"grip {figures[role + '_gripper_accuracy']:.0%}" for role in ("primary", "auxiliary"))
                      + f" ({figures['samples']} keyframes)")
    elif not args.json:
        for name, task in summary["tasks"].items():
            low, high = task["ci95"]
            print(f"{name}: {task['success_rate']:.0%} of {task['episodes']} (95 % CI {low:.0%}..{high:.0%})")
        print(f"average success ({args.policy}): {summary['average_success']:.0%}")
    print(json.dumps(summary))
    return 0
