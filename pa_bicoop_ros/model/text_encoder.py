"""Language encoders, chosen by name from a small registry; the default needs no download.

`hashing` (the default): a deterministic tokeniser - lowercase, split into runs of letters and
digits, each word mapped to ``2 + crc32(word) mod (vocabulary_size - 2)``, id 0 padding, id 1 a
start token that every instruction begins with (so no sequence is all padding) - then learned
embeddings, learned positions and a small transformer. Words beyond ``max_tokens - 1`` are
dropped. Hash collisions are accepted: a robot cell's instruction vocabulary is tiny next to
the vocabulary size. The tokeniser's behaviour is pinned by `spec()`, which a checkpoint records
and compares on load.
"""

from __future__ import annotations

import re
import zlib
from typing import Annotated, Any

import torch
from pydantic import Field, field_validator
from torch import nn

from pa_bicoop_ros.configuration import ConfigSchema, Integer, Name, key_error
from pa_bicoop_ros.model.blocks import SelfAttentionBlock

PADDING_ID = 0
START_ID = 1
_WORD = re.compile(r"[a-z0-9]+")


class TextEncoderConfig(ConfigSchema):
    """The model config's `text_encoder:` section."""

    name: Name  # a key of TEXT_ENCODERS
    vocabulary_size: Annotated[Integer, Field(ge=16)]
    max_tokens: Annotated[Integer, Field(ge=1)]
    layers: Annotated[Integer, Field(ge=0)]

    @field_validator("name")
    @classmethod
    def _registered(cls, name: str) -> str:
        if name not in TEXT_ENCODERS:
            raise key_error(f"unknown text encoder {name!r}; known: {', '.join(TEXT_ENCODERS)}")
        return name


class HashingTextEncoder(nn.Module):
    TOKENIZER_RULE = "lowercase-alnum-words-crc32/v1"

    def __init__(self, config: TextEncoderConfig, width: int, heads: int, mlp_ratio: int) -> None:
        super().__init__()
        self.config = config
        self.embedding = nn.Embedding(config.vocabulary_size, width, padding_idx=PADDING_ID)
        self.positions = nn.Parameter(torch.randn(config.max_tokens, width) * 0.02)
        self.layers = nn.ModuleList(
            SelfAttentionBlock(width, heads, mlp_ratio) for _ in range(config.layers)
        )
        self.norm = nn.LayerNorm(width)

    def spec(self) -> dict[str, Any]:
        return {
            "name": self.config.name,
            "vocabulary_size": self.config.vocabulary_size,
            "max_tokens": self.config.max_tokens,
            "tokenizer": self.TOKENIZER_RULE,
        }

    def token_ids(self, instruction: str) -> list[int]:
        if not isinstance(instruction, str):
            raise TypeError(f"an instruction must be a string, got {type(instruction).__name__}")
        words = _WORD.findall(instruction.lower())[: self.config.max_tokens - 1]
        buckets = self.config.vocabulary_size - 2
        return [START_ID] + [2 + zlib.crc32(word.encode()) % buckets for word in words]

    def tokenize(
        self, instructions: list[str], device: torch.device | str | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Instructions -> ids (B, max_tokens) int64 and the padding mask, True at padding."""
        ids = torch.full((len(instructions), self.config.max_tokens), PADDING_ID, dtype=torch.int64)
        for row, instruction in enumerate(instructions):
            tokens = self.token_ids(instruction)
            ids[row, : len(tokens)] = torch.tensor(tokens)
        ids = ids.to(device) if device is not None else ids
        return ids, ids == PADDING_ID

    def forward(self, ids: torch.Tensor, padding_mask: torch.Tensor) -> torch.Tensor:
        """ids (B, L) -> language tokens (B, L, D); padding positions are masked in attention."""
        if ids.ndim != 2 or ids.shape[1] != self.config.max_tokens:
            raise ValueError(
                f"token ids must have shape (B, {self.config.max_tokens}), got {tuple(ids.shape)}"
            )
        tokens = self.embedding(ids) + self.positions
        for layer in self.layers:
            tokens = layer(tokens, padding_mask)
        return self.norm(tokens)


# name -> encoder class; each takes (TextEncoderConfig, width, heads, mlp_ratio) and has
# tokenize(), forward(ids, padding_mask) and spec().
TEXT_ENCODERS: dict[str, type[nn.Module]] = {"hashing": HashingTextEncoder}


def build_text_encoder(
    config: TextEncoderConfig, width: int, heads: int, mlp_ratio: int
) -> nn.Module:
    return TEXT_ENCODERS[config.name](config, width, heads, mlp_ratio)
