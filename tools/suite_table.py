"""The results table of tools/run_suite.sh: per-task and average closed-loop success of PA-BiCoop
and its ablations, with the demonstrations and the budget behind them, as markdown (stdout) and
JSON (--json). Like the paper's Table 2; every figure is read from the suite's own outputs."""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from collections import defaultdict
from pathlib import Path

VARIANTS = {  # run name -> what it is (the paper's wording)
    "full": "PA-BiCoop (learned xi, auxiliary in C_pc)",
    "fixed_role": "no learned xi (right arm always primary)",
    "base_frame": "auxiliary predicted in C_bc",
    "primary_primary": "primary-primary (PerAct2-style symmetric)",
}


def load_json(path: Path, last_line: bool = False) -> dict:
    """A JSON file, or with last_line the JSON object on its last line (`pa-bicoop eval --json`)."""
    try:
        text = path.read_text()
        return json.loads(text.strip().splitlines()[-1] if last_line else text)
    except (OSError, IndexError, json.JSONDecodeError) as error:
        sys.exit(f"suite_table: {path}: no result ({error})")


def training_summary(run: Path) -> dict:
    recipe = load_json(run / "run.json")["recipe"]
    rows = [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines() if line.strip()]
    train_rows = [row for row in rows if row.get("kind") == "train"]
    samples_per_s = statistics.median(row["samples_per_s"] for row in train_rows)
    return {
        "model": recipe["model"],
        "ablation": recipe["model_config"]["ablation"],
        "iterations": train_rows[-1]["iteration"],
        "batch_size": recipe["batch_size"],
        "samples_per_s_median": round(samples_per_s, 2),
        "final_train_loss": round(train_rows[-1]["loss"], 4),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--dataset", type=Path, required=True)
    parser.add_argument("--runs", type=Path, required=True)
    parser.add_argument("--eval", type=Path, required=True)
    parser.add_argument("--json", type=Path, required=True)
    args = parser.parse_args()

    manifest = load_json(args.dataset / "manifest.json")
    demos: dict[str, int] = defaultdict(int)
    keyframes: dict[str, int] = defaultdict(int)
    for episode in manifest["episodes"]:
        if episode.get("samples"):
            task = episode["episode"].split("/")[0]
            demos[task] += 1
            keyframes[task] += episode["samples"]
    results = {"demonstrations_per_task": dict(demos), "keyframes_per_task": dict(keyframes), "variants": {}}
    missing = []
    for name in VARIANTS:
        if not (args.eval / f"{name}.json").is_file():
            missing.append(name)  # not trained or not evaluated (yet): a row saying so
            continue
        evaluation = load_json(args.eval / f"{name}.json", last_line=True)
        results["variants"][name] = {
            "description": VARIANTS[name],
            "training": training_summary(args.runs / name),
            "tasks": evaluation["tasks"],
            "average_success": evaluation["average_success"],
            "seed_base": evaluation["seed_base"],
        }

    tasks = list(next(iter(results["variants"].values()))["tasks"])
    header = "| variant | " + " | ".join(tasks) + " | average |"
    lines = [header, "|" + "---|" * (len(tasks) + 2)]
    for name, variant in results["variants"].items():
        cells = []
        for task in tasks:
            score = variant["tasks"][task]
            low, high = score["ci95"]
            cells.append(f"{100 * score['success_rate']:.0f} % ({100 * low:.0f}-{100 * high:.0f})")
        average = f"{100 * variant['average_success']:.1f} %"
        lines.append(f"| {variant['description']} | " + " | ".join(cells) + f" | {average} |")
    for name in missing:
        lines.append(f"| {VARIANTS[name]} | " + " | ".join("not run" for _ in tasks) + " | not run |")
    results["not_run"] = missing
    episodes = {task: variant["tasks"][task]["episodes"] for task in tasks}
    lines += ["", f"Success rate (Wilson 95 % interval) over {episodes} closed-loop episodes per task, seeds from "
              f"{variant['seed_base']}; demonstrations per task {dict(demos)} ({dict(keyframes)} keyframes)."]
    args.json.write_text(json.dumps(results, indent=2) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
