"""The model configuration (config/model/NAME.yaml): sizes, loss weights and ablation switches.

Every key is validated on load and unknown keys are refused (ConfigNode.finish), so a misspelt
switch can never silently train the wrong ablation.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from pa_bicoop_ros.configuration import ConfigNode
from pa_bicoop_ros.resources import shipped_config_path

VIEW_NAMES = ("top", "front", "side", "back", "left", "right")
DECODER_MODES = ("primary_auxiliary", "primary_primary")
AUXILIARY_FRAMES = ("primary", "base")  # C_pc (the paper) or C_bc
ROLE_MODES = ("learned", "fixed_left", "fixed_right")
PRIMARY_TOKENS = ("argmax", "soft")  # the auxiliary decoder reads the primary's argmax (the paper) or expectations


_LOSS_KEYS = ("heatmap_sigma_px", "lambda_auxiliary", "lambda_role", "kappa", "auxiliary_point_unit_px")
_ABLATION_KEYS = ("decoders", "auxiliary_frame", "role", "primary_token")
# What a config written before a key existed was trained with: checkpoints keep loading unchanged.
_LEGACY_DEFAULTS = {"auxiliary_point_unit_px": 1.0, "primary_token": "soft"}


@dataclass(frozen=True)
class TextEncoderConfig:
    name: str  # a key of text_encoder.TEXT_ENCODERS
    vocabulary_size: int
    max_tokens: int
    layers: int


@dataclass(frozen=True)
class ModelConfig:
    name: str
    views: tuple[str, ...]
    image_size: int  # S: every virtual view is S x S pixels
    image_channels: int  # C of the renderer's images
    patch_size: int
    width: int  # token width of the encoder and every decoder
    heads: int
    mlp_ratio: int  # hidden width of each transformer MLP = mlp_ratio * width
    within_view_layers: int
    joint_layers: int
    text_encoder: TextEncoderConfig
    primary_layers: int  # paper: 8 self-attention layers
    heatmap_channels: int  # channels between the primary decoder's two conv layers
    auxiliary_cross_layers: int  # paper: 1
    auxiliary_self_layers: int  # paper: 6
    role_context_layers: int  # paper: 1 cross-attention to image/language tokens
    role_action_layers: int  # paper: 6 cross-attention blocks to the action tokens
    rotation_resolution_deg: float
    heatmap_sigma_px: float
    lambda_auxiliary: float
    lambda_role: float
    kappa: float
    auxiliary_point_unit_px: float  # the auxiliary 2D-point MSE is in units of this many pixels
    decoders: str
    auxiliary_frame: str
    role: str
    primary_token: str  # PRIMARY_TOKENS

    @property
    def view_count(self) -> int:
        return len(self.views)

    @property
    def rotation_bins(self) -> int:
        return round(360.0 / self.rotation_resolution_deg)

    @property
    def patches_per_side(self) -> int:
        return self.image_size // self.patch_size

    def to_dict(self) -> dict[str, Any]:
        """The YAML layout as plain data (for a checkpoint); model_config_from_dict reads it."""
        data = asdict(self)
        data["views"] = list(self.views)
        data["loss"] = {key: data.pop(key) for key in _LOSS_KEYS}
        data["ablation"] = {key: data.pop(key) for key in _ABLATION_KEYS}
        return data


def model_config_file(name: str) -> Path:
    return shipped_config_path("model", name)


def load_model_config(name_or_file: str | Path) -> ModelConfig:
    """Load a shipped config by name (tiny, cpu, paper) or any model YAML by path."""
    return read_model_config(ConfigNode.from_file(shipped_config_path("model", name_or_file)))


def model_config_from_dict(data: dict[str, Any], source: str = "checkpoint") -> ModelConfig:
    """A config as to_dict() wrote it; one written before a key existed gets the value it was
    trained with (_LEGACY_DEFAULTS)."""
    return read_model_config(ConfigNode(data, source), _LEGACY_DEFAULTS)


def read_model_config(root: ConfigNode, defaults: dict[str, Any] | None = None) -> ModelConfig:
    """defaults: values of keys a YAML may omit (none: every key is required)."""
    defaults = defaults or {}
    views = root.raw("views")
    if (
        not isinstance(views, (list, tuple))
        or not views
        or any(view not in VIEW_NAMES for view in views)
        or len(set(views)) != len(views)
    ):
        known = ", ".join(VIEW_NAMES)
        raise root.error("views", f"expected distinct names from {known}, got {views!r}")
    image_size = root.integer("image_size", minimum=4)
    patch_size = root.integer("patch_size", minimum=1)
    if image_size % patch_size:
        raise root.error("patch_size", f"{patch_size} does not divide image_size {image_size}")
    width = root.integer("width", minimum=4)
    heads = root.integer("heads", minimum=1)
    if width % heads:
        raise root.error("heads", f"{heads} does not divide width {width}")
    resolution = root.number("rotation_resolution_deg", positive=True)
    if abs(360.0 / resolution - round(360.0 / resolution)) > 1e-9:
        raise root.error("rotation_resolution_deg", f"{resolution:g} does not divide 360 degrees")

    text = root.child("text_encoder")
    text_config = TextEncoderConfig(
        name=text.string("name"),
        vocabulary_size=text.integer("vocabulary_size", minimum=16),
        max_tokens=text.integer("max_tokens", minimum=1),
        layers=text.integer("layers", minimum=0),
    )
    text.finish()
    # Imported here: text_encoder imports this module for TextEncoderConfig.
    from pa_bicoop_ros.model.text_encoder import TEXT_ENCODERS

    if text_config.name not in TEXT_ENCODERS:
        known = ", ".join(TEXT_ENCODERS)
        raise text.error("name", f"unknown text encoder {text_config.name!r}; known: {known}")

    ablation = root.child("ablation")
    decoders = ablation.choice("decoders", DECODER_MODES)
    auxiliary_frame = ablation.choice("auxiliary_frame", AUXILIARY_FRAMES)
    role = ablation.choice("role", ROLE_MODES)
    primary_token = ablation.choice("primary_token", PRIMARY_TOKENS, **_default(defaults, "primary_token"))
    if decoders == "primary_primary" and auxiliary_frame != "base":
        # Two primary decoders both predict heatmaps in C_bc: there is no C_pc prediction to switch.
        raise ablation.error(
            "auxiliary_frame", "primary_primary decoders predict in C_bc: set it to base"
        )
    ablation.finish()

    loss = root.child("loss")
    config = ModelConfig(
        name=root.string("name"),
        views=tuple(views),
        image_size=image_size,
        image_channels=root.integer("image_channels", minimum=1),
        patch_size=patch_size,
        width=width,
        heads=heads,
        mlp_ratio=root.integer("mlp_ratio", minimum=1),
        within_view_layers=root.integer("within_view_layers", minimum=0),
        joint_layers=root.integer("joint_layers", minimum=0),
        text_encoder=text_config,
        primary_layers=root.integer("primary_layers", minimum=0),
        heatmap_channels=root.integer("heatmap_channels", minimum=1),
        auxiliary_cross_layers=root.integer("auxiliary_cross_layers", minimum=1),
        auxiliary_self_layers=root.integer("auxiliary_self_layers", minimum=0),
        role_context_layers=root.integer("role_context_layers", minimum=1),
        role_action_layers=root.integer("role_action_layers", minimum=0),
        rotation_resolution_deg=resolution,
        heatmap_sigma_px=loss.number("heatmap_sigma_px", positive=True),
        lambda_auxiliary=loss.number("lambda_auxiliary", minimum=0.0),
        lambda_role=loss.number("lambda_role", minimum=0.0),
        kappa=loss.number("kappa", positive=True),
        auxiliary_point_unit_px=loss.number("auxiliary_point_unit_px", positive=True,
                                            **_default(defaults, "auxiliary_point_unit_px")),
        decoders=decoders,
        auxiliary_frame=auxiliary_frame,
        role=role,
        primary_token=primary_token,
    )
    loss.finish()
    root.finish()
    return config


def _default(defaults: dict[str, Any], key: str) -> dict[str, Any]:
    return {"default": defaults[key]} if key in defaults else {}
