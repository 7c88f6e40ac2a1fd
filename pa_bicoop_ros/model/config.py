"""The model configuration (config/model/NAME.yaml): sizes, loss weights and ablation switches.

`ModelConfig` is the file's schema: every key is validated on load and unknown keys are refused, so
a misspelt switch can never silently train the wrong ablation. A checkpoint stores its dump
(`model_dump`) and reads it back with `ModelConfig.from_checkpoint`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field, field_validator, model_validator

from pa_bicoop_ros.configuration import ConfigSchema, Integer, Name, NonNegative, Positive, key_error, load_config
from pa_bicoop_ros.configuration import merged, validated
from pa_bicoop_ros.model.text_encoder import TextEncoderConfig
from pa_bicoop_ros.resources import shipped_config_path

VIEW_NAMES = ("top", "front", "side", "back", "left", "right")
DECODER_MODES = ("primary_auxiliary", "primary_primary")
AUXILIARY_FRAMES = ("primary", "base", "primary_mirrored")  # C_pc (the paper), C_bc, C_pc mirrored for a left primary
ROLE_MODES = ("learned", "fixed_left", "fixed_right")
PRIMARY_TOKENS = ("argmax", "soft")  # the auxiliary decoder reads the primary's argmax (the paper) or expectations
# The auxiliary translation: regressed per-view 2D points (the paper; offsets in C_pc), or a heatmap in
# C_bc drawn from the primary decoder's pixel features, modulated by the auxiliary query (#15).
AUXILIARY_TRANSLATIONS = ("points", "heatmap")

# What a config written before a key existed was trained with, in the file's layout: checkpoints keep
# loading unchanged. A key added to ModelConfig gets its entry here (a YAML must still name it).
_LEGACY_DEFAULTS = {"loss": {"auxiliary_point_unit_px": 1.0},
                    "ablation": {"primary_token": "soft", "auxiliary_translation": "points"}}

Count = Annotated[Integer, Field(ge=0)]
AtLeastOne = Annotated[Integer, Field(ge=1)]


class LossWeights(ConfigSchema):
    heatmap_sigma_px: Positive
    lambda_auxiliary: NonNegative
    lambda_role: NonNegative
    kappa: Positive
    auxiliary_point_unit_px: Positive  # the auxiliary 2D-point MSE is in units of this many pixels


class AblationSwitches(ConfigSchema):
    decoders: Literal[DECODER_MODES]
    auxiliary_frame: Literal[AUXILIARY_FRAMES]
    role: Literal[ROLE_MODES]
    primary_token: Literal[PRIMARY_TOKENS]
    auxiliary_translation: Literal[AUXILIARY_TRANSLATIONS]

    @property
    def relative_to_primary(self) -> bool:
        """Whether the auxiliary is predicted in a C_pc (the paper's or the mirrored one), not in C_bc."""
        return self.auxiliary_frame != "base"

    @model_validator(mode="after")
    def _frame_fits_the_decoders(self) -> AblationSwitches:
        if self.decoders == "primary_primary" and self.relative_to_primary:
            # Two primary decoders both predict heatmaps in C_bc: there is no C_pc prediction to switch.
            raise key_error("primary_primary decoders predict in C_bc: set it to base", "auxiliary_frame")
        if self.auxiliary_translation == "heatmap":
            if self.decoders != "primary_auxiliary":
                raise key_error("a heatmap is the auxiliary decoder's: decoders must be primary_auxiliary",
                                "auxiliary_translation")
            if self.auxiliary_frame == "primary_mirrored":
                # The heatmap places the auxiliary in C_bc; the mirror is defined on C_pc offsets.
                raise key_error("a heatmap translation is in C_bc: auxiliary_frame primary or base",
                                "auxiliary_translation")
        return self


class ModelConfig(ConfigSchema):
    name: Name
    views: tuple[str, ...]
    image_size: Annotated[Integer, Field(ge=4)]  # S: every virtual view is S x S pixels
    image_channels: AtLeastOne  # C of the renderer's images
    patch_size: AtLeastOne
    width: Annotated[Integer, Field(ge=4)]  # token width of the encoder and every decoder
    heads: AtLeastOne
    mlp_ratio: AtLeastOne  # hidden width of each transformer MLP = mlp_ratio * width
    within_view_layers: Count
    joint_layers: Count
    text_encoder: TextEncoderConfig
    primary_layers: Count  # paper: 8 self-attention layers
    heatmap_channels: AtLeastOne  # channels between the primary decoder's two conv layers
    auxiliary_cross_layers: AtLeastOne  # paper: 1
    auxiliary_self_layers: Count  # paper: 6
    role_context_layers: AtLeastOne  # paper: 1 cross-attention to image/language tokens
    role_action_layers: Count  # paper: 6 cross-attention blocks to the action tokens
    rotation_resolution_deg: Positive
    loss: LossWeights
    ablation: AblationSwitches

    @field_validator("views")
    @classmethod
    def _known_distinct_views(cls, views: tuple[str, ...]) -> tuple[str, ...]:
        if not views or any(view not in VIEW_NAMES for view in views) or len(set(views)) != len(views):
            raise key_error(f"expected distinct names from {', '.join(VIEW_NAMES)}, got {list(views)!r}")
        return views

    @model_validator(mode="after")
    def _sizes_divide(self) -> ModelConfig:
        if self.image_size % self.patch_size:
            raise key_error(f"{self.patch_size} does not divide image_size {self.image_size}", "patch_size")
        if self.width % self.heads:
            raise key_error(f"{self.heads} does not divide width {self.width}", "heads")
        bins = 360.0 / self.rotation_resolution_deg
        if abs(bins - round(bins)) > 1e-9:
            raise key_error(f"{self.rotation_resolution_deg:g} does not divide 360 degrees", "rotation_resolution_deg")
        return self

    @property
    def view_count(self) -> int:
        return len(self.views)

    @property
    def rotation_bins(self) -> int:
        return round(360.0 / self.rotation_resolution_deg)

    @property
    def patches_per_side(self) -> int:
        return self.image_size // self.patch_size

    @classmethod
    def from_checkpoint(cls, data: Any, source: str = "checkpoint") -> ModelConfig:
        """A config as a checkpoint stored it (`model_dump`); one written before a key existed gets the
        value it was trained with (_LEGACY_DEFAULTS)."""
        return validated(cls, merged(_LEGACY_DEFAULTS, data) if isinstance(data, dict) else data, source)


def model_config_file(name: str) -> Path:
    return shipped_config_path("model", name)


def load_model_config(name_or_file: str | Path) -> ModelConfig:
    """Load a shipped config by name (tiny, cpu, paper) or any model YAML by path."""
    return load_config(ModelConfig, shipped_config_path("model", name_or_file))
