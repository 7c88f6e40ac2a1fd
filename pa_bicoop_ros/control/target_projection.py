"""Near-miss targets projected onto what the cell can do, before the executor plans them.

A policy a centimetre off asks for the impossible often: a tool target just under the table
margin, a pose just out of the arm's reach, a motion whose end brings the two arms a few
millimetres too close. Refusing the whole keyframe for that throws away an otherwise useful
motion, so a keyframe first goes through `TargetProjection.project`:

1. table: a tool target below the safety layer's table margin is raised to the margin plus
   `ProjectionLimits.floor_clearance_m`;
2. reach: an arm whose target the keyframe solver cannot reach goes to the nearest reachable
   position within `max_reach_shift_m` (searched at growing distances, along the line to the arm's
   shoulder first, then along the cell's axes); its orientation is the requested one (turning the
   approach within the arm's plane, up to the solver's max_pitch_change_deg, and dropping the yaw
   no DoFbot has are the solver's own job, so a shift is tried only where no such turn reaches);
3. arm distance: when the solved target brings the arms closer than the safety layer's minimum
   distance, it is shortened along the joint-space path from the start to the last safe point
   (with a margin of `shorten_backoff` of the path, since the planned motion does not follow the
   straight joint-space line exactly). Arms that start under the minimum (tracking left them
   there) may move while the path takes them apart, as the safety layer allows; a path that
   closes in from its first step is refused.

Each step that changes the keyframe adds a note ("left z +0.8 cm"); anything beyond the bounds
is refused (`KeyframeRefused`), as before. Nothing here weakens the safety layer: the executor
still checks every sample of the motion it plans from the projected keyframe, and every command.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from pa_bicoop_ros.cell.config import ARM_JOINTS, ARM_SIDES
from pa_bicoop_ros.control.keyframe_solver import KeyframeRefused, KeyframeSolver
from pa_bicoop_ros.control.safety import TABLE_HEIGHT_M, SafetyLayer, SafetyReason
from pa_bicoop_ros.geometry.se3 import pose_from_transform
from pa_bicoop_ros.keyframe import ArmTarget, BimanualKeyframe
from pa_bicoop_ros.kinematics.cell_model import CellKinematics
from pa_bicoop_ros.kinematics.ik import ArmChain

_JOINTS_PER_ARM = len(ARM_JOINTS)
# Besides the line to the shoulder (where an arm out of reach nearly always gets back into it),
# the reach search tries the cell's six axis directions.
_AXES = np.vstack([np.eye(3), -np.eye(3)])


@dataclass(frozen=True)
class ProjectionLimits:
    floor_clearance_m: float = 0.002  # a target under the table margin goes this far above it
    max_reach_shift_m: float = 0.02
    reach_step_m: float = 0.005  # the radius step of the reach search
    path_samples: int = 20  # joint-space path samples of the arm-distance check
    shorten_backoff: float = 0.1  # fraction of the path kept clear short of the first unsafe sample

    def __post_init__(self) -> None:
        for name in ("floor_clearance_m", "max_reach_shift_m", "reach_step_m", "shorten_backoff"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"projection limit {name} must be >= 0, got {getattr(self, name)}")
        if self.path_samples < 2:
            raise ValueError(f"projection limit path_samples must be at least 2, got {self.path_samples}")


@dataclass(frozen=True, eq=False)
class Projection:
    keyframe: BimanualKeyframe
    notes: tuple[str, ...]  # what was changed, e.g. "left z +0.8 cm"; empty when nothing was

    @property
    def status(self) -> str:
        """The executor's status reason: "projected: left z +0.8 cm; ..." or ""."""
        return f"projected: {'; '.join(self.notes)}" if self.notes else ""


class TargetProjection:
    def __init__(self, solver: KeyframeSolver, kinematics: CellKinematics, safety: SafetyLayer,
                 limits: ProjectionLimits = ProjectionLimits()) -> None:
        self.solver = solver
        self.kinematics = kinematics
        self.safety = safety
        self.limits = limits
        self._shoulders = {}
        for side in ARM_SIDES:
            chain = ArmChain.from_model(kinematics, side)
            self._shoulders[side] = (chain.T_cell_joint1 @ np.array([0.0, 0.0, chain.shoulder_height, 1.0]))[:3]

    def project(self, keyframe: BimanualKeyframe, q_start: np.ndarray) -> Projection:
        """The keyframe moved onto what can be executed from `q_start` (12,), with notes; raises
        KeyframeRefused when a change beyond the limits would be needed."""
        q_start = np.asarray(q_start, dtype=np.float64)
        notes: list[str] = []
        targets = {side: self._above_the_table(side, keyframe.arm(side), notes) for side in ARM_SIDES}
        targets = {side: self._within_reach(side, targets, q_start, notes) for side in ARM_SIDES}
        keyframe = replace(keyframe, **targets)
        keyframe = self._clear_of_the_other_arm(keyframe, q_start, notes)
        return Projection(keyframe, tuple(notes))

    def _above_the_table(self, side: str, target: ArmTarget, notes: list[str]) -> ArmTarget:
        floor = TABLE_HEIGHT_M + self.safety.parameters.tool_floor_margin_m
        if target.position[2] >= floor:
            return target
        raised = floor + self.limits.floor_clearance_m
        notes.append(f"{side} z +{(raised - target.position[2]) * 100:.1f} cm")
        return replace(target, position=np.array([target.position[0], target.position[1], raised]))

    def _within_reach(self, side: str, targets: dict[str, ArmTarget], q_start: np.ndarray,
                      notes: list[str]) -> ArmTarget:
        target = targets[side]
        if self._reachable(side, target, q_start):
            return target
        steps = int(round(self.limits.max_reach_shift_m / self.limits.reach_step_m)) if self.limits.reach_step_m else 0
        floor = TABLE_HEIGHT_M + self.safety.parameters.tool_floor_margin_m
        to_shoulder = self._shoulders[side] - target.position
        to_shoulder /= max(np.linalg.norm(to_shoulder), 1e-9)
        directions = np.vstack([to_shoulder, -to_shoulder, _AXES])
        for radius in self.limits.reach_step_m * np.arange(1, steps + 1):
            for direction in directions:
                position = target.position + radius * direction
                if position[2] < floor:
                    continue
                moved = replace(target, position=position)
                if self._reachable(side, moved, q_start):
                    notes.append(f"{side} reach {radius * 100:.1f} cm")
                    return moved
        raise KeyframeRefused(
            f"{side} arm: target {np.round(target.position, 3).tolist()} m is out of reach, and no reachable "
            f"position is within {self.limits.max_reach_shift_m * 100:g} cm"
        )

    def _reachable(self, side: str, target: ArmTarget, q_start: np.ndarray) -> bool:
        """Whether the solver reaches this arm's target (the other arm asked to stay where it is)."""
        other = ARM_SIDES[1 - ARM_SIDES.index(side)]
        index = ARM_SIDES.index(other)
        q_other = q_start[index * _JOINTS_PER_ARM:(index + 1) * _JOINTS_PER_ARM]
        position, quaternion = pose_from_transform(self.kinematics.tool_pose(other, q_other))
        here = ArmTarget(position, quaternion, gripper_closed=False, ignore_collisions=False)
        probe = BimanualKeyframe(**{side: target, other: here}, primary_arm=side, primary_probability=1.0, stamp_ns=0,
                                 frame_id="cell")
        try:
            self.solver.solve(probe, q_start)
        except KeyframeRefused:
            return False
        return True

    def _clear_of_the_other_arm(self, keyframe: BimanualKeyframe, q_start: np.ndarray,
                                notes: list[str]) -> BimanualKeyframe:
        q_goal = self.solver.solve(keyframe, q_start).target
        end = self.safety.check_configuration(q_goal)
        if end is None or end.reason is not SafetyReason.ARM_DISTANCE:
            return keyframe  # the target itself is clear (a path that is not stays the executor's to refuse)
        fractions = np.linspace(0.0, 1.0, self.limits.path_samples)
        for before, fraction in zip(fractions[:-1], fractions[1:]):  # the start is where the arms are
            refusal = self.safety.check_configuration(q_start + fraction * (q_goal - q_start),
                                                      previous=q_start + before * (q_goal - q_start))
            if refusal is None or refusal.reason is not SafetyReason.ARM_DISTANCE:
                continue
            safe = fraction - self.limits.shorten_backoff
            if safe <= 0.0:
                raise KeyframeRefused(f"{refusal.reason.value} at the start of the motion: {refusal.message}")
            q_safe = q_start + safe * (q_goal - q_start)
            notes.append(f"motion shortened to {safe:.0%} ({refusal.reason.value})")
            return self._keyframe_at(keyframe, q_safe)
        return keyframe

    def _keyframe_at(self, keyframe: BimanualKeyframe, q_cell: np.ndarray) -> BimanualKeyframe:
        """The keyframe with both tool targets at a joint configuration (grippers as asked)."""
        targets = {}
        for index, side in enumerate(ARM_SIDES):
            q_arm = q_cell[index * _JOINTS_PER_ARM:(index + 1) * _JOINTS_PER_ARM]
            position, quaternion = pose_from_transform(self.kinematics.tool_pose(side, q_arm))
            targets[side] = replace(keyframe.arm(side), position=position, quaternion_xyzw=quaternion)
        return replace(keyframe, **targets)
