"""The network's raw outputs (logits and continuous values, batched), before decoding to poses.

Binary conventions, used by the heads, the targets and the decoding: gripper class 1 = closed,
collision class 1 = the planner may ignore collisions, role class 0 = the LEFT arm is primary,
class 1 = the RIGHT arm is primary (the paper's xi).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

GRIPPER_CLOSED = 1
IGNORE_COLLISIONS = 1
LEFT_PRIMARY = 0
RIGHT_PRIMARY = 1
ARM_SIDES = ("left", "right")  # index = role class: ARM_SIDES[xi] is the primary arm


@dataclass
class PrimaryPrediction:
    """One primary decoder's output: an arm's action in C_bc."""

    heatmap_logits: torch.Tensor  # (B, V, S, S), one softmax over the S*S pixels per view
    rotation_logits: torch.Tensor  # (B, 3, bins): extrinsic x, y, z Euler angle bins
    gripper_logits: torch.Tensor  # (B, 2)
    collision_logits: torch.Tensor  # (B, 2)
    # (B, V, C, S, S) the full-resolution features the heatmaps are projected from (the auxiliary
    # decoder's heatmap translation reads them); None where no decoder needs them.
    pixel_features: torch.Tensor | None = None


@dataclass
class AuxiliaryPrediction:
    """The auxiliary decoder's output, in the configured auxiliary frame.

    auxiliary_frame "primary" (C_pc, the paper): ``points`` are per-view 2D offsets from the
    primary's 2D points and ``euler_deg`` the rotation relative to the primary's, R_p^T R_a.
    auxiliary_frame "base" (C_bc): ``points`` are the auxiliary's own 2D points and ``euler_deg``
    its rotation in the cell frame. Points are in pixels divided by the image size S.
    auxiliary_translation heatmap: ``heatmap_logits`` places the auxiliary in C_bc as the primary's
    heatmaps do and is what decoding reads; ``points`` are still predicted (and trained) as above.
    ``euler_deg`` is unwrapped (any real number); decoding wraps it to [0, 360).
    """

    points: torch.Tensor  # (B, V, 2), (u, v) / S
    euler_deg: torch.Tensor  # (B, 3)
    gripper_logits: torch.Tensor  # (B, 2)
    collision_logits: torch.Tensor  # (B, 2)
    heatmap_logits: torch.Tensor | None = None  # (B, V, S, S), auxiliary_translation heatmap


@dataclass
class NetworkOutput:
    primary: PrimaryPrediction
    # AuxiliaryPrediction with decoders primary_auxiliary; a second PrimaryPrediction (the
    # auxiliary arm, predicted like the primary in C_bc) with decoders primary_primary.
    auxiliary: AuxiliaryPrediction | PrimaryPrediction
    role_logits: torch.Tensor | None  # (B, 2) xi logits; None when the role is fixed


def fixed_role_class(role: str) -> int:
    """The role class of a fixed-role config (role fixed_left or fixed_right)."""
    if role == "fixed_left":
        return LEFT_PRIMARY
    if role == "fixed_right":
        return RIGHT_PRIMARY
    raise ValueError(f"role {role!r} is not a fixed role")
