"""The simulated cell's two arms behind DofbotArm's interface, so the hardware driver core drives them.

`SimServos` keeps the twelve servo set points of a `CellSimulation` (cell joint order); each
`SimArm` writes its own six. A command takes effect at once: the simulated servos' own dynamics
(mjcf.ServoModel, a position actuator per joint) stand for the real servos' move time, so
`move_time_s` is accepted and not used. Teach mode has no hands to move the arm: the arm's set
points follow its measured joints (it goes limp and keeps where it is; the gripper still obeys),
and leaving teach mode it stays where it is, as DofbotArm does.
"""

from __future__ import annotations

import numpy as np

from pa_bicoop_ros.cell.config import ARM_JOINTS, ARM_SIDES, GRIPPER_INDEX
from pa_bicoop_ros.sim.simulation import CellSimulation

_JOINTS = len(ARM_JOINTS)


class SimServos:
    """The set points of both simulated arms; `arm(side)` is one arm's DofbotArm-like view."""

    def __init__(self, sim: CellSimulation) -> None:
        self.sim = sim
        self.set_points = sim.joint_positions()
        self.arms = {side: SimArm(self, side) for side in ARM_SIDES}

    def resync(self) -> None:
        """After the simulation was reset: the set points are where the joints now are."""
        self.set_points = self.sim.joint_positions()
        self.sim.command(self.set_points)

    def write(self, side: str, positions: np.ndarray) -> None:
        start = ARM_SIDES.index(side) * _JOINTS
        self.set_points[start : start + _JOINTS] = positions
        self.sim.command(self.set_points)

    def measured(self, side: str) -> np.ndarray:
        start = ARM_SIDES.index(side) * _JOINTS
        return self.sim.joint_positions()[start : start + _JOINTS]


class SimArm:
    """One simulated DoFbot with DofbotArm's interface (radians, ARM_JOINTS order)."""

    def __init__(self, servos: SimServos, side: str) -> None:
        if side not in ARM_SIDES:
            raise ValueError(f"side must be one of {ARM_SIDES}, got {side!r}")
        self.servos = servos
        self.side = side
        self.teaching = False

    @property
    def name(self) -> str:
        return self.side

    def command(self, joint_positions_rad: np.ndarray, move_time_s: float) -> None:
        """Set all six joints' targets (the simulated servos move there at their own speed)."""
        positions = np.asarray(joint_positions_rad, dtype=np.float64)
        if positions.shape != (_JOINTS,) or not np.all(np.isfinite(positions)):
            raise ValueError(
                f"{self.side} arm: a command is {_JOINTS} finite joint positions, got {joint_positions_rad!r}")
        self.servos.write(self.side, positions)

    def command_joint(self, joint: str, position_rad: float, move_time_s: float) -> None:
        """Set one joint's target (e.g. the gripper, also in teach mode), the others unchanged."""
        if joint not in ARM_JOINTS:
            raise ValueError(f"{self.side} arm: unknown joint {joint!r}; the joints are {', '.join(ARM_JOINTS)}")
        if not np.isfinite(position_rad):
            raise ValueError(f"{self.side} arm: {joint} target must be finite, got {position_rad}")
        positions = self.servos.set_points[ARM_SIDES.index(self.side) * _JOINTS :][:_JOINTS].copy()
        positions[ARM_JOINTS.index(joint)] = position_rad
        self.servos.write(self.side, positions)

    def read_positions(self) -> np.ndarray:
        measured = self.servos.measured(self.side)
        if self.teaching:
            # Limp, except the gripper: it may still be toggled in teach mode.
            limp = measured.copy()
            limp[GRIPPER_INDEX] = self.servos.set_points[ARM_SIDES.index(self.side) * _JOINTS + GRIPPER_INDEX]
            self.servos.write(self.side, limp)
        return measured

    def set_teach_mode(self, enabled: bool) -> None:
        # Either way the arm is told to stay where it is now.
        self.servos.write(self.side, self.servos.measured(self.side))
        self.teaching = enabled
