"""The trajectory node's core: keyframes become safe synchronised motion, or are refused whole."""

import numpy as np
import pytest

from pa_bicoop_ros.control.keyframe_executor import ExecutionTolerances, ExecutorState, KeyframeExecutor
from pa_bicoop_ros.control.keyframe_solver import GripperPositions, KeyframeRefused, KeyframeSolver
from pa_bicoop_ros.control.safety import SafetyLayer, VerdictKind
from pa_bicoop_ros.control.trajectory import CellTrajectoryPlanner
from pa_bicoop_ros.geometry.se3 import pose_from_transform
from pa_bicoop_ros.keyframe import ArmTarget, BimanualKeyframe

PERIOD = 0.02


@pytest.fixture
def executor(cell, kinematics):
    return KeyframeExecutor(KeyframeSolver(cell, kinematics), CellTrajectoryPlanner(cell),
                            SafetyLayer(cell, kinematics))


def target_from_joints(kinematics, side_q, gripper_closed=False):
    """An ArmTarget that FK of a known configuration reaches: solvable by construction."""
    poses = kinematics.tool_poses(side_q["left"], side_q["right"])
    targets = {}
    for side, pose in poses.items():
        position, quaternion = pose_from_transform(pose)
        targets[side] = ArmTarget(position, quaternion, gripper_closed, False)
    return targets


def keyframe(targets, stamp=1):
    return BimanualKeyframe(targets["left"], targets["right"], "left", 0.9, stamp, "cell")


def run(executor, home, start_s, end_s):
    """Step the executor at the control period, the measured state following the commands exactly."""
    outputs = []
    t = start_s
    while t < end_s:
        output = executor.step(t)
        outputs.append((t, output))
        if output.verdict.target is not None:
            executor.observe_joint_state(output.verdict.target, t)
        t += PERIOD
    return outputs


REACH_LEFT = np.radians([-20.0, 40.0, 50.0, 60.0, 10.0, 0.0])
REACH_RIGHT = np.radians([20.0, 45.0, 40.0, 65.0, -10.0, 0.0])


def test_keyframe_is_executed_synchronised_and_arrives(cell, kinematics, executor):
    executor.observe_joint_state(np.concatenate([cell.home, cell.home]), 0.0)
    targets = target_from_joints(kinematics, {"left": REACH_LEFT, "right": REACH_RIGHT})
    status = executor.on_keyframe(keyframe(targets), 0.0)
    assert status.state is ExecutorState.MOVING, status.reason
    duration = executor.trajectory.duration
    outputs = run(executor, cell.home, 0.0, duration + 0.2)
    assert all(output.verdict.kind is VerdictKind.ACCEPTED for _, output in outputs), [
        o.verdict.message for _, o in outputs if not o.verdict.accepted][:1]
    assert outputs[-1][1].status.state is ExecutorState.ARRIVED
    final = outputs[-1][1].verdict.target
    np.testing.assert_allclose(final[:5], REACH_LEFT[:5], atol=1e-6)
    np.testing.assert_allclose(final[6:11], REACH_RIGHT[:5], atol=1e-6)
    # Both arms start and stop together: every joint that moves is still moving until the end.
    moving = np.array([o.verdict.target for _, o in outputs])
    last_change = [np.flatnonzero(np.abs(np.diff(moving[:, j])) > 1e-9).max() for j in (0, 1, 6, 7)]
    assert max(last_change) - min(last_change) <= 1


def test_closing_gripper_closes_after_arrival(cell, kinematics, executor):
    executor.observe_joint_state(np.concatenate([cell.home, cell.home]), 0.0)
    targets = target_from_joints(kinematics, {"left": REACH_LEFT, "right": REACH_RIGHT}, gripper_closed=True)
    executor.on_keyframe(keyframe(targets), 0.0)
    outputs = run(executor, cell.home, 0.0, executor.trajectory.duration + 0.2)
    positions = np.array([o.verdict.target for _, o in outputs])
    arm_done = np.flatnonzero(np.abs(np.diff(positions[:, 1])) > 1e-9).max()
    gripper_starts = np.flatnonzero(np.abs(np.diff(positions[:, 5])) > 1e-9).min()
    assert gripper_starts >= arm_done
    assert positions[-1, 5] == pytest.approx(GripperPositions().closed_rad)


def test_unreachable_keyframe_is_refused_whole_and_nothing_moves(cell, kinematics, executor):
    executor.observe_joint_state(np.concatenate([cell.home, cell.home]), 0.0)
    targets = target_from_joints(kinematics, {"left": REACH_LEFT, "right": REACH_RIGHT})
    far = ArmTarget(np.array([0.9, -0.16, 0.1]), targets["right"].quaternion_xyzw, False, False)
    status = executor.on_keyframe(keyframe({"left": targets["left"], "right": far}), 0.0)
    assert status.state is ExecutorState.REFUSED
    assert status.reason.startswith("right arm:")
    assert executor.trajectory is None
    verdict = executor.step(0.02).verdict
    assert verdict.kind is VerdictKind.HOLD and np.allclose(verdict.target, np.concatenate([cell.home, cell.home]))


def test_colliding_motion_is_refused_before_it_starts(cell, kinematics, executor):
    executor.observe_joint_state(np.concatenate([cell.home, cell.home]), 0.0)
    # Each arm turned towards the other and reaching across the middle: reachable, but crossing.
    left = np.radians([-80.0, 45.0, 30.0, 0.0, 0.0, 0.0])
    right = left * [-1, 1, 1, 1, 1, 1]
    status = executor.on_keyframe(keyframe(target_from_joints(kinematics, {"left": left, "right": right})), 0.0)
    assert status.state is ExecutorState.REFUSED
    assert status.reason.startswith("arm_distance at t = "), status.reason
    assert executor.trajectory is None


def test_replanning_mid_motion_is_continuous(cell, kinematics, executor):
    executor.observe_joint_state(np.concatenate([cell.home, cell.home]), 0.0)
    first = target_from_joints(kinematics, {"left": REACH_LEFT, "right": REACH_RIGHT})
    executor.on_keyframe(keyframe(first, stamp=1), 0.0)
    before = run(executor, cell.home, 0.0, 1.0)
    second = target_from_joints(kinematics,
                                {"left": REACH_RIGHT * [-1, 1, 1, 1, -1, 1],
                                 "right": REACH_LEFT * [-1, 1, 1, 1, -1, 1]})
    switch = before[-1][0] + PERIOD
    assert executor.on_keyframe(keyframe(second, stamp=2), switch).state is ExecutorState.MOVING
    after = run(executor, cell.home, switch, switch + 0.5)
    positions = np.array([o.verdict.target for _, o in before + after])
    steps = np.abs(np.diff(positions, axis=0))
    # No jump at the switch: the step there is no larger than the largest step before it (+ margin).
    assert steps[len(before) - 1].max() <= steps[: len(before) - 1].max() * 1.2 + 1e-9
    assert all(o.verdict.accepted for _, o in after)


def test_a_keyframe_between_control_cycles_replans_without_a_jerk(cell, kinematics, executor):
    """A keyframe arrives mid-motion halfway between two cycles (as it does from another node): the
    new motion continues from the state at that instant, so the next cycle's command is where the
    old motion would have been, not half a cycle behind it (a jump in velocity the safety layer
    reads as a burst of acceleration)."""
    executor.observe_joint_state(np.concatenate([cell.home, cell.home]), 0.0)
    first = target_from_joints(kinematics, {"left": REACH_LEFT, "right": REACH_RIGHT})
    executor.on_keyframe(keyframe(first, stamp=1), 0.0)
    before = run(executor, cell.home, 0.0, 0.6)
    second = target_from_joints(kinematics, {"left": REACH_LEFT * 0.6, "right": REACH_RIGHT * 0.6})
    between = before[-1][0] + PERIOD / 2
    assert executor.on_keyframe(keyframe(second, stamp=2), between).state is ExecutorState.MOVING
    after = run(executor, cell.home, before[-1][0] + PERIOD, before[-1][0] + 1.5)
    rejected = [o.verdict.message for _, o in after if not o.verdict.accepted]
    assert not rejected, rejected[:1]


def test_estop_stops_both_arms_within_one_cycle(cell, kinematics, executor):
    executor.observe_joint_state(np.concatenate([cell.home, cell.home]), 0.0)
    executor.on_keyframe(keyframe(target_from_joints(kinematics, {"left": REACH_LEFT, "right": REACH_RIGHT})), 0.0)
    outputs = run(executor, cell.home, 0.0, 0.6)
    last = outputs[-1][1].verdict.target
    executor.engage_estop()
    stopped = executor.step(0.6 + PERIOD)
    assert stopped.verdict.kind is VerdictKind.STOPPED
    np.testing.assert_allclose(stopped.verdict.target, last)
    assert executor.on_keyframe(keyframe(target_from_joints(kinematics, {"left": REACH_LEFT, "right": REACH_RIGHT})),
                                0.7).state is ExecutorState.STOPPED
    executor.release_estop()
    assert executor.status.state is ExecutorState.IDLE


def test_motion_starts_from_where_the_arms_are_after_they_moved_while_held(cell, kinematics, executor):
    executor.observe_joint_state(np.concatenate([cell.home, cell.home]), 0.0)
    assert executor.step(0.02).verdict.kind is VerdictKind.HOLD  # idle: held at home
    moved = np.concatenate([REACH_LEFT, REACH_RIGHT]) * 0.5  # e.g. a simulator reset or a hand
    executor.observe_joint_state(moved, 0.04)
    targets = target_from_joints(kinematics, {"left": REACH_LEFT, "right": REACH_RIGHT})
    assert executor.on_keyframe(keyframe(targets), 0.04).state is ExecutorState.MOVING
    first = executor.step(0.06)
    assert first.verdict.accepted, first.verdict.message
    np.testing.assert_allclose(first.verdict.target, moved, atol=1e-3)


def test_an_unreachable_approach_pitch_is_tilted_to_the_nearest_reachable_one(cell, kinematics):
    # A straight-down grasp 0.25 m in front of the left base: too far for top-down, reachable tilted.
    down = np.array([0.0, 1.0, 0.0, 0.0])  # tool z pointing down, no roll
    target = ArmTarget(np.array([0.25, 0.16, 0.05]), down, False, False)
    right = target_from_joints(kinematics, {"left": REACH_LEFT, "right": REACH_RIGHT})["right"]
    q_home = np.concatenate([cell.home, cell.home])
    strict = KeyframeSolver(cell, kinematics, max_pitch_change_deg=0.0)
    with pytest.raises(KeyframeRefused, match="left arm"):
        strict.solve(keyframe({"left": target, "right": right}), q_home)
    solution = KeyframeSolver(cell, kinematics,
                              max_pitch_change_deg=60.0).solve(keyframe({"left": target, "right": right}), q_home)
    tilt = solution.pitch_change_deg["left"]
    assert 0 < abs(tilt) <= 60 and solution.pitch_change_deg["right"] == 0.0
    reached = kinematics.tool_pose("left", solution.target[:6])
    np.testing.assert_allclose(reached[:3, 3], target.position, atol=1e-6)  # the position is never changed
    # The approach stays in the arm's vertical plane, tilted from straight down by exactly the tilt.
    assert np.degrees(np.arccos(-reached[2, 2])) == pytest.approx(abs(tilt), abs=1e-6)
    assert abs(reached[1, 2]) < 1e-9


def test_a_wrist_roll_the_arm_cannot_take_is_grasped_turned_by_pi(cell, kinematics):
    # The left tool where REACH_LEFT (wrist roll 1.0 rad) puts it, asked for turned by pi about its
    # approach axis: roll 1.0 + pi lies in the wrist's gap (-1.54 .. 3.14 rad is its range).
    q_left = REACH_LEFT.copy()
    q_left[4] = 1.0
    reachable = kinematics.tool_pose("left", q_left)
    position, quaternion = pose_from_transform(reachable @ np.diag([-1.0, -1.0, 1.0, 1.0]))
    targets = target_from_joints(kinematics, {"left": q_left, "right": REACH_RIGHT})
    targets["left"] = ArmTarget(position, quaternion, False, False)
    q_home = np.concatenate([cell.home, cell.home])
    solution = KeyframeSolver(cell, kinematics, max_pitch_change_deg=0.0).solve(keyframe(targets), q_home)
    np.testing.assert_allclose(kinematics.tool_pose("left", solution.target[:6]), reachable, atol=1e-6)


def test_a_late_first_cycle_starts_the_motion_instead_of_skipping_into_it(cell, kinematics, executor):
    executor.observe_joint_state(np.concatenate([cell.home, cell.home]), 0.0)
    executor.on_keyframe(keyframe(target_from_joints(kinematics, {"left": REACH_LEFT, "right": REACH_RIGHT})), 0.0)
    executor.observe_joint_state(np.concatenate([cell.home, cell.home]), 0.7)
    late = executor.step(0.7)  # the first control cycle after planning comes 0.7 s late
    assert late.verdict.accepted, late.verdict.message
    np.testing.assert_allclose(late.verdict.target, np.concatenate([cell.home, cell.home]), atol=1e-9)


def test_arms_that_moved_before_the_first_command_get_a_new_plan(cell, kinematics, executor):
    executor.observe_joint_state(np.concatenate([cell.home, cell.home]), 0.0)
    executor.on_keyframe(keyframe(target_from_joints(kinematics, {"left": REACH_LEFT, "right": REACH_RIGHT})), 0.0)
    drifted = np.concatenate([cell.home, cell.home])
    drifted[10] += 0.3  # right wrist roll still settling when the motion starts
    executor.observe_joint_state(drifted, 0.02)
    first = executor.step(0.02)
    assert first.verdict.accepted, first.verdict.message
    np.testing.assert_allclose(first.verdict.target, drifted, atol=1e-9)


def arrive_closed(cell, kinematics, executor):
    """Execute a keyframe that closes the left gripper, until arrived; (outputs, next cycle's time)."""
    executor.observe_joint_state(np.concatenate([cell.home, cell.home]), 0.0)
    closed = target_from_joints(kinematics, {"left": REACH_LEFT, "right": REACH_RIGHT}, gripper_closed=True)
    executor.on_keyframe(keyframe(closed), 0.0)
    outputs = run(executor, cell.home, 0.0, executor.trajectory.duration + 0.6)
    assert outputs[-1][1].status.state is ExecutorState.ARRIVED
    return outputs, outputs[-1][0] + PERIOD


def test_arms_pushed_off_a_held_setpoint_continue_from_the_setpoint(cell, kinematics, executor):
    """Arrived and holding, the arms are pushed off the setpoint (a contact) and the gripper stops
    short of closed (it holds an object): the next motion starts from the setpoint, the command
    stream goes on without a jump (the driver judges it against its last command), and the
    gripper command stays closed."""
    outputs, t = arrive_closed(cell, kinematics, executor)
    held = outputs[-1][1].verdict.target.copy()
    moved = held.copy()
    moved[:5] += np.radians([10.0, -8.0, 6.0, 12.0, 0.0])
    moved[5] -= 0.3
    executor.observe_joint_state(moved, t)
    targets = target_from_joints(kinematics,
                                 {"left": REACH_LEFT + np.radians([5, 5, 5, 5, 0, 0]), "right": REACH_RIGHT},
                                 gripper_closed=True)
    assert executor.on_keyframe(keyframe(targets, stamp=2), t).state is ExecutorState.MOVING
    first = executor.step(t)
    assert first.verdict.accepted, first.verdict.message
    np.testing.assert_allclose(first.verdict.target, held, atol=1e-9)


def test_after_a_reported_fault_the_next_motion_starts_where_the_arms_are(cell, kinematics, executor):
    """The driver refused a command (or teach mode moved the arms): the motion ends as refused with
    the driver's reason, nothing is commanded for the gap G, then the next motion starts from rest
    at the measured joints."""
    outputs, t = arrive_closed(cell, kinematics, executor)
    executor.restart_from_measured("driver: step_limit: left_arm_joint2 would step by +0.2 rad")
    assert executor.status.state is ExecutorState.REFUSED and "driver: step_limit" in executor.status.reason
    moved = outputs[-1][1].verdict.target.copy()
    moved[:5] += np.radians([10.0, -8.0, 6.0, 12.0, 0.0])
    executor.observe_joint_state(moved, t)
    targets = target_from_joints(kinematics,
                                 {"left": REACH_LEFT + np.radians([5, 5, 5, 5, 0, 0]), "right": REACH_RIGHT})
    assert executor.on_keyframe(keyframe(targets, stamp=2), t).state is ExecutorState.MOVING
    gap = executor.gap_s
    quiet = [executor.step(t + k * PERIOD) for k in range(int(gap / PERIOD))]
    assert all(not o.verdict.accepted for o in quiet)
    executor.observe_joint_state(moved, t + gap + PERIOD)
    first = executor.step(t + gap + PERIOD)
    assert first.verdict.accepted, first.verdict.message
    np.testing.assert_allclose(first.verdict.target, moved, atol=1e-9)


def test_a_watchdog_hold_mid_motion_resumes_from_where_the_arms_stopped(cell, kinematics, executor):
    """The joint states stall mid-motion (a busy machine, a bus hiccup): the watchdog holds the arms
    at the last command; when they come back, the rest of the motion is planned again from that
    command, at rest, to the same keyframe, instead of jumping to where the plan's clock had got to
    (a step the safety layer would refuse)."""
    executor.observe_joint_state(np.concatenate([cell.home, cell.home]), 0.0)
    targets = target_from_joints(kinematics, {"left": REACH_LEFT, "right": REACH_RIGHT})
    executor.on_keyframe(keyframe(targets), 0.0)
    before = run(executor, cell.home, 0.0, 0.8)
    stalled_at = before[-1][0]
    t = stalled_at + PERIOD
    held = []
    while t < stalled_at + 0.6:  # no joint state for 0.6 s: past the 0.25 s timeout
        held.append(executor.step(t).verdict.kind)
        t += PERIOD
    assert VerdictKind.HOLD in held
    executor.observe_joint_state(before[-1][1].verdict.target, t)  # the arms stood where they were held
    after = run(executor, cell.home, t, t + 6.0)
    rejected = [o.verdict.message for _, o in after if o.verdict.kind is VerdictKind.REFUSED]
    assert not rejected, rejected[:1]
    assert after[-1][1].status.state is ExecutorState.ARRIVED
    final = after[-1][1].verdict.target
    np.testing.assert_allclose(final[:5], REACH_LEFT[:5], atol=1e-6)


def test_joint_states_that_stop_for_good_abort_the_motion_and_say_why(cell, kinematics, executor):
    """The driver dies mid-motion: its joint states stop. The watchdog holds; the motion is not
    "moving" for ever, nor planned again every cycle: it is aborted after the goal time, the
    reason naming the stale joint state."""
    executor.observe_joint_state(np.concatenate([cell.home, cell.home]), 0.0)
    executor.on_keyframe(keyframe(target_from_joints(kinematics, {"left": REACH_LEFT, "right": REACH_RIGHT})), 0.0)
    stalled_at = run(executor, cell.home, 0.0, 0.6)[-1][0]
    plans = []
    plan = executor.planner.plan
    executor.planner.plan = lambda *args: plans.append(args) or plan(*args)
    t, states = stalled_at + PERIOD, []
    while t < stalled_at + 3.0:
        output = executor.step(t)
        assert output.verdict.target is not None  # accepted until the watchdog fires, then held
        states.append(output.status.state)
        t += PERIOD
    assert len(plans) <= 1  # once, from the last command after the gap G; then held, not re-planned
    assert ExecutorState.ABORTED in states and states[-1] is ExecutorState.ABORTED
    aborted_at = stalled_at + PERIOD * (1 + states.index(ExecutorState.ABORTED))
    # The watchdog fires 0.25 s after the last joint state; then the goal time (1 s) of holding.
    assert aborted_at - stalled_at == pytest.approx(0.25 + executor.tolerances.goal_time_s, abs=3 * PERIOD)
    assert "held for" in executor.status.reason and "joint state" in executor.status.reason


def test_arrived_only_when_the_measured_joints_reach_the_goal(cell, kinematics, executor):
    """The commands run to their end but one arm never follows (a servo that does not move): not
    arrived, but aborted goal_time_s after the planned end, naming the joint and its error."""
    home = np.concatenate([cell.home, cell.home])
    executor.observe_joint_state(home, 0.0)
    executor.on_keyframe(keyframe(target_from_joints(kinematics, {"left": REACH_LEFT, "right": REACH_RIGHT})), 0.0)
    duration = executor.trajectory.duration
    states, t = [], 0.0
    while t < duration + executor.tolerances.goal_time_s + 0.1:
        output = executor.step(t)
        states.append(output.status.state)
        stuck = output.verdict.target.copy()
        stuck[6:] = home[6:]  # the right arm stays at home
        executor.observe_joint_state(stuck, t)
        t += PERIOD
    assert ExecutorState.ARRIVED not in states
    status = executor.status
    assert status.state is ExecutorState.ABORTED
    assert status.reason.startswith("right_arm_joint") and "rad from its goal (tolerance 0.05 rad)" in status.reason
    # Aborted at the end of the motion: the final setpoint keeps being commanded, continuous.
    assert executor.step(t).verdict.accepted


def test_a_path_tolerance_aborts_a_motion_the_arms_do_not_follow(cell, kinematics):
    executor = KeyframeExecutor(KeyframeSolver(cell, kinematics), CellTrajectoryPlanner(cell),
                                SafetyLayer(cell, kinematics),
                                tolerances=ExecutionTolerances(path_rad=0.2))
    home = np.concatenate([cell.home, cell.home])
    executor.observe_joint_state(home, 0.0)
    executor.on_keyframe(keyframe(target_from_joints(kinematics, {"left": REACH_LEFT, "right": REACH_RIGHT})), 0.0)
    t = 0.0
    while executor.status.state is ExecutorState.MOVING and t < 5.0:
        executor.step(t)
        executor.observe_joint_state(home, t)  # nothing moves
        t += PERIOD
    assert executor.status.state is ExecutorState.ABORTED
    assert "rad behind its command (tolerance 0.2 rad) mid-motion" in executor.status.reason
    assert not executor.step(t).verdict.accepted  # stopped mid-motion: silent, the driver holds
