"""The paper's training loss: L = L_P + lambda_A L_A + lambda_xi L_xi, returned with its parts.

Reductions (batch means throughout):
* L_P = CE(heatmaps) + CE(rotation bins) + CE(gripper) + CE(collision). The heatmap term is the
  cross-entropy between each view's softmax and its Gaussian target, averaged over views; the
  rotation term sums the three Euler axes' CEs (as RVT does).
* L_A = MSE(2D points, in units of auxiliary_point_unit_px pixels, averaged over views and u, v)
  + CE(gripper) + CE(collision) + kappa * circular MSE(Euler angles, in degrees), the circular term
  averaged over the three angles. With auxiliary_translation heatmap the 2D-point MSE is replaced
  by the heatmap cross-entropy of L_P, against the auxiliary's Gaussians in C_bc.
  With decoders primary_primary the second decoder is a primary decoder and L_A is its L_P
  (both arms get primary losses; lambda_A still weights it).
* L_xi = CE(role logits, primary-arm class); 0 when the role is fixed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torch.nn import functional

from pa_bicoop_ros.geometry.rotations import circular_distance_deg
from pa_bicoop_ros.model.config import ModelConfig
from pa_bicoop_ros.model.outputs import AuxiliaryPrediction, NetworkOutput, PrimaryPrediction
from pa_bicoop_ros.model.targets import ArmTargets, LossTargets


@dataclass
class LossBreakdown:
    total: torch.Tensor
    primary: torch.Tensor  # L_P
    auxiliary: torch.Tensor  # L_A, before lambda_A
    role: torch.Tensor  # L_xi, before lambda_xi
    # The terms L_P and L_A sum, as they enter them (kappa applied): "primary_heatmap", ...,
    # "auxiliary_points", "auxiliary_rotation", ...; the log shows which one dominates.
    terms: dict[str, torch.Tensor] = field(default_factory=dict)

    def as_floats(self) -> dict[str, float]:
        names = ("total", "primary", "auxiliary", "role")
        values = {name: float(getattr(self, name).detach()) for name in names}
        return {**values, **{f"term_{name}": float(value.detach()) for name, value in self.terms.items()}}


def circular_squared_error(predicted_deg: torch.Tensor, target_deg: torch.Tensor) -> torch.Tensor:
    """Element-wise min(|d|, 360 - |d|)^2 of angles in degrees (unwrapped inputs allowed).

    45 vs 270 gives 135^2 (not the 225^2 of a plain squared error).
    """
    return circular_distance_deg(predicted_deg, target_deg) ** 2


def primary_loss(prediction: PrimaryPrediction, targets: ArmTargets) -> torch.Tensor:
    return sum(primary_terms(prediction, targets).values())


def heatmap_cross_entropy(logits: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """Each view's softmax (B, V, S, S logits) against its target distribution, averaged."""
    return -(targets.flatten(2) * torch.log_softmax(logits.flatten(2), dim=-1)).sum(-1).mean()


def primary_terms(prediction: PrimaryPrediction, targets: ArmTargets) -> dict[str, torch.Tensor]:
    heatmap = heatmap_cross_entropy(prediction.heatmap_logits, targets.heatmaps)
    rotation = functional.cross_entropy(
        prediction.rotation_logits.flatten(0, 1), targets.rotation_bins.flatten(), reduction="none"
    ).reshape(targets.rotation_bins.shape).sum(-1).mean()
    gripper = functional.cross_entropy(prediction.gripper_logits, targets.gripper)
    collision = functional.cross_entropy(prediction.collision_logits, targets.collision)
    return {"heatmap": heatmap, "rotation": rotation, "gripper": gripper, "collision": collision}


def auxiliary_loss(
    prediction: AuxiliaryPrediction, targets: LossTargets, kappa: float, image_size: int, point_unit_px: float = 1.0
) -> torch.Tensor:
    return sum(auxiliary_terms(prediction, targets, kappa, image_size, point_unit_px).values())


def auxiliary_terms(
    prediction: AuxiliaryPrediction, targets: LossTargets, kappa: float, image_size: int, point_unit_px: float = 1.0
) -> dict[str, torch.Tensor]:
    # The paper's MSE over the multi-view 2D points; the paper leaves its unit open. The network
    # works in fractions of the image: an MSE in those is image_size^2 times weaker than the other
    # terms and the auxiliary translation barely learns (v1), one in pixels starts near 360 and
    # outweighs the rest (v3); the unit sets that balance (config: loss.auxiliary_point_unit_px).
    # auxiliary_translation heatmap adds the heatmap's CE and keeps the points' MSE (auxiliary_decoder.py).
    scale = image_size / point_unit_px
    translation = {"points": functional.mse_loss(prediction.points * scale, targets.auxiliary_points * scale)}
    if prediction.heatmap_logits is not None:
        translation["heatmap"] = heatmap_cross_entropy(prediction.heatmap_logits, targets.auxiliary.heatmaps)
    rotation = circular_squared_error(prediction.euler_deg, targets.auxiliary_euler_deg).mean()
    gripper = functional.cross_entropy(prediction.gripper_logits, targets.auxiliary.gripper)
    collision = functional.cross_entropy(prediction.collision_logits, targets.auxiliary.collision)
    return {**translation, "gripper": gripper, "collision": collision, "rotation": kappa * rotation}


def pabicoop_loss(
    output: NetworkOutput, targets: LossTargets, config: ModelConfig
) -> LossBreakdown:
    primary_parts = primary_terms(output.primary, targets.primary)
    if isinstance(output.auxiliary, AuxiliaryPrediction):
        auxiliary_parts = auxiliary_terms(output.auxiliary, targets, config.loss.kappa, config.image_size,
                                          config.loss.auxiliary_point_unit_px)
    else:
        auxiliary_parts = primary_terms(output.auxiliary, targets.auxiliary)
    primary, auxiliary = sum(primary_parts.values()), sum(auxiliary_parts.values())
    if output.role_logits is not None:
        role = functional.cross_entropy(output.role_logits, targets.primary_arm)
    else:
        role = torch.zeros((), device=primary.device)
    total = primary + config.loss.lambda_auxiliary * auxiliary + config.loss.lambda_role * role
    terms = {**{f"primary_{k}": v for k, v in primary_parts.items()},
             **{f"auxiliary_{k}": v for k, v in auxiliary_parts.items()}}
    return LossBreakdown(total=total, primary=primary, auxiliary=auxiliary, role=role, terms=terms)
