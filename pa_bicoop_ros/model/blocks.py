"""Transformer building blocks shared by the encoder, decoders and role module (pre-norm)."""

from __future__ import annotations

import torch
from torch import nn


def additive_padding_mask(padding_mask: torch.Tensor | None, dtype: torch.dtype) -> torch.Tensor | None:
    """Bool padding mask (B, N), True = ignore -> additive float mask (0 or -inf).

    Same result, but nn.MultiheadAttention's CPU fast path takes a slow masked-softmax kernel for
    a bool mask (about 4x the time of the float mask on the `cpu` config's token count).
    """
    if padding_mask is None or padding_mask.is_floating_point():
        return padding_mask
    return torch.zeros(padding_mask.shape, dtype=dtype, device=padding_mask.device).masked_fill(
        padding_mask, float("-inf")
    )


class FeedForward(nn.Sequential):
    """Linear -> GELU -> Linear: the paper's "MLP" wherever tokens or features are adjusted."""

    def __init__(self, in_features: int, hidden_features: int, out_features: int) -> None:
        super().__init__(
            nn.Linear(in_features, hidden_features),
            nn.GELU(),
            nn.Linear(hidden_features, out_features),
        )


class SelfAttentionBlock(nn.Module):
    """x + SelfAttention(LN(x)), then x + MLP(LN(x))."""

    def __init__(self, width: int, heads: int, mlp_ratio: int) -> None:
        super().__init__()
        self.attention_norm = nn.LayerNorm(width)
        self.attention = nn.MultiheadAttention(width, heads, batch_first=True)
        self.mlp_norm = nn.LayerNorm(width)
        self.mlp = FeedForward(width, mlp_ratio * width, width)

    def forward(
        self, tokens: torch.Tensor, padding_mask: torch.Tensor | None = None
    ) -> torch.Tensor:
        """tokens (B, N, D); padding_mask (B, N), True where a token is padding (ignored)."""
        normed = self.attention_norm(tokens)
        attended, _ = self.attention(
            normed,
            normed,
            normed,
            key_padding_mask=additive_padding_mask(padding_mask, normed.dtype),
            need_weights=False,
        )
        tokens = tokens + attended
        return tokens + self.mlp(self.mlp_norm(tokens))


class CrossAttentionBlock(nn.Module):
    """queries + CrossAttention(LN(queries), LN(context)), then queries + MLP(LN(queries))."""

    def __init__(self, width: int, heads: int, mlp_ratio: int) -> None:
        super().__init__()
        self.query_norm = nn.LayerNorm(width)
        self.context_norm = nn.LayerNorm(width)
        self.attention = nn.MultiheadAttention(width, heads, batch_first=True)
        self.mlp_norm = nn.LayerNorm(width)
        self.mlp = FeedForward(width, mlp_ratio * width, width)

    def forward(
        self,
        queries: torch.Tensor,
        context: torch.Tensor,
        context_padding_mask: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """queries (B, Q, D) attend to context (B, N, D); the mask is True at padding tokens."""
        context = self.context_norm(context)
        attended, _ = self.attention(
            self.query_norm(queries),
            context,
            context,
            key_padding_mask=additive_padding_mask(context_padding_mask, context.dtype),
            need_weights=False,
        )
        queries = queries + attended
        return queries + self.mlp(self.mlp_norm(queries))
