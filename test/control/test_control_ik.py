"""5-DoF DoFbot IK on the cell's Pinocchio model: precision, branch choice, limits, refusals, the
reachable-orientation rule, and the model's tool Jacobian."""

import math

import numpy as np
import pinocchio as pin
import pytest
import yaml

from pa_bicoop_ros.cell import ARM_SIDES, load_cell
from pa_bicoop_ros.kinematics.cell_model import CellKinematics
from pa_bicoop_ros.kinematics.ik import IK_JOINTS, ArmIK, IKTolerance
from pa_bicoop_ros.resources import default_cell_file, share_directory

ARM = len(IK_JOINTS)


@pytest.fixture(scope="module")
def solvers(kinematics):
    return {side: ArmIK(kinematics, side) for side in ARM_SIDES}


def random_configurations(cell, count, seed):
    return np.random.default_rng(seed).uniform(cell.lower_limits, cell.upper_limits, size=(count, 6))


def rz(angle):
    return pin.rpy.rpyToMatrix(0, 0, angle)


def rotation_angle_deg(R):
    return math.degrees(np.linalg.norm(pin.log3(R)))


def test_fk_sampled_targets_are_solved_to_the_full_pose(cell, kinematics, solvers):
    # FK of an in-limit configuration is reachable, so its whole 6-DoF pose must come back.
    truths = random_configurations(cell, 200, seed=1)
    currents = random_configurations(cell, 200, seed=2)
    solved = 0
    for index, (truth, current) in enumerate(zip(truths, currents)):
        side = ARM_SIDES[index % 2]
        target = kinematics.tool_pose(side, truth)
        result = solvers[side].solve(target, current)
        if not result.success:
            continue
        solved += 1
        assert result.position_error_m < 1e-3 and result.orientation_error_deg < 1.0
        assert result.unreachable_orientation_deg < 1e-6  # nothing to project away
        reached = kinematics.tool_pose(side, result.q)  # independent of the solver's own residuals
        np.testing.assert_allclose(reached[:3, 3], target[:3, 3], atol=1e-9)
        assert rotation_angle_deg(reached[:3, :3].T @ target[:3, :3]) < 1e-6
        assert np.all(result.q >= cell.lower_limits) and np.all(result.q <= cell.upper_limits)
        assert result.q[-1] == current[-1]  # the gripper is not IK's business
    assert solved / len(truths) >= 0.99


def test_the_solution_nearest_the_current_joints_is_chosen(cell, kinematics, solvers):
    truths = random_configurations(cell, 60, seed=3)
    currents = random_configurations(cell, 60, seed=4)
    solver = solvers["left"]
    for truth, current in zip(truths, currents):
        target = kinematics.tool_pose("left", truth)
        # From the true configuration itself, the IK must return it (it is a candidate at distance 0).
        np.testing.assert_allclose(solver.solve(target, truth).q[:ARM], truth[:ARM], atol=1e-9)
        # From elsewhere, the answer is never farther than the configuration that made the target.
        chosen = solver.solve(target, current).q
        chosen_distance = np.sum((chosen[:ARM] - current[:ARM]) ** 2)
        assert chosen_distance <= np.sum((truth[:ARM] - current[:ARM]) ** 2) + 1e-12


def test_the_other_elbow_is_taken_when_the_arm_is_there(kinematics, solvers):
    elbow_one_way = np.array([0.3, 0.2, 0.9, 0.3, 0.5, 0.0])
    target = kinematics.tool_pose("right", elbow_one_way)
    from_far_side = solvers["right"].solve(target, np.array([0.3, 1.1, -0.9, 1.0, 0.5, 0.0])).q
    assert from_far_side[2] < 0  # elbow bent the other way
    np.testing.assert_allclose(kinematics.tool_pose("right", from_far_side), target, atol=1e-9)


def test_a_target_behind_the_base_turns_the_base_back(kinematics, solvers):
    # Reaching backwards over the top: the tool ends behind the base plane (x < 0 for the left arm).
    backwards = np.array([0.4, -0.9, -0.5, -0.2, 0.3, 0.0])
    target = kinematics.tool_pose("left", backwards)
    assert target[0, 3] < 0
    result = solvers["left"].solve(target, np.zeros(6))
    assert result.success
    np.testing.assert_allclose(kinematics.tool_pose("left", result.q), target, atol=1e-9)


def test_solving_is_deterministic(kinematics, solvers):
    target = kinematics.tool_pose("left", np.array([0.2, 0.4, 0.6, -0.1, 1.2, 0.0]))
    current = np.array([-0.3, 0.1, 0.2, 0.3, 0.0, 0.5])
    first = solvers["left"].solve(target, current)
    again = ArmIK(kinematics, "left").solve(target, current)
    assert np.array_equal(first.q, again.q)
    assert first.position_error_m == again.position_error_m


def test_an_out_of_reach_target_is_refused_with_the_reason(kinematics, solvers):
    target = np.eye(4)
    target[:3, 3] = [0.6, 0.16, 0.1]  # 0.6 m in front of the left arm: far beyond its 0.31 m reach
    result = solvers["left"].solve(target, np.zeros(6))
    assert not result.success and result.q is None
    assert "out of reach" in result.reason and "wrist centre" in result.reason
    assert math.isinf(result.position_error_m)


def test_a_target_needing_a_joint_past_its_limit_is_refused_naming_it(kinematics, solvers):
    # Stretched straight up with the wrist pitched 2 rad: a unique chain, and joint 4 stops at 1.5707.
    over_the_limit = np.array([0.0, 0.0, 0.0, 2.0, 0.0, 0.0])
    target = kinematics.tool_pose("left", over_the_limit)
    result = solvers["left"].solve(target, np.zeros(6))
    assert not result.success
    assert "within the joint limits" in result.reason and "arm_joint4" in result.reason


def test_an_unreachable_orientation_is_projected_and_the_rest_solved(kinematics, solvers):
    q = np.array([0.5, 0.3, 0.6, 0.4, -0.7, 0.0])
    reachable = kinematics.tool_pose("left", q)
    # Tilt the approach axis out of the arm's plane by 20 degrees about an in-plane axis normal to it.
    approach = reachable[:3, 2]
    plane_normal = np.array([-math.sin(q[0]), math.cos(q[0]), 0.0])  # base not rotated in this cell
    tilt_axis = np.cross(approach, plane_normal)
    requested = reachable.copy()
    tilt = pin.exp3(math.radians(20.0) * tilt_axis / np.linalg.norm(tilt_axis))
    requested[:3, :3] = tilt @ reachable[:3, :3]
    solver = solvers["left"]
    np.testing.assert_allclose(solver.reachable_pose(requested, np.zeros(6)), reachable, atol=1e-9)
    result = solver.solve(requested, np.zeros(6))
    assert result.success
    assert result.unreachable_orientation_deg == pytest.approx(20.0, abs=1e-6)
    np.testing.assert_allclose(kinematics.tool_pose("left", result.q), reachable, atol=1e-9)


def test_the_reachable_orientation_is_the_nearest_reachable_one(kinematics, solvers):
    rng = np.random.default_rng(5)
    solver = solvers["right"]
    base_yaw = 0.4
    for _ in range(20):
        requested = np.eye(4)
        requested[:3, :3] = pin.exp3(rng.normal(size=3))
        requested[:3, 3] = kinematics.tool_pose("right", np.array([base_yaw, 0.5, 0.5, 0.2, 0.0, 0.0]))[:3, 3]
        projected = solver.reachable_pose(requested, np.zeros(6))
        distance = rotation_angle_deg(projected[:3, :3].T @ requested[:3, :3])
        # Every rotation the arm can take at that position: Rz(yaw) Ry(pitch) Rz(roll) in its base.
        for pitch, roll in rng.uniform(-math.pi, math.pi, size=(300, 2)):
            candidate = rz(base_yaw) @ pin.rpy.rpyToMatrix(0, pitch, 0) @ rz(roll)
            assert distance <= rotation_angle_deg(candidate.T @ requested[:3, :3]) + 1e-9
        # Projecting twice changes nothing.
        np.testing.assert_allclose(solver.reachable_pose(projected, np.zeros(6)), projected, atol=1e-12)


def test_an_approach_axis_normal_to_the_plane_becomes_straight_down(kinematics, solvers):
    target = np.eye(4)
    # Where a top-down grasp straight ahead of the left arm lands (q2 + q3 + q4 = pi): its plane is xz.
    target[:3, 3] = kinematics.tool_pose("left", np.array([0.0, 0.9, 1.0, math.pi - 1.9, 0.0, 0.0]))[:3, 3]
    # Tool z along +y, normal to that plane; tool x along -x, which the swing down keeps.
    target[:3, :3] = pin.rpy.rpyToMatrix(math.pi / 2, 0, math.pi)
    projected = solvers["left"].reachable_pose(target, np.zeros(6))
    np.testing.assert_allclose(projected[:3, :3], np.diag([-1.0, 1.0, -1.0]), atol=1e-12)
    result = solvers["left"].solve(target, np.zeros(6))
    assert result.success and result.unreachable_orientation_deg == pytest.approx(90.0)
    np.testing.assert_allclose(result.q[:ARM], [0.0, 0.9, 1.0, math.pi - 1.9, 0.0], atol=1e-9)


def test_a_rotated_and_shifted_base_is_solved_in_its_own_frame(tmp_path):
    data = yaml.safe_load(default_cell_file().read_text())
    data["urdf"] = str(share_directory() / "urdf" / "dofbot.urdf")
    data["arms"]["left"]["base_pose"] = {"xyz": [0.1, 0.2, 0.05], "quat_xyzw": [0.0, 0.0, 0.5**0.5, 0.5**0.5]}
    path = tmp_path / "cell.yaml"
    path.write_text(yaml.safe_dump(data))
    cell = load_cell(path)
    kinematics = CellKinematics(cell)
    solver = ArmIK(kinematics, "left")
    for truth in random_configurations(cell, 40, seed=6):
        target = kinematics.tool_pose("left", truth)
        result = solver.solve(target, truth)
        np.testing.assert_allclose(result.q, truth, atol=1e-9)


def test_a_model_outside_the_closed_form_is_refused(tmp_path):
    # The vendor URDF's 2 mm sideways wrist offset breaks the "every offset along the arm axis" chain.
    urdf = (share_directory() / "urdf" / "dofbot.urdf").read_text()
    original = '<origin xyz="0 0 0.07385" rpy="0 0 0"/>'
    assert urdf.count(original) == 1
    vendor_offset = '<origin xyz="-0.00215 0 0.07385" rpy="0 0 0"/>'
    (tmp_path / "dofbot.urdf").write_text(urdf.replace(original, vendor_offset))
    data = yaml.safe_load(default_cell_file().read_text())
    data["urdf"] = str(tmp_path / "dofbot.urdf")
    path = tmp_path / "cell.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ValueError, match="left_arm_joint5: the DoFbot IK needs a pure offset along z"):
        ArmIK(CellKinematics(load_cell(path)), "left")


def test_a_residual_above_the_tolerance_is_refused(cell, kinematics, solvers):
    strict = ArmIK(kinematics, "left", IKTolerance(position_m=0.0, orientation_deg=0.0))
    refused = 0
    for truth in random_configurations(cell, 5, seed=10):
        target = kinematics.tool_pose("left", truth)
        exact = solvers["left"].solve(target, truth)
        if exact.position_error_m > 0 or exact.orientation_error_deg > 0:  # rounding leaves some
            result = strict.solve(target, truth)
            assert not result.success and "exceeds the tolerance 0 mm / 0 deg" in result.reason
            refused += 1
    assert refused


def test_malformed_input_raises(solvers):
    with pytest.raises(ValueError, match="4x4"):
        solvers["left"].solve(np.eye(3), np.zeros(6))
    skewed = np.eye(4)
    skewed[0, 1] = 0.3
    with pytest.raises(ValueError, match="rigid transform"):
        solvers["left"].solve(skewed, np.zeros(6))
    with pytest.raises(ValueError, match="current joints must be 6 finite values"):
        solvers["left"].solve(np.eye(4), np.zeros(5))


def test_tool_jacobian_matches_finite_differences_of_fk(kinematics):
    q = np.array([0.3, -0.4, 0.7, 0.2, 1.1, 0.5])
    jacobian = kinematics.tool_jacobian("right", q)
    assert jacobian.shape == (6, 6)
    step = 1e-6
    pose = kinematics.tool_pose("right", q)
    for joint in range(6):
        moved = q.copy()
        moved[joint] += step
        moved_pose = kinematics.tool_pose("right", moved)
        linear = (moved_pose[:3, 3] - pose[:3, 3]) / step
        angular = pin.log3(moved_pose[:3, :3] @ pose[:3, :3].T) / step  # in the cell frame
        np.testing.assert_allclose(jacobian[:3, joint], linear, atol=1e-5)
        np.testing.assert_allclose(jacobian[3:, joint], angular, atol=1e-5)
    np.testing.assert_allclose(jacobian[:, 5], 0.0)  # the gripper does not move the gripping point
