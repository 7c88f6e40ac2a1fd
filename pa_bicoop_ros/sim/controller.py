"""The keyframe controller the episode runner calls once per control step.

It is the trajectory node's core, `control.keyframe_executor.KeyframeExecutor`, with no ROS
around it: a keyframe's two tool poses through the project's closed-form IK (`KeyframeSolver`),
both arms' joint targets as ONE synchronised Ruckig trajectory with the gripper sequencing rule
(`CellTrajectoryPlanner`), every sample checked against the safety layer's geometry before
anything moves and every command through the full safety check (`SafetyLayer`). So an expert's
or a policy's keyframes move the simulated arms exactly as they would move the real ones.

What the episode runner adds is when to ask for the next keyframe: a keyframe has arrived when
the executor's trajectory is over and the measured arm joints have settled within
`SETTLE_TOLERANCE_RAD` of its final setpoint (grippers are not waited for: one closed on an
object stalls short of its setpoint), or `SETTLE_TIMEOUT_S` after the trajectory ended.
"""

from __future__ import annotations

import numpy as np

from pa_bicoop_ros.cell.config import CellConfig
from pa_bicoop_ros.control.gripper import ARM_JOINT_DOFS
from pa_bicoop_ros.control.keyframe_executor import ExecutorState, KeyframeExecutor
from pa_bicoop_ros.control.keyframe_solver import KeyframeRefused, KeyframeSolver
from pa_bicoop_ros.control.safety import SafetyLayer, SafetyVerdict
from pa_bicoop_ros.control.target_projection import TargetProjection
from pa_bicoop_ros.control.trajectory import CellTrajectoryPlanner
from pa_bicoop_ros.keyframe import BimanualKeyframe
from pa_bicoop_ros.kinematics.cell_model import CellKinematics

SETTLE_TOLERANCE_RAD = 0.01
SETTLE_TIMEOUT_S = 0.5


def arms_settled(q_measured: np.ndarray, setpoint: np.ndarray | None, seconds_since_arrival: float) -> bool:
    """The arm joints (grippers not waited for) are within SETTLE_TOLERANCE_RAD of the final
    setpoint, or SETTLE_TIMEOUT_S have passed since the trajectory ended (or there is no setpoint
    to compare with and that time has passed)."""
    if seconds_since_arrival >= SETTLE_TIMEOUT_S:
        return True
    if setpoint is None:
        return False
    error = np.abs(np.asarray(q_measured) - setpoint)[ARM_JOINT_DOFS]
    return bool(error.max() <= SETTLE_TOLERANCE_RAD)


class KeyframeController:
    """One `KeyframeExecutor` per episode, stepped by the simulation's clock."""

    def __init__(self, cell: CellConfig, kinematics: CellKinematics | None = None,
                 project_near_misses: bool = True) -> None:
        self.cell = cell
        self.kinematics = kinematics or CellKinematics(cell)
        self.project_near_misses = project_near_misses  # the executor's TargetProjection, or hard refusals
        self._solver = KeyframeSolver(cell, self.kinematics)
        self._planner = CellTrajectoryPlanner(cell)
        self.executor = self._new_executor()
        self._final_setpoint: np.ndarray | None = None
        self._arrived_at: float | None = None

    def reset(self, q_measured: np.ndarray, now: float) -> None:
        """A fresh executor and safety layer (no command history) for a new episode, at rest."""
        self.executor = self._new_executor()
        self.executor.observe_joint_state(q_measured, now)
        self._final_setpoint = None
        self._arrived_at = None

    def execute(self, keyframe: BimanualKeyframe, now: float) -> str:
        """Plan the motion to a keyframe from the present motion state; it starts at `now`.
        Returns what the executor projected to make it executable ("projected: ...", or "")."""
        status = self.executor.on_keyframe(keyframe, now)
        if status.state is not ExecutorState.MOVING:
            self._final_setpoint = None  # the arms hold where they are: ready for the next keyframe
            refused = status.state is ExecutorState.REFUSED
            reason = status.reason if refused else f"{status.state.value}: {status.reason}"
            raise KeyframeRefused(reason)
        trajectory = self.executor.trajectory
        self._final_setpoint = trajectory.state_at(trajectory.duration).position
        self._arrived_at = None
        return status.reason

    def step(self, now: float, q_measured: np.ndarray) -> SafetyVerdict:
        """This control step's verdict; its `target` (if any) is what the servos get."""
        self.executor.observe_joint_state(q_measured, now)
        output = self.executor.step(now)
        if output.status.state in (ExecutorState.ARRIVED, ExecutorState.ABORTED) and self._arrived_at is None:
            self._arrived_at = now
        elif output.status.state is ExecutorState.REFUSED:
            self._final_setpoint = None  # refused mid-motion: held, ready for the next keyframe
        return output.verdict

    def arrived(self, now: float, q_measured: np.ndarray) -> bool:
        """The current keyframe's motion is over and the arms have settled (see the module docstring)."""
        if self._final_setpoint is None:
            return True
        if self._arrived_at is None:
            return False
        return arms_settled(q_measured, self._final_setpoint, now - self._arrived_at)

    def _new_executor(self) -> KeyframeExecutor:
        safety = SafetyLayer(self.cell, self.kinematics)
        projection = TargetProjection(self._solver, self.kinematics, safety) if self.project_near_misses else None
        return KeyframeExecutor(self._solver, self._planner, safety, projection=projection)
