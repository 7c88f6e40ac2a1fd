"""The cell file: the shipped default loads, and every kind of malformed file is refused by key."""

import copy
from pathlib import Path

import numpy as np
import pytest
import yaml

from pa_bicoop_ros.cell import ARM_JOINTS, ServoCalibration, load_cell
from pa_bicoop_ros.configuration import ConfigError
from pa_bicoop_ros.resources import default_cell_file

DEFAULT = yaml.safe_load(default_cell_file().read_text())


def write_cell(tmp_path: Path, edit) -> Path:
    data = copy.deepcopy(DEFAULT)
    edit(data)
    path = tmp_path / "cell.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_default_cell_loads_with_its_values():
    cell = load_cell()
    assert cell.name == "dofbot_pair"
    assert cell.joint_names[:6] == tuple(f"left_{j}" for j in ARM_JOINTS)
    assert cell.joint_names[6:] == tuple(f"right_{j}" for j in ARM_JOINTS)
    np.testing.assert_allclose(cell.arms["left"].base_pose[:3, 3], [0.0, 0.16, 0.0])
    np.testing.assert_allclose(cell.arms["right"].base_pose[:3, 3], [0.0, -0.16, 0.0])
    front = cell.cameras["front"]
    assert (front.intrinsics.width, front.intrinsics.height) == (1280, 720)
    assert front.topics.color == "/camera/color/image_raw"
    # The default camera looks back at the arms: its optical axis points towards -x and down.
    optical_axis = front.pose_in_cell[:3, 2]
    assert optical_axis[0] < -0.5 and optical_axis[2] < -0.3
    np.testing.assert_allclose(front.pose_in_cell[:3, :3] @ front.pose_in_cell[:3, :3].T, np.eye(3), atol=1e-6)
    assert cell.workspace.contains(np.array([0.2, 0.0, 0.1]))
    assert not cell.workspace.contains(np.array([0.2, 0.0, 0.9]))
    assert cell.joint_limits[ARM_JOINTS.index("grip_joint")].velocity == 2.0
    # The safety box is its own, inside the policy's scene box (here it starts at the table top).
    assert cell.workspace.encloses(cell.safety.workspace) and cell.safety.workspace.minimum[2] == 0.0
    assert cell.safety.max_step_rad == (0.05, 0.05, 0.05, 0.05, 0.05, 0.1)


def test_servo_calibration_maps_both_ways():
    gripper = ServoCalibration(sign=1, zero_deg=0.0, gain=170 / 90)
    assert gripper.joint_to_servo_deg(np.pi / 2) == pytest.approx(170.0)
    shoulder = ServoCalibration(sign=-1, zero_deg=92.0)
    assert shoulder.joint_to_servo_deg(np.radians(30.0)) == pytest.approx(62.0)
    angles = np.linspace(-1.5, 1.5, 7)
    np.testing.assert_allclose(shoulder.servo_deg_to_joint(shoulder.joint_to_servo_deg(angles)), angles)
    with pytest.raises(ValueError, match="sign"):
        ServoCalibration(sign=2, zero_deg=90.0)


def _set(path: str, value):
    def edit(data):
        *parents, last = path.split(".")
        node = data
        for key in parents:
            node = node[key]
        node[last] = value
    return edit


def _delete(path: str):
    def edit(data):
        *parents, last = path.split(".")
        node = data
        for key in parents:
            node = node[key]
        del node[last]
    return edit


@pytest.mark.parametrize(
    ("edit", "key", "message"),
    [
        (_delete("arms.left.base_pose"), "arms.left.base_pose", "required key is missing"),
        (_set("arms.left.base_pose.xyz", [0.0, 0.1]), "arms.left.base_pose.xyz", "list of 3 numbers"),
        (_set("arms.right.base_pose.quat_xyzw", [0, 0, 0, 2]), "arms.right.base_pose.quat_xyzw", "unit quaternion"),
        (_set("arms.left.servo_calibration.arm_joint2.sign", 0), "arms.left.servo_calibration.arm_joint2.sign",
         "1 or -1"),
        (_set("arms.left.servo_calibration.arm_joint2.zero_deg", 80.0), "arms.left.servo_calibration.arm_joint2",
         "outside the servo's range"),
        (_set("joint_limits.arm_joint3.velocity", -1.0), "joint_limits.arm_joint3.velocity", "must be positive"),
        (_set("joint_limits.arm_joint3.upper", -2.0), "joint_limits.arm_joint3.upper", "must be above lower"),
        (_set("joint_limits.arm_joint1.jerk", "fast"), "joint_limits.arm_joint1.jerk", "finite number"),
        (_set("joint_limits.arm_joint1.jerk_limit", 3.0), "joint_limits.arm_joint1", "unknown key(s): jerk_limit"),
        (_set("home", [0.0, 0.0, 0.0, 0.0, 0.0, 3.0]), "home", "outside the joint limits"),
        (_set("cameras.front.intrinsics.fx", 0.0), "cameras.front.intrinsics.fx", "must be positive"),
        (_set("cameras.front.depth_range", [2.0, 0.5]), "cameras.front.depth_range", "near < far"),
        (_set("cameras.front.width", 12.5), "cameras.front.width", "integer"),
        (_set("workspace.max", [0.1, 0.1, -1.0]), "workspace.max", "must exceed min"),
        (_set("arms.right.prefix", "left_"), "arms.right.prefix", "same joint-name prefix"),
        (_set("urdf", "urdf/missing.urdf"), "urdf", "no such file"),
        (_set("camera", {}), "", "unknown key(s): camera"),
        (_delete("safety"), "safety", "required key is missing"),
        (_delete("safety.command_timeout_s"), "safety.command_timeout_s", "required key is missing"),
        (_set("safety.gripper_radius_m", 0.0), "safety.gripper_radius_m", "must be positive"),
        (_set("safety.min_arm_distance_m", -0.01), "safety.min_arm_distance_m", "must be >= 0"),
        (_set("safety.max_step_rad", [0.05] * 5), "safety.max_step_rad", "list of 6 numbers"),
        (_set("safety.max_step_rad", [0.05] * 5 + [0.0]), "safety.max_step_rad.5", "must be positive, got 0"),
        (_set("safety.workspace.max", [0.48, 0.36, 0.7]), "safety.workspace", "must lie inside the scene box"),
        (_set("safety.workspace.min", [-0.2, -0.36, 0.0]), "safety.workspace", "must lie inside the scene box"),
        (_set("safety.step_rad", 0.1), "safety", "unknown key(s): step_rad"),
        (_set("arms.left.geometry", {"tool_offset": 0.1}), "arms.left.geometry", "unknown key(s): tool_offset"),
        (_set("arms.left.geometry", {"tool_offset_m": -0.1}), "arms.left.geometry.tool_offset_m", "must be positive"),
        (_set("arms.left.prefix", 5), "arms.left.prefix", "expected a non-empty string, got int 5"),
        (_set("cameras.front.topics.color", ""), "cameras.front.topics.color", "non-empty string"),
        (_set("arms.left.servo_calibration.arm_joint1.sign", True), "arms.left.servo_calibration.arm_joint1.sign",
         "expected an integer"),
        (_set("safety.command_timeout_s", "0.2"), "safety.command_timeout_s", "expected a finite number, got str"),
        (_set("cameras.front.height", 0), "cameras.front.height", "must be >= 1, got 0"),
        (_set("cameras", {}), "cameras", "at least one camera"),
        (_set("cameras.front", [1, 2]), "cameras.front", "expected a mapping, got a list of 2"),
    ],
)
def test_malformed_cell_is_refused_naming_file_and_key(tmp_path, edit, key, message):
    path = write_cell(tmp_path, edit)
    with pytest.raises(ConfigError) as caught:
        load_cell(path)
    assert caught.value.source == str(path)
    assert caught.value.key == key
    assert message in str(caught.value)
    assert str(path) in str(caught.value)


def test_invalid_yaml_names_the_line(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("name: x\narms: [unclosed\n")
    with pytest.raises(ConfigError, match=r"not valid YAML at line \d+"):
        load_cell(path)


def test_missing_and_empty_files_are_refused(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_cell(tmp_path / "nope.yaml")
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    with pytest.raises(ConfigError, match="empty"):
        load_cell(empty)
    listing = tmp_path / "list.yaml"
    listing.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="expected a mapping"):
        load_cell(listing)
