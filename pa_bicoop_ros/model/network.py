"""PABiCoopNetwork: the whole model, assembled according to the config's ablation switches.

decoders primary_auxiliary (the paper): shared encoder -> primary decoder -> auxiliary decoder
(reading the primary's prediction) -> role module (reading the auxiliary decoder's action
tokens). decoders primary_primary: a second, independent primary decoder predicts the auxiliary
arm in C_bc; the role module then reads one action token per primary prediction, each from its
own token MLP so that the module can tell the two apart. role fixed_left / fixed_right: no role
module at all; the configured arm is always primary.
"""

from __future__ import annotations

import torch
from torch import nn

from pa_bicoop_ros.model.action_token import PrimaryActionToken
from pa_bicoop_ros.model.auxiliary_decoder import AuxiliaryDecoder
from pa_bicoop_ros.model.config import ModelConfig
from pa_bicoop_ros.model.encoder import SharedEncoder
from pa_bicoop_ros.model.outputs import NetworkOutput
from pa_bicoop_ros.model.primary_decoder import PrimaryDecoder
from pa_bicoop_ros.model.role_module import RoleModule
from pa_bicoop_ros.model.view_projection import ViewProjection


class PABiCoopNetwork(nn.Module):
    def __init__(
        self,
        config: ModelConfig,
        projection: ViewProjection,
        joint_lower: torch.Tensor | None = None,
        joint_upper: torch.Tensor | None = None,
    ) -> None:
        """projection: the renderer whose views the network sees (its soft_pixels builds the
        auxiliary decoder's token). joint_lower / joint_upper (12,): see encoder.py."""
        super().__init__()
        rendered = tuple(projection.view_names)
        if rendered != config.views or projection.image_size != config.image_size:
            raise ValueError(
                f"the renderer gives views {rendered} at {projection.image_size} px, "
                f"the model config {config.name!r} expects {config.views} at {config.image_size} px"
            )
        self.config = config
        self.projection = projection
        self.encoder = SharedEncoder(config, joint_lower, joint_upper)
        self.primary_decoder = PrimaryDecoder(config)
        if config.ablation.decoders == "primary_auxiliary":
            self.auxiliary_decoder = AuxiliaryDecoder(config)
        else:
            self.second_primary_decoder = PrimaryDecoder(config)
            if config.ablation.role == "learned":
                self.role_tokens = nn.ModuleList(PrimaryActionToken(config) for _ in range(2))
        if config.ablation.role == "learned":
            self.role_module = RoleModule(config)

    def tokenize(
        self, instructions: list[str], device: torch.device | str | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Instructions -> (token ids, padding mask) for forward()."""
        return self.encoder.text_encoder.tokenize(instructions, device)

    def text_encoder_spec(self) -> dict:
        return self.encoder.text_encoder.spec()

    def forward(
        self,
        images: torch.Tensor,
        proprioception: torch.Tensor,
        token_ids: torch.Tensor,
        token_padding: torch.Tensor,
    ) -> NetworkOutput:
        """images (B, V, C, S, S) from the renderer, proprioception (B, 12) left arm first,
        token ids / padding (B, L) from tokenize()."""
        tokens = self.encoder(images, proprioception, token_ids, token_padding)
        primary = self.primary_decoder(tokens, images)
        if self.config.ablation.decoders == "primary_auxiliary":
            auxiliary, action_tokens = self.auxiliary_decoder(tokens, primary, self.projection)
        else:
            auxiliary = self.second_primary_decoder(tokens, images)
            if self.config.ablation.role == "learned":
                action_tokens = torch.cat(
                    [
                        self.role_tokens[0](primary, self.projection),
                        self.role_tokens[1](auxiliary, self.projection),
                    ],
                    dim=1,
                )
        role_logits = None
        if self.config.ablation.role == "learned":
            role_logits = self.role_module(tokens, action_tokens)
        return NetworkOutput(primary=primary, auxiliary=auxiliary, role_logits=role_logits)
