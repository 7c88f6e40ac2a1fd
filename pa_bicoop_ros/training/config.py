"""The training configuration (config/train/NAME.yaml): `TrainingConfig`, its schema; unknown keys are refused.

Layout (every key required unless marked optional):

    model: tiny                  a config/model name (tiny, cpu, paper) or a path to a model YAML,
                                 relative paths from the training YAML's folder
    batch_size: 4                per process (the global batch is batch_size * world size)
    iterations: 200
    seed: 0
    num_workers: 0               DataLoader workers building batches (0: in the training process)
    log_interval: 10             iterations between train lines in RUN/log.jsonl
    checkpoint_interval: 100     iterations between RUN/checkpoints/last.pt writes (and at the end)
    optimizer: {lr, weight_decay, betas: [b1, b2], eps, max_trust_norm}     LAMB (training.lamb)
    schedule: {warmup_iterations, final_lr_fraction}                        training.schedule
    loss: {lambda_auxiliary, lambda_role}                                   optional overrides
    augmentation: {enabled, translation_m: [x, y, z], yaw_deg, tries, mirror_probability (optional)}
    first_keyframe_repeats: 1    optional: times each episode's first keyframe is in an epoch
    validation: {fraction, interval, batch_size}

Once validated, `model` is the model config itself, with the loss overrides applied.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

from pydantic import Field, PrivateAttr, ValidationInfo, field_validator, model_validator

from pa_bicoop_ros.configuration import ConfigSchema, Integer, Number, NonNegative, Positive, key_error, load_config
from pa_bicoop_ros.configuration import vector
from pa_bicoop_ros.model.config import ModelConfig, load_model_config
from pa_bicoop_ros.resources import shipped_config_path
from pa_bicoop_ros.training.augmentation import AugmentationSettings

SHIPPED_MODELS = ("tiny", "cpu", "paper")

Count = Annotated[Integer, Field(ge=0)]
AtLeastOne = Annotated[Integer, Field(ge=1)]
Fraction = Annotated[Number, Field(ge=0, le=1)]


class OptimizerSettings(ConfigSchema):
    lr: Positive
    weight_decay: NonNegative
    betas: vector(2, Annotated[Number, Field(ge=0, lt=1)])
    eps: Positive
    max_trust_norm: Positive


class ScheduleSettings(ConfigSchema):
    warmup_iterations: Count
    final_lr_fraction: Fraction


class LossOverrides(ConfigSchema):
    """Loss weights that replace the model config's (None: keep the model's)."""

    lambda_auxiliary: NonNegative | None = None
    lambda_role: NonNegative | None = None


class ValidationSettings(ConfigSchema):
    fraction: Annotated[Number, Field(ge=0, le=0.9)]  # of the episodes, held out whole
    interval: AtLeastOne
    batch_size: AtLeastOne


class TrainingConfig(ConfigSchema):
    model: ModelConfig
    batch_size: AtLeastOne
    iterations: AtLeastOne
    seed: Count
    num_workers: Count
    log_interval: AtLeastOne
    checkpoint_interval: AtLeastOne
    optimizer: OptimizerSettings
    schedule: ScheduleSettings
    loss: LossOverrides = LossOverrides()
    augmentation: AugmentationSettings
    first_keyframe_repeats: AtLeastOne = 1  # training.data_order.training_pool
    validation: ValidationSettings
    _source: str = PrivateAttr("")  # the YAML file (for messages), not part of the recipe

    @field_validator("model", mode="before")
    @classmethod
    def _load_model(cls, model: Any, info: ValidationInfo) -> Any:
        """A model name or YAML path is read here; a mapping is a model config already (a recipe)."""
        if not isinstance(model, str):
            return model
        if model in SHIPPED_MODELS:
            return load_model_config(model)
        path = Path(model)
        if path.suffix not in (".yaml", ".yml"):
            raise key_error(f"expected one of {', '.join(SHIPPED_MODELS)} or a .yaml path, got {model!r}")
        folder = (info.context or {}).get("folder", Path("."))
        return load_model_config(path if path.is_absolute() else folder / path)

    @model_validator(mode="after")
    def _apply_loss_overrides(self, info: ValidationInfo) -> TrainingConfig:
        self._source = (info.context or {}).get("source", "")
        if self.schedule.warmup_iterations > self.iterations:
            raise key_error(f"{self.schedule.warmup_iterations} exceeds iterations {self.iterations}",
                            "schedule.warmup_iterations")
        overrides = self.loss.model_dump(exclude_none=True)
        if overrides:  # set once, while validating: the config is immutable from here on
            object.__setattr__(self, "model", self.model.changed(self._source, loss=overrides))
        return self

    @property
    def source(self) -> str:
        return self._source

    def changed(self, source: str | None = None, **changes: Any) -> TrainingConfig:
        """As ConfigSchema.changed; `source` names the change in messages, the copy keeps this file."""
        copy = super().changed(source or self.source, **changes)
        copy._source = self.source
        return copy

    def recipe(self) -> dict[str, Any]:
        """Everything that shapes the training run, as plain data: a resume must match it exactly."""
        return self.model_dump(mode="json")


def with_ablation(config: TrainingConfig, overrides: dict[str, str]) -> TrainingConfig:
    """The same recipe with some of the model's ablation switches changed (decoders, auxiliary_frame,
    primary_token, role, auxiliary_translation), validated as a model YAML would be: an ablation run
    differs from the full one in nothing else."""
    if not overrides:
        return config
    return config.changed(f"{config.source} with ablation {overrides}", model={"ablation": overrides})


def load_training_config(name_or_file: str | Path) -> TrainingConfig:
    """A shipped training config by name (config/train/NAME.yaml) or any training YAML by path."""
    path = shipped_config_path("train", name_or_file)
    return load_config(TrainingConfig, path, {"folder": path.parent, "source": str(path)})
