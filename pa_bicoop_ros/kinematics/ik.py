"""Inverse kinematics of one 5-DoF DoFbot arm: position plus the orientation the arm can reach.

The chain (urdf/dofbot.urdf, read back from the cell's Pinocchio model) is base yaw (z), three
pitch joints (y) and a wrist roll (z) about the tool's approach axis, every link offset along the
arm axis. So with theta = q2 + q3 + q4 and psi = q5 the tool rotation in the arm's joint1 frame
is Rz(q1) Ry(theta) Rz(psi): the base joint fixes the arm's vertical plane, and inside it the arm
controls the approach axis's pitch and the roll about it, never the yaw out of the plane.

Reachable orientation (the rule `reachable_pose` applies to a requested 6-DoF pose): the arm's
plane is the plane through the base (joint1) axis and the target position. The requested
approach axis (tool z) is replaced by its projection onto that plane, and the whole tool frame is
carried along by the shortest rotation that does it (a swing, no twist about the axis), which
keeps the roll the request asked for. This is the nearest reachable rotation (geodesic angle): a
rotation by an angle g moves the approach axis by at most g, and the swing turns it by exactly
the angle to the plane, which every reachable rotation must cover. An approach axis exactly
perpendicular to the plane has no projection; it becomes straight down along the base axis (a
top-down grasp). A target on the base axis has no plane of its own: the plane then follows the
requested approach axis, or the current base angle.

Solving is closed form: the plane gives q1 (forward, or turned by pi and reaching backwards),
the approach pitch gives the wrist centre, a two-link triangle gives q2, q3 (elbow either way),
then q4 = theta - q2 - q3 and q5 = psi. Every candidate inside the joint limits is kept and the
one nearest the current joints wins, so a result is deterministic and moves the arm least.
Residuals are measured with the Pinocchio forward kinematics, independently of the solve.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from pa_bicoop_ros.cell.config import ARM_JOINTS
from pa_bicoop_ros.geometry.se3 import invert
from pa_bicoop_ros.kinematics.cell_model import CellKinematics

IK_JOINTS = ARM_JOINTS[:5]  # the gripper is commanded separately, never solved for

# The joint types (Pinocchio short names) of arm_joint1..5 that the closed form is written for.
_CHAIN_JOINT_TYPES = ("JointModelRZ", "JointModelRY", "JointModelRY", "JointModelRY", "JointModelRZ")
_STRUCTURE_TOLERANCE = 1e-9  # metres / matrix entries: placements must be pure offsets along z
_LIMIT_TOLERANCE = 1e-9  # radians a closed-form angle may stray past a limit through rounding
_ON_AXIS_TOLERANCE = 1e-9  # metres (target) or unit-vector length (approach axis) taken as zero
_ROTATION_TOLERANCE = 1e-6  # how far a target's rotation block may be from orthonormal

# The two-finger gripper grasps the same way turned by pi about its approach axis (the tool z axis):
# a tool pose T and T @ HALF_TURN_ABOUT_APPROACH are one grasp.
HALF_TURN_ABOUT_APPROACH = np.diag([-1.0, -1.0, 1.0, 1.0])

_BOTTOM_ROW = np.array([0.0, 0.0, 0.0, 1.0])
_IDENTITY = np.eye(3)

# Candidate branches: base forward (+1) or turned by pi reaching backwards (-1); elbow sign.
_BASE_BRANCH = np.array([1.0, 1.0, -1.0, -1.0])
_ELBOW_BRANCH = np.array([1.0, -1.0, 1.0, -1.0])


@dataclass(frozen=True, eq=False)
class IKResult:
    """The outcome of one solve. On failure `q` is None and `reason` says why."""

    success: bool
    q: np.ndarray | None  # (6,) ARM_JOINTS order; the gripper copied unchanged from the current joints
    position_error_m: float  # |FK position - target position|
    orientation_error_deg: float  # angle between FK rotation and the reachable target rotation
    unreachable_orientation_deg: float  # angle between requested and reachable rotation (not an error)
    reason: str = ""
    # Failed on the wrist roll's range alone (some branch has every other joint inside its limits):
    # the same grasp turned by pi about the approach axis differs in that joint only.
    wrist_roll_out_of_range: bool = False


@dataclass(frozen=True, eq=False)
class ArmChain:
    """The dimensions of one arm's chain as the cell's Pinocchio model has them."""

    T_cell_joint1: np.ndarray  # 4x4, joint1's frame at q1 = 0 in the cell (base pose included)
    T_joint1_cell: np.ndarray  # its inverse, kept to map every target into the arm's frame
    shoulder_height: float  # joint1 -> joint2 (shoulder pitch), along z
    upper_arm: float  # joint2 -> joint3
    forearm: float  # joint3 -> joint4
    wrist_to_tool: float  # joint4 -> joint5 -> tool frame
    lower: np.ndarray  # (5,) position limits of IK_JOINTS
    upper: np.ndarray

    def limit_margin(self, q: np.ndarray) -> float:
        """How far (rad) the arm joints of `q` (IK_JOINTS first) stay inside their nearest limit."""
        q = np.asarray(q, dtype=np.float64)[: len(IK_JOINTS)]
        return float(np.min(np.minimum(q - self.lower, self.upper - q)))

    @classmethod
    def from_model(cls, kinematics: CellKinematics, side: str) -> ArmChain:
        """Read the chain off the model, refusing a model the closed form does not describe."""
        model = kinematics.model
        names = kinematics.cell.arms[side].joint_names[: len(IK_JOINTS)]
        joint_ids = kinematics.arm_joint_ids(side)[: len(IK_JOINTS)]
        for name, joint_id, expected in zip(names, joint_ids, _CHAIN_JOINT_TYPES):
            found = model.joints[joint_id].shortname()
            if found != expected:
                raise ValueError(f"{name}: the DoFbot IK needs a {expected} joint, the model has {found}")
        for name, joint_id, parent_id in zip(names[1:], joint_ids[1:], joint_ids[:-1]):
            if model.parents[joint_id] != parent_id:
                raise ValueError(f"{name}: the DoFbot IK needs it to follow the previous arm joint directly")
        offsets = [
            _axial_offset(name, model.jointPlacements[joint_id])
            for name, joint_id in zip(names[1:], joint_ids[1:])
        ]
        tool = model.frames[kinematics.tool_frame_ids[side]]
        if tool.parentJoint != joint_ids[-1]:
            raise ValueError(f"{tool.name}: the DoFbot IK needs the tool frame on {names[-1]}")
        tool_offset = _axial_offset(tool.name, tool.placement)
        limits = slice(0, len(IK_JOINTS))
        T_cell_joint1 = model.jointPlacements[joint_ids[0]].homogeneous.copy()
        return cls(
            T_cell_joint1=T_cell_joint1,
            T_joint1_cell=invert(T_cell_joint1),
            shoulder_height=offsets[0],
            upper_arm=offsets[1],
            forearm=offsets[2],
            wrist_to_tool=offsets[3] + tool_offset,
            lower=kinematics.cell.lower_limits[limits].copy(),
            upper=kinematics.cell.upper_limits[limits].copy(),
        )


@dataclass(frozen=True, eq=False)
class PlaneTarget:
    """A target seen from the arm's plane (the base turned to `angle`, not yet to a branch)."""

    angle: float  # azimuth of the plane in the joint1 frame
    reach: float  # target position along the plane's x axis
    height: float  # and along joint1's z axis
    pitch: float  # approach axis of the reachable rotation, from joint1's z towards the plane's x
    roll: float  # about the approach axis
    R_cell_reachable: np.ndarray  # the reachable rotation in the cell frame


@dataclass(frozen=True)
class IKTolerance:
    """Residuals above which a solve is refused (the closed form lands orders of magnitude below)."""

    position_m: float = 1e-4
    orientation_deg: float = 0.05


class ArmIK:
    """Closed-form IK of one arm of the cell, checked against the cell's Pinocchio model."""

    def __init__(self, kinematics: CellKinematics, side: str, tolerance: IKTolerance = IKTolerance()) -> None:
        self.kinematics = kinematics
        self.side = side
        self.tolerance = tolerance
        self.chain = ArmChain.from_model(kinematics, side)

    def reachable_pose(self, target: np.ndarray, q_current: np.ndarray) -> np.ndarray:
        """The target (4x4, cell frame) with its rotation replaced by the nearest reachable one."""
        target = _checked_pose(target)
        reachable = target.copy()
        reachable[:3, :3] = self._in_plane(target, _checked_arm_joints(q_current)[0]).R_cell_reachable
        return reachable

    def solve(self, target: np.ndarray, q_current: np.ndarray) -> IKResult:
        """Joints that put the tool at `target` (4x4, cell frame) with its reachable orientation.

        `q_current` (6,) is the arm's present configuration: the solution nearest it is chosen and
        its gripper value is carried over. Malformed input raises ValueError; an unreachable target
        is an unsuccessful IKResult with the reason.
        """
        target = _checked_pose(target)
        q_current = _checked_arm_joints(q_current)
        chain = self.chain
        plane = self._in_plane(target, q_current[0])
        unreachable_deg = _angle_deg(plane.R_cell_reachable.T @ target[:3, :3])
        a, b = chain.upper_arm, chain.forearm

        # Turning the base by pi mirrors the plane: reach and pitch change sign, roll gains pi.
        flipped = np.where(_BASE_BRANCH > 0, 0.0, math.pi)
        pitch = _BASE_BRANCH * plane.pitch
        wrist_x = _BASE_BRANCH * plane.reach - chain.wrist_to_tool * np.sin(pitch)
        wrist_z = plane.height - chain.shoulder_height - chain.wrist_to_tool * np.cos(pitch)
        wrist_distance = math.hypot(wrist_x[0], wrist_z[0])  # the same for both base branches
        cos_elbow = (wrist_distance**2 - a**2 - b**2) / (2 * a * b)
        if abs(cos_elbow) > 1 + _LIMIT_TOLERANCE:
            return _failure(
                unreachable_deg,
                f"out of reach: at approach pitch {math.degrees(plane.pitch):.1f} deg the wrist centre "
                f"is {wrist_distance:.4f} m from the shoulder, the links span "
                f"{abs(a - b):.4f} .. {a + b:.4f} m",
            )
        q1 = _wrap(plane.angle + flipped)
        q3 = _ELBOW_BRANCH * math.acos(min(1.0, max(-1.0, cos_elbow)))
        q2 = _wrap(np.arctan2(wrist_x, wrist_z) - np.arctan2(b * np.sin(q3), a + b * np.cos(q3)))
        q4 = _wrap(pitch - q2 - q3)
        # The wrist-roll range is under 2 pi wide: each roll has at most one value inside it.
        q5 = chain.lower[4] + np.mod(plane.roll + flipped - chain.lower[4], 2 * math.pi)
        candidates = np.stack([q1, q2, q3, q4, q5], axis=1)

        excess = np.maximum(chain.lower - candidates, candidates - chain.upper)  # > 0: outside a limit
        inside = np.all(excess <= _LIMIT_TOLERANCE, axis=1)
        if not inside.any():
            roll_alone = np.all(excess[:, :-1] <= _LIMIT_TOLERANCE, axis=1) & (excess[:, -1] > _LIMIT_TOLERANCE)
            return _failure(unreachable_deg, self._limit_reason(candidates, excess), bool(roll_alone.any()))
        distances = np.sum((candidates - q_current[: len(IK_JOINTS)]) ** 2, axis=1)
        best = int(np.argmin(np.where(inside, distances, np.inf)))
        q = np.append(np.clip(candidates[best], chain.lower, chain.upper), q_current[-1])

        # Checked on the Pinocchio model, so a closed-form slip can never reach the arm.
        reached = self.kinematics.tool_pose(self.side, q)
        position_error = float(np.linalg.norm(reached[:3, 3] - target[:3, 3]))
        orientation_error = _angle_deg(reached[:3, :3].T @ plane.R_cell_reachable)
        tolerance = self.tolerance
        if position_error > tolerance.position_m or orientation_error > tolerance.orientation_deg:
            return IKResult(
                False, None, position_error, orientation_error, unreachable_deg,
                f"residual {position_error * 1e3:.3g} mm / {orientation_error:.3g} deg on the model exceeds "
                f"the tolerance {tolerance.position_m * 1e3:g} mm / {tolerance.orientation_deg:g} deg",
            )
        return IKResult(True, q, position_error, orientation_error, unreachable_deg)

    def _in_plane(self, target: np.ndarray, current_base_angle: float) -> PlaneTarget:
        T_joint1_target = self.chain.T_joint1_cell @ target
        angle = _plane_angle(T_joint1_target, current_base_angle)
        to_plane = _rz(angle)
        R_plane_reachable, pitch, roll = _swing_into_plane(to_plane.T @ T_joint1_target[:3, :3])
        position = to_plane.T @ T_joint1_target[:3, 3]
        return PlaneTarget(
            angle=angle,
            reach=float(position[0]),
            height=float(position[2]),
            pitch=pitch,
            roll=roll,
            R_cell_reachable=self.chain.T_cell_joint1[:3, :3] @ to_plane @ R_plane_reachable,
        )

    def _limit_reason(self, candidates: np.ndarray, excess: np.ndarray) -> str:
        nearest = int(np.argmin(np.max(excess, axis=1)))
        joint = int(np.argmax(excess[nearest]))
        base = "forward" if _BASE_BRANCH[nearest] > 0 else "turned back"
        return (
            f"no solution within the joint limits: the nearest (base {base}) needs {IK_JOINTS[joint]} = "
            f"{candidates[nearest, joint]:.4f} rad, "
            f"limits [{self.chain.lower[joint]:g}, {self.chain.upper[joint]:g}]"
        )


def _plane_angle(T_joint1_target: np.ndarray, current_base_angle: float) -> float:
    """The azimuth of the arm's plane through the target, in the joint1 frame."""
    x, y = T_joint1_target[0, 3], T_joint1_target[1, 3]
    if math.hypot(x, y) > _ON_AXIS_TOLERANCE:
        return math.atan2(y, x)
    approach_x, approach_y = T_joint1_target[0, 2], T_joint1_target[1, 2]
    if math.hypot(approach_x, approach_y) > _ON_AXIS_TOLERANCE:
        return math.atan2(approach_y, approach_x)
    return float(current_base_angle)


def _swing_into_plane(R_plane_tool: np.ndarray) -> tuple[np.ndarray, float, float]:
    """The nearest reachable rotation (see the module docstring), its approach pitch and roll.

    `R_plane_tool` is the tool rotation in the arm-plane frame (x along the plane, z up): the
    reachable rotations are those whose approach axis has no y component, Ry(pitch) Rz(roll).
    """
    approach = R_plane_tool[:, 2]
    in_plane = math.hypot(approach[0], approach[2])
    if in_plane > _ON_AXIS_TOLERANCE:
        projected = np.array([approach[0] / in_plane, 0.0, approach[2] / in_plane])
    else:
        projected = np.array([0.0, 0.0, -1.0])
    cosine = float(approach @ projected)  # >= 0: a projection never turns the axis past 90 degrees
    # The rotation axis approach x projected (projected has no y), written out: np.cross is slow.
    ax, ay, az = approach
    px, pz = projected[0], projected[2]
    vx, vy, vz = ay * pz, az * px - ax * pz, -ay * px
    skew = np.array([[0.0, -vz, vy], [vz, 0.0, -vx], [-vy, vx, 0.0]])
    swing = np.eye(3) + skew + skew @ skew / (1.0 + cosine)  # Rodrigues' formula for the shortest rotation
    reachable = swing @ R_plane_tool
    pitch = math.atan2(projected[0], projected[2])
    # The y row of Ry(pitch) Rz(roll) is (sin roll, cos roll, 0).
    roll = math.atan2(reachable[1, 0], reachable[1, 1])
    return reachable, pitch, roll


def _axial_offset(name: str, placement: pin.SE3) -> float:
    """The length of a placement that must be a pure translation along the parent's z axis."""
    rotated = not np.allclose(placement.rotation, np.eye(3), atol=_STRUCTURE_TOLERANCE)
    if rotated or not np.allclose(placement.translation[:2], 0.0, atol=_STRUCTURE_TOLERANCE):
        raise ValueError(
            f"{name}: the DoFbot IK needs a pure offset along z, the model places it at "
            f"xyz {placement.translation.tolist()}" + (" with a rotation" if rotated else "")
        )
    return float(placement.translation[2])


def _failure(unreachable_deg: float, reason: str, wrist_roll_out_of_range: bool = False) -> IKResult:
    return IKResult(False, None, math.inf, math.inf, unreachable_deg, reason, wrist_roll_out_of_range)


def _checked_pose(target: np.ndarray) -> np.ndarray:
    target = np.asarray(target, dtype=np.float64)
    if target.shape != (4, 4):
        raise ValueError(f"IK target must be a 4x4 transform, got shape {target.shape}")
    if not np.all(np.isfinite(target)):
        raise ValueError("IK target must be finite")
    rotation = target[:3, :3]
    # Plain max-abs tests: np.allclose would cost more than the solve itself.
    bottom_row_ok = np.abs(target[3] - _BOTTOM_ROW).max() <= _ROTATION_TOLERANCE
    orthonormal = np.abs(rotation.T @ rotation - _IDENTITY).max() <= _ROTATION_TOLERANCE
    if not (bottom_row_ok and orthonormal) or np.linalg.det(rotation) < 0:
        raise ValueError("IK target must be a rigid transform (orthonormal rotation, last row 0 0 0 1)")
    return target


def _checked_arm_joints(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    if q.shape != (len(ARM_JOINTS),) or not np.all(np.isfinite(q)):
        raise ValueError(
            f"current joints must be {len(ARM_JOINTS)} finite values ({', '.join(ARM_JOINTS)}), "
            f"got {q.tolist()}"
        )
    return q


def _rz(angle: float) -> np.ndarray:
    return pin.rpy.rpyToMatrix(0.0, 0.0, angle)


def _wrap(angles: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi)."""
    return np.mod(angles + math.pi, 2 * math.pi) - math.pi


def _angle_deg(rotation: np.ndarray) -> float:
    return math.degrees(float(np.linalg.norm(pin.log3(rotation))))
