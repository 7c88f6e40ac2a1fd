"""Shared helpers of the model tests: real renderer views over a 0.32 m box, synthetic inputs, outputs."""

from __future__ import annotations

import torch

from pa_bicoop_ros.model.config import ModelConfig
from pa_bicoop_ros.model.outputs import AuxiliaryPrediction, NetworkOutput, PrimaryPrediction
from pa_bicoop_ros.model.targets import ArmTargets, LossTargets
from pa_bicoop_ros.perception.virtual_views import VirtualViews

BOUNDS_MIN = (-0.16, -0.16, 0.0)
BOUNDS_MAX = (0.16, 0.16, 0.32)  # 0.32 m over 32 px: 1 cm voxels in `tiny`, centres at 0.5 cm


def make_views(config: ModelConfig) -> VirtualViews:
    return VirtualViews(BOUNDS_MIN, BOUNDS_MAX, config.views, config.image_size)


def synthetic_images(config: ModelConfig, batch: int, generator: torch.Generator) -> torch.Tensor:
    """Random views whose last two channels are the pixel coordinates in [-1, 1], as rendered."""
    size = config.image_size
    shape = (batch, config.view_count, config.image_channels, size, size)
    images = torch.rand(shape, generator=generator) * 2 - 1
    steps = (torch.arange(size) + 0.5) / size * 2 - 1
    rows, columns = torch.meshgrid(steps, steps, indexing="ij")
    images[:, :, -2] = columns
    images[:, :, -1] = rows
    return images


def _logits(classes: torch.Tensor, count: int) -> torch.Tensor:
    return torch.nn.functional.one_hot(classes, count).float() * 20.0


def _primary_from(targets: ArmTargets) -> PrimaryPrediction:
    return PrimaryPrediction(
        heatmap_logits=torch.log(targets.heatmaps.clamp_min(1e-30)),  # finite logits
        rotation_logits=_logits(targets.rotation_bins, 72),
        gripper_logits=_logits(targets.gripper, 2),
        collision_logits=_logits(targets.collision, 2),
    )


def perfect_output(targets: LossTargets, config: ModelConfig) -> NetworkOutput:
    """The raw output that matches the targets: what a perfectly trained network would give."""
    if config.ablation.decoders == "primary_primary":
        auxiliary = _primary_from(targets.auxiliary)
    else:
        heatmap = config.ablation.auxiliary_translation == "heatmap"
        auxiliary = AuxiliaryPrediction(
            points=targets.auxiliary_points,
            euler_deg=targets.auxiliary_euler_deg,
            gripper_logits=_logits(targets.auxiliary.gripper, 2),
            collision_logits=_logits(targets.auxiliary.collision, 2),
            heatmap_logits=_primary_from(targets.auxiliary).heatmap_logits if heatmap else None,
        )
    role = _logits(targets.primary_arm, 2) if config.ablation.role == "learned" else None
    return NetworkOutput(_primary_from(targets.primary), auxiliary, role)


