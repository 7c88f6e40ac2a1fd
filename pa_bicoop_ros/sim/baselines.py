"""The reference policies an evaluation compares a checkpoint with: the scripted expert with noise,
and a blind replay of the experts' mean keyframes.

- `NoisyExpert`: the task's scripted expert, each keyframe's tool poses perturbed per arm by
  independent Gaussian noise, isotropic in position and in rotation (an axis-angle vector), each
  scaled so that the MEDIAN error is the one asked for (the length of a 3-D Gaussian vector
  follows a chi distribution with 3 degrees of freedom, whose median is `CHI3_MEDIAN` sigmas).
  It tells how precise a policy has to be. After a refusal, the same expert keyframe is tried
  again with fresh noise (as a policy predicts again from the new observation).
- `MeanKeyframes`: the per-index mean of the expert keyframes of the training seeds' successful
  episodes, replayed with no observation at all. A task whose placements this solves does not
  need perception.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, replace

import numpy as np

from pa_bicoop_ros.cell.config import CellConfig
from pa_bicoop_ros.geometry.rotations import matrix_to_quaternion, quaternion_to_matrix
from pa_bicoop_ros.keyframe import ArmTarget, BimanualKeyframe
from pa_bicoop_ros.kinematics.cell_model import CellKinematics
from pa_bicoop_ros.sim.controller import KeyframeController
from pa_bicoop_ros.sim.episode import run_episode
from pa_bicoop_ros.sim.experts import make_expert
from pa_bicoop_ros.sim.simulation import CellSimulation
from pa_bicoop_ros.sim.tasks.base import Task

# The median of the chi distribution with 3 degrees of freedom: sqrt of chi-square(3)'s median.
CHI3_MEDIAN = 1.5381722


@dataclass(frozen=True)
class Noise:
    """Median tool errors per arm: position (cm) and rotation (deg)."""

    position_cm: float = 0.0
    rotation_deg: float = 0.0

    def __post_init__(self) -> None:
        for name, value in (("position_cm", self.position_cm), ("rotation_deg", self.rotation_deg)):
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"noise {name} must be finite and >= 0, got {value}")

    def perturb(self, target: ArmTarget, rng: np.random.Generator) -> ArmTarget:
        position = target.position + rng.normal(0.0, self.position_cm / 100.0 / CHI3_MEDIAN, 3)
        rotation_vector = rng.normal(0.0, math.radians(self.rotation_deg) / CHI3_MEDIAN, 3)
        rotation = _rotation_from_vector(rotation_vector) @ quaternion_to_matrix(target.quaternion_xyzw)
        return replace(target, position=position, quaternion_xyzw=matrix_to_quaternion(rotation))


def _rotation_from_vector(vector: np.ndarray) -> np.ndarray:
    angle = float(np.linalg.norm(vector))
    if angle < 1e-12:
        return np.eye(3)
    return quaternion_to_matrix(np.append(vector / angle * math.sin(angle / 2), math.cos(angle / 2)))


class NoisyExpert:
    """The scripted expert of `task`, its keyframes perturbed by `noise` (see the module docstring)."""

    def __init__(self, task: Task, sim: CellSimulation, kinematics: CellKinematics, noise: Noise,
                 rng: np.random.Generator) -> None:
        self.expert = make_expert(task, sim, kinematics)
        self.noise = noise
        self.rng = rng
        self._last: BimanualKeyframe | None = None  # the clean keyframe last perturbed
        self._retry: BimanualKeyframe | None = None  # that keyframe again, after its noisy version was refused

    def next_keyframe(self, sim: CellSimulation) -> BimanualKeyframe | None:
        clean = self._retry or self.expert.next_keyframe(sim)
        self._retry = None
        if clean is None:
            return None
        self._last = clean
        return replace(clean, left=self.noise.perturb(clean.left, self.rng),
                       right=self.noise.perturb(clean.right, self.rng))

    def on_refused(self, keyframe: BimanualKeyframe | None, reason: str) -> None:
        self._retry = self._last


class MeanKeyframes:
    """Replays fixed keyframes in order, whatever the scene (no observation)."""

    def __init__(self, keyframes: list[BimanualKeyframe]) -> None:
        self._keyframes = iter(keyframes)

    def next_keyframe(self, sim: CellSimulation) -> BimanualKeyframe | None:
        return next(self._keyframes, None)


def expert_keyframes(task: Task, sim: CellSimulation, cell: CellConfig, kinematics: CellKinematics,
                     seeds: Iterable[int]) -> list[list[BimanualKeyframe]]:
    """The executed keyframes of the expert's successful episodes on `seeds` (the demonstrations)."""
    episodes = []
    for seed in seeds:
        result = run_episode(task, sim, KeyframeController(cell, kinematics), seed, lambda s,
                             _: make_expert(task, s, kinematics))
        if result.success:
            episodes.append(result.keyframes)
    return episodes


def mean_keyframes(episodes: list[list[BimanualKeyframe]]) -> list[BimanualKeyframe]:
    """Per keyframe index, over the episodes that have it: mean positions, the normalised mean of
    sign-aligned quaternions, majority gripper, collision flag and primary arm."""
    if not episodes:
        raise ValueError("no expert episodes to average (none of the training seeds succeeded)")
    length = Counter(len(episode) for episode in episodes).most_common(1)[0][0]
    means = []
    for index in range(length):
        frames = [episode[index] for episode in episodes if len(episode) > index]
        arms = {side: _mean_target([frame.arm(side) for frame in frames]) for side in ("left", "right")}
        primary = Counter(frame.primary_arm for frame in frames).most_common(1)[0][0]
        means.append(BimanualKeyframe(left=arms["left"], right=arms["right"], primary_arm=primary,
                                      primary_probability=1.0,
                                      stamp_ns=0, frame_id=frames[0].frame_id))
    return means


def _mean_target(targets: list[ArmTarget]) -> ArmTarget:
    reference = targets[0].quaternion_xyzw
    quaternions = np.array([t.quaternion_xyzw * (1.0 if t.quaternion_xyzw @ reference >= 0 else -1.0) for t in targets])
    mean_quaternion = quaternions.mean(axis=0)
    return ArmTarget(
        position=np.mean([t.position for t in targets], axis=0),
        quaternion_xyzw=mean_quaternion / np.linalg.norm(mean_quaternion),
        gripper_closed=majority([t.gripper_closed for t in targets]),
        ignore_collisions=majority([t.ignore_collisions for t in targets]),
    )


def majority(flags: list[bool]) -> bool:
    return sum(flags) * 2 > len(flags)
