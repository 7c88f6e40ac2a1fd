"""Near-miss targets are projected onto what the cell can do (and noted); beyond the bounds, refused."""

import numpy as np
import pytest

from pa_bicoop_ros.control.keyframe_executor import ExecutorState, KeyframeExecutor
from pa_bicoop_ros.control.keyframe_solver import KeyframeRefused, KeyframeSolver
from pa_bicoop_ros.control.safety import SafetyLayer, SafetyReason
from pa_bicoop_ros.control.target_projection import ProjectionLimits, TargetProjection
from pa_bicoop_ros.control.trajectory import CellTrajectoryPlanner
from pa_bicoop_ros.geometry.rotations import matrix_to_quaternion
from pa_bicoop_ros.geometry.se3 import pose_from_transform
from pa_bicoop_ros.keyframe import ArmTarget, BimanualKeyframe
from pa_bicoop_ros.sim.experts import READY_JOINTS


@pytest.fixture(scope="module")
def parts(cell, kinematics):
    solver = KeyframeSolver(cell, kinematics)
    safety = SafetyLayer(cell, kinematics)
    return solver, safety, TargetProjection(solver, kinematics, safety)


def ready_q():
    return np.concatenate([READY_JOINTS, READY_JOINTS])


def target_at(kinematics, side, q_arm, shift=(0.0, 0.0, 0.0)):
    position, quaternion = pose_from_transform(kinematics.tool_pose(side, q_arm))
    return ArmTarget(position + np.asarray(shift), quaternion, False, False)


# A top-down grasp orientation: x forward, fingers closing along y, approach straight down.
TOP_DOWN = matrix_to_quaternion(np.diag([1.0, -1.0, -1.0]))


def keyframe(left, right):
    return BimanualKeyframe(left, right, "left", 1.0, 7, "cell")


def test_a_tool_target_below_the_table_margin_is_raised_to_it(parts, kinematics):
    solver, safety, projection = parts
    # A grasp 4 mm too low: the tool 1 mm above the table, under its 5 mm margin.
    low = ArmTarget(np.array([0.16, 0.1, 0.001]), TOP_DOWN, False, False)
    result = projection.project(keyframe(low, target_at(kinematics, "right", READY_JOINTS)), ready_q())
    margin = safety.parameters.tool_floor_margin_m
    assert result.keyframe.left.position[2] == pytest.approx(margin + 0.002)
    np.testing.assert_array_equal(result.keyframe.left.position[:2], low.position[:2])
    assert result.notes[0] == "left z +0.6 cm" and result.status.startswith("projected: left z +0.6 cm")
    np.testing.assert_array_equal(result.keyframe.right.position, target_at(kinematics, "right", READY_JOINTS).position)


def test_a_target_just_out_of_reach_goes_to_the_nearest_reachable_one(parts, kinematics, cell):
    solver, safety, projection = parts
    # Home (straight up) is the edge of the reach: 1 cm above it no configuration reaches.
    above_home = target_at(kinematics, "left", cell.home[:6], (0.0, 0.0, 0.01))
    request = keyframe(above_home, target_at(kinematics, "right", READY_JOINTS))
    with pytest.raises(KeyframeRefused):
        solver.solve(request, ready_q())
    result = projection.project(request, ready_q())
    shift = np.linalg.norm(result.keyframe.left.position - above_home.position)
    assert 0.0 < shift <= 0.02
    assert any(note.startswith("left reach") for note in result.notes)
    solver.solve(result.keyframe, ready_q())  # now solvable


def test_a_target_4_cm_out_of_reach_is_refused(parts, kinematics, cell):
    solver, safety, projection = parts
    far = target_at(kinematics, "left", cell.home[:6], (0.0, 0.0, 0.04))
    with pytest.raises(KeyframeRefused, match="left arm: .*out of reach.*within 2 cm"):
        projection.project(keyframe(far, target_at(kinematics, "right", READY_JOINTS)), ready_q())


def both_tools_to_one_point(kinematics):
    """Both tools asked to the same point between the arms (their ready orientations): the
    motion's end from the ready pose collides."""
    shared = np.array([0.16, 0.0, 0.08])
    left = ArmTarget(shared + [0, 0.005, 0], target_at(kinematics, "left", READY_JOINTS).quaternion_xyzw, False, False)
    right = ArmTarget(shared - [0, 0.005, 0], target_at(kinematics, "right", READY_JOINTS).quaternion_xyzw, False,
                      False)
    return keyframe(left, right)


def test_a_motion_that_brings_the_arms_too_close_is_shortened_to_the_last_safe_point(parts, kinematics):
    solver, safety, projection = parts
    request = both_tools_to_one_point(kinematics)
    goal = solver.solve(request, ready_q()).target
    assert safety.check_configuration(goal).reason is SafetyReason.ARM_DISTANCE
    result = projection.project(request, ready_q())
    assert any(note.startswith("motion shortened to") for note in result.notes)
    shortened = solver.solve(result.keyframe, ready_q()).target
    for fraction in np.linspace(0.0, 1.0, 30):
        assert safety.check_configuration(ready_q() + fraction * (shortened - ready_q())) is None


def test_arms_left_closer_than_the_minimum_may_still_move_apart(parts, kinematics, cell):
    # Tracking left the arms 1.9 cm apart (8/10 of the way into the collision above): a keyframe a
    # little further apart, still under the 2 cm minimum, is executed; one closer in is refused.
    solver, safety, projection = parts
    collision = solver.solve(both_tools_to_one_point(kinematics), ready_q()).target

    def on_the_way(fraction):
        q = ready_q() + fraction * (collision - ready_q())
        return q, keyframe(target_at(kinematics, "left", q[:6]), target_at(kinematics, "right", q[6:]))

    q_start, _ = on_the_way(0.8)
    assert safety.check_configuration(q_start).reason is SafetyReason.ARM_DISTANCE
    apart_goal, apart = on_the_way(0.7975)
    assert safety.check_configuration(apart_goal).reason is SafetyReason.ARM_DISTANCE  # still under the minimum
    assert projection.project(apart, q_start).notes == ()
    executor = KeyframeExecutor(solver, CellTrajectoryPlanner(cell), safety, projection=projection)
    executor.observe_joint_state(q_start, 0.0)
    assert executor.on_keyframe(apart, 0.0).state is ExecutorState.MOVING
    with pytest.raises(KeyframeRefused, match="arm_distance at the start of the motion: .*closer than"):
        projection.project(on_the_way(0.81)[1], q_start)


def test_limits_are_validated():
    with pytest.raises(ValueError, match="max_reach_shift_m"):
        ProjectionLimits(max_reach_shift_m=-0.01)


def test_the_executor_executes_the_projected_keyframe_and_says_so(cell, kinematics):
    solver, safety = KeyframeSolver(cell, kinematics), SafetyLayer(cell, kinematics)
    executor = KeyframeExecutor(solver, CellTrajectoryPlanner(cell), safety,
                                projection=TargetProjection(solver, kinematics, safety))
    executor.observe_joint_state(ready_q(), 0.0)
    low = ArmTarget(np.array([0.16, 0.1, 0.003]), TOP_DOWN, False, False)
    status = executor.on_keyframe(keyframe(low, target_at(kinematics, "right", READY_JOINTS)), 0.0)
    assert status.state is ExecutorState.MOVING and status.reason == "projected: left z +0.4 cm"
    end = executor.trajectory.state_at(executor.trajectory.duration).position
    assert kinematics.tool_pose("left", end[:6])[2, 3] == pytest.approx(0.007, abs=1e-4)
    # Without a projection the same keyframe is refused, as before.
    plain = KeyframeExecutor(solver, CellTrajectoryPlanner(cell), SafetyLayer(cell, kinematics))
    plain.observe_joint_state(ready_q(), 0.0)
    assert plain.on_keyframe(keyframe(low, target_at(kinematics, "right", READY_JOINTS)),
                             0.0).state is ExecutorState.REFUSED
