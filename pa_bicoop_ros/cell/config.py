"""The cell file (config/cell.yaml) loaded into typed, validated objects.

A cell is what calibration of a real rig produces and what the simulator is built from: both arms'
base poses in the cell frame C_bc, the joint limits, each arm's servo calibration, the RGB-D
cameras, the workspace the policy sees, and the safety limits every command of the cell is held
to. Every problem is a `ConfigError` naming file and key.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pa_bicoop_ros.cell.servo_calibration import SERVO_RANGE_DEG, ServoCalibration
from pa_bicoop_ros.configuration import ConfigError, ConfigNode
from pa_bicoop_ros.geometry.camera import PinholeIntrinsics
from pa_bicoop_ros.geometry.se3 import transform_from_pose
from pa_bicoop_ros.resources import default_cell_file, share_directory

# The joints of one arm, in the order every per-arm vector of the project uses.
ARM_JOINTS = ("arm_joint1", "arm_joint2", "arm_joint3", "arm_joint4", "arm_joint5", "grip_joint")
ARM_SIDES = ("left", "right")
GRIPPER_INDEX = ARM_JOINTS.index("grip_joint")

_QUATERNION_NORM_TOLERANCE = 1e-3


@dataclass(frozen=True)
class JointLimit:
    lower: float
    upper: float
    velocity: float
    acceleration: float
    jerk: float


@dataclass(frozen=True, eq=False)
class ArmConfig:
    side: str
    prefix: str
    base_pose: np.ndarray  # 4x4, the arm's base_link in the cell frame
    servo_calibration: dict[str, ServoCalibration]
    # Measured geometry (`pa-bicoop calibrate arm`); None: the URDF's. The shoulder axis's height
    # above base_link, the gripping point's distance past the wrist-pitch axis.
    shoulder_height_m: float | None = None
    tool_offset_m: float | None = None

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The arm's names on /joint_states, e.g. left_arm_joint1 .. left_grip_joint."""
        return tuple(self.prefix + joint for joint in ARM_JOINTS)

    def frame(self, link: str) -> str:
        """Name of one of the arm's URDF links in the two-arm cell model, e.g. left_tool."""
        return self.prefix + link


@dataclass(frozen=True)
class CameraTopics:
    color: str
    depth: str
    camera_info: str


@dataclass(frozen=True, eq=False)
class CameraConfig:
    name: str
    topics: CameraTopics
    intrinsics: PinholeIntrinsics
    depth_range: tuple[float, float]
    pose_in_cell: np.ndarray  # 4x4, the optical frame (z forward, x right, y down) in the cell frame


@dataclass(frozen=True, eq=False)
class WorkspaceBounds:
    minimum: np.ndarray
    maximum: np.ndarray

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Which of the (..., 3) points lie inside the bounds (boundary included)."""
        points = np.asarray(points)
        return np.all((points >= self.minimum) & (points <= self.maximum), axis=-1)

    @property
    def size(self) -> np.ndarray:
        return self.maximum - self.minimum

    def encloses(self, other: "WorkspaceBounds") -> bool:
        """Whether `other` lies inside these bounds (touching them included)."""
        return bool(np.all(other.minimum >= self.minimum) and np.all(other.maximum <= self.maximum))


@dataclass(frozen=True, eq=False)
class SafetyConfig:
    """The cell file's `safety:` section, the one source of both safety layers' limits (control/safety.py).

    trajectory_node checks every sample of a planned motion against them, the driver every command.
    """

    workspace: WorkspaceBounds  # the tools stay inside; it lies inside the policy's scene box
    max_step_rad: tuple[float, ...]  # per control period, one per ARM_JOINTS entry
    limit_tolerance_rad: float  # beyond a joint limit by less: clamped; by more: refused
    dynamics_margin: float  # velocity, acceleration and jerk may exceed the cell's limits by this fraction
    min_arm_distance_m: float  # between any link capsule of one arm and any of the other
    tool_floor_margin_m: float  # the tools stay this high above the table
    gripper_radius_m: float  # the capsule covering the fingers
    joint_state_timeout_s: float  # older joint states: hold
    command_timeout_s: float  # an older newest command: hold


@dataclass(frozen=True, eq=False)
class CellConfig:
    name: str
    source: Path
    urdf_path: Path
    arms: dict[str, ArmConfig]
    joint_limits: tuple[JointLimit, ...]  # one per ARM_JOINTS entry, shared by both arms
    home: np.ndarray  # (6,) joint configuration of one arm
    cameras: dict[str, CameraConfig]
    workspace: WorkspaceBounds  # the policy's scene box: its point cloud crop and virtual views
    safety: SafetyConfig
    lower_limits: np.ndarray = field(init=False)
    upper_limits: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "lower_limits", np.array([l.lower for l in self.joint_limits]))
        object.__setattr__(self, "upper_limits", np.array([l.upper for l in self.joint_limits]))

    @property
    def joint_names(self) -> tuple[str, ...]:
        """All twelve joint names, left arm first: the order of the cell's joint vectors."""
        return self.arms["left"].joint_names + self.arms["right"].joint_names


def load_cell(file: str | Path | None = None) -> CellConfig:
    """Load and validate a cell file (the shipped config/cell.yaml when none is given)."""
    path = Path(file) if file is not None else default_cell_file()
    root = ConfigNode.from_file(path)
    name = root.string("name")
    urdf_path = _resolve_urdf(root, path)
    limits_node = root.child("joint_limits")
    joint_limits = tuple(_read_joint_limit(limits_node.child(joint)) for joint in ARM_JOINTS)
    limits_node.finish()

    arms_node = root.child("arms")
    arms = {side: _read_arm(arms_node.child(side), side, joint_limits) for side in ARM_SIDES}
    arms_node.finish()
    if arms["left"].prefix == arms["right"].prefix:
        raise arms_node.error("right.prefix", "both arms have the same joint-name prefix")

    home = root.vector("home", len(ARM_JOINTS))
    lower = np.array([l.lower for l in joint_limits])
    upper = np.array([l.upper for l in joint_limits])
    if np.any(home < lower) or np.any(home > upper):
        raise root.error("home", f"{home.tolist()} is outside the joint limits")

    cameras_node = root.child("cameras")
    cameras = {name_: _read_camera(node, name_) for name_, node in cameras_node.children()}
    if not cameras:
        raise root.error("cameras", "at least one camera is required")

    workspace = _read_workspace(root.child("workspace"))
    safety = _read_safety(root.child("safety"), workspace)
    root.finish()
    return CellConfig(
        name=name,
        source=path,
        urdf_path=urdf_path,
        arms=arms,
        joint_limits=joint_limits,
        home=home,
        cameras=cameras,
        workspace=workspace,
        safety=safety,
    )


def _resolve_urdf(root: ConfigNode, cell_file: Path) -> Path:
    """An absolute path, or one relative to the cell file's folder, else to the package share root."""
    relative = Path(root.string("urdf"))
    candidates = [relative] if relative.is_absolute() else [
        cell_file.parent / relative,
        share_directory() / relative,
    ]
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise root.error("urdf", f"no such file: {', '.join(str(c) for c in candidates)}")


def _read_pose(node: ConfigNode) -> np.ndarray:
    xyz = node.vector("xyz", 3)
    quat = node.vector("quat_xyzw", 4)
    norm = float(np.linalg.norm(quat))
    if abs(norm - 1.0) > _QUATERNION_NORM_TOLERANCE:
        raise node.error("quat_xyzw", f"must be a unit quaternion (x y z w), its norm is {norm:.6g}")
    node.finish()
    return transform_from_pose(xyz, quat / norm)


def _read_joint_limit(node: ConfigNode) -> JointLimit:
    limit = JointLimit(
        lower=node.number("lower"),
        upper=node.number("upper"),
        velocity=node.number("velocity", positive=True),
        acceleration=node.number("acceleration", positive=True),
        jerk=node.number("jerk", positive=True),
    )
    if limit.lower >= limit.upper:
        raise node.error("upper", f"must be above lower ({limit.lower:g}), got {limit.upper:g}")
    node.finish()
    return limit


def _read_arm(node: ConfigNode, side: str, joint_limits: tuple[JointLimit, ...]) -> ArmConfig:
    prefix = node.string("prefix")
    base_pose = _read_pose(node.child("base_pose"))
    calibration_node = node.child("servo_calibration")
    calibration = {}
    for joint, limit in zip(ARM_JOINTS, joint_limits):
        calibration[joint] = _read_servo_calibration(calibration_node.child(joint), joint, limit)
    calibration_node.finish()
    geometry = {}
    if node.has("geometry"):
        geometry_node = node.child("geometry")
        geometry = {key: geometry_node.number(key, positive=True)
                    for key in ("shoulder_height_m", "tool_offset_m") if geometry_node.has(key)}
        geometry_node.finish()
    node.finish()
    return ArmConfig(side=side, prefix=prefix, base_pose=base_pose, servo_calibration=calibration, **geometry)


def _read_servo_calibration(node: ConfigNode, joint: str, limit: JointLimit) -> ServoCalibration:
    sign = node.integer("sign")
    if sign not in (-1, 1):
        raise node.error("sign", f"must be 1 or -1, got {sign}")
    calibration = ServoCalibration(
        sign=sign, zero_deg=node.number("zero_deg"), gain=node.number("gain", 1.0, positive=True)
    )
    node.finish()
    # The joint limits must map into what the servo can reach, or a limit-respecting command could
    # still ask a servo for an angle it cannot take.
    low, high = sorted(calibration.joint_to_servo_deg(np.array([limit.lower, limit.upper])))
    servo_low, servo_high = SERVO_RANGE_DEG[joint]
    if low < servo_low - 1e-6 or high > servo_high + 1e-6:
        raise ConfigError(
            node.source,
            node.path,
            f"joint limits [{limit.lower:g}, {limit.upper:g}] rad map to servo angles "
            f"[{low:.2f}, {high:.2f}] deg, outside the servo's range [{servo_low:g}, {servo_high:g}]; "
            f"narrow joint_limits.{joint} or fix the calibration",
        )
    return calibration


def _read_camera(node: ConfigNode, name: str) -> CameraConfig:
    topics_node = node.child("topics")
    topics = CameraTopics(
        color=topics_node.string("color"),
        depth=topics_node.string("depth"),
        camera_info=topics_node.string("camera_info"),
    )
    topics_node.finish()
    width = node.integer("width", minimum=1)
    height = node.integer("height", minimum=1)
    k = node.child("intrinsics")
    intrinsics = PinholeIntrinsics(
        fx=k.number("fx", positive=True),
        fy=k.number("fy", positive=True),
        cx=k.number("cx"),
        cy=k.number("cy"),
        width=width,
        height=height,
    )
    k.finish()
    near, far = node.vector("depth_range", 2)
    if not 0 < near < far:
        raise node.error("depth_range", f"expected 0 < near < far, got [{near:g}, {far:g}]")
    pose = _read_pose(node.child("pose_in_cell"))
    node.finish()
    return CameraConfig(
        name=name,
        topics=topics,
        intrinsics=intrinsics,
        depth_range=(float(near), float(far)),
        pose_in_cell=pose,
    )


def _read_workspace(node: ConfigNode) -> WorkspaceBounds:
    minimum = node.vector("min", 3)
    maximum = node.vector("max", 3)
    if np.any(maximum <= minimum):
        raise node.error("max", f"must exceed min on every axis: min {minimum.tolist()}, max {maximum.tolist()}")
    node.finish()
    return WorkspaceBounds(minimum=minimum, maximum=maximum)


def _read_safety(node: ConfigNode, scene: WorkspaceBounds) -> SafetyConfig:
    workspace_node = node.child("workspace")
    workspace = _read_workspace(workspace_node)
    if not scene.encloses(workspace):
        # Outside the scene box the policy sees nothing: it could never have put a tool there.
        raise node.error(
            "workspace", f"must lie inside the scene box (workspace: min {scene.minimum.tolist()}, max {scene.maximum.tolist()}), "
            f"got min {workspace.minimum.tolist()}, max {workspace.maximum.tolist()}")
    max_step = node.vector("max_step_rad", len(ARM_JOINTS))
    if np.any(max_step <= 0):
        raise node.error("max_step_rad", f"every step must be positive, got {max_step.tolist()}")
    safety = SafetyConfig(
        workspace=workspace,
        max_step_rad=tuple(float(step) for step in max_step),
        limit_tolerance_rad=node.number("limit_tolerance_rad", minimum=0.0),
        dynamics_margin=node.number("dynamics_margin", minimum=0.0),
        min_arm_distance_m=node.number("min_arm_distance_m", minimum=0.0),
        tool_floor_margin_m=node.number("tool_floor_margin_m", minimum=0.0),
        gripper_radius_m=node.number("gripper_radius_m", positive=True),
        joint_state_timeout_s=node.number("joint_state_timeout_s", positive=True),
        command_timeout_s=node.number("command_timeout_s", positive=True),
    )
    node.finish()
    return safety
