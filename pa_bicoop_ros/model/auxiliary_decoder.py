"""The auxiliary decoder (paper Fig. 3b): primary prediction + image/language -> auxiliary action.

Action tokens are [the primary prediction's token (action_token.py), a learnable query standing
for the auxiliary action]. The image/language tokens go through their own MLP; the action tokens
cross-attend to them (1 layer in the paper), then self-attend among themselves (6 layers), and an
MLP on the query's token gives per-view 2D points (offsets in C_pc, or points in C_bc; in units
of S), three continuous Euler angles (degrees) and gripper / collision logits.

auxiliary_translation heatmap (a departure from the paper, #15): the translation is decoded from
a heatmap instead of the 2D points. The query's token scales and shifts a 1x1 conv of the primary
decoder's full-resolution pixel features, and a 1x1 projection gives one auxiliary heatmap logit
per pixel, in C_bc. A point regressed from one token is a weighted average, imprecise and placed
between two modes where the data has two; a heatmap keeps the primary's pixel precision and picks
a mode. The paper's points are still predicted and trained: without their loss the query's token
no longer has to carry where the auxiliary is relative to the primary, and its rotation and the
role both fit worse (model card, twelfth pass). The three 1x1 convs cost little beside the
primary decoder's 3x3 convs at full resolution.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional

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
        self.heatmap_translation = config.ablation.auxiliary_translation == "heatmap"
        self.head = FeedForward(width, width, 2 * config.view_count + 3 + 4)
        if self.heatmap_translation:
            channels = config.heatmap_channels
            self.pixel_conv = nn.Conv2d(channels, channels, kernel_size=1)
            self.query_modulation = nn.Linear(width, 2 * channels)  # per-channel scale and shift
            self.heatmap_projection = nn.Conv2d(channels, 1, kernel_size=1)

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
        points, out = out[:, : 2 * views].reshape(batch, views, 2), out[:, 2 * views :]
        heatmap_logits = None
        if self.heatmap_translation:
            heatmap_logits = self._heatmap_logits(primary.pixel_features, action[:, 1])
        prediction = AuxiliaryPrediction(
            points=points,
            euler_deg=out[:, :3] * _EULER_SCALE_DEG,
            gripper_logits=out[:, 3:5],
            collision_logits=out[:, 5:],
            heatmap_logits=heatmap_logits,
        )
        return prediction, action

    def _heatmap_logits(self, pixel_features: torch.Tensor, query: torch.Tensor) -> torch.Tensor:
        """pixel_features (B, V, C, S, S) from the primary decoder, query (B, D) -> (B, V, S, S)."""
        batch, views, channels, size, _ = pixel_features.shape
        features = self.pixel_conv(pixel_features.flatten(0, 1)).reshape(batch, views, channels, size, size)
        scale, shift = self.query_modulation(query)[:, None, :, None, None].chunk(2, dim=2)
        features = functional.gelu(features * (1 + scale) + shift)
        return self.heatmap_projection(features.flatten(0, 1)).reshape(batch, views, size, size)
