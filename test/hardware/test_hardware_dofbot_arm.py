"""A DofbotArm driving the simulated bus: joint commands arrive, read-backs track them, teach mode."""

import numpy as np
import pytest

from pa_bicoop_ros.cell import load_cell
from pa_bicoop_ros.hardware import DofbotArm, JointServoMap, ServoCommandError, SimulatedServoBus
from pa_bicoop_ros.hardware.dofbot_arm import ReadCounters, read_arms_together
from pa_bicoop_ros.hardware.simulated_bus import VENDOR_HOME_DEG

# One count of the position encoding, the read-back resolution: 180/2200 deg (270/3320 for servo 5).
COUNT_RAD = np.radians(180 / 2200)


class Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


@pytest.fixture()
def rig():
    cell = load_cell()
    clock = Clock()
    bus = SimulatedServoBus(time_constant_s=0.03, clock=clock)
    return DofbotArm.from_arm_config(bus, cell.arms["left"]), bus, clock


def test_commanded_joints_are_read_back_within_a_count(rig):
    arm, bus, clock = rig
    target = np.array([0.4, -0.3, 0.8, -1.2, 2.5, 1.2])
    arm.command(target, move_time_s=0.5)
    clock.now = 0.25
    midway = arm.read_positions()
    assert np.all(np.abs(midway - target) > 0.05)  # still on its way
    clock.now = 1.0
    np.testing.assert_allclose(arm.read_positions(), target, atol=COUNT_RAD)
    # The servos really sit at the calibrated servo angles (left arm_joint2: 92 - (-17.19) deg).
    np.testing.assert_allclose(bus.angles_deg, arm.servo_map.to_servo_deg(target), atol=0.07)


def test_teach_mode_frees_the_arm_and_keeps_reading(rig):
    arm, bus, clock = rig
    arm.set_teach_mode(True)
    assert arm.teaching and not bus.torque_on.any()
    bus.move_by_hand(1, 120.0)  # a person turns the base: servo 1 at 120 deg is joint1 = +30 deg
    bus.move_by_hand(3, 60.0)  # and bends the elbow: 92 - 60 = +32 deg
    clock.now = 0.5
    q = arm.read_positions()
    assert q[0] == pytest.approx(np.radians(30.0), abs=COUNT_RAD)
    assert q[2] == pytest.approx(np.radians(32.0), abs=COUNT_RAD)
    # The gripper is still commanded while teaching.
    arm.command_joint("grip_joint", 1.0, move_time_s=0.1)
    clock.now = 1.0
    assert arm.read_positions()[5] == pytest.approx(1.0, abs=COUNT_RAD)
    arm.set_teach_mode(False)
    assert not arm.teaching and bus.torque_on.all()
    clock.now = 3.0
    # Torque back on: the arm stays where the hand left it, it does not spring back to home.
    np.testing.assert_allclose(arm.read_positions()[[0, 2]], np.radians([30.0, 32.0]), atol=COUNT_RAD)


def test_out_of_range_commands_leave_the_servos_alone(rig):
    arm, bus, clock = rig
    before = bus.angles_deg
    with pytest.raises(ServoCommandError, match=r"left arm_joint5 = 3.5 rad: servo 5 angle 288.535 deg"):
        arm.command([0, 0, 0, 0, 3.5, 0], move_time_s=0.5)
    clock.now = 1.0
    np.testing.assert_array_equal(bus.angles_deg, before)


def test_servo_map_needs_every_joint():
    calibration = dict(load_cell().arms["left"].servo_calibration)
    del calibration["grip_joint"]
    with pytest.raises(ValueError, match="left arm: no servo calibration for grip_joint"):
        JointServoMap(calibration, "left")


def test_arms_on_their_own_buses_are_asked_before_either_answers():
    cell = load_cell()
    log = []

    class LoggingBus(SimulatedServoBus):
        def __init__(self, name):
            super().__init__()
            self.name = name

        def request_count(self, servo_id):
            log.append((self.name, "request", servo_id))
            super().request_count(servo_id)

        def fetch_count(self, servo_id):
            log.append((self.name, "fetch", servo_id))
            return super().fetch_count(servo_id)

    arms = [DofbotArm.from_arm_config(LoggingBus(side), cell.arms[side]) for side in ("left", "right")]
    left, right = read_arms_together(arms, ReadCounters())
    np.testing.assert_allclose(left, arms[0].servo_map.to_joint_rad(VENDOR_HOME_DEG), atol=COUNT_RAD)
    np.testing.assert_allclose(right, arms[1].servo_map.to_joint_rad(VENDOR_HOME_DEG), atol=COUNT_RAD)
    assert log[:8] == [("left", "request", 1), ("right", "request", 1), ("left", "fetch", 1), ("right", "fetch", 1),
                       ("left", "request", 2), ("right", "request", 2), ("left", "fetch", 2), ("right", "fetch", 2)]
    assert len(log) == 24
