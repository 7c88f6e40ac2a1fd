"""How well a checkpoint fits its own training samples, open loop: per task and arm role, the
translation and rotation errors of the decoded keyframes and the gripper and xi accuracy.

The closed-loop table says whether episodes succeed; this says why not: an arm predicted 3 cm off
on the very samples it was trained on is underfitting, not failing to generalise.

    .venv/bin/python tools/fit_report.py CHECKPOINT DATASET [--json FILE]   # markdown on stdout
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict

import numpy as np
import torch

from pa_bicoop_ros.cell import ARM_SIDES, load_cell
from pa_bicoop_ros.data.dataset import load_dataset
from pa_bicoop_ros.geometry.se3 import pose_from_transform
from pa_bicoop_ros.model.checkpoint import load_checkpoint
from pa_bicoop_ros.model.decoding import decode_keyframes
from pa_bicoop_ros.training.batching import collate_samples, network_inputs
from pa_bicoop_ros.training.metrics import geodesic_deg

BATCH = 16


@torch.no_grad()
def fit_errors(checkpoint_path: str, dataset_path: str) -> dict[tuple[str, str], dict[str, list[float]]]:
    """{(task, "primary" | "auxiliary"): {"cm": [...], "deg": [...], "gripper": [...], "xi": [...]}}."""
    checkpoint = load_checkpoint(checkpoint_path, expected_cell=load_cell())
    network, views = checkpoint.network.eval(), checkpoint.renderer
    dataset = load_dataset(dataset_path)
    errors: dict[tuple[str, str], dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for first in range(0, len(dataset), BATCH):
        samples = [dataset[i] for i in range(first, min(first + BATCH, len(dataset)))]
        output = network(*network_inputs(collate_samples(samples), views, network.tokenize))
        for sample, keyframe in zip(samples, decode_keyframes(output, views, network.config)):
            for index, side in enumerate(ARM_SIDES):
                role = "primary" if sample.primary == index else "auxiliary"
                position, quaternion = pose_from_transform(sample.tool_poses[index])
                arm = keyframe.arm(side)
                row = errors[(sample.task, role)]
                row["cm"].append(float(np.linalg.norm(arm.position - position)) * 100)
                row["deg"].append(geodesic_deg(arm.quaternion_xyzw, quaternion))
                row["gripper"].append(float(arm.gripper_closed == bool(sample.gripper_closed[index])))
                row["xi"].append(float(keyframe.primary_arm == ARM_SIDES[sample.primary]))
    return errors


def summarise(errors: dict[tuple[str, str], dict[str, list[float]]]) -> list[dict]:
    rows = []
    for (task, role), values in sorted(errors.items()):
        cm, deg = np.array(values["cm"]), np.array(values["deg"])
        rows.append({
            "task": task, "role": role, "samples": len(cm),
            "translation_cm_median": float(np.median(cm)), "translation_cm_p90": float(np.percentile(cm, 90)),
            "rotation_deg_median": float(np.median(deg)), "rotation_deg_p90": float(np.percentile(deg, 90)),
            "gripper_accuracy": float(np.mean(values["gripper"])), "xi_accuracy": float(np.mean(values["xi"])),
        })
    return rows


def markdown(rows: list[dict]) -> str:
    lines = ["| task | arm | samples | translation cm (median / p90) | rotation deg (median / p90) | gripper | xi |",
             "|---|---|---|---|---|---|---|"]
    for row in rows:
        lines.append(
            f"| {row['task']} | {row['role']} | {row['samples']} | {row['translation_cm_median']:.1f} / "
            f"{row['translation_cm_p90']:.1f} | {row['rotation_deg_median']:.1f} / {row['rotation_deg_p90']:.1f} | "
            f"{row['gripper_accuracy']:.0%} | {row['xi_accuracy']:.0%} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint")
    parser.add_argument("dataset")
    parser.add_argument("--json", help="also write the rows to this file")
    args = parser.parse_args()
    rows = summarise(fit_errors(args.checkpoint, args.dataset))
    if args.json:
        with open(args.json, "w") as stream:
            json.dump({"checkpoint": args.checkpoint, "dataset": args.dataset, "rows": rows}, stream, indent=1)
    print(markdown(rows))


if __name__ == "__main__":
    main()
