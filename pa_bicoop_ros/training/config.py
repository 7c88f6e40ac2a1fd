"""The training configuration (config/train/NAME.yaml), validated on load; unknown keys are refused.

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
    augmentation: {enabled, translation_m: [x, y, z], yaw_deg, tries}       training.augmentation
    validation: {fraction, interval, batch_size}
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pa_bicoop_ros.configuration import ConfigNode
from pa_bicoop_ros.model.config import ModelConfig, load_model_config, model_config_from_dict
from pa_bicoop_ros.resources import shipped_config_path
from pa_bicoop_ros.training.augmentation import AugmentationSettings

SHIPPED_MODELS = ("tiny", "cpu", "paper")


@dataclass(frozen=True)
class OptimizerSettings:
    lr: float
    weight_decay: float
    betas: tuple[float, float]
    eps: float
    max_trust_norm: float


@dataclass(frozen=True)
class TrainingConfig:
    source: str  # the YAML file (for messages), not part of the recipe
    model: str  # as written in the YAML
    model_config: ModelConfig  # with the loss overrides applied
    batch_size: int
    iterations: int
    seed: int
    num_workers: int
    log_interval: int
    checkpoint_interval: int
    optimizer: OptimizerSettings
    warmup_iterations: int
    final_lr_fraction: float
    augmentation: AugmentationSettings
    validation_fraction: float
    validation_interval: int
    validation_batch_size: int

    def recipe(self) -> dict[str, Any]:
        """Everything that shapes the training run, as plain data: a resume must match it exactly."""
        data = dataclasses.asdict(self)
        data.pop("source")
        data["model_config"] = self.model_config.to_dict()
        return _plain(data)


def with_ablation(config: TrainingConfig, overrides: dict[str, str]) -> TrainingConfig:
    """The same recipe with some of the model's ablation switches changed (decoders, auxiliary_frame, primary_token,
    role), validated as a model YAML would be: an ablation run differs from the full one in nothing else."""
    if not overrides:
        return config
    data = config.model_config.to_dict()
    data["ablation"] = {**data["ablation"], **overrides}
    model_config = model_config_from_dict(data, f"{config.source} with ablation {overrides}")
    return dataclasses.replace(config, model_config=model_config)


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(key): _plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(item) for item in value]
    return value


def load_training_config(name_or_file: str | Path) -> TrainingConfig:
    """A shipped training config by name (config/train/NAME.yaml) or any training YAML by path."""
    path = shipped_config_path("train", name_or_file)
    return read_training_config(ConfigNode.from_file(path), path.parent)


def _model_config(root: ConfigNode, folder: Path) -> tuple[str, ModelConfig]:
    model = root.string("model")
    if model in SHIPPED_MODELS:
        return model, load_model_config(model)
    path = Path(model)
    if path.suffix not in (".yaml", ".yml"):
        raise root.error("model", f"expected one of {', '.join(SHIPPED_MODELS)} or a .yaml path, got {model!r}")
    return model, load_model_config(path if path.is_absolute() else folder / path)


def read_training_config(root: ConfigNode, folder: Path) -> TrainingConfig:
    model, model_config = _model_config(root, folder)
    iterations = root.integer("iterations", minimum=1)

    optimizer_node = root.child("optimizer")
    betas = optimizer_node.vector("betas", 2)
    if not all(0.0 <= beta < 1.0 for beta in betas):
        raise optimizer_node.error("betas", f"each must lie in [0, 1), got {betas.tolist()}")
    optimizer = OptimizerSettings(
        lr=optimizer_node.number("lr", positive=True),
        weight_decay=optimizer_node.number("weight_decay", minimum=0.0),
        betas=(float(betas[0]), float(betas[1])),
        eps=optimizer_node.number("eps", positive=True),
        max_trust_norm=optimizer_node.number("max_trust_norm", positive=True),
    )
    optimizer_node.finish()

    schedule = root.child("schedule")
    warmup = schedule.integer("warmup_iterations", minimum=0)
    if warmup > iterations:
        raise schedule.error("warmup_iterations", f"{warmup} exceeds iterations {iterations}")
    final_fraction = schedule.number("final_lr_fraction", minimum=0.0, maximum=1.0)
    schedule.finish()

    if root.has("loss"):
        loss = root.child("loss")
        overrides = {
            key: loss.number(key, minimum=0.0)
            for key in ("lambda_auxiliary", "lambda_role")
            if loss.has(key)
        }
        loss.finish()
        model_config = dataclasses.replace(model_config, **overrides)

    augmentation_node = root.child("augmentation")
    translation = augmentation_node.vector("translation_m", 3)
    if (translation < 0).any():
        raise augmentation_node.error("translation_m", f"ranges must be >= 0, got {translation.tolist()}")
    enabled = augmentation_node.raw("enabled")
    if not isinstance(enabled, bool):
        raise augmentation_node.error("enabled", f"expected true or false, got {enabled!r}")
    augmentation = AugmentationSettings(
        enabled=enabled,
        translation_m=tuple(float(value) for value in translation),
        yaw_deg=augmentation_node.number("yaw_deg", minimum=0.0, maximum=180.0),
        tries=augmentation_node.integer("tries", minimum=1),
    )
    augmentation_node.finish()

    validation = root.child("validation")
    fraction = validation.number("fraction", minimum=0.0, maximum=0.9)
    validation_interval = validation.integer("interval", minimum=1)
    validation_batch = validation.integer("batch_size", minimum=1)
    validation.finish()

    config = TrainingConfig(
        source=root.source,
        model=model,
        model_config=model_config,
        batch_size=root.integer("batch_size", minimum=1),
        iterations=iterations,
        seed=root.integer("seed", minimum=0),
        num_workers=root.integer("num_workers", minimum=0),
        log_interval=root.integer("log_interval", minimum=1),
        checkpoint_interval=root.integer("checkpoint_interval", minimum=1),
        optimizer=optimizer,
        warmup_iterations=warmup,
        final_lr_fraction=final_fraction,
        augmentation=augmentation,
        validation_fraction=fraction,
        validation_interval=validation_interval,
        validation_batch_size=validation_batch,
    )
    root.finish()
    return config
