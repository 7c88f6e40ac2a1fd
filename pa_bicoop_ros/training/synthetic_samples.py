"""Synthetic keyframe samples for the training tests and benchmark, without bags or cameras.

Each sample is a table plane of points plus one coloured cube of points at each arm's target
position (red: left, blue: right), random targets inside the workspace, random orientations,
grippers and primary arm: a scene whose labels can be read from the cloud, so training on it must
lower the loss.
"""

from __future__ import annotations

import numpy as np

from pa_bicoop_ros.cell.config import CellConfig
from pa_bicoop_ros.data.dataset import KeyframeSample
from pa_bicoop_ros.geometry.frames import auxiliary_pose_in_primary
from pa_bicoop_ros.geometry.rotations import euler_to_matrix, matrix_to_euler
from pa_bicoop_ros.geometry.se3 import make_transform

_ARM_COLOURS = np.array([[0.9, 0.1, 0.1], [0.1, 0.2, 0.9]])
_INSTRUCTIONS = ("lift the box together", "hand over the cup", "press both buttons")


def synthetic_samples(
    cell: CellConfig, episodes: int, keyframes: int, points: int = 2048, seed: int = 0
) -> list[KeyframeSample]:
    generator = np.random.default_rng(seed)
    low, high = cell.workspace.minimum, cell.workspace.maximum
    margin = 0.1 * (high - low)
    samples = []
    for episode in range(episodes):
        instruction = _INSTRUCTIONS[episode % len(_INSTRUCTIONS)]
        for index in range(keyframes):
            positions = generator.uniform(low + margin, high - margin, size=(2, 3))
            euler = generator.uniform(0, 360, size=(2, 3))
            tool_poses = make_transform(euler_to_matrix(euler), positions)
            primary = int(generator.integers(2))
            auxiliary_pc = auxiliary_pose_in_primary(tool_poses[primary], tool_poses[1 - primary])
            table_count = points - 2 * (points // 8)
            table = np.column_stack([
                generator.uniform(low[0], high[0], table_count),
                generator.uniform(low[1], high[1], table_count),
                np.full(table_count, low[2] + 0.01),
            ])
            cubes = [positions[arm] + generator.uniform(-0.02, 0.02, size=(points // 8, 3)) for arm in range(2)]
            colours = [np.full((table_count, 3), 0.5)] + [np.tile(_ARM_COLOURS[arm],
                                                                  (points // 8, 1)) for arm in range(2)]
            cloud = np.concatenate([table, *cubes]).astype(np.float32)
            inside = cell.workspace.contains(cloud)
            samples.append(KeyframeSample(
                points=cloud[inside],
                colors=np.concatenate(colours).astype(np.float32)[inside],
                proprioception=generator.uniform(-1, 1, 12).astype(np.float32),
                instruction=instruction,
                tool_poses=tool_poses,
                gripper_closed=generator.integers(0, 2, 2).astype(bool),
                ignore_collisions=np.zeros(2, dtype=bool),
                primary=primary,
                role_source="synthetic",
                auxiliary_euler_pc_deg=matrix_to_euler(auxiliary_pc[:3, :3]),
                auxiliary_pose_pc=auxiliary_pc,
                episode=f"synthetic/episode_{episode:04d}",
                keyframe_index=index,
                observation_frame=index,
                keyframe_frame=index + 1,
                stamp_ns=index,
                task="synthetic",
                seed=seed,
            ))
    return samples
