"""Scripted experts: keyframe sequences that solve each task, with the ground-truth primary arm.

This is what every expert shares; each task's own expert lives beside it in sim/tasks/ (`Task.expert`).

An expert reads the simulator's ground truth (object poses, as RLBench's waypoints do) when it
is asked for its next keyframe, so later keyframes follow what physics actually did (where the
handed-over bar really is). Each keyframe gives both arms' tool poses in the cell frame, the
gripper states and the collision flag; an arm with nothing to do keeps its previous target.
The keyframes are executed by the same controller a policy's keyframes go through.

Ready pose: an arm that has nothing to do from the start waits at `READY_JOINTS`, not at home.
Home (straight up) is the edge of the arm's reach, where a policy's keyframe a centimetre off is
out of reach and the whole keyframe is refused; the ready pose leaves margin on every joint and
in reach, so the same error there is a small, executable motion.

Primary arm (the role label xi): the arm that performs the keyframe's task-relevant action (the
one that moves to grasp, carries, releases). Symmetric keyframes, where both arms do the same
thing at once (lift_tray, push_box), label the left arm primary.

Orientations: the DoFbot controls the tool's approach pitch and roll, never its yaw out of the
arm's plane (kinematics.ik). So a grasp is requested as an approach axis inside the arm's
vertical plane, tilted from straight down by the smallest of `TILTS_DEG` at which the IK reaches
the waypoint with `JOINT_MARGIN_RAD` to spare on every joint (one tilt shared by all waypoints of a
rigid move such as a lift, so a carried object does not turn), with the fingers closing along a
requested direction (projected across the approach axis) or across the arm's plane. When no tilt
leaves that margin (low targets near the base bind the wrist pitch), the tilt with the most margin
is taken: a demonstration at a joint limit teaches a policy whose small errors cross it. An arm
carrying an object keeps the fingers' order of its grasp (`carrying_from`): the other order would
turn the object half a turn about the approach axis.

Roles: where a task draws them (the handover's giver, the bin task's picker), the expert reads
them from the scene through the task (`HandoverItem.giver`, `PutItemInBin.picker`).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from pa_bicoop_ros.cell.config import ARM_SIDES, CellConfig
from pa_bicoop_ros.geometry.se3 import make_transform, pose_from_transform
from pa_bicoop_ros.keyframe import ArmTarget, BimanualKeyframe
from pa_bicoop_ros.kinematics.cell_model import CellKinematics
from pa_bicoop_ros.kinematics.ik import ArmIK
from pa_bicoop_ros.sim.episode import PolicyGaveUp
from pa_bicoop_ros.sim.simulation import CellSimulation
from pa_bicoop_ros.sim.tasks.base import Task

# Forward tilts of the approach axis from straight down, smallest first; a negative tilt leans the
# approach back towards the base, which is how the arm reaches low targets close to itself.
TILTS_DEG = tuple(sorted(range(-45, 91, 5), key=lambda tilt: (abs(tilt), -tilt)))
CELL_FRAME = "cell"
UP = np.array([0.0, 0.0, 1.0])
# arm_joint1..5, grip_joint: leaning over its own side of the table, tool 0.17 m in front of the
# base and 0.17 m up, every joint at least 0.37 rad inside its limits.
READY_JOINTS = np.array([0.0, -0.2, 1.1, 1.2, 0.0, 0.0])
JOINT_MARGIN_RAD = 0.2


class ExpertFailure(PolicyGaveUp):
    """The expert found no reachable way to do its next step (the message says which)."""


@dataclass(frozen=True, eq=False)
class ArmGoal:
    pose: np.ndarray  # 4x4 tool pose in the cell frame
    gripper_closed: bool
    ignore_collisions: bool = False


class ScriptedExpert(ABC):
    """Base of the experts: per-arm goals, reachable grasp orientations, keyframe assembly."""

    def __init__(self, task: Task, sim: CellSimulation, kinematics: CellKinematics) -> None:
        self.task = task
        self.sim = sim
        self.cell: CellConfig = sim.cell
        self.kinematics = kinematics
        self.ik = {side: ArmIK(kinematics, side) for side in ARM_SIDES}
        self.goals = {side: ArmGoal(kinematics.tool_pose(side, READY_JOINTS),
                                    gripper_closed=False) for side in ARM_SIDES}
        self._plan = self.plan()

    # The episode passes the simulation each time; the expert keeps the one it was made for.
    @abstractmethod
    def plan(self) -> Iterator[BimanualKeyframe]:
        """The task's keyframes; resumed once per keyframe, so it may read the simulator between them."""

    def next_keyframe(self, sim: CellSimulation) -> BimanualKeyframe | None:
        return next(self._plan, None)

    def keyframe(self, primary: str, **goals: ArmGoal) -> BimanualKeyframe:
        """Both arms' targets: the given goals, the other arm's previous one."""
        self.goals.update(goals)
        targets = {}
        for side in ARM_SIDES:
            goal = self.goals[side]
            position, quaternion = pose_from_transform(goal.pose)
            targets[side] = ArmTarget(position, quaternion, goal.gripper_closed, goal.ignore_collisions)
        return BimanualKeyframe(
            left=targets["left"], right=targets["right"], primary_arm=primary, primary_probability=1.0,
            stamp_ns=int(self.sim.time * 1e9), frame_id=CELL_FRAME,
        )

    def reachable_poses(
        self, side: str, positions: list[np.ndarray], closing: np.ndarray | None = None,
        carrying_from: np.ndarray | None = None
    ) -> list[np.ndarray]:
        """Tool poses at `positions` sharing the smallest tilt that reaches them all with margin.
        `carrying_from`: the tool pose that grasped what the arm now carries; the poses keep its
        fingers' order (the closing axis and its sign), or the carried object turns half a turn."""
        if carrying_from is not None:
            closing = carrying_from[:3, 1]
        flips = (1.0,) if carrying_from is not None else (1.0, -1.0)
        best_margin, best = -math.inf, None
        for tilt in TILTS_DEG:
            for flip in flips:  # the wrist roll's range is under a turn: one finger order may be out
                poses = [make_transform(self._grasp_rotation(side, p, tilt, closing, flip), p) for p in positions]
                margin = min(self._joint_margin(side, pose) for pose in poses)
                if margin >= JOINT_MARGIN_RAD:
                    return poses
                if margin > best_margin:
                    best_margin, best = margin, poses
        if best is not None:  # reachable, with less margin than asked
            return best
        raise ExpertFailure(f"{self.task.name}: the {side} arm reaches no tilt for {np.round(positions, 3).tolist()}")

    def _joint_margin(self, side: str, pose: np.ndarray) -> float:
        """How far (rad) the IK solution stays inside the nearest joint limit; -inf when unreachable."""
        result = self.ik[side].solve(pose, self.cell.home)
        return self.ik[side].chain.limit_margin(result.q) if result.success else -math.inf

    def reachable_pose(
        self, side: str, position: np.ndarray, closing: np.ndarray | None = None,
        carrying_from: np.ndarray | None = None
    ) -> np.ndarray:
        return self.reachable_poses(side, [position], closing, carrying_from)[0]

    def _grasp_rotation(self, side: str, position: np.ndarray, tilt_deg: float, closing: np.ndarray | None,
                        flip: float) -> np.ndarray:
        base = self.cell.arms[side].base_pose[:3, 3]
        azimuth = math.atan2(position[1] - base[1], position[0] - base[0])
        forward = np.array([math.cos(azimuth), math.sin(azimuth), 0.0])
        across = np.array([-math.sin(azimuth), math.cos(azimuth), 0.0])
        tilt = math.radians(tilt_deg)
        approach = math.sin(tilt) * forward - math.cos(tilt) * UP
        fingers = across
        if closing is not None:
            projected = closing - (closing @ approach) * approach
            if np.linalg.norm(projected) > 1e-6:
                fingers = projected / np.linalg.norm(projected)
        fingers = flip * fingers
        return np.column_stack([np.cross(fingers, approach), fingers, approach])

    def raised(self, side: str, pose: np.ndarray, height: float) -> np.ndarray:
        """A reachable pose `height` above a tool pose (a retreat)."""
        return self.reachable_pose(side, lifted(pose[:3, 3], height), pose[:3, 1])


def lifted(position: np.ndarray, height: float) -> np.ndarray:
    return position + height * UP


def both_arms(poses: dict[str, list[np.ndarray]], index: int, closed: bool,
              ignore_collisions: bool = False) -> dict[str, ArmGoal]:
    """The same step of a symmetric move for both arms: waypoint `index` of each arm's list."""
    return {side: ArmGoal(poses[side][index], closed, ignore_collisions) for side in ARM_SIDES}


def make_expert(task: Task, sim: CellSimulation, kinematics: CellKinematics) -> ScriptedExpert:
    """The task's own expert (`Task.expert`), for the episode set up in `sim`."""
    return task.expert(task, sim, kinematics)
