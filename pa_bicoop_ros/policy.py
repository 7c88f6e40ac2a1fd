"""The Policy: one observation (RGB-D of the cell's cameras, instruction, joints) -> the next keyframe.

observation -> fused point cloud in the cell frame (each camera lifted at the coarsest image
stride that still fills every voxel of the virtual views) -> virtual views -> PA-BiCoop network
-> decoded prediction per physical arm (model.decoding). Everything runs on one device; a
Policy holds no per-call state, so a node may call it from any single thread.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from pa_bicoop_ros.cell.config import CellConfig
from pa_bicoop_ros.keyframe import ArmTarget, BimanualKeyframe
from pa_bicoop_ros.model.config import ModelConfig
from pa_bicoop_ros.model.decoding import KeyframePrediction, decode_keyframes
from pa_bicoop_ros.model.network import PABiCoopNetwork
from pa_bicoop_ros.errors import InputError
from pa_bicoop_ros.perception.point_cloud import (
    CLOUD_POINTS,
    CameraFrame,
    batch_point_clouds,
    fuse_point_cloud,
    lifting_stride,
)
from pa_bicoop_ros.perception.synthetic_depth import plane_depth_image
from pa_bicoop_ros.perception.virtual_views import VirtualViews



class ObservationError(InputError):
    """An observation the policy cannot act on (e.g. no depth inside the workspace)."""


@dataclass(frozen=True, eq=False)
class Observation:
    frames: Sequence[CameraFrame]  # one per camera of the cell, registered RGB-D
    instruction: str
    joint_positions: np.ndarray  # (12,) the cell's joint order, left arm first
    stamp_ns: int = 0


@dataclass
class PredictionTimings:
    """Milliseconds spent in each stage of one predict() call."""

    cloud_ms: float = 0.0
    render_ms: float = 0.0
    forward_ms: float = 0.0
    decode_ms: float = 0.0

    @property
    def total_ms(self) -> float:
        return self.cloud_ms + self.render_ms + self.forward_ms + self.decode_ms


@dataclass(eq=False)
class Policy:
    network: PABiCoopNetwork
    views: VirtualViews
    cell: CellConfig
    device: torch.device
    max_points: int = CLOUD_POINTS  # the dataset builder's budget
    seed: int = 0
    last_timings: PredictionTimings = field(default_factory=PredictionTimings)
    trained_instructions: tuple[str, ...] | None = None  # from the checkpoint; None: not listed

    @property
    def config(self) -> ModelConfig:
        return self.network.config

    @classmethod
    def untrained(cls, config: ModelConfig, cell: CellConfig, device: str = "cpu", seed: int = 0) -> "Policy":
        """A freshly initialised network for a cell (benchmarks, tests, the start of training)."""
        torch.manual_seed(seed)
        views = VirtualViews.from_workspace(cell.workspace, config.views, config.image_size)
        network = PABiCoopNetwork(config, views, *joint_limit_tensors(cell))
        return cls._on_device(network, views, cell, device)

    @classmethod
    def from_checkpoint(cls, path: str | Path, cell: CellConfig, device: str = "cpu") -> "Policy":
        """A trained policy; the checkpoint must have been made for this cell (bounds, joints, cameras)."""
        from pa_bicoop_ros.model.checkpoint import load_checkpoint

        checkpoint = load_checkpoint(path, expected_cell=cell)
        policy = cls._on_device(checkpoint.network, checkpoint.renderer, cell, device)
        policy.trained_instructions = checkpoint.trained_instructions
        return policy

    @classmethod
    def _on_device(cls, network: PABiCoopNetwork, views: VirtualViews, cell: CellConfig, device: str) -> "Policy":
        target = torch.device(device)  # the renderer follows its inputs' device
        return cls(network=network.to(target).eval(), views=views, cell=cell, device=target)

    @torch.inference_mode()
    def predict(self, observation: Observation) -> KeyframePrediction:
        timings = PredictionTimings()
        started = time.perf_counter()
        cloud = fuse_point_cloud(
            observation.frames, self.cell.workspace, self.max_points, stride=self._stride(observation.frames),
            seed=self.seed,
        )
        if len(cloud[0]) == 0:
            raise ObservationError("no depth reading inside the workspace: check the cameras, their depth "
                                   "and extrinsics")
        points, colors, valid = batch_point_clouds([cloud], self.device)
        checkpoint_1 = time.perf_counter()
        images = self.views.render(points, colors, valid)
        checkpoint_2 = time.perf_counter()
        proprioception = torch.as_tensor(observation.joint_positions, dtype=torch.float32, device=self.device)[None]
        token_ids, token_padding = self.network.tokenize([observation.instruction], self.device)
        output = self.network(images, proprioception, token_ids, token_padding)
        checkpoint_3 = time.perf_counter()
        prediction = decode_keyframes(output, self.views, self.config)[0]
        finished = time.perf_counter()
        timings.cloud_ms = (checkpoint_1 - started) * 1e3
        timings.render_ms = (checkpoint_2 - checkpoint_1) * 1e3
        timings.forward_ms = (checkpoint_3 - checkpoint_2) * 1e3
        timings.decode_ms = (finished - checkpoint_3) * 1e3
        self.last_timings = timings
        return prediction

    def _stride(self, frames: Sequence[CameraFrame]) -> int:
        """The coarsest image stride at which every camera still fills each voxel of the views."""
        voxel = float(np.min(self.views.voxel_size))
        return min(lifting_stride(f.intrinsics, f.T_cell_camera, self.cell.workspace, voxel) for f in frames)


def joint_limit_tensors(cell: CellConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """The cell's twelve joint limits (left arm, then right), which normalise the proprioception."""
    lower = np.concatenate([cell.lower_limits, cell.lower_limits])
    upper = np.concatenate([cell.upper_limits, cell.upper_limits])
    return torch.as_tensor(lower, dtype=torch.float32), torch.as_tensor(upper, dtype=torch.float32)


def prediction_to_keyframe(prediction: KeyframePrediction, stamp_ns: int, frame_id: str) -> BimanualKeyframe:
    """The decoded prediction as the keyframe the trajectory node executes."""
    targets = {
        side: ArmTarget(arm.position, arm.quaternion_xyzw, arm.gripper_closed, arm.ignore_collisions)
        for side, arm in (("left", prediction.left), ("right", prediction.right))
    }
    return BimanualKeyframe(
        left=targets["left"],
        right=targets["right"],
        primary_arm=prediction.primary_arm,
        primary_probability=prediction.primary_probability,
        stamp_ns=stamp_ns,
        frame_id=frame_id,
    )


def synthetic_observation(cell: CellConfig, seed: int = 0) -> Observation:
    """The cell's first camera looking at the table with a few coloured boxes on it, at full
    resolution: for warming a policy up and for benchmarks."""
    camera = next(iter(cell.cameras.values()))
    k = camera.intrinsics
    depth = plane_depth_image(k, camera.pose_in_cell, 0.0)
    rng = np.random.default_rng(seed)
    rgb = np.full((k.height, k.width, 3), 150, dtype=np.uint8)
    for _ in range(4):  # boxes: nearer patches of the image, coloured
        row, column = rng.integers(k.height // 3, k.height - 80), rng.integers(100, k.width - 180)
        depth[row:row + 60, column:column + 80] -= 0.04
        rgb[row:row + 60, column:column + 80] = rng.integers(0, 255, 3)
    frame = CameraFrame(rgb, depth, k, camera.pose_in_cell, camera.depth_range)
    joints = np.concatenate([cell.home, cell.home])
    return Observation(frames=[frame], instruction="hand the cube to the other arm", joint_positions=joints)
