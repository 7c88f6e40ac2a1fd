"""The auxiliary decoder (paper Fig. 3b): primary prediction + image/language -> auxiliary action.

Action tokens are [the primary prediction's token (action_token.py), a learnable query standing
for the auxiliary action]. The image/language tokens go through their own MLP; the action tokens
cross-attend to them (1 layer in the paper), then self-attend among themselves (6 layers), and an
MLP on the query's token gives per-view 2D points (offsets in C_pc, or points in C_bc; in units
of S), three continuous Euler angles (degrees) and gripper / collision logits.
"""

from __future__ import annotations

import torch
from torch import nn

from pa_bicoop_ros.model.action_token import PrimaryActionToken
from pa_bicoop_ros.model.blocks import CrossAttentionBlock, FeedForward, SelfAttentionBlock
from pa_bicoop_ros.model.config import ModelConfig
from pa_bicoop_ros.model.encoder import EncodedTokens
from pa_bicoop_ros.model.outputs import AuxiliaryPrediction, PrimaryPrediction
from pa_bicoop_ros.model.view_projection import ViewProjection

# The Euler head's raw output is scaled so that a unit activation is half a turn: the angles
# then start near the scale of the offsets and need no large weights to cover 360 degrees.
_EULER_SCALE_DEG = 180.0


class AuxiliaryDecoder(nn.Module):
    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        width, heads, ratio = config.width, config.heads, config.mlp_ratio
        self.primary_token = PrimaryActionToken(config)
        self.query = nn.Parameter(torch.randn(1, 1, width) * 0.02)
        self.context_mlp = FeedForward(width, ratio * width, width)
        self.cross_layers = nn.ModuleList(
            CrossAttentionBlock(width, heads, ratio) for _ in range(config.auxiliary_cross_layers)
        )
        self.self_layers = nn.ModuleList(
            SelfAttentionBlock(width, heads, ratio) for _ in range(config.auxiliary_self_layers)
        )
        self.norm = nn.LayerNorm(width)
        self.head = FeedForward(width, width, 2 * config.view_count + 3 + 4)

    def forward(
        self, tokens: EncodedTokens, primary: PrimaryPrediction, projection: ViewProjection
    ) -> tuple[AuxiliaryPrediction, torch.Tensor]:
        """-> the prediction and the final action tokens (B, 2, D) that the role module reads."""
        batch = tokens.image.shape[0]
        action = torch.cat(
            [self.primary_token(primary, projection), self.query.expand(batch, -1, -1)], dim=1
        )
        context, padding = tokens.image_and_language()
        context = self.context_mlp(context)
        for layer in self.cross_layers:
            action = layer(action, context, padding)
        for layer in self.self_layers:
            action = layer(action)
        action = self.norm(action)
        out = self.head(action[:, 1])
        views = self.config.view_count
        prediction = AuxiliaryPrediction(
            points=out[:, : 2 * views].reshape(batch, views, 2),
            euler_deg=out[:, 2 * views : 2 * views + 3] * _EULER_SCALE_DEG,
            gripper_logits=out[:, 2 * views + 3 : 2 * views + 5],
            collision_logits=out[:, 2 * views + 5 :],
        )
        return prediction, action
