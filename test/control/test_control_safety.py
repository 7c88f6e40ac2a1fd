"""The safety layer: every rule refuses (or clamps, or holds) with the right reason and values."""

import re

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pa_bicoop_ros.configuration import ConfigError
from pa_bicoop_ros.control.safety import (
    JointCommand,
    SafetyLayer,
    SafetyParameters,
    SafetyReason,
    VerdictKind,
    arm_capsules,
    segment_distances,
)
from pa_bicoop_ros.control.trajectory import CellTrajectoryPlanner, MotionState

DT = 0.02  # the control period the safety layers are built with here
HALF_PI = 1.5707  # the cell's upper limit of arm joints 1-4


@pytest.fixture()
def layer(cell, kinematics):
    return SafetyLayer(cell, kinematics)


@pytest.fixture()
def new_layer(cell, kinematics):
    """A factory: after a refusal a layer holds, so each unrelated configuration gets its own."""
    return lambda: SafetyLayer(cell, kinematics)


def both(left, right=None):
    """A cell vector from two per-arm 6-vectors (right defaults to home)."""
    return np.concatenate([np.asarray(left, float), np.zeros(6) if right is None else np.asarray(right, float)])


def at(layer, q, now=0.0):
    """Measure the arms at q, then check a command to exactly q."""
    layer.observe_joint_state(q, now)
    return layer.check(JointCommand(q, now), now)


def test_a_command_where_the_arms_are_is_accepted(layer):
    q = both([0.1, 0.2, 0.3, 0.0, 0.5, 0.4])
    verdict = at(layer, q)
    assert verdict.kind is VerdictKind.ACCEPTED and verdict.accepted
    assert verdict.reason is None and verdict.clamped == ()
    np.testing.assert_array_equal(verdict.target, q)


def test_non_finite_values_are_refused(layer):
    layer.observe_joint_state(np.zeros(12), 0.0)
    q = np.zeros(12)
    q[2] = np.nan
    verdict = layer.check(JointCommand(q, 0.0), 0.0)
    assert verdict.kind is VerdictKind.REFUSED and verdict.reason is SafetyReason.NON_FINITE
    assert "left_arm_joint3 position is nan" in verdict.message
    np.testing.assert_array_equal(verdict.target, np.zeros(12))  # hold where the arms are
    velocities = np.zeros(12)
    velocities[7] = np.inf
    verdict = layer.check(JointCommand(np.zeros(12), 0.0, velocities), 0.0)
    assert verdict.reason is SafetyReason.NON_FINITE and "right_arm_joint2 velocity is inf" in verdict.message


def test_malformed_commands_are_refused(layer):
    layer.observe_joint_state(np.zeros(12), 0.0)
    assert layer.check(JointCommand(np.zeros(6), 0.0), 0.0).reason is SafetyReason.MALFORMED
    assert layer.check(JointCommand(np.zeros(12), 0.0, np.zeros(3)), 0.0).reason is SafetyReason.MALFORMED


def test_joint_limits_clamp_within_the_tolerance_and_refuse_beyond(layer, cell):
    upper = cell.joint_limits[0].upper
    layer.observe_joint_state(both([upper, 0, 0, 0, 0, 0]), 0.0)
    verdict = layer.check(JointCommand(both([upper + 0.01, 0, 0, 0, 0, 0]), 0.0), 0.0)
    assert verdict.accepted and verdict.clamped == ("left_arm_joint1",)
    assert verdict.target[0] == upper and "clamped into the joint limits: left_arm_joint1" in verdict.message
    verdict = layer.check(JointCommand(both([1.60, 0, 0, 0, 0, 0]), 0.02), 0.02)
    assert verdict.kind is VerdictKind.REFUSED and verdict.reason is SafetyReason.JOINT_LIMIT
    assert "left_arm_joint1 = 1.6000 rad is beyond its upper limit 1.5707 rad by 0.0293 rad" in verdict.message
    lower_gripper = both([0] * 6, [0, 0, 0, 0, 0, -0.05])
    verdict = layer.check(JointCommand(lower_gripper, 0.04), 0.04)
    assert verdict.reason is SafetyReason.JOINT_LIMIT
    assert "right_grip_joint = -0.0500 rad is beyond its lower limit 0.0000" in verdict.message


def test_step_and_velocity_limits(layer):
    layer.observe_joint_state(np.zeros(12), 0.0)
    verdict = layer.check(JointCommand(both([0] * 6, [0, 0.06, 0, 0, 0, 0]), 0.0), 0.0)
    assert verdict.reason is SafetyReason.STEP_LIMIT
    assert "right_arm_joint2 would step in one cycle by +0.0600 rad (limit 0.0500 rad)" in verdict.message
    # 0.03 rad in one 20 ms cycle is 1.5 rad/s: within the step limit, over 1 rad/s + 10 %.
    verdict = layer.check(JointCommand(both([0, 0, 0.03, 0, 0, 0]), 0.0), 0.0)
    assert verdict.reason is SafetyReason.VELOCITY_LIMIT
    assert "left_arm_joint3 would move at +1.5000 rad/s (limit 1.1000 rad/s)" in verdict.message
    velocities = np.zeros(12)
    velocities[11] = -2.5  # the gripper's limit is 2 rad/s
    verdict = layer.check(JointCommand(np.zeros(12), 0.0, velocities), 0.0)
    assert verdict.reason is SafetyReason.VELOCITY_LIMIT
    assert "right_grip_joint is commanded at -2.5000 rad/s" in verdict.message
    # From rest a first command may only begin a jerk-limited motion: 5e-5 rad is 1 rad/s^3 of jerk.
    assert layer.check(JointCommand(both([0, 0, 5e-5, 0, 0, 0]), 0.0), 0.0).accepted


def cruise(layer, planner, cell):
    """Stream a planned motion of left_arm_joint1 (home to 1.4 rad) one command a period, as
    trajectory_node does, until it cruises at its 1 rad/s; the trajectory and the time reached."""
    start = np.zeros(12)
    target = start.copy()
    target[0] = 1.4
    trajectory = planner.plan(MotionState.at_rest(start), target)
    t = 0.0
    while t < 0.8:
        q = trajectory.state_at(t).position
        layer.observe_joint_state(q, t)
        assert layer.check(JointCommand(q, t), t).accepted
        t = round(t + DT, 9)
    return trajectory, round(t - DT, 9)


@pytest.mark.parametrize("late_s", [0.02, 0.06, 0.1, 0.18, 0.2])
def test_a_late_command_is_a_longer_interval_up_to_the_command_gap(layer, cell, late_s):
    """A trajectory sampled on a late cycle has moved on: up to the gap G (command_timeout_s) that
    is the same motion, its step judged over the real interval; nothing is refused."""
    planner = CellTrajectoryPlanner(cell)
    trajectory, t = cruise(layer, planner, cell)
    for now in (t + late_s, t + late_s + DT):
        q = trajectory.state_at(now).position
        layer.observe_joint_state(q, now)
        verdict = layer.check(JointCommand(q, now), now)
        assert verdict.accepted, verdict.message


def test_real_discontinuities_are_refused_whatever_the_interval(layer, cell):
    planner = CellTrajectoryPlanner(cell)
    trajectory, t = cruise(layer, planner, cell)
    last = trajectory.state_at(t).position

    def judged(positions, now):
        layer.observe_joint_state(last, now)
        return layer.check(JointCommand(positions, now), now)

    jump = last.copy()
    jump[3] += 0.3  # 0.3 rad within 20 ms
    assert judged(jump, t + DT).reason is SafetyReason.STEP_LIMIT
    fast = last.copy()
    fast[0] += 1.3 * 0.06  # after a 60 ms late cycle, 1.3 rad/s against 1 rad/s + 10 %
    verdict = judged(fast, t + 0.06)
    assert verdict.reason is SafetyReason.VELOCITY_LIMIT and "left_arm_joint1 would move at +1.3000" in verdict.message
    # After a gap longer than G the next command is judged as a motion from rest: resuming at speed
    # where the plan's clock has got to is a jump, and so is resuming at speed from the last command.
    gap = cell.safety.command_timeout_s + 0.05
    assert judged(trajectory.state_at(t + gap).position, t + gap).reason is SafetyReason.STEP_LIMIT
    at_speed = last.copy()
    at_speed[0] += 1.0 * DT
    assert judged(at_speed, t + gap).reason is SafetyReason.ACCELERATION_LIMIT
    # The same motion planned again from rest at the last command passes.
    again = planner.plan(MotionState.at_rest(last), trajectory.state_at(trajectory.duration).position)
    for k in range(10):
        now = t + gap + k * DT
        verdict = judged(again.state_at(k * DT).position, now)
        assert verdict.accepted, verdict.message


def stream(layer, positions, start=0.0):
    """Feed commands one per cycle (the arms measured at each one); the verdicts."""
    verdicts = []
    for k, q in enumerate(positions):
        now = start + k * DT
        layer.observe_joint_state(q, now)
        verdicts.append(layer.check(JointCommand(q, now), now))
    return verdicts


def test_acceleration_limit(layer):
    # At rest for three cycles, then 0.5 rad/s at once: 25 rad/s^2 against 2 (+10 %).
    steps = [0.0, 0.0, 0.0, 0.01]
    verdicts = stream(layer, [both([0, 0, 0, s, 0, 0]) for s in steps])
    assert [v.kind for v in verdicts[:3]] == [VerdictKind.ACCEPTED] * 3
    assert verdicts[3].reason is SafetyReason.ACCELERATION_LIMIT
    assert "left_arm_joint4 would accelerate at +25.0000 rad/s^2 (limit 2.2000 rad/s^2)" in verdicts[3].message


def test_jerk_limit(layer):
    # At rest for three cycles, then 2 rad/s^2 at once: within the acceleration limit, 100 rad/s^3 of jerk.
    positions = [np.zeros(12)] * 3 + [both([0] * 6, [0, 0, 0, 0, 2.0 * DT * DT, 0])]
    verdicts = stream(layer, positions)
    assert all(v.accepted for v in verdicts[:3])
    assert verdicts[3].reason is SafetyReason.JERK_LIMIT
    assert "right_arm_joint5 would jerk at +100.0000 rad/s^3 (limit 11.0000 rad/s^3)" in verdicts[3].message


def test_a_trajectory_planned_within_the_cell_limits_passes_every_sample(cell, layer):
    start = both([0.0, 0.2, 0.3, 0.2, 0.0, 0.2], [0.1, 0.1, 0.4, 0.1, 0.3, 0.0])
    target = both([0.6, 0.5, 0.2, 0.5, 1.0, 0.2], [-0.5, 0.3, 0.5, 0.3, -0.3, 0.0])
    samples = CellTrajectoryPlanner(cell).plan(MotionState.at_rest(start), target).sample(DT)
    verdicts = stream(layer, [samples.positions[0]] + list(samples.positions))
    refused = [v.message for v in verdicts if not v.accepted]
    assert refused == []
    assert len(verdicts) > 20  # a real motion, not a single step


# Both arms turned towards each other with the shoulders tipped 35 degrees: the tools meet mid-cell.
ARMS_TOUCHING = both([-HALF_PI, 0.61, 0, 0, 0, 0], [HALF_PI, 0.61, 0, 0, 0, 0])
ARMS_APART = both([-HALF_PI, 0.35, 0, 0, 0, 0], [HALF_PI, 0.35, 0, 0, 0, 0])


# The same with the shoulders tipped 0.42 rad: the grippers 1.9 cm apart, under the 2 cm minimum.
def arms_tipped(shoulder):
    return both([-HALF_PI, shoulder, 0, 0, 0, 0], [HALF_PI, shoulder, 0, 0, 0, 0])


ARMS_CLOSE = arms_tipped(0.42)


def planned(cell, start, target):
    """The commands of a planned motion from rest at `start`, one per control period."""
    return list(CellTrajectoryPlanner(cell).plan(MotionState.at_rest(start), target).sample(DT).positions)


def test_a_motion_that_brings_the_arms_closer_than_the_minimum_is_refused_there(new_layer, cell):
    verdicts = stream(new_layer(), planned(cell, ARMS_APART, ARMS_CLOSE))
    refused = next(v for v in verdicts if not v.accepted)
    assert refused.reason is SafetyReason.ARM_DISTANCE
    # Refused at the first sample under the minimum, the one before still above it.
    expected = r"left_gripper and right_gripper are 0\.019\d m apart \(minimum 0\.02 m, closer than the 0\.020\d m"
    assert re.search(expected, refused.message), refused.message


def test_arms_closer_than_the_minimum_may_move_apart_but_not_closer(new_layer, cell):
    # Tracking can leave the arms under the minimum; moving them apart is the way out, so it passes.
    verdicts = stream(new_layer(), planned(cell, ARMS_CLOSE, ARMS_APART))
    assert [v.message for v in verdicts if not v.accepted] == []
    layer = new_layer()
    verdicts = stream(layer, planned(cell, ARMS_CLOSE, arms_tipped(0.43)))
    assert verdicts[0].accepted  # holding where they are brings them no closer
    refused = next(v for v in verdicts if not v.accepted)
    assert refused.reason is SafetyReason.ARM_DISTANCE and "closer than the 0.0191 m before" in refused.message
    # The same for a planned motion checked at once, and for one configuration after another.
    assert layer.check_configurations(np.stack([arms_tipped(q) for q in (0.42, 0.415, 0.41, 0.40)])) is None
    index, refusal = layer.check_configurations(np.stack([arms_tipped(q) for q in (0.42, 0.415, 0.42, 0.43)]))
    assert index == 2 and refusal.reason is SafetyReason.ARM_DISTANCE
    assert layer.check_configuration(ARMS_CLOSE).reason is SafetyReason.ARM_DISTANCE  # alone, it breaks the rule
    assert layer.check_configuration(ARMS_CLOSE, previous=arms_tipped(0.425)) is None


def test_check_configuration_applies_the_stateless_rules_only(layer, cell):
    assert layer.check_configuration(ARMS_APART) is None
    refusal = layer.check_configuration(ARMS_TOUCHING)
    assert refusal.reason is SafetyReason.ARM_DISTANCE and "left_gripper and right_gripper are -0.0" in refusal.message
    assert "they overlap" in refusal.message
    assert layer.check_configuration(both([0, 2.0, 0, 0, 0, 0])).reason is SafetyReason.JOINT_LIMIT
    assert layer.check_configuration(both([np.nan, 0, 0, 0, 0, 0])).reason is SafetyReason.NON_FINITE
    assert layer.check_configuration(np.zeros(11)).reason is SafetyReason.MALFORMED
    # Within the tolerance past a limit is fine (a command there is clamped), and no step rule applies.
    assert layer.check_configuration(both([cell.joint_limits[0].upper + 0.01, 0.5, 0, 0, 0, 0])) is None
    # Nothing was latched: a command where the arms are is still accepted.
    assert at(layer, np.zeros(12)).accepted


def test_minimum_arm_distance_is_a_parameter(cell, kinematics):
    layer = SafetyLayer(cell, kinematics, SafetyParameters.from_cell(cell, min_arm_distance_m=0.3))
    verdict = next(v for v in stream(layer, planned(cell, np.zeros(12), ARMS_APART)) if not v.accepted)
    assert verdict.reason is SafetyReason.ARM_DISTANCE and "(minimum 0.3 m, closer than" in verdict.message


def test_a_tool_outside_the_workspace_is_refused(layer):
    # The left arm turned outwards (+y) and reaching out: its tool passes y = 0.36.
    verdict = at(layer, both([HALF_PI, 1.2, 0, 0, 0, 0]))
    assert verdict.reason is SafetyReason.WORKSPACE
    assert verdict.message.startswith("left tool at [") and "is outside the workspace" in verdict.message


def test_tools_and_links_stay_above_the_table(new_layer):
    # Shoulder forward, elbow down and further: the right tool would go through the table.
    verdict = at(new_layer(), both([0] * 6, [0, HALF_PI, 1.5, 0, 0, 0]))
    assert verdict.reason is SafetyReason.TABLE and verdict.message.startswith("right tool at z = -0.1")
    # Wrist pitched back to horizontal just above the table, rolled so the wrist housing points down:
    # the tool is 2 cm up, the housing is in the table.
    verdict = at(new_layer(), both([0, HALF_PI, HALF_PI, -1.5358, HALF_PI, 0]))
    assert verdict.reason is SafetyReason.TABLE and verdict.message.startswith("left_link5 reaches z = -0.0")
    assert at(new_layer(), both([0, HALF_PI, HALF_PI, -1.5358, 0, 0])).accepted


def test_watchdog_holds_without_joint_states(layer):
    verdict = layer.check(JointCommand(np.zeros(12), 0.0), 0.0)
    assert verdict.kind is VerdictKind.HOLD and verdict.reason is SafetyReason.NO_JOINT_STATE
    assert verdict.target is None and "send nothing" in verdict.message
    q = both([0.2, 0, 0, 0, 0, 0])
    assert at(layer, q, now=1.0).accepted
    verdict = layer.check(JointCommand(q, 1.3), 1.3)  # the command is fresh, the joint state 0.3 s old
    assert verdict.kind is VerdictKind.HOLD and verdict.reason is SafetyReason.STALE_JOINT_STATE
    assert "0.300 s old (timeout 0.25 s)" in verdict.message
    np.testing.assert_array_equal(verdict.target, q)
    # A non-finite joint state does not refresh the watchdog.
    assert not layer.observe_joint_state(np.full(12, np.nan), 1.3)
    assert layer.check(JointCommand(q, 1.3), 1.3).reason is SafetyReason.STALE_JOINT_STATE


def test_watchdog_holds_without_fresh_commands(layer):
    q = both([0.2, 0, 0, 0, 0, 0])
    layer.observe_joint_state(q, 0.0)
    verdict = layer.check(None, 0.0)
    assert verdict.kind is VerdictKind.HOLD and verdict.reason is SafetyReason.NO_FRESH_COMMAND
    np.testing.assert_array_equal(verdict.target, q)
    layer.observe_joint_state(q, 0.25)
    verdict = layer.check(JointCommand(q, 0.0), 0.25)  # the newest command is 0.25 s old
    assert verdict.reason is SafetyReason.NO_FRESH_COMMAND and "0.250 s old (timeout 0.2 s)" in verdict.message
    # A driver judges freshness by when it took the command from its queue, not by its stamp.
    assert layer.check(JointCommand(q, 0.0, received_s=0.24), 0.25).accepted
    # A hold keeps the last accepted command as its target (a lagging servo is not pulled back).
    lagging = both([0.18, 0, 0, 0, 0, 0])
    layer.observe_joint_state(lagging, 0.3)
    verdict = layer.check(None, 0.3)
    assert verdict.kind is VerdictKind.HOLD and "holding at the last accepted command" in verdict.message
    np.testing.assert_array_equal(verdict.target, q)


def test_the_hold_target_is_latched_and_motion_resumes_only_from_it(layer):
    q = both([0.2, 0, 0, 0, 0, 0])
    layer.observe_joint_state(q, 0.0)
    assert layer.check(None, 0.0).kind is VerdictKind.HOLD
    drifted = both([0.23, 0, 0, 0, 0, 0])
    layer.observe_joint_state(drifted, 0.02)  # the arm sags while holding: the hold target stays put
    np.testing.assert_array_equal(layer.check(None, 0.02).target, q)
    # Resuming, from rest: a command a big step from both the hold target and where the arm is is
    # refused; one that stays where the arm is (a stop is never unsafe) is accepted.
    assert layer.check(JointCommand(both([0.3, 0, 0, 0, 0, 0]), 0.04), 0.04).reason is SafetyReason.STEP_LIMIT
    assert layer.check(JointCommand(drifted, 0.04), 0.04).accepted


def test_a_motion_from_rest_a_servo_count_from_the_measured_position_is_no_jerk(layer, cell):
    """A motion planned from one joint-state reading starts a count or so from the next one (servo
    noise, quantisation, an arm still settling): from a measurement the step and its speed over one
    period are judged, not acceleration and jerk (a 0.1 mrad offset read as 12.5 rad/s^3 and
    refused the stack's own restart). The motion then goes on judged from rest at its first command."""
    planner = CellTrajectoryPlanner(cell)
    reading = both([0.2, 0.3, 0.3, 0.3, 0, 0.1], [-0.2, 0.3, 0.3, 0.3, 0, 0.1])
    count = np.radians(0.1)  # about one count of a bus servo
    for run, offset in enumerate((1e-4, count, 3 * count)):
        layer.forget_commands()
        layer.observe_joint_state(reading, 10.0 * run)
        start = reading.copy()
        start[6] += offset
        plan = planner.plan(MotionState.at_rest(start), start + both([0.3, -0.2, 0, 0, 0, 0]))
        for k in range(int(plan.duration / DT) + 1):
            now = 10.0 * run + k * DT
            command = plan.state_at(k * DT).position
            verdict = layer.check(JointCommand(command, now), now)
            assert verdict.accepted, (offset, k, verdict.message)
            layer.observe_joint_state(command, now)
    # Faster than the velocity limit over one period, or beyond the step limit: still refused.
    for offset, reason in ((0.03, SafetyReason.VELOCITY_LIMIT), (0.08, SafetyReason.STEP_LIMIT)):
        layer.forget_commands()
        layer.observe_joint_state(reading, 50.0)
        jumped = reading.copy()
        jumped[6] += offset
        assert layer.check(JointCommand(jumped, 50.0), 50.0).reason is reason


def test_hold_target_is_clamped_into_the_limits(layer, cell):
    measured = both([cell.joint_limits[0].upper + 0.01, 0, 0, 0, 0, 0])
    layer.observe_joint_state(measured, 0.0)
    assert layer.check(None, 0.0).target[0] == cell.joint_limits[0].upper


def test_estop_stops_both_arms_in_the_next_verdict_until_released(layer):
    start = both([0.1, 0.1, 0, 0, 0, 0], [-0.1, 0.1, 0, 0, 0, 0])
    verdicts = stream(layer, [start, start])
    assert all(v.accepted for v in verdicts)
    layer.observe_joint_state(start + 0.01, 0.04)
    layer.engage_estop("e-stop topic")
    assert layer.estopped
    for k in range(3):  # a perfectly good command, every cycle: stopped
        now = 0.04 + k * DT
        verdict = layer.check(JointCommand(start + 0.02, now), now)
        assert verdict.kind is VerdictKind.STOPPED and verdict.reason is SafetyReason.ESTOP
        assert "e-stop topic: both arms stopped until released" in verdict.message
        np.testing.assert_array_equal(verdict.target, start + 0.01)  # all twelve joints hold
    layer.release_estop()
    assert not layer.estopped
    # The next motion starts from rest where the arms are: 0.03 rad from there in one period is
    # 1.5 rad/s, beyond the limit of 1 rad/s + 10 %.
    assert layer.check(JointCommand(start + 0.04, 0.1), 0.1).reason is SafetyReason.VELOCITY_LIMIT
    assert layer.check(JointCommand(start + 0.01, 0.12), 0.12).accepted


def test_every_refusal_and_hold_carries_a_reason(layer):
    verdicts = [layer.check(None, 0.0)]
    layer.observe_joint_state(np.zeros(12), 0.0)
    verdicts += [layer.check(JointCommand(np.full(12, 5.0), 0.0), 0.0), layer.check(None, 0.0)]
    assert all(v.reason is not None and v.message for v in verdicts)


@pytest.mark.parametrize(
    "parameters, message",
    [
        (dict(control_period_s=0.0), "control_period_s: must be positive"),
        (dict(min_arm_distance_m=-0.01), "min_arm_distance_m: must be >= 0"),
        (dict(command_timeout_s=float("nan")), "command_timeout_s: expected a finite number"),
        (dict(max_step_rad=(0.1,) * 5), "max_step_rad: expected a list of 6 numbers"),
        (dict(max_step_rad=(0.1,) * 5 + (-0.1,)), r"max_step_rad\.5: must be positive"),
        (dict(gripper_radius="0.02"), "unknown key"),
    ],
)
def test_bad_parameters_are_refused(cell, parameters, message):
    with pytest.raises(ConfigError, match=message) as caught:
        SafetyParameters.from_cell(cell, **parameters)
    assert str(cell.source) in str(caught.value)


def test_capsules_come_from_the_urdf_collision_cylinders(kinematics):
    capsules = {c.name: c for c in arm_capsules(kinematics, "right", 0.025)}
    link2 = capsules["right_link2"]  # cylinder r 0.02, length 0.0829 centred at z 0.0414
    assert link2.radius == 0.02
    np.testing.assert_allclose([link2.start, link2.end], [[0, 0, -0.00005], [0, 0, 0.08285]], atol=1e-12)
    gripper = capsules["right_gripper"]
    np.testing.assert_allclose(gripper.end, [0, 0, 0.0681], atol=1e-12)
    assert not capsules["right_base_link"].above_table and capsules["right_link3"].above_table


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-1.5, 1.5), min_size=5, max_size=5))
def test_the_wrist_box_lies_inside_its_capsule(kinematics, cell, q):
    # The URDF's link5 box (0.03 x 0.05 x 0.03 at z 0.015): all eight corners inside the capsule.
    layer = SafetyLayer(cell, kinematics)
    placed = layer.capsules.place(both(q + [0.0]))
    index = layer.capsules.names.index("left_link5")
    start, end = placed.ends[index]
    data = kinematics.model.createData()
    pin.forwardKinematics(kinematics.model, data, kinematics.configuration(np.array(q + [0.0]), np.zeros(6)))
    frame = pin.updateFramePlacement(kinematics.model, data, kinematics.model.getFrameId("left_link5"))
    signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
    corners = signs * [0.015, 0.025, 0.015] + [0, 0, 0.015]
    corners_cell = corners @ frame.rotation.T + frame.translation
    distances = segment_distances(corners_cell, corners_cell, start[None], end[None])
    assert np.all(distances <= layer.capsules.radii[index] + 1e-12)


def brute_force_distance(p0, p1, q0, q1, n=201):
    s = np.linspace(0, 1, n)
    a = p0 + np.outer(s, p1 - p0)
    b = q0 + np.outer(s, q1 - q0)
    return np.min(np.linalg.norm(a[:, None] - b[None], axis=-1))


def test_segment_distances_known_cases():
    o = np.zeros(3)
    x = np.array([1.0, 0, 0])
    # Crossing at right angles 0.5 apart in z; parallel overlapping 0.3 apart; collinear with a gap; point.
    assert segment_distances(o, x, np.array([0.5, -1, 0.5]), np.array([0.5, 1, 0.5])) == pytest.approx(0.5)
    assert segment_distances(o, x, np.array([0.5, 0.3, 0]), np.array([2, 0.3, 0])) == pytest.approx(0.3)
    assert segment_distances(o, x, np.array([1.5, 0, 0]), np.array([3, 0, 0])) == pytest.approx(0.5)
    assert segment_distances(o, x, np.array([0.5, 2, 0]), np.array([0.5, 2, 0])) == pytest.approx(2.0)
    assert segment_distances(o, o, x, x) == pytest.approx(1.0)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=12, max_size=12))
def test_segment_distances_match_brute_force(values):
    p0, p1, q0, q1 = np.array(values).reshape(4, 3)
    exact = float(segment_distances(p0, p1, q0, q1))
    sampled = brute_force_distance(p0, p1, q0, q1)
    # The sampled minimum is an upper bound, at most half a sample spacing along each segment above.
    spacing = (np.linalg.norm(p1 - p0) + np.linalg.norm(q1 - q0)) / 200
    assert exact <= sampled + 1e-9  # nanometres of rounding on degenerate (zero-length) segments
    assert sampled - exact <= spacing / 2 + 1e-12


def test_batched_placement_equals_pinocchio_forward_kinematics(layer, kinematics, cell):
    """CellCapsules.place_all (vectorised over configurations) against Pinocchio, one at a time."""
    rng = np.random.default_rng(3)
    q = rng.uniform(np.tile(cell.lower_limits, 2), np.tile(cell.upper_limits, 2), size=(20, 12))
    capsules = layer.capsules
    placed = capsules.place_all(q)
    data = kinematics.model.createData()
    for k, q_cell in enumerate(q):
        pin.forwardKinematics(kinematics.model, data, kinematics.configuration(q_cell[:6], q_cell[6:]))
        for n, capsule in enumerate(capsules.capsules):
            frame = data.oMi[capsule.joint_id]
            ends = np.array([capsule.start, capsule.end]) @ frame.rotation.T + frame.translation
            np.testing.assert_allclose(placed.ends[k, n], ends, atol=1e-12)
        for s, side in enumerate(("left", "right")):
            tool = pin.updateFramePlacement(kinematics.model, data, kinematics.tool_frame_ids[side]).translation
            np.testing.assert_allclose(placed.tools[k, s], tool, atol=1e-12)


def test_checking_all_samples_at_once_finds_the_first_unsafe_one(layer, cell):
    planner = CellTrajectoryPlanner(cell)
    rng = np.random.default_rng(5)
    unsafe = 0
    for _ in range(6):
        left = rng.uniform(cell.lower_limits, cell.upper_limits)
        target = np.concatenate([left, left * np.array([-1, 1, 1, 1, 1, 1])])
        samples = planner.plan(MotionState.at_rest(np.zeros(12)), target).sample(DT).positions
        one_by_one = [layer.check_configuration(q) for q in samples]
        first = next((i for i, refusal in enumerate(one_by_one) if refusal is not None), None)
        found = layer.check_configurations(samples)
        assert (found is None) == (first is None)
        if first is not None:
            assert found[0] == first and found[1] == one_by_one[first]
            unsafe += 1
    assert 0 < unsafe < 6  # both outcomes compared, not only one
