"""Checkpoints: one file with the weights and everything needed to use them correctly.

Layout (a plain dict, so that ``torch.load(weights_only=True)`` reads it: tensors, dicts, lists,
str, int, float, bool, None only)::

    format            "pa_bicoop_checkpoint"
    format_version    CHECKPOINT_FORMAT_VERSION
    model_config      ModelConfig.model_dump(): the model YAML's layout, validated by the schema on load
    weights           the network's state dict (its proprioception normalisation buffers included)
    scene             workspace_min / workspace_max (3 floats each, metres, cell frame), the
                      camera names and the cell name the model was trained with
    conventions       euler: "rvt_extrinsic_xyz_deg", rotation_resolution_deg, xi: "0=left primary",
                      joint_order: the cell's twelve joint names, left arm first
    text_encoder      the text encoder's spec() (name, vocabulary, tokeniser rule)
    training          None, or the state to resume a run (optimizer, scheduler, iteration, RNG ...)
    provenance        what it was trained on: data (the dataset), episode_seeds (per task), and
                      instructions (every instruction of its training samples; checkpoints made
                      before it was added lack it, and their instructions cannot be checked)

Loading checks every field and raises CheckpointError naming what is wrong.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pa_bicoop_ros.cell.config import CellConfig
from pa_bicoop_ros.errors import InputError
from pa_bicoop_ros.model.config import ModelConfig
from pa_bicoop_ros.model.network import PABiCoopNetwork
from pa_bicoop_ros.perception.virtual_views import VirtualViews

CHECKPOINT_FORMAT = "pa_bicoop_checkpoint"
CHECKPOINT_FORMAT_VERSION = 1
EULER_CONVENTION = "rvt_extrinsic_xyz_deg"
XI_MEANING = "0=left primary"
_FIELDS = (
    "format", "format_version", "model_config", "weights", "scene", "conventions", "text_encoder", "training",
    "provenance",
)


class CheckpointError(InputError):
    """A file that is not a usable checkpoint, or one that does not fit the model code or the cell."""


@dataclass(frozen=True)
class SceneSpec:
    """What the model was trained to see: the workspace box, the cameras and the joint order."""

    workspace_min: tuple[float, float, float]
    workspace_max: tuple[float, float, float]
    cameras: tuple[str, ...]
    joint_names: tuple[str, ...]
    cell_name: str

    @classmethod
    def from_cell(cls, cell: CellConfig, cameras: tuple[str, ...] | None = None) -> SceneSpec:
        return cls(
            workspace_min=tuple(float(v) for v in cell.workspace.minimum),
            workspace_max=tuple(float(v) for v in cell.workspace.maximum),
            cameras=tuple(cameras if cameras is not None else cell.cameras),
            joint_names=tuple(cell.joint_names),
            cell_name=cell.name,
        )

    def renderer(self, config: ModelConfig) -> VirtualViews:
        return VirtualViews(self.workspace_min, self.workspace_max, config.views, config.image_size)


@dataclass
class LoadedCheckpoint:
    config: ModelConfig
    network: PABiCoopNetwork  # weights loaded, on the CPU, in eval mode
    renderer: VirtualViews  # the views the network was trained on
    scene: SceneSpec
    text_encoder: dict[str, Any]
    training: dict[str, Any] | None
    provenance: dict[str, Any]

    @property
    def trained_instructions(self) -> tuple[str, ...] | None:
        """The instructions the network was trained on; None for a checkpoint that does not list them."""
        instructions = self.provenance.get("instructions")
        return None if instructions is None else tuple(instructions)


def save_checkpoint(
    path: str | Path,
    network: PABiCoopNetwork,
    scene: SceneSpec,
    training: dict[str, Any] | None = None,
    provenance: dict[str, Any] | None = None,
) -> None:
    """Write the checkpoint atomically: a temporary file in the same folder, then a rename, so a
    crash mid-write never leaves a truncated file under `path`. `provenance` says what the network
    was trained on (plain data: the dataset, and the episode seeds per task, which an evaluation
    must not reuse)."""
    path = Path(path)
    config = network.config
    content = {
        "format": CHECKPOINT_FORMAT,
        "format_version": CHECKPOINT_FORMAT_VERSION,
        "model_config": config.model_dump(mode="json"),
        "weights": {name: tensor.detach().cpu() for name, tensor in network.state_dict().items()},
        "scene": {
            "workspace_min": list(scene.workspace_min),
            "workspace_max": list(scene.workspace_max),
            "cameras": list(scene.cameras),
            "joint_names": list(scene.joint_names),
            "cell_name": scene.cell_name,
        },
        "conventions": {
            "euler": EULER_CONVENTION,
            "rotation_resolution_deg": config.rotation_resolution_deg,
            "xi": XI_MEANING,
            "joint_order": list(scene.joint_names),
        },
        "text_encoder": network.text_encoder_spec(),
        "training": training,
        "provenance": provenance or {},
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    descriptor, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".partial", dir=path.parent)
    try:
        with os.fdopen(descriptor, "wb") as file:
            torch.save(content, file)
            file.flush()
            os.fsync(file.fileno())
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def save_deployable_copy(source: str | Path, destination: str | Path) -> LoadedCheckpoint:
    """Write `source` to `destination` without its training state (the optimizer's moments are
    two thirds of a run's last.pt): the same weights, configuration and provenance, checked by
    load_checkpoint on the way. Returns the copy as loaded."""
    loaded = load_checkpoint(source)
    save_checkpoint(destination, loaded.network, loaded.scene, provenance=loaded.provenance)
    return load_checkpoint(destination)


def load_checkpoint(path: str | Path, expected_cell: CellConfig | None = None) -> LoadedCheckpoint:
    """Read and check a checkpoint; with `expected_cell`, also check it fits that cell."""
    path = Path(path)
    content = _read(path)

    def fail(message: str) -> CheckpointError:
        return CheckpointError(f"checkpoint {path}: {message}")

    version = content.get("format_version")
    if version != CHECKPOINT_FORMAT_VERSION:
        raise fail(f"format version {version!r}, this code reads version {CHECKPOINT_FORMAT_VERSION}")
    missing = [name for name in _FIELDS if name not in content]
    unexpected = sorted(set(content) - set(_FIELDS))
    if missing or unexpected:
        raise fail(f"missing field(s) {missing}, unexpected field(s) {unexpected}")
    if not isinstance(content["model_config"], dict):
        raise fail("model_config must be a mapping")
    try:
        config = ModelConfig.from_checkpoint(content["model_config"], source=f"{path} model_config")
    except InputError as error:
        raise fail(f"its model config does not validate: {error}") from None

    scene = _read_scene(content["scene"], fail)
    _check_conventions(content["conventions"], config, scene, fail)
    renderer = scene.renderer(config)
    network = PABiCoopNetwork(config, renderer)
    expected_spec = network.text_encoder_spec()
    if content["text_encoder"] != expected_spec:
        raise fail(
            f"text encoder mismatch: the checkpoint was trained with {content['text_encoder']!r}, "
            f"this code's encoder for its config is {expected_spec!r}"
        )
    _load_weights(network, content["weights"], fail)
    network.eval()
    if expected_cell is not None:
        check_scene_fits_cell(scene, expected_cell, str(path))
    training = content["training"]
    if training is not None and not isinstance(training, dict):
        raise fail("training must be a mapping or None")
    provenance = content["provenance"]
    if not isinstance(provenance, dict):
        raise fail("provenance must be a mapping")
    instructions = provenance.get("instructions", [])
    if not (isinstance(instructions, list) and all(isinstance(text, str) for text in instructions)):
        raise fail("provenance.instructions must be a list of strings")
    return LoadedCheckpoint(config, network, renderer, scene, dict(content["text_encoder"]), training, provenance)


def check_scene_fits_cell(scene: SceneSpec, cell: CellConfig, what: str) -> None:
    """CheckpointError unless the cell has the checkpoint's workspace bounds and joint names."""
    if not (
        np.allclose(scene.workspace_min, cell.workspace.minimum, rtol=0, atol=1e-9)
        and np.allclose(scene.workspace_max, cell.workspace.maximum, rtol=0, atol=1e-9)
    ):
        raise CheckpointError(
            f"{what}: trained for workspace bounds min {list(scene.workspace_min)} max "
            f"{list(scene.workspace_max)}, but cell {cell.name!r} ({cell.source}) has min "
            f"{cell.workspace.minimum.tolist()} max {cell.workspace.maximum.tolist()}: the virtual "
            "views would not match; retrain or use the cell file it was trained with"
        )
    if tuple(cell.joint_names) != scene.joint_names:
        raise CheckpointError(
            f"{what}: trained with joint order {list(scene.joint_names)}, but cell {cell.name!r} "
            f"has {list(cell.joint_names)}"
        )


def _read(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path}: no such file")
    try:
        content = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # torch raises many types here (unpickling, zip, weights-only refusals)
        raise CheckpointError(
            f"checkpoint {path}: not a checkpoint, or a corrupt or truncated file ({_load_failure(error)})"
        ) from None
    if not isinstance(content, dict) or content.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"checkpoint {path}: not a PA-BiCoop checkpoint (no format {CHECKPOINT_FORMAT!r})")
    return content


def _load_failure(error: Exception) -> str:
    """torch's reason in one line, without its advice to load with weights_only=False: that would
    run whatever code the file holds, and a checkpoint of ours never needs it."""
    lines = [line.strip() for line in str(error).strip().splitlines() if line.strip()]
    if any("weights_only" in line for line in lines):
        unsupported = next((line for line in lines if "Unsupported" in line or "global" in line.lower()), "")
        return f"it is not plain tensor data{': ' + unsupported if unsupported else ''}"
    return lines[0] if lines else type(error).__name__


def _read_scene(scene: Any, fail) -> SceneSpec:
    keys = {"workspace_min", "workspace_max", "cameras", "joint_names", "cell_name"}
    if not isinstance(scene, dict) or set(scene) != keys:
        raise fail(f"scene must be a mapping with exactly {sorted(keys)}")
    bounds = []
    for key in ("workspace_min", "workspace_max"):
        value = scene[key]
        if not (isinstance(value, list) and len(value) == 3 and all(isinstance(v, float) for v in value)):
            raise fail(f"scene.{key} must be 3 floats, got {value!r}")
        bounds.append(tuple(value))
    if not all(a < b for a, b in zip(*bounds)):
        raise fail(f"scene.workspace_max {bounds[1]} must exceed workspace_min {bounds[0]}")
    for key in ("cameras", "joint_names"):
        if not (isinstance(scene[key], list) and all(isinstance(v, str) for v in scene[key])):
            raise fail(f"scene.{key} must be a list of names")
    if len(scene["joint_names"]) != 12:
        raise fail(f"scene.joint_names must name 12 joints, got {len(scene['joint_names'])}")
    return SceneSpec(bounds[0], bounds[1], tuple(scene["cameras"]), tuple(scene["joint_names"]),
                     str(scene["cell_name"]))


def _check_conventions(conventions: Any, config: ModelConfig, scene: SceneSpec, fail) -> None:
    expected = {
        "euler": EULER_CONVENTION,
        "rotation_resolution_deg": config.rotation_resolution_deg,
        "xi": XI_MEANING,
        "joint_order": list(scene.joint_names),
    }
    if not isinstance(conventions, dict):
        raise fail("conventions must be a mapping")
    for key, value in expected.items():
        if conventions.get(key) != value:
            raise fail(f"label convention {key} is {conventions.get(key)!r}, this code uses {value!r}")
    unexpected = sorted(set(conventions) - set(expected))
    if unexpected:
        raise fail(f"unknown label convention(s) {unexpected}")


def _load_weights(network: PABiCoopNetwork, weights: Any, fail) -> None:
    if not isinstance(weights, dict) or not all(isinstance(v, torch.Tensor) for v in weights.values()):
        raise fail("weights must be a mapping of names to tensors")
    expected = network.state_dict()
    missing = sorted(set(expected) - set(weights))
    unexpected = sorted(set(weights) - set(expected))
    if missing or unexpected:
        raise fail(
            f"weights do not fit the model config {network.config.name!r}: missing {_names(missing)}, "
            f"unexpected {_names(unexpected)}"
        )
    wrong = [
        f"{name} {tuple(weights[name].shape)} (expected {tuple(tensor.shape)})"
        for name, tensor in expected.items()
        if weights[name].shape != tensor.shape
    ]
    if wrong:
        raise fail(f"weights of the wrong shape: {_names(wrong)}")
    network.load_state_dict(weights)


def _names(names: list[str], shown: int = 5) -> str:
    if not names:
        return "none"
    more = f" and {len(names) - shown} more" if len(names) > shown else ""
    return ", ".join(names[:shown]) + more
