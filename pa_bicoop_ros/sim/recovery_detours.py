"""Recovery detours: the scripted expert sometimes goes a little astray first, so that its
demonstrations show how to get back to the task (DART-style data: Laskey et al. 2017 inject noise
into what the demonstrator executes and keep the demonstrator's own action as the label).

A policy's small errors take it to states no clean demonstration shows, and there it is
confidently wrong (#15: a grasp closed 3.8 cm off, then the next step repeated empty-handed).
Before a drawn share of its keyframes (never the first), the expert here first sends a detour:
that keyframe with the tool poses of the arms it moves perturbed (`baselines.Noise`, a median
error in position and rotation), never lower than the keyframe (a detour must not push what the
keyframe is about to grasp), each gripper as it was (a detour never grasps or releases). Then it
sends the keyframe itself, from wherever the detour left the arms. A detour the IK cannot reach
with the experts' joint margin is not made, nor one while both grippers are closed (the arms may
hold one object together); one the stack refuses is skipped.

A recording keeps each detour's span on the simulated clock (`EpisodeMetadata.detours_ns`), and
the dataset builder labels the keyframe found inside it with the keyframe the detour went before,
as it labels the keyframe observed where the detour ended (data/dataset.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from pa_bicoop_ros.cell.config import ARM_JOINTS, ARM_SIDES
from pa_bicoop_ros.geometry.rotations import geodesic_deg
from pa_bicoop_ros.geometry.se3 import transform_from_pose
from pa_bicoop_ros.keyframe import ArmTarget, BimanualKeyframe
from pa_bicoop_ros.kinematics.cell_model import CellKinematics
from pa_bicoop_ros.kinematics.ik import ArmIK
from pa_bicoop_ros.sim.baselines import Noise
from pa_bicoop_ros.sim.experts import JOINT_MARGIN_RAD, ScriptedExpert
from pa_bicoop_ros.sim.simulation import CellSimulation

# An arm whose target moves less than this (metres, or degrees) from its last keyframe's is idle there.
_IDLE_M, _IDLE_DEG = 1e-3, 0.5


@dataclass(frozen=True)
class DetourSettings:
    share: float = 0.0  # probability that a keyframe after the first is preceded by a detour
    noise: Noise = field(default_factory=lambda: Noise(position_cm=2.0, rotation_deg=5.0))

    def __post_init__(self) -> None:
        if not (math.isfinite(self.share) and 0.0 <= self.share <= 1.0):
            raise ValueError(f"detour share must be in [0, 1], got {self.share}")


class RecoveryDetours:
    """A scripted expert whose keyframes are sometimes preceded by a detour (module docstring)."""

    def __init__(self, expert: ScriptedExpert, kinematics: CellKinematics, settings: DetourSettings,
                 rng: np.random.Generator) -> None:
        self.expert = expert
        self.settings = settings
        self.rng = rng
        self.ik = {side: ArmIK(kinematics, side) for side in ARM_SIDES}
        self.on_detour = False  # the keyframe last returned is a detour
        self._pending: BimanualKeyframe | None = None  # the keyframe a detour goes before
        self._previous: BimanualKeyframe | None = None  # the expert's keyframe last returned

    def next_keyframe(self, sim: CellSimulation) -> BimanualKeyframe | None:
        if self._pending is not None:
            keyframe, self._pending, self.on_detour = self._pending, None, False
        else:
            keyframe = self.expert.next_keyframe(sim)
            detour = self._detour(keyframe, sim) if keyframe is not None else None
            if detour is not None:
                self._pending, self.on_detour = keyframe, True
                return detour
        if keyframe is not None:
            self._previous = keyframe
        return keyframe

    def on_refused(self, keyframe: BimanualKeyframe | None, reason: str) -> None:
        """A refused detour is skipped: the next keyframe is the one it went before."""
        self.on_detour = False

    def _detour(self, keyframe: BimanualKeyframe, sim: CellSimulation) -> BimanualKeyframe | None:
        previous = self._previous
        if previous is None or self.rng.random() >= self.settings.share:
            return None
        if all(previous.arm(side).gripper_closed for side in ARM_SIDES):
            return None  # the arms may hold one object together: separate detours would pull it apart
        joints = sim.joint_positions()
        targets, moving = {}, False
        for index, side in enumerate(ARM_SIDES):
            target, before = keyframe.arm(side), previous.arm(side)
            targets[side] = replace(target, gripper_closed=before.gripper_closed)
            if _idle(target, before):
                continue
            moved = self.settings.noise.perturb(target, self.rng)
            lift = max(0.0, target.position[2] - moved.position[2])
            moved = replace(moved, position=moved.position + [0.0, 0.0, 2 * lift],  # mirrored above
                            gripper_closed=before.gripper_closed)
            arm_joints = joints[len(ARM_JOINTS) * index:len(ARM_JOINTS) * (index + 1)]
            # Near the edge of the reach a turned approach is often out of it: then the position alone.
            moved = next((candidate for candidate in (moved, replace(moved, quaternion_xyzw=target.quaternion_xyzw))
                          if self._reachable(side, candidate, arm_joints)), None)
            if moved is None:
                return None
            targets[side], moving = moved, True
        if not moving:
            return None  # only a gripper changes in this keyframe: nothing to stray from
        return replace(keyframe, left=targets["left"], right=targets["right"])

    def _reachable(self, side: str, target: ArmTarget, arm_joints: np.ndarray) -> bool:
        ik = self.ik[side]
        result = ik.solve(transform_from_pose(target.position, target.quaternion_xyzw), arm_joints)
        return result.success and ik.chain.limit_margin(result.q) >= JOINT_MARGIN_RAD


def _idle(target: ArmTarget, before: ArmTarget) -> bool:
    return (float(np.linalg.norm(target.position - before.position)) <= _IDLE_M
            and geodesic_deg(target.quaternion_xyzw, before.quaternion_xyzw) <= _IDLE_DEG)
