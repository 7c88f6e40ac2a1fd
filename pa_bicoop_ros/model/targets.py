"""Training targets: from ground-truth keyframes of the two physical arms to per-role tensors.

Labels come per physical arm (index 0 left, 1 right) plus which arm is primary. They are mapped
to primary / auxiliary by the ground-truth role (role learned) or by the configured arm (role
fixed_left / fixed_right, where the network never predicts a role). The auxiliary targets are
then expressed in the configured auxiliary frame:
* C_pc (auxiliary_frame primary, the paper): per-view 2D offsets = auxiliary pixels - primary
  pixels (geometry.frames.offsets_from_points) and Euler angles relative to the ground-truth
  primary rotation (geometry.frames.auxiliary_euler_to_primary);
* mirrored C_pc (auxiliary_frame primary_mirrored): C_pc, and where the left arm is primary both
  as the cell's mirror y -> -y shows them (geometry.frames.mirrored_where), so that the side the
  auxiliary arm lies on is one direction whichever arm is primary;
* C_bc (auxiliary_frame base): the auxiliary's own pixels and Euler angles.
2D targets for the auxiliary decoder are in pixels divided by S, like its outputs. Heatmap targets
are the renderer's Gaussians (sigma from the config) at the projected ground-truth points.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from pa_bicoop_ros.geometry.frames import auxiliary_euler_to_primary, mirrored_where, offsets_from_points
from pa_bicoop_ros.geometry.rotations import euler_to_bins, quaternion_to_euler
from pa_bicoop_ros.model.config import ModelConfig
from pa_bicoop_ros.model.outputs import LEFT_PRIMARY, RIGHT_PRIMARY, fixed_role_class
from pa_bicoop_ros.model.view_projection import ViewProjection


@dataclass
class KeyframeLabels:
    """Ground truth of a batch of keyframes, per physical arm: index 0 left, 1 right."""

    positions: torch.Tensor  # (B, 2, 3) metres in C_bc
    quaternions: torch.Tensor  # (B, 2, 4) x y z w in C_bc
    gripper_closed: torch.Tensor  # (B, 2) bool or 0/1
    ignore_collisions: torch.Tensor  # (B, 2) bool or 0/1
    primary_arm: torch.Tensor  # (B,) 0 = left primary, 1 = right primary (the paper's xi)

    def validate(self) -> int:
        """Raise ValueError on a malformed field; return the batch size."""
        batch = self.positions.shape[0]
        expected = {
            "positions": (batch, 2, 3),
            "quaternions": (batch, 2, 4),
            "gripper_closed": (batch, 2),
            "ignore_collisions": (batch, 2),
            "primary_arm": (batch,),
        }
        for name, shape in expected.items():
            value = getattr(self, name)
            if tuple(value.shape) != shape:
                raise ValueError(f"labels.{name} must have shape {shape}, got {tuple(value.shape)}")
        roles = self.primary_arm
        if not bool(torch.all((roles == LEFT_PRIMARY) | (roles == RIGHT_PRIMARY))):
            raise ValueError("labels.primary_arm must be 0 (left) or 1 (right)")
        finite = torch.isfinite(self.positions).all() & torch.isfinite(self.quaternions).all()
        if not bool(finite):
            raise ValueError("labels.positions and labels.quaternions must be finite")
        return batch


@dataclass
class ArmTargets:
    """One arm's targets in C_bc (what a primary decoder is trained on)."""

    pixels: torch.Tensor  # (B, V, 2) its point's (u, v) in every view
    heatmaps: torch.Tensor  # (B, V, S, S) Gaussian at `pixels`, each view summing to 1
    euler_deg: torch.Tensor  # (B, 3) in [0, 360)
    rotation_bins: torch.Tensor  # (B, 3) int64
    gripper: torch.Tensor  # (B,) int64 class, outputs.GRIPPER_CLOSED = closed
    collision: torch.Tensor  # (B,) int64 class, outputs.IGNORE_COLLISIONS = ignore


@dataclass
class LossTargets:
    primary: ArmTargets
    auxiliary: ArmTargets
    auxiliary_points: torch.Tensor  # (B, V, 2) / S: offsets (C_pc) or the auxiliary's points (C_bc)
    auxiliary_euler_deg: torch.Tensor  # (B, 3) in the auxiliary frame, [0, 360)
    primary_arm: torch.Tensor  # (B,) int64: the role class the targets were mapped with


def left_primary_in_the_mirror(
    offsets: torch.Tensor, euler_deg: torch.Tensor, roles: torch.Tensor, projection: ViewProjection
) -> tuple[torch.Tensor, torch.Tensor]:
    """C_pc offsets (B, V, 2, any unit) and relative Euler angles (B, 3), the rows whose role (B,)
    is LEFT_PRIMARY as the mirror y -> -y shows them: the mirrored C_pc. Its own inverse, so
    decoding maps a prediction back with it."""
    return mirrored_where(roles == LEFT_PRIMARY, offsets, euler_deg, projection.mirrored_offset_signs().to(offsets))


def role_classes(labels: KeyframeLabels, config: ModelConfig) -> torch.Tensor:
    """(B,) the primary arm per sample: the label when the role is learned, else the fixed arm."""
    if config.ablation.role == "learned":
        return labels.primary_arm.long()
    return torch.full_like(labels.primary_arm, fixed_role_class(config.ablation.role), dtype=torch.long)


def build_targets(
    labels: KeyframeLabels, projection: ViewProjection, config: ModelConfig
) -> LossTargets:
    """The loss targets of a labelled batch, in the views of `projection` (see the module notes)."""
    batch = labels.validate()
    primary_arm = role_classes(labels, config)
    rows = torch.arange(batch, device=primary_arm.device)

    def arm_targets(arm: torch.Tensor) -> ArmTargets:
        pixels = projection.points_to_pixels(labels.positions[rows, arm].float())
        euler = quaternion_to_euler(labels.quaternions[rows, arm].float())
        return ArmTargets(
            pixels=pixels,
            heatmaps=projection.gaussian_heatmaps(pixels, config.loss.heatmap_sigma_px),
            euler_deg=euler,
            rotation_bins=euler_to_bins(euler, config.rotation_resolution_deg),
            gripper=labels.gripper_closed[rows, arm].long(),
            collision=labels.ignore_collisions[rows, arm].long(),
        )

    primary = arm_targets(primary_arm)
    auxiliary = arm_targets(1 - primary_arm)
    if config.ablation.relative_to_primary:
        points = offsets_from_points(primary.pixels, auxiliary.pixels)
        euler = auxiliary_euler_to_primary(primary.euler_deg, auxiliary.euler_deg)
        if config.ablation.auxiliary_frame == "primary_mirrored":
            points, euler = left_primary_in_the_mirror(points, euler, primary_arm, projection)
    else:
        points, euler = auxiliary.pixels, auxiliary.euler_deg
    return LossTargets(
        primary=primary,
        auxiliary=auxiliary,
        auxiliary_points=points / config.image_size,
        auxiliary_euler_deg=euler,
        primary_arm=primary_arm,
    )
