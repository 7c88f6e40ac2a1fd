"""The generated MuJoCo cell: same kinematics as Pinocchio, servos that track, fingers, table, GL errors."""

import numpy as np
import pytest

import pa_bicoop_ros.sim  # noqa: F401  (sets the MUJOCO_GL default before mujoco is imported)
import mujoco

from pa_bicoop_ros.cell import ARM_JOINTS, ARM_SIDES
from pa_bicoop_ros.kinematics.cell_model import CellKinematics
from pa_bicoop_ros.sim.mjcf import FingerGeometry, finger_joint_name
from pa_bicoop_ros.sim.rendering import CameraRenderer, RenderingUnavailable
from pa_bicoop_ros.sim.simulation import CellSimulation, compile_cell_model


@pytest.fixture(scope="module")
def model(cell):
    return compile_cell_model(cell)


def test_tool_sites_match_pinocchio_forward_kinematics(cell, model):
    kinematics = CellKinematics(cell)
    sim = CellSimulation(cell, model)
    rng = np.random.default_rng(7)
    qpos = [model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)] for n in cell.joint_names]
    worst_position, worst_rotation = 0.0, 0.0
    for _ in range(40):
        q = rng.uniform(cell.lower_limits, cell.upper_limits, size=(2, len(ARM_JOINTS)))
        sim.data.qpos[qpos] = q.reshape(-1)
        mujoco.mj_kinematics(model, sim.data)
        expected = kinematics.tool_poses(q[0], q[1])
        for side in ARM_SIDES:
            pose = sim.tool_pose(side)
            worst_position = max(worst_position, float(np.linalg.norm(pose[:3, 3] - expected[side][:3, 3])))
            worst_rotation = max(worst_rotation, float(np.abs(pose[:3, :3] - expected[side][:3, :3]).max()))
    assert worst_position < 1e-3
    assert worst_rotation < 1e-6


def test_every_joint_has_a_position_servo_within_the_cell_limits(cell, model):
    for name, lower, upper in zip(cell.joint_names, np.tile(cell.lower_limits, 2), np.tile(cell.upper_limits, 2)):
        joint = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        actuator = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
        assert model.actuator_trnid[actuator, 0] == joint
        np.testing.assert_allclose(model.jnt_range[joint], [lower, upper])
        np.testing.assert_allclose(model.actuator_ctrlrange[actuator], [lower, upper])
        assert model.actuator_gainprm[actuator, 0] > 0 and model.actuator_biasprm[actuator, 2] < 0  # kp, -kv


def test_shoulder_servo_responds_within_its_time_constant_without_ringing(cell, model):
    sim = CellSimulation(cell, model)
    command = np.tile(cell.home, 2)
    shoulder = cell.joint_names.index("left_arm_joint2")
    command[shoulder] += 0.02
    sim.command(command)
    trace = []
    for _ in range(25):  # 0.5 s
        sim.step()
        trace.append(sim.joint_positions()[shoulder])
    trace = np.array(trace) - cell.home[1]
    assert trace[2] >= 0.63 * 0.02  # 63 % within 60 ms (documented: about 34 ms)
    assert trace.max() <= 1.05 * 0.02
    assert abs(trace[-1] - 0.02) < 2e-4


def test_arms_hold_an_outstretched_pose_against_gravity(cell, model):
    sim = CellSimulation(cell, model)
    pose = np.array([0.3, 1.0, 0.6, 0.4, 0.5, 0.0])
    command = np.concatenate([pose, pose * [-1, 1, 1, 1, 1, 1]])
    sim.command(command)
    for _ in range(75):
        sim.step()
    np.testing.assert_allclose(sim.joint_positions(), command, atol=2e-3)


def test_fingers_close_as_the_gripper_joint_closes(cell, model):
    sim = CellSimulation(cell, model)
    fingers = FingerGeometry()
    gap_joints = [
        model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT,
                                            finger_joint_name("left_", f))] for f in "ab"
    ]
    command = np.tile(cell.home, 2)
    command[cell.joint_names.index("left_grip_joint")] = cell.upper_limits[-1]
    sim.command(command)
    for _ in range(40):
        sim.step()
    slides = sim.data.qpos[gap_joints]
    np.testing.assert_allclose(slides, fingers.travel, atol=5e-4)
    right_slides = [model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT,
                                                        finger_joint_name("right_", f))] for f in "ab"]
    np.testing.assert_allclose(sim.data.qpos[right_slides], 0.0, atol=5e-4)  # the open right gripper stays open


def test_table_top_is_the_cell_frame_z_zero_under_the_workspace(cell, model):
    table = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "table")
    assert model.geom_pos[table, 2] + model.geom_size[table, 2] == pytest.approx(0.0, abs=1e-12)
    half = model.geom_size[table, :2]
    centre = model.geom_pos[table, :2]
    assert np.all(centre - half <= cell.workspace.minimum[:2]) and np.all(centre + half >= cell.workspace.maximum[:2])
    assert model.vis.quality.shadowsize == 0


def test_rendering_without_a_headless_backend_names_egl_and_osmesa(cell, model, monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "glfw")
    with pytest.raises(RenderingUnavailable, match="egl.*osmesa"):
        CameraRenderer(model, cell.cameras["front"])
