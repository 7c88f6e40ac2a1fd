"""The role assignment module (paper Fig. 3c): which physical arm is primary at this keyframe.

A learnable query cross-attends to the MLP-processed image/language tokens (1 block in the
paper), then to the action tokens (6 blocks), and an MLP gives the two logits xi: class 0 = the
LEFT arm is primary, class 1 = the RIGHT arm (outputs.LEFT_PRIMARY / RIGHT_PRIMARY).
"""

from __future__ import annotations

import torch
from torch import nn

from pa_bicoop_ros.model.blocks import CrossAttentionBlock, FeedForward
from pa_bicoop_ros.model.config import ModelConfig
from pa_bicoop_ros.model.encoder import EncodedTokens


class RoleModule(nn.Module):
    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        width, heads, ratio = config.width, config.heads, config.mlp_ratio
        self.query = nn.Parameter(torch.randn(1, 1, width) * 0.02)
        self.context_mlp = FeedForward(width, ratio * width, width)
        self.context_layers = nn.ModuleList(
            CrossAttentionBlock(width, heads, ratio) for _ in range(config.role_context_layers)
        )
        self.action_layers = nn.ModuleList(
            CrossAttentionBlock(width, heads, ratio) for _ in range(config.role_action_layers)
        )
        self.norm = nn.LayerNorm(width)
        self.head = FeedForward(width, width, 2)

    def forward(self, tokens: EncodedTokens, action_tokens: torch.Tensor) -> torch.Tensor:
        """action_tokens (B, A, D) -> xi logits (B, 2)."""
        batch = tokens.image.shape[0]
        role = self.query.expand(batch, -1, -1)
        context, padding = tokens.image_and_language()
        context = self.context_mlp(context)
        for layer in self.context_layers:
            role = layer(role, context, padding)
        for layer in self.action_layers:
            role = layer(role, action_tokens)
        return self.head(self.norm(role[:, 0]))
