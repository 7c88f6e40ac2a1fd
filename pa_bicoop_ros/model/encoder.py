"""The shared RVT-style encoder: virtual views, proprioception, language -> image/language tokens.

Each view's C-channel image is cut into patches (a strided convolution); every patch token gets a
learned per-view position and the proprioception embedding (both arms, 12 joint positions, left
arm first in ARM_JOINTS order). Within-view self-attention layers run on each view's patches
alone, then joint layers run over the patches of all views together with the language tokens.

Proprioception is normalised as ``(q - centre) / half_range`` with buffers set from joint limits
when they are given (the cell's limits for both arms, e.g. ``np.tile(cell.lower_limits, 2)``
and ``np.tile(cell.upper_limits, 2)``, map to [-1, 1]); without limits the buffers are 0 and 1
and the network sees raw radians. The buffers live in the state dict, so a checkpoint
carries the normalisation it was trained with.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import nn

from pa_bicoop_ros.model.blocks import FeedForward, SelfAttentionBlock
from pa_bicoop_ros.model.config import ModelConfig
from pa_bicoop_ros.model.text_encoder import build_text_encoder

PROPRIOCEPTION_SIZE = 12  # two arms x ARM_JOINTS


class EncodedTokens(NamedTuple):
    image: torch.Tensor  # (B, V, P, D), P = (S / patch)^2 patches in row-major order
    language: torch.Tensor  # (B, L, D)
    language_padding: torch.Tensor  # (B, L) bool, True at padding tokens

    def image_and_language(self) -> tuple[torch.Tensor, torch.Tensor]:
        """All views' image tokens, then the language tokens (B, V P + L, D); the padding mask."""
        image = self.image.flatten(1, 2)
        image_padding = torch.zeros(image.shape[:2], dtype=torch.bool, device=image.device)
        return (
            torch.cat([image, self.language], dim=1),
            torch.cat([image_padding, self.language_padding], dim=1),
        )


class SharedEncoder(nn.Module):
    def __init__(
        self,
        config: ModelConfig,
        joint_lower: torch.Tensor | None = None,
        joint_upper: torch.Tensor | None = None,
    ) -> None:
        super().__init__()
        self.config = config
        width = config.width
        patches = config.patches_per_side**2
        self.patch_embedding = nn.Conv2d(
            config.image_channels, width, kernel_size=config.patch_size, stride=config.patch_size
        )
        self.view_positions = nn.Parameter(torch.randn(config.view_count, patches, width) * 0.02)
        self.proprioception_embedding = FeedForward(PROPRIOCEPTION_SIZE, width, width)
        self.text_encoder = build_text_encoder(
            config.text_encoder, width, config.heads, config.mlp_ratio
        )
        # Tells language tokens apart from image tokens in the joint layers.
        self.language_type = nn.Parameter(torch.zeros(width))
        self.within_view_layers = nn.ModuleList(
            SelfAttentionBlock(width, config.heads, config.mlp_ratio)
            for _ in range(config.within_view_layers)
        )
        self.joint_layers = nn.ModuleList(
            SelfAttentionBlock(width, config.heads, config.mlp_ratio)
            for _ in range(config.joint_layers)
        )
        self.norm = nn.LayerNorm(width)
        centre = torch.zeros(PROPRIOCEPTION_SIZE)
        half_range = torch.ones(PROPRIOCEPTION_SIZE)
        if (joint_lower is None) != (joint_upper is None):
            raise ValueError("give both joint_lower and joint_upper, or neither")
        if joint_lower is not None:
            lower = torch.as_tensor(joint_lower, dtype=torch.float32).reshape(-1)
            upper = torch.as_tensor(joint_upper, dtype=torch.float32).reshape(-1)
            if lower.shape != (PROPRIOCEPTION_SIZE,) or upper.shape != (PROPRIOCEPTION_SIZE,):
                raise ValueError(
                    f"joint limits must have {PROPRIOCEPTION_SIZE} entries (both arms)"
                )
            if not torch.all(upper > lower):
                raise ValueError("every upper joint limit must exceed its lower limit")
            centre = (upper + lower) / 2
            half_range = (upper - lower) / 2
        self.register_buffer("proprioception_centre", centre)
        self.register_buffer("proprioception_half_range", half_range)

    def forward(
        self,
        images: torch.Tensor,
        proprioception: torch.Tensor,
        token_ids: torch.Tensor,
        token_padding: torch.Tensor,
    ) -> EncodedTokens:
        """images (B, V, C, S, S), proprioception (B, 12) radians, token ids/padding (B, L)."""
        config = self.config
        expected = (config.view_count, config.image_channels, config.image_size, config.image_size)
        if images.ndim != 5 or tuple(images.shape[1:]) != expected:
            shape = ", ".join(map(str, expected))
            raise ValueError(f"images must have shape (B, {shape}), got {tuple(images.shape)}")
        batch = images.shape[0]
        if tuple(proprioception.shape) != (batch, PROPRIOCEPTION_SIZE):
            raise ValueError(
                f"proprioception must have shape ({batch}, {PROPRIOCEPTION_SIZE}), "
                f"got {tuple(proprioception.shape)}"
            )
        patches = self.patch_embedding(images.flatten(0, 1))  # (B V, D, h, w)
        tokens = patches.flatten(2).transpose(1, 2)
        tokens = tokens.reshape(batch, config.view_count, -1, config.width)
        joints = (proprioception - self.proprioception_centre) / self.proprioception_half_range
        proprioception_tokens = self.proprioception_embedding(joints)[:, None, None, :]
        tokens = tokens + self.view_positions + proprioception_tokens

        within = tokens.flatten(0, 1)
        for layer in self.within_view_layers:
            within = layer(within)
        image_tokens = within.reshape(batch, -1, config.width)  # all views' patches in a row

        language = self.text_encoder(token_ids, token_padding) + self.language_type
        joint = torch.cat([image_tokens, language], dim=1)
        image_padding = torch.zeros(image_tokens.shape[:2], dtype=torch.bool, device=images.device)
        padding = torch.cat([image_padding, token_padding], dim=1)
        for layer in self.joint_layers:
            joint = layer(joint, padding)
        joint = self.norm(joint)
        image_count = image_tokens.shape[1]
        return EncodedTokens(
            image=joint[:, :image_count].reshape(batch, config.view_count, -1, config.width),
            language=joint[:, image_count:],
            language_padding=token_padding,
        )
