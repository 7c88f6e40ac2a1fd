"""How well a checkpoint fits its own training samples, open loop: per task and arm role, the
translation and rotation errors of the decoded keyframes and the gripper and xi accuracy.

Where an instruction names an arm ("... with the left arm"), each sample is also decoded with
that word swapped for the other arm's: xi then still right says the role is read from the scene
(or not at all), xi then wrong says it follows the word. Both at the first keyframe, the one read
from the scene alone, as well as over every keyframe.

The closed-loop table says whether episodes succeed; this says why not: an arm predicted 3 cm off
on the very samples it was trained on is underfitting, not failing to generalise.

    .venv/bin/python tools/fit_report.py CHECKPOINT DATASET [--json FILE]   # markdown on stdout
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
from collections import defaultdict
from collections.abc import Sequence

import numpy as np
import torch

from pa_bicoop_ros.cell import ARM_SIDES, load_cell
from pa_bicoop_ros.data.dataset import KeyframeSample, load_dataset
from pa_bicoop_ros.geometry.se3 import pose_from_transform
from pa_bicoop_ros.model.checkpoint import LoadedCheckpoint, load_checkpoint
from pa_bicoop_ros.model.decoding import decode_keyframes
from pa_bicoop_ros.training.batching import collate_samples, network_inputs
from pa_bicoop_ros.training.metrics import geodesic_deg

BATCH = 16
_ARM_WORD = re.compile(r"\b(left|right)\b")


def swap_arm_words(instruction: str) -> str:
    """The instruction with "left" and "right" exchanged; unchanged when it names no arm."""
    return _ARM_WORD.sub(lambda word: "right" if word.group(1) == "left" else "left", instruction)


Errors = dict[tuple[str, str], dict[str, list[float]]]


@torch.no_grad()
def fit_errors(checkpoint: LoadedCheckpoint, dataset: Sequence[KeyframeSample]) -> Errors:
    """{(task, "primary" | "auxiliary"): {"cm": [...], "deg": [...], "gripper": [...], "xi": [...]}}, and
    for tasks whose instructions name an arm {(task, "xi_all" | "xi_first"): {"xi": [...],
    "xi_word_swapped": [...]}} (every keyframe, the first keyframe)."""
    network, views = checkpoint.network.eval(), checkpoint.renderer
    errors: dict[tuple[str, str], dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for first in range(0, len(dataset), BATCH):
        samples = [dataset[i] for i in range(first, min(first + BATCH, len(dataset)))]
        batch = collate_samples(samples)
        keyframes = decode_keyframes(network(*network_inputs(batch, views, network.tokenize)), views, network.config)
        swapped_texts = [swap_arm_words(text) for text in batch.instructions]
        swapped = keyframes  # a batch whose instructions name no arm needs no second pass
        if swapped_texts != batch.instructions:
            swapped_batch = dataclasses.replace(batch, instructions=swapped_texts)
            swapped = decode_keyframes(network(*network_inputs(swapped_batch, views, network.tokenize)), views,
                                       network.config)
        for sample, keyframe, other, swapped_text in zip(samples, keyframes, swapped, swapped_texts):
            true_arm = ARM_SIDES[sample.primary]
            if swapped_text != sample.instruction:
                for scope in ("all", "first") if sample.keyframe_index == 0 else ("all",):
                    row = errors[(sample.task, f"xi_{scope}")]
                    row["xi"].append(float(keyframe.primary_arm == true_arm))
                    row["xi_word_swapped"].append(float(other.primary_arm == true_arm))
            for index, side in enumerate(ARM_SIDES):
                role = "primary" if sample.primary == index else "auxiliary"
                position, quaternion = pose_from_transform(sample.tool_poses[index])
                arm = keyframe.arm(side)
                row = errors[(sample.task, role)]
                row["cm"].append(float(np.linalg.norm(arm.position - position)) * 100)
                row["deg"].append(geodesic_deg(arm.quaternion_xyzw, quaternion))
                row["gripper"].append(float(arm.gripper_closed == bool(sample.gripper_closed[index])))
                row["xi"].append(float(keyframe.primary_arm == true_arm))
    return errors


def summarise(errors: Errors) -> list[dict]:
    rows = []
    for (task, role), values in sorted(errors.items()):
        if role.startswith("xi_"):
            continue
        cm, deg = np.array(values["cm"]), np.array(values["deg"])
        rows.append({
            "task": task, "role": role, "samples": len(cm),
            "translation_cm_median": float(np.median(cm)), "translation_cm_p90": float(np.percentile(cm, 90)),
            "rotation_deg_median": float(np.median(deg)), "rotation_deg_p90": float(np.percentile(deg, 90)),
            "gripper_accuracy": float(np.mean(values["gripper"])), "xi_accuracy": float(np.mean(values["xi"])),
        })
    return rows


def summarise_arm_words(errors: Errors) -> list[dict]:
    return [{"task": task, "keyframes": role.removeprefix("xi_"), "samples": len(values["xi"]),
             "xi_accuracy": float(np.mean(values["xi"])),
             "xi_accuracy_word_swapped": float(np.mean(values["xi_word_swapped"]))}
            for (task, role), values in sorted(errors.items()) if role.startswith("xi_")]


def arm_word_markdown(rows: list[dict]) -> str:
    lines = ["| task | keyframes | samples | xi right | xi right, arm word swapped |", "|---|---|---|---|---|"]
    lines += [f"| {row['task']} | {row['keyframes']} | {row['samples']} | {row['xi_accuracy']:.0%} | "
              f"{row['xi_accuracy_word_swapped']:.0%} |" for row in rows]
    return "\n".join(lines)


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
    errors = fit_errors(load_checkpoint(args.checkpoint, expected_cell=load_cell()), load_dataset(args.dataset))
    rows, arm_words = summarise(errors), summarise_arm_words(errors)
    if args.json:
        with open(args.json, "w") as stream:
            json.dump({"checkpoint": args.checkpoint, "dataset": args.dataset, "rows": rows,
                       "arm_word_swap": arm_words}, stream, indent=1)
    print(markdown(rows))
    if arm_words:
        print("\nThe role against the instruction's arm word:\n")
        print(arm_word_markdown(arm_words))


if __name__ == "__main__":
    main()
