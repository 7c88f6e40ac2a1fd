"""KeyframeSample lists -> one batch: padded clouds, proprioception, instructions and KeyframeLabels.

Collation runs on the CPU (in DataLoader workers when there are any); `network_inputs` then moves
the batch to the training device, renders the virtual views there and tokenises the instructions.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from pa_bicoop_ros.data.dataset import KeyframeSample
from pa_bicoop_ros.geometry.se3 import pose_from_transform
from pa_bicoop_ros.model.targets import KeyframeLabels
from pa_bicoop_ros.perception.point_cloud import batch_point_clouds
from pa_bicoop_ros.perception.virtual_views import VirtualViews

Tokenizer = Callable[[list[str], torch.device], tuple[torch.Tensor, torch.Tensor]]


@dataclass
class SampleBatch:
    points: torch.Tensor  # (B, N, 3) float32, cell frame, zero padding
    colors: torch.Tensor  # (B, N, 3) float32 in [0, 1]
    valid: torch.Tensor  # (B, N) bool
    proprioception: torch.Tensor  # (B, 12) float32, cell joint order
    instructions: list[str]
    labels: KeyframeLabels

    def __len__(self) -> int:
        return len(self.instructions)

    def to(self, device: torch.device) -> SampleBatch:
        labels = KeyframeLabels(**{name: value.to(device) for name, value in vars(self.labels).items()})
        return SampleBatch(
            self.points.to(device), self.colors.to(device), self.valid.to(device),
            self.proprioception.to(device), self.instructions, labels,
        )


def collate_samples(samples: Sequence[KeyframeSample]) -> SampleBatch:
    if not samples:
        raise ValueError("a batch needs at least one sample")
    points, colors, valid = batch_point_clouds([(sample.points, sample.colors) for sample in samples])
    poses = pose_from_transform(np.stack([sample.tool_poses for sample in samples]))
    labels = KeyframeLabels(
        positions=torch.as_tensor(poses.position, dtype=torch.float32),
        quaternions=torch.as_tensor(poses.quaternion_xyzw, dtype=torch.float32),
        gripper_closed=torch.as_tensor(np.stack([sample.gripper_closed for sample in samples])).long(),
        ignore_collisions=torch.as_tensor(np.stack([sample.ignore_collisions for sample in samples])).long(),
        primary_arm=torch.tensor([sample.primary for sample in samples], dtype=torch.long),
    )
    labels.validate()
    proprioception = torch.as_tensor(np.stack([sample.proprioception for sample in samples]), dtype=torch.float32)
    return SampleBatch(points, colors, valid, proprioception, [sample.instruction for sample in samples], labels)


def network_inputs(
    batch: SampleBatch, renderer: VirtualViews, tokenize: Tokenizer
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """(images, proprioception, token ids, token padding) for PABiCoopNetwork.forward, on the
    batch's device (call batch.to(device) first)."""
    images = renderer.render(batch.points, batch.colors, batch.valid)
    token_ids, token_padding = tokenize(batch.instructions, batch.points.device)
    return images, batch.proprioception, token_ids, token_padding
