"""The token that summarises a primary prediction for the auxiliary decoder and the role module.

Features (ablation switch ``primary_token``):
* ``argmax`` (the paper): each view's heatmap peak pixel, divided by S; the three Euler angles of
  the highest-scoring bins, as (sin, cos) so that bins 0 and 71 are neighbours; the predicted
  gripper-closed and ignore-collisions classes (0 / 1). Not differentiable: the auxiliary and role
  losses reach the shared encoder through the decoders' attention, never the primary heads, so
  they cannot reshape the primary heatmap.
* ``soft`` (checkpoints before the switch; an ablation): the same features as expectations, all
  differentiable: soft-argmax pixels (the renderer's soft_pixels), each angle's expected
  (sin, cos) under its bin distribution, and the two probabilities. The auxiliary and role losses
  then train the primary decoder too.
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
        soft = self.config.ablation.primary_token == "soft"
        features = self._soft(primary, projection) if soft else self._argmax(primary)
        return self.mlp(features)[:, None, :]

    @torch.no_grad()
    def _argmax(self, primary: PrimaryPrediction) -> torch.Tensor:
        size = self.config.image_size
        peak = primary.heatmap_logits.flatten(-2).argmax(-1)  # (B, V), row-major: v * S + u
        pixels = torch.stack([peak % size, peak // size], dim=-1).to(primary.heatmap_logits.dtype) / size
        bins = primary.rotation_logits.argmax(-1)  # (B, 3)
        rotation = torch.stack([self.bin_sin[bins], self.bin_cos[bins]], dim=-1)
        binaries = torch.stack(
            [primary.gripper_logits.argmax(-1) == GRIPPER_CLOSED,
             primary.collision_logits.argmax(-1) == IGNORE_COLLISIONS],
            dim=-1,
        ).to(pixels.dtype)
        return torch.cat([pixels.flatten(1), rotation.flatten(1), binaries], dim=-1)

    def _soft(self, primary: PrimaryPrediction, projection: ViewProjection) -> torch.Tensor:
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
        return torch.cat([pixels.flatten(1), rotation.flatten(1), binaries], dim=-1)
