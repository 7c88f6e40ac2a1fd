"""The primary decoder (paper Fig. 3a): tokens -> per-view heatmaps, rotation bins, binary outputs.

MLP on the image and language tokens, self-attention layers over all of them, each view's image
features reshaped to its patch grid, then the paper's two conv layers with bilinear upsampling to
the full view resolution between them, and a 1x1 projection to one heatmap logit per pixel. The
joint features concatenate, per view, the sum of the full-resolution features weighted by the
softmax heatmap and their max over space; an MLP maps the joint features of all views to
3 x bins Euler logits, gripper logits and collision logits.

Sub-patch precision: upsampling is linear, so convs after it alone give a piecewise-bilinear map
whose peak can only sit on the patch grid (8 px apart in `tiny`). As in RVT's decoder, the second
conv therefore also sees the full-resolution view image (whose channels include each pixel's
normalised coordinates) and is followed by a nonlinearity, and only then projected to logits:
the peak can land on any pixel.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional

from pa_bicoop_ros.model.blocks import FeedForward, SelfAttentionBlock
from pa_bicoop_ros.model.config import ModelConfig
from pa_bicoop_ros.model.encoder import EncodedTokens
from pa_bicoop_ros.model.outputs import PrimaryPrediction


class PrimaryDecoder(nn.Module):
    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        width, channels = config.width, config.heatmap_channels
        self.token_mlp = FeedForward(width, config.mlp_ratio * width, width)
        self.layers = nn.ModuleList(
            SelfAttentionBlock(width, config.heads, config.mlp_ratio)
            for _ in range(config.primary_layers)
        )
        self.norm = nn.LayerNorm(width)
        self.patch_conv = nn.Conv2d(width, channels, kernel_size=3, padding=1)
        self.pixel_conv = nn.Conv2d(
            channels + config.image_channels, channels, kernel_size=3, padding=1
        )
        self.heatmap_projection = nn.Conv2d(channels, 1, kernel_size=1)
        joint_features = 2 * channels * config.view_count
        self.action_mlp = FeedForward(joint_features, width, 3 * config.rotation_bins + 4)

    def forward(self, tokens: EncodedTokens, images: torch.Tensor) -> PrimaryPrediction:
        """tokens from the encoder, images (B, V, C, S, S) the encoder's input views."""
        config = self.config
        batch, views, patches, width = tokens.image.shape
        joint, padding = tokens.image_and_language()
        joint = self.token_mlp(joint)
        for layer in self.layers:
            joint = layer(joint, padding)
        image = self.norm(joint[:, : views * patches])

        grid = config.patches_per_side
        size = config.image_size
        image = image.reshape(batch * views, grid, grid, width).permute(0, 3, 1, 2)
        features = functional.gelu(self.patch_conv(image))
        features = functional.interpolate(
            features, size=(size, size), mode="bilinear", align_corners=False
        )
        features = torch.cat([features, images.flatten(0, 1)], dim=1)
        features = functional.gelu(self.pixel_conv(features))
        heatmap_logits = self.heatmap_projection(features).reshape(batch, views, size * size)

        features = features.reshape(batch, views, config.heatmap_channels, size * size)
        weights = torch.softmax(heatmap_logits, dim=-1)
        weighted_sum = torch.einsum("bvcp,bvp->bvc", features, weights)
        max_pooled = features.amax(dim=-1)
        joint_features = torch.cat([weighted_sum, max_pooled], dim=-1).flatten(1)
        actions = self.action_mlp(joint_features)
        bins = config.rotation_bins
        return PrimaryPrediction(
            heatmap_logits=heatmap_logits.reshape(batch, views, size, size),
            rotation_logits=actions[:, : 3 * bins].reshape(batch, 3, bins),
            gripper_logits=actions[:, 3 * bins : 3 * bins + 2],
            collision_logits=actions[:, 3 * bins + 2 :],
            pixel_features=features.reshape(batch, views, config.heatmap_channels, size, size),
        )
