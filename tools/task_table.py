"""The task benchmark table (docs/tasks.md): per task, its placement regions, the scripted expert's
success, the blind mean-keyframes replay's, and the expert-plus-noise grid with and without the
executor's near-miss projection. Every number is a closed-loop `pa_bicoop_ros.evaluation` run,
the same loop as `pa-bicoop eval --policy ...`.

    python tools/task_table.py --out docs/tasks.md --json docs/tasks.json            # the full table
    python tools/task_table.py --noise 1:3 --noise-episodes 5 --tasks push_box ...   # a subset

The JSON is rewritten after every cell, so an interrupted run keeps what it measured; the table
says how many episodes each cell ran.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from pa_bicoop_ros.cell import load_cell
from pa_bicoop_ros.cli.evaluate import seed_list
from pa_bicoop_ros.evaluation import PolicySpec, evaluate
from pa_bicoop_ros.sim.baselines import Noise
from pa_bicoop_ros.sim.task_registry import TASKS, make_task

FULL_NOISE = ((0.5, 2.0), (1.0, 3.0), (2.0, 5.0), (3.0, 8.0))
CAMERA_SIZE = (64, 36)  # nothing here renders but a failure strip, and none is written


def noise_levels(text: str) -> tuple[tuple[float, float], ...]:
    """'0.5:2,1:3' -> ((0.5, 2.0), (1.0, 3.0)): cm:deg pairs."""
    try:
        return tuple((float(cm), float(deg)) for cm, deg in (pair.split(":") for pair in text.split(",")))
    except ValueError:
        raise argparse.ArgumentTypeError(f"noise levels are CM:DEG,CM:DEG,...; got {text!r}") from None


def measure(cell, task: str, spec: PolicySpec, episodes: int, seed_base: int, projection: bool = True) -> dict:
    started = time.perf_counter()
    score = evaluate(spec, cell, [task], episodes, seed_base, CAMERA_SIZE, project_near_misses=projection)[task]
    summary = score.summary()
    summary["wall_s"] = round(time.perf_counter() - started, 1)
    print(f"{task} {spec.describe()} projection={projection}: {score.successes}/{episodes} ({summary['wall_s']} s)",
          file=sys.stderr, flush=True)
    return {key: summary[key] for key in ("success_rate", "episodes", "failures", "refusals", "projections", "wall_s")}


def percent(cell: dict | None) -> str:
    return "-" if cell is None else f"{100 * cell['success_rate']:.0f} % ({cell['episodes']})"


def markdown(results: dict, settings: dict) -> str:
    levels = [tuple(level) for level in settings["noise"]]
    lines = [
        "| task | placement regions | expert | mean-keyframes | "
        + " | ".join(f"noise {cm:g} cm / {deg:g} deg: projected / refused" for cm, deg in levels) + " |",
        "|---|---|---|---|" + "---|" * len(levels),
    ]
    for task, row in results.items():
        regions = "<br>".join(f"{name}: {text}" for name, text in row["regions"].items())
        noisy = []
        for cm, deg in levels:
            cell = row["noise"].get(f"{cm:g}cm_{deg:g}deg", {})
            noisy.append(f"{percent(cell.get('projected'))} / {percent(cell.get('refused'))}")
        lines.append(f"| {task} | {regions} | {percent(row.get('expert'))} | {percent(row.get('mean_keyframes'))} | "
                     + " | ".join(noisy) + " |")
    rates = [row["mean_keyframes"]["success_rate"] for row in results.values() if "mean_keyframes" in row]
    if rates:
        lines.append("")
        lines.append(f"mean-keyframes average: {100 * sum(rates) / len(rates):.1f} % over {len(rates)} tasks")
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cell", default=None)
    parser.add_argument("--tasks", nargs="+", choices=tuple(TASKS), default=list(TASKS))
    parser.add_argument("--seed-base", type=int, default=100_000, help="first evaluation seed of every cell")
    parser.add_argument("--expert-episodes", type=int, default=50)
    parser.add_argument("--train-seeds", type=seed_list, default=tuple(range(20)),
                        help="mean-keyframes' seeds (default 0-19)")
    parser.add_argument("--mean-episodes", type=int, default=25)
    parser.add_argument("--noise", type=noise_levels, default=FULL_NOISE, help="CM:DEG,... (default 0.5:2,1:3,2:5,3:8)")
    parser.add_argument("--noise-episodes", type=int, default=20)
    parser.add_argument("--out", type=Path, help="the markdown table")
    parser.add_argument("--json", type=Path, help="every cell's numbers")
    args = parser.parse_args()

    cell = load_cell(args.cell)
    settings = {"seed_base": args.seed_base, "expert_episodes": args.expert_episodes,
                "train_seeds": list(args.train_seeds),
                "mean_episodes": args.mean_episodes, "noise": [list(level) for level in args.noise],
                "noise_episodes": args.noise_episodes}
    results: dict[str, dict] = {}

    def save() -> None:
        if args.json is not None:
            args.json.write_text(json.dumps({"settings": settings, "tasks": results}, indent=1) + "\n")
        if args.out is not None:
            args.out.write_text(markdown(results, settings))

    for task in args.tasks:
        row = results[task] = {"regions": {name: region.describe() for name,
                                           region in make_task(task).regions().items()}, "noise": {}}
        if args.expert_episodes:
            row["expert"] = measure(cell, task, PolicySpec("expert"), args.expert_episodes, args.seed_base)
            save()
        if args.mean_episodes:
            row["mean_keyframes"] = measure(cell, task, PolicySpec("mean-keyframes", train_seeds=args.train_seeds),
                                            args.mean_episodes, args.seed_base)
            save()
        for cm, deg in args.noise:
            spec = PolicySpec("expert", noise=Noise(cm, deg))
            cell_results = row["noise"][f"{cm:g}cm_{deg:g}deg"] = {}
            for label, projection in (("projected", True), ("refused", False)):
                cell_results[label] = measure(cell, task, spec, args.noise_episodes, args.seed_base, projection)
                save()
    if args.out is not None:
        print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
