"""One 12-DoF Ruckig trajectory for both arms: limits, synchronised arrival, re-planning, the
gripper sequencing rule, and the per-arm JointTrajectory conversion."""

import sys
import threading

import numpy as np
import pytest
from builtin_interfaces.msg import Time

from pa_bicoop_ros.cell import ARM_JOINTS, ARM_SIDES
from pa_bicoop_ros.control.gripper import ARM_JOINT_DOFS, GRASP, GRIPPER_DOFS, MOVE, RELEASE
from pa_bicoop_ros.control.trajectory import CellTrajectoryPlanner, MotionState, TrajectoryError
from pa_bicoop_ros.messages.joint_state import ArmJointNames
from pa_bicoop_ros.messages.trajectory import arm_joint_trajectories, joint_trajectory_to_arrays

PERIOD = 0.002
LEFT_GRIP, RIGHT_GRIP = GRIPPER_DOFS


@pytest.fixture(scope="module")
def planner(cell):
    return CellTrajectoryPlanner(cell)


def random_cell_joints(planner, rng):
    return rng.uniform(planner.limits.lower, planner.limits.upper)


def assert_within_limits(planner, samples):
    limits = planner.limits
    slack = 1e-9
    assert np.all(samples.positions >= limits.lower - slack)
    assert np.all(samples.positions <= limits.upper + slack)
    assert np.all(np.abs(samples.velocities) <= limits.velocity + slack)
    assert np.all(np.abs(samples.accelerations) <= limits.acceleration + slack)
    dt = np.diff(samples.times)[:, None]
    # Finite differences of the sampled states: the jerk, and that the samples agree with each other.
    assert np.all(np.abs(np.diff(samples.accelerations, axis=0)) / dt <= limits.jerk * (1 + 1e-6))
    assert np.all(np.abs(np.diff(samples.velocities, axis=0)) / dt <= limits.acceleration * (1 + 1e-6))
    assert np.all(np.abs(np.diff(samples.positions, axis=0)) / dt <= limits.velocity * (1 + 1e-6))


def test_every_sample_is_within_every_limit(planner):
    rng = np.random.default_rng(7)
    for _ in range(6):  # grippers change at random: release, move and grasp phases all occur
        start, target = random_cell_joints(planner, rng), random_cell_joints(planner, rng)
        trajectory = planner.plan(MotionState.at_rest(start), target)
        samples = trajectory.sample(PERIOD)
        assert_within_limits(planner, samples)
        assert samples.times[-1] == trajectory.duration


def test_both_arms_arrive_together_at_the_target(planner):
    rng = np.random.default_rng(8)
    start, target = random_cell_joints(planner, rng), random_cell_joints(planner, rng)
    target[GRIPPER_DOFS] = start[GRIPPER_DOFS]  # keep one phase: the grippers stay
    target[LEFT_GRIP] = start[LEFT_GRIP] + 0.01  # within tolerance: corrected during the move
    trajectory = planner.plan(MotionState.at_rest(start), target)
    assert trajectory.phases == (MOVE,)
    samples = trajectory.sample(PERIOD)
    np.testing.assert_allclose(samples.positions[-1], target, atol=1e-12)
    np.testing.assert_allclose(samples.velocities[-1], 0.0, atol=1e-12)
    # Time synchronisation: every joint that moves is still short of its target one period before
    # the end (none arrives early).
    for joint in np.flatnonzero(np.abs(target - start) > 1e-6):
        short_of_target = np.abs(samples.positions[:, joint] - target[joint]) > 1e-9
        last_far = samples.times[np.flatnonzero(short_of_target)[-1]]
        assert last_far >= trajectory.duration - PERIOD - 1e-12


def test_replanning_mid_motion_continues_without_a_jump(planner):
    rng = np.random.default_rng(9)
    start, target = random_cell_joints(planner, rng), random_cell_joints(planner, rng)
    target[GRIPPER_DOFS] = start[GRIPPER_DOFS]
    first = planner.plan(MotionState.at_rest(start), target)
    switch = 0.4 * first.duration
    state = first.state_at(switch)
    assert np.abs(state.velocity).max() > 0.1  # really mid-motion
    new_target = random_cell_joints(planner, rng)
    new_target[GRIPPER_DOFS] = start[GRIPPER_DOFS]
    second = planner.plan(state, new_target)
    resumed = second.state_at(0.0)
    np.testing.assert_allclose(resumed.position, state.position, atol=1e-12)
    np.testing.assert_allclose(resumed.velocity, state.velocity, atol=1e-12)
    np.testing.assert_allclose(resumed.acceleration, state.acceleration, atol=1e-12)
    # Across the switch, one period either side: position and velocity change only as the limits allow.
    before, after = first.state_at(switch - PERIOD), second.state_at(PERIOD)
    assert np.all(np.abs(after.position - before.position) <= planner.limits.velocity * 2 * PERIOD + 1e-12)
    velocity_jump = np.abs(after.velocity - before.velocity)
    assert np.all(velocity_jump <= planner.limits.acceleration * 2 * PERIOD + 1e-12)
    assert_within_limits(planner, second.sample(PERIOD))
    np.testing.assert_allclose(second.state_at(second.duration).position, new_target, atol=1e-12)


def phase_window(trajectory, name):
    segment = next(s for s in trajectory.segments if s.phase == name)
    return segment.start_time, segment.end_time


def test_a_closing_gripper_closes_after_the_arm_arrives(planner, cell):
    start = np.zeros(12)
    target = np.concatenate([[0.4, 0.5, 0.3, 0.2, 0.1, 1.2], [-0.4, 0.3, 0.3, 0.3, 0.0, 0.0]])
    trajectory = planner.plan(MotionState.at_rest(start), target)
    assert trajectory.phases == (MOVE, GRASP)
    move_start, move_end = phase_window(trajectory, MOVE)
    during_move = trajectory.state_at(0.5 * move_end)
    assert during_move.position[LEFT_GRIP] == 0.0  # the gripper waits
    arrived = trajectory.state_at(move_end)
    np.testing.assert_allclose(arrived.position[ARM_JOINT_DOFS], target[ARM_JOINT_DOFS], atol=1e-12)
    grasp_start, grasp_end = phase_window(trajectory, GRASP)
    midway = trajectory.state_at(0.5 * (grasp_start + grasp_end))
    assert 0.0 < midway.position[LEFT_GRIP] < 1.2
    np.testing.assert_allclose(midway.position[ARM_JOINT_DOFS], target[ARM_JOINT_DOFS], atol=1e-12)
    assert trajectory.state_at(grasp_end).position[LEFT_GRIP] == pytest.approx(1.2, abs=1e-12)


def test_an_opening_gripper_opens_before_the_arm_leaves(planner):
    start = np.concatenate([[0.4, 0.5, 0.3, 0.2, 0.1, 0.0], [-0.4, 0.3, 0.3, 0.3, 0.0, 1.0]])
    target = np.concatenate([[0.0, 0.2, 0.2, 0.2, 0.2, 0.0], [0.1, 0.1, 0.1, 0.1, 0.1, 0.1]])
    trajectory = planner.plan(MotionState.at_rest(start), target)
    assert trajectory.phases == (RELEASE, MOVE)
    _, release_end = phase_window(trajectory, RELEASE)
    midway = trajectory.state_at(0.5 * release_end)
    np.testing.assert_array_equal(midway.position[ARM_JOINT_DOFS], start[ARM_JOINT_DOFS])  # arms wait
    assert 0.1 < midway.position[RIGHT_GRIP] < 1.0
    opened = trajectory.state_at(release_end)
    assert opened.position[RIGHT_GRIP] == pytest.approx(0.1, abs=1e-12)
    np.testing.assert_allclose(trajectory.state_at(trajectory.duration).position, target, atol=1e-12)


def test_one_gripper_opening_and_the_other_closing_take_three_phases(planner):
    start = np.concatenate([[0.0] * 5, [1.0], [0.0] * 5, [0.0]])
    target = np.concatenate([[0.2] * 5, [0.0], [0.2] * 5, [1.0]])
    trajectory = planner.plan(MotionState.at_rest(start), target)
    assert trajectory.phases == (RELEASE, MOVE, GRASP)
    _, release_end = phase_window(trajectory, RELEASE)
    after_release = trajectory.state_at(release_end).position
    assert after_release[LEFT_GRIP] == pytest.approx(0.0, abs=1e-12) and after_release[RIGHT_GRIP] == 0.0
    assert_within_limits(planner, trajectory.sample(PERIOD))


def test_a_release_mid_motion_brakes_the_arms_first(planner):
    start = np.concatenate([[0.0] * 5, [1.0], [0.0] * 5, [0.0]])
    moving = planner.plan(MotionState.at_rest(start), np.concatenate([[0.8] * 5, [1.0], [0.8] * 5, [0.0]]))
    state = moving.state_at(0.5 * moving.duration)
    target = np.concatenate([[0.8] * 5, [0.0], [0.8] * 5, [0.0]])  # a new keyframe: open the left gripper
    trajectory = planner.plan(state, target)
    assert trajectory.phases == (RELEASE, MOVE)
    np.testing.assert_allclose(trajectory.state_at(0.0).velocity, state.velocity, atol=1e-12)
    _, release_end = phase_window(trajectory, RELEASE)
    np.testing.assert_allclose(trajectory.state_at(release_end).velocity, 0.0, atol=1e-9)  # at rest to let go
    assert_within_limits(planner, trajectory.sample(PERIOD))


def test_plans_on_two_threads_at_once_each_start_from_their_own_state(planner, cell):
    """The executor plans keyframes on its planning thread while a control cycle may re-plan after
    a gap: two plans at once must not mix their inputs (a shared Ruckig input did, and the motion
    then jumped to the other plan's start). Thread switches forced every microsecond."""
    wrong = []

    def plan_many(seed):
        rng = np.random.default_rng(seed)
        for _ in range(600):
            start = np.tile(rng.uniform(cell.lower_limits, cell.upper_limits) * 0.5, 2)
            trajectory = planner.plan(MotionState.at_rest(start), np.tile(cell.home, 2))
            if np.max(np.abs(trajectory.state_at(0.0).position - start)) > 1e-9:
                wrong.append(seed)

    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    try:
        threads = [threading.Thread(target=plan_many, args=(seed,)) for seed in (1, 2)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
    finally:
        sys.setswitchinterval(interval)
    assert not wrong, f"{len(wrong)} of 1200 plans started from another plan's state"


def test_targets_outside_the_limits_are_refused_naming_the_joint(planner):
    target = np.zeros(12)
    target[8] = 2.0  # right_arm_joint3
    with pytest.raises(TrajectoryError, match=r"right_arm_joint3 = 2.0000 \(limits"):
        planner.plan(MotionState.at_rest(np.zeros(12)), target)
    target[8] = np.nan
    with pytest.raises(TrajectoryError, match="right_arm_joint3"):
        planner.plan(MotionState.at_rest(np.zeros(12)), target)
    with pytest.raises(TrajectoryError, match="start velocity is not finite for left_arm_joint1"):
        planner.plan(MotionState(np.zeros(12), np.array([np.nan] + [0.0] * 11), np.zeros(12)), np.zeros(12))


def test_a_motion_that_would_overrun_a_limit_is_refused(planner):
    # Full speed towards the upper limit of left_arm_joint1, 0.12 rad short of it: it cannot stop in time.
    position = np.zeros(12)
    position[0] = 1.45
    velocity = np.zeros(12)
    velocity[0] = 1.0
    with pytest.raises(TrajectoryError, match="move phase: left_arm_joint1 would reach"):
        planner.plan(MotionState(position, velocity, np.zeros(12)), position)


def test_joint_trajectories_per_arm_carry_names_times_and_values(planner, cell):
    start = np.zeros(12)
    target = np.concatenate([[0.3, 0.2, 0.1, 0.0, -0.1, 0.0], [-0.3, 0.1, 0.2, 0.3, 0.4, 0.0]])
    samples = planner.plan(MotionState.at_rest(start), target).sample(0.02)
    names = [ArmJointNames(cell.arms[side].joint_names) for side in ARM_SIDES]
    left, right = arm_joint_trajectories(
        samples.times, samples.positions, samples.velocities, samples.accelerations, names, stamp=Time(sec=5)
    )
    assert list(left.joint_names) == [f"left_{joint}" for joint in ARM_JOINTS]
    assert list(right.joint_names)[0] == "right_arm_joint1" and right.header.stamp.sec == 5
    assert len(right.points) == samples.times.size
    point = right.points[3]
    assert point.time_from_start.sec == 0 and point.time_from_start.nanosec == 60_000_000
    last = right.points[-1].time_from_start
    assert last.sec + last.nanosec * 1e-9 == pytest.approx(samples.times[-1], abs=1e-9)
    np.testing.assert_allclose(right.points[-1].positions, target[6:], atol=1e-12)
    np.testing.assert_allclose(left.points[3].velocities, samples.velocities[3, :6])
    # Back to arrays, from a message listing the joints in another order.
    right.joint_names = list(reversed(right.joint_names))
    for p in right.points:
        p.positions = list(reversed(p.positions))
        p.velocities = list(reversed(p.velocities))
    times, positions, velocities = joint_trajectory_to_arrays(right, names[1])
    np.testing.assert_allclose(times, samples.times, atol=1e-9)
    np.testing.assert_allclose(positions, samples.positions[:, 6:])
    np.testing.assert_allclose(velocities, samples.velocities[:, 6:])


def test_joint_trajectory_conversion_refuses_bad_samples(cell):
    names = [ArmJointNames(cell.arms[side].joint_names) for side in ARM_SIDES]
    values = np.zeros((3, 12))
    with pytest.raises(ValueError, match="strictly increasing"):
        arm_joint_trajectories(np.array([0.0, 0.1, 0.1]), values, values, values, names)
    with pytest.raises(ValueError, match=r"positions must have shape \(3, 12\)"):
        arm_joint_trajectories(np.array([0.0, 0.1, 0.2]), np.zeros((3, 6)), values, values, names)
