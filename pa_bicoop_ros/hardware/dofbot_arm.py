"""One DoFbot arm on one servo bus: joint commands in, joint positions out, torque and teach mode.

Joint positions are radians in ARM_JOINTS order. A command is validated and fully encoded before
the first byte goes out, so a bad value never leaves the arm half-commanded. Joint limits and
motion limits are not checked here: every command is meant to have passed the safety layer
(control/safety.py); this layer refuses only what no servo can do.

Reads: a read that fails (no answer, an empty or impossible count, a bus error) is retried once at
once, as the vendor library does; `ReadCounters` counts the retries and the reads that failed
twice (those raise). Arms on their own buses are read together (`read_arms_together`): each
servo's request goes out on every bus before any answer is fetched, so the boards' settle times
(docs/dofbot-protocol.md, "Timing") overlap instead of adding up.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike

from pa_bicoop_ros.cell.config import ArmConfig
from pa_bicoop_ros.hardware import dofbot_protocol as protocol
from pa_bicoop_ros.hardware.joint_servo_map import JointServoMap
from pa_bicoop_ros.hardware.servo_bus import ServoBus, ServoBusError, read_count

# When teach mode ends, the arm is told to stay where the hand left it over this move time.
TEACH_HOLD_MOVE_TIME_S = 0.2


@dataclass
class ReadCounters:
    """Servo reads that failed once and were retried, and those that failed on the retry too."""

    retried: int = 0
    failed: int = 0


class DofbotArm:
    """`command` / `command_joint` move the arm, `read_positions` reads it back, teach mode frees it."""

    def __init__(self, bus: ServoBus, servo_map: JointServoMap) -> None:
        self.bus = bus
        self.servo_map = servo_map
        self.teaching = False

    @classmethod
    def from_arm_config(cls, bus: ServoBus, arm: ArmConfig) -> "DofbotArm":
        return cls(bus, JointServoMap.from_arm(arm))

    @property
    def name(self) -> str:
        return self.servo_map.arm_name

    def command(self, joint_positions_rad: ArrayLike, move_time_s: float) -> None:
        """Move all six joints to `joint_positions_rad`, arriving after `move_time_s`."""
        self._write_all(self.servo_map.to_servo_deg(joint_positions_rad), move_time_s)

    def command_joint(self, joint: str, position_rad: float, move_time_s: float) -> None:
        """Move one joint (e.g. the gripper, also in teach mode) and leave the others as they are."""
        servo_deg = self.servo_map.joint_to_servo_deg(joint, position_rad)
        time_ms = protocol.move_time_ms(move_time_s)
        write = protocol.write_servo(protocol.SERVO_IDS[joint], servo_deg, time_ms, f"{self.name} {joint}")
        self.bus.write(write)

    def read_positions(self, counters: ReadCounters | None = None) -> np.ndarray:
        """The six joint positions (radians) read back from the servos, one bus read each."""
        return self.servo_map.to_joint_rad(_read_servo_deg([self.bus], counters or ReadCounters())[0])

    def set_torque(self, on: bool) -> None:
        self.bus.write(protocol.set_torque(on))

    def set_teach_mode(self, enabled: bool) -> None:
        """Teach mode: torque off so a person can move the arm, positions still read back.

        Leaving it, the arm is first told to stay where it is (so it does not spring back to its
        last target) and torque then comes back on.
        """
        if enabled:
            self.set_torque(False)
        else:
            # A read-back may lie up to the read tolerance past a range end: hold at the end then.
            here = _read_servo_deg([self.bus], ReadCounters())[0]
            ranges = np.array([protocol.servo_range_deg(servo_id) for servo_id in protocol.JOINT_OF_SERVO])
            self._write_all(np.clip(here, ranges[:, 0], ranges[:, 1]), TEACH_HOLD_MOVE_TIME_S)
            self.set_torque(True)
        self.teaching = enabled

    def _write_all(self, servo_deg: np.ndarray, move_time_s: float) -> None:
        self.bus.write(protocol.write_all(servo_deg.tolist(), protocol.move_time_ms(move_time_s), f"{self.name} arm"))


def read_arms_together(arms: Sequence[DofbotArm], counters: ReadCounters) -> list[np.ndarray]:
    """The joint positions of arms on their own buses, read with their settle times overlapped."""
    angles = _read_servo_deg([arm.bus for arm in arms], counters)
    return [arm.servo_map.to_joint_rad(servo_deg) for arm, servo_deg in zip(arms, angles)]


def _read_servo_deg(buses: Sequence[ServoBus], counters: ReadCounters) -> np.ndarray:
    """(buses, 6) servo angles: servo by servo, requested on every bus, then fetched from every bus."""
    angles = np.empty((len(buses), len(protocol.JOINT_OF_SERVO)))
    for column, servo in enumerate(protocol.JOINT_OF_SERVO):
        failed = []
        for index, bus in enumerate(buses):
            try:
                bus.request_count(servo)
            except ServoBusError:
                failed.append(index)
        for index, bus in enumerate(buses):
            if index in failed:
                continue
            try:
                angles[index, column] = protocol.count_to_angle(servo, bus.fetch_count(servo))
            except ServoBusError:
                failed.append(index)
        for index in failed:
            try:
                angles[index, column] = protocol.count_to_angle(servo, read_count(buses[index], servo))
            except ServoBusError:
                counters.failed += 1
                raise
            counters.retried += 1
    return angles
