"""Transformer building blocks shared by the encoder, decoders and role module (pre-norm)."""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional


def attend(
    attention: nn.MultiheadAttention,
    queries: torch.Tensor,
    context: torch.Tensor,
    padding_mask: torch.Tensor | None = None,
) -> torch.Tensor:
    """nn.MultiheadAttention's output (batch first) with its own weights, through
    scaled_dot_product_attention; padding_mask (B, N) is True at context tokens to ignore.

    The same result, but nn.MultiheadAttention checks a key padding mask with torch._check_with,
    whose first call imports sympy: 0.55 CPU-s at the first inference of every process.
    """
    heads = attention.num_heads
    if queries is context:
        q, k, v = functional.linear(queries, attention.in_proj_weight, attention.in_proj_bias).chunk(3, dim=-1)
    else:
        width = queries.shape[-1]
        weight_q, weight_kv = attention.in_proj_weight.split([width, 2 * width])
        bias_q, bias_kv = attention.in_proj_bias.split([width, 2 * width])
        q = functional.linear(queries, weight_q, bias_q)
        k, v = functional.linear(context, weight_kv, bias_kv).chunk(2, dim=-1)
    q, k, v = (x.unflatten(-1, (heads, -1)).transpose(1, 2) for x in (q, k, v))  # (B, heads, N, D / heads)
    keep = None if padding_mask is None else ~padding_mask[:, None, None, :]
    dropout = attention.dropout if attention.training else 0.0
    attended = functional.scaled_dot_product_attention(q, k, v, attn_mask=keep, dropout_p=dropout)
    return attention.out_proj(attended.transpose(1, 2).flatten(2))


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
        tokens = tokens + attend(self.attention, normed, normed, padding_mask)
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
        queries = queries + attend(self.attention, self.query_norm(queries), self.context_norm(context),
                                   context_padding_mask)
        return queries + self.mlp(self.mlp_norm(queries))
