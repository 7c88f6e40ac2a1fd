"""The token that summarises a primary prediction for the auxiliary decoder and the role module.

Features, all differentiable so that the auxiliary (and role) losses train the primary decoder
too:
* per-view 2D points: the soft-argmax (expected) pixels of each view's heatmap, from the
  renderer's soft_pixels, divided by S; for a sharp heatmap this is the peak that decoding uses;
* the three Euler angles: each angle's bin distribution summarised by its expected (sin, cos),
  which is periodic (bins 0 and 71 are neighbours) and, for a confident prediction, the direction
  of the argmax bin;
* the gripper-closed and ignore-collisions probabilities.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from pa_bicoop_ros.model.blocks import FeedForward
from pa_bicoop_ros.model.config import ModelConfig
from pa_bicoop_ros.model.outputs import GRIPPER_CLOSED, IGNORE_COLLISIONS, PrimaryPrediction
from pa_bicoop_ros.model.view_projection import ViewProjection


class PrimaryActionToken(nn.Module):
    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        bins = config.rotation_bins
        angles = torch.arange(bins, dtype=torch.float32) * (2 * math.pi / bins)
        self.register_buffer("bin_sin", torch.sin(angles), persistent=False)
        self.register_buffer("bin_cos", torch.cos(angles), persistent=False)
        features = 2 * config.view_count + 6 + 2
        self.mlp = FeedForward(features, config.width, config.width)

    def forward(self, primary: PrimaryPrediction, projection: ViewProjection) -> torch.Tensor:
        """-> (B, 1, D)."""
        pixels = projection.soft_pixels(primary.heatmap_logits) / self.config.image_size
        probabilities = torch.softmax(primary.rotation_logits, dim=-1)
        rotation = torch.stack([probabilities @ self.bin_sin, probabilities @ self.bin_cos], dim=-1)
        binaries = torch.stack(
            [
                torch.softmax(primary.gripper_logits, dim=-1)[:, GRIPPER_CLOSED],
                torch.softmax(primary.collision_logits, dim=-1)[:, IGNORE_COLLISIONS],
            ],
            dim=-1,
        )
        features = torch.cat([pixels.flatten(1), rotation.flatten(1), binaries], dim=-1)
        return self.mlp(features)[:, None, :]
