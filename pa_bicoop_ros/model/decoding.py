"""From raw network outputs to one keyframe per sample, per physical arm, in the cell frame C_bc.

Primary: the translation from the multi-view heatmaps (the renderer's heatmaps_to_points: the
voxel the views' softmax heatmaps agree on best, refined within the voxel), the rotation from the
argmax bins, refined within the bin (`refined_bin_angles`). The paper takes the voxel's and the
bin's centres.
Auxiliary, auxiliary_frame primary (the paper's coordinate transformation):
R_A = Gamma(R_P) Gamma(R_hat_A) and V_A = V_P + V_hat_A, back-projected to 3D, where V_P are the
2D points of the decoded primary translation in every view (so the auxiliary is placed relative
to where the primary arm will actually go).
auxiliary_frame primary_mirrored: the same, after mirroring the prediction back where xi (or the
fixed role) makes the left arm primary. auxiliary_frame base: the auxiliary's own 2D points and
angles, no transform. auxiliary_translation heatmap: the translation from the auxiliary's own
heatmaps, as the primary's; the rotation as above. primary_primary:
the second decoder is decoded like the primary. Finally xi (or the fixed role) says which
physical arm is the primary.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from pa_bicoop_ros.geometry.frames import auxiliary_euler_to_base, points_from_offsets
from pa_bicoop_ros.geometry.rotations import bins_to_euler, euler_to_quaternion, wrap_degrees
from pa_bicoop_ros.model.config import ModelConfig
from pa_bicoop_ros.model.outputs import (
    ARM_SIDES,
    GRIPPER_CLOSED,
    IGNORE_COLLISIONS,
    LEFT_PRIMARY,
    AuxiliaryPrediction,
    NetworkOutput,
    PrimaryPrediction,
    fixed_role_class,
)
from pa_bicoop_ros.model.targets import left_primary_in_the_mirror
from pa_bicoop_ros.model.view_projection import ViewProjection


# Pixels on either side of the best voxel's, and bins on either side of the best angle's, that
# refine a decoded translation and angle (v8 open loop, two seed blocks of 10 episodes a task;
# models/pa_bicoop_cpu.md, fourteenth pass). Translation, 3: primary 0.79-1.17 -> 0.74-1.08 cm,
# auxiliary 0.58-1.04 -> 0.36-0.82 cm (2 less, 4 about the same). Rotation, 2: primary 0.4-1.3 deg
# better (1 less on lift_tray, 4 no better).
TRANSLATION_NEIGHBOURS = 3
ROTATION_NEIGHBOURS = 2


@dataclass(frozen=True, eq=False)
class ArmPrediction:
    position: np.ndarray  # (3,) metres in C_bc
    quaternion_xyzw: np.ndarray  # (4,)
    euler_deg: np.ndarray  # (3,) the same rotation in the project's Euler convention
    gripper_closed: bool
    gripper_closed_probability: float
    ignore_collisions: bool


@dataclass(frozen=True, eq=False)
class KeyframePrediction:
    left: ArmPrediction
    right: ArmPrediction
    primary_arm: str  # "left" or "right"
    primary_probability: float  # the role module's confidence; 1.0 for a fixed role
    heatmaps: np.ndarray  # (V, S, S) the primary decoder's per-view softmax, for visualisation

    def arm(self, side: str) -> ArmPrediction:
        if side not in ARM_SIDES:
            raise ValueError(f"arm side must be one of {ARM_SIDES}, got {side!r}")
        return self.left if side == "left" else self.right


@dataclass
class _BatchPose:
    position: torch.Tensor  # (B, 3)
    euler_deg: torch.Tensor  # (B, 3)
    gripper_probability: torch.Tensor  # (B,)
    collision_probability: torch.Tensor  # (B,)


def _binary_probabilities(
    prediction: PrimaryPrediction | AuxiliaryPrediction,
) -> tuple[torch.Tensor, torch.Tensor]:
    return (
        torch.softmax(prediction.gripper_logits, -1)[:, GRIPPER_CLOSED],
        torch.softmax(prediction.collision_logits, -1)[:, IGNORE_COLLISIONS],
    )


def _primary_pose(
    prediction: PrimaryPrediction, projection: ViewProjection, config: ModelConfig
) -> _BatchPose:
    position = projection.heatmaps_to_points(prediction.heatmap_logits, TRANSLATION_NEIGHBOURS)
    euler = refined_bin_angles(prediction.rotation_logits, config.rotation_resolution_deg)
    return _BatchPose(position, euler, *_binary_probabilities(prediction))


def refined_bin_angles(logits: torch.Tensor, resolution_deg: float,
                       neighbours: int = ROTATION_NEIGHBOURS) -> torch.Tensor:
    """Angles (..., 3) in degrees from bin logits (..., 3, bins): the best bin's centre moved by the
    softmax-weighted mean offset of the bins within `neighbours` of it, around the circle.

    A network unsure between two neighbouring bins is most likely between them; the bin centre
    alone is off by up to half a bin (2.5 deg at 5 deg bins) even when it is the right bin. Only
    the neighbourhood counts, so a second mode far away cannot drag the angle towards it. A
    distribution with all its mass on one bin gives that bin's centre, as the argmax does.
    """
    best = logits.argmax(-1, keepdim=True)
    offsets = torch.arange(-neighbours, neighbours + 1, device=logits.device)
    window = torch.remainder(best + offsets, logits.shape[-1])
    weights = torch.softmax(logits.gather(-1, window), -1)
    shift = (weights * offsets.to(weights.dtype)).sum(-1)
    return bins_to_euler(best[..., 0], resolution_deg) + shift * resolution_deg


def _auxiliary_pose(
    prediction: AuxiliaryPrediction,
    primary: _BatchPose,
    roles: torch.Tensor,
    projection: ViewProjection,
    config: ModelConfig,
) -> _BatchPose:
    euler = prediction.euler_deg
    if prediction.heatmap_logits is not None:  # its own point in C_bc (the frame is primary or base)
        position = projection.heatmaps_to_points(prediction.heatmap_logits, TRANSLATION_NEIGHBOURS)
    else:
        pixels = prediction.points * config.image_size
        if config.ablation.auxiliary_frame == "primary_mirrored":  # back from the mirror, by the role read
            pixels, euler = left_primary_in_the_mirror(pixels, euler, roles, projection)
        if config.ablation.relative_to_primary:
            pixels = points_from_offsets(projection.points_to_pixels(primary.position), pixels)
        position = projection.pixels_to_points(pixels)
    relative = config.ablation.relative_to_primary
    euler = auxiliary_euler_to_base(primary.euler_deg, euler) if relative else wrap_degrees(euler)
    return _BatchPose(position, euler, *_binary_probabilities(prediction))


def _arm(pose: _BatchPose, quaternions: np.ndarray, row: int) -> ArmPrediction:
    gripper = float(pose.gripper_probability[row])
    return ArmPrediction(
        position=pose.position[row].numpy().astype(np.float64),
        quaternion_xyzw=quaternions[row],
        euler_deg=pose.euler_deg[row].numpy().astype(np.float64),
        gripper_closed=gripper > 0.5,
        gripper_closed_probability=gripper,
        ignore_collisions=bool(pose.collision_probability[row] > 0.5),
    )


@torch.no_grad()
def decode_keyframes(
    output: NetworkOutput, projection: ViewProjection, config: ModelConfig
) -> list[KeyframePrediction]:
    primary = _primary_pose(output.primary, projection, config)
    batch = primary.position.shape[0]
    if output.role_logits is not None:
        role_probabilities = torch.softmax(output.role_logits, -1)
        roles = role_probabilities.argmax(-1)
        confidence = role_probabilities.gather(1, roles[:, None])[:, 0]
    else:
        roles = torch.full((batch,), fixed_role_class(config.ablation.role), dtype=torch.long)
        confidence = torch.ones(batch)
    if isinstance(output.auxiliary, AuxiliaryPrediction):
        auxiliary = _auxiliary_pose(output.auxiliary, primary, roles.to(primary.position.device), projection, config)
    else:
        auxiliary = _primary_pose(output.auxiliary, projection, config)
    primary, auxiliary = (
        _BatchPose(*(tensor.detach().float().cpu() for tensor in vars(pose).values()))
        for pose in (primary, auxiliary)
    )
    primary_quaternions = euler_to_quaternion(primary.euler_deg.double()).numpy()
    auxiliary_quaternions = euler_to_quaternion(auxiliary.euler_deg.double()).numpy()
    logits = output.primary.heatmap_logits
    heatmaps = torch.softmax(logits.flatten(2), -1).reshape(logits.shape).float().cpu().numpy()
    keyframes = []
    for row in range(batch):
        primary_arm = _arm(primary, primary_quaternions, row)
        auxiliary_arm = _arm(auxiliary, auxiliary_quaternions, row)
        left_is_primary = int(roles[row]) == LEFT_PRIMARY
        keyframes.append(
            KeyframePrediction(
                left=primary_arm if left_is_primary else auxiliary_arm,
                right=auxiliary_arm if left_is_primary else primary_arm,
                primary_arm=ARM_SIDES[int(roles[row])],
                primary_probability=float(confidence[row]),
                heatmaps=heatmaps[row],
            )
        )
    return keyframes
