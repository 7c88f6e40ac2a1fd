"""The two-arm cell as one URDF, built from the single-arm URDF and the cell file.

One source of truth for kinematics: Pinocchio (control), MuJoCo (simulation) and the visualisers
all load this document. Each arm's links and joints get the arm's prefix (left_, right_), its base
is fixed to the `cell` root link at the calibrated base pose, and the cell's (possibly narrower)
joint limits replace the URDF's. An arm's measured geometry in the cell file (shoulder height,
tool offset: `pa-bicoop calibrate arm`) moves its shoulder joint and its tool point along the arm
axis to the measured distances.
"""

from __future__ import annotations

import copy
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from pa_bicoop_ros.cell.config import ARM_JOINTS, ARM_SIDES, ArmConfig, CellConfig
from pa_bicoop_ros.configuration import ConfigError
from pa_bicoop_ros.geometry.rotations import matrix_to_euler

CELL_ROOT_LINK = "cell"
_LIMIT_TOLERANCE = 1e-6
# The measured distances and the URDF joints they set: (the joint moved, the joint whose axis the
# distance is measured from; None: from base_link).
SHOULDER_JOINTS = ("arm_joint2", None)  # the shoulder axis's height above base_link
TOOL_JOINTS = ("tool_joint", "arm_joint4")  # the gripping point past the wrist-pitch axis


@dataclass(frozen=True)
class ArmUrdf:
    """The parsed single-arm URDF and the position limits it declares per joint."""

    robot: ET.Element
    position_limits: dict[str, tuple[float, float]]
    base_link: str


def read_arm_urdf(cell: CellConfig) -> ArmUrdf:
    try:
        robot = ET.parse(cell.urdf_path).getroot()
    except ET.ParseError as error:
        raise ConfigError(str(cell.urdf_path), "", f"not a valid URDF: {error}") from None
    joints = {joint.get("name"): joint for joint in robot.findall("joint")}
    limits = {}
    for name in ARM_JOINTS:
        limit = joints[name].find("limit") if name in joints else None
        if limit is None:
            raise ConfigError(str(cell.urdf_path), name, "the arm URDF must declare this joint with a <limit>")
        limits[name] = (float(limit.get("lower")), float(limit.get("upper")))
    children = {joint.find("child").get("link") for joint in robot.findall("joint")}
    roots = [link.get("name") for link in robot.findall("link") if link.get("name") not in children]
    if len(roots) != 1:
        raise ConfigError(str(cell.urdf_path), "", f"expected one root link, found {roots}")
    return ArmUrdf(robot=robot, position_limits=limits, base_link=roots[0])


def build_cell_urdf(cell: CellConfig) -> str:
    """The URDF text of the whole cell: root link `cell` and both prefixed arms."""
    arm = read_arm_urdf(cell)
    _check_limits_narrow_the_urdf(cell, arm)
    cell_robot = ET.Element("robot", name=cell.name)
    ET.SubElement(cell_robot, "link", name=CELL_ROOT_LINK)
    for side in ARM_SIDES:
        arm_config = cell.arms[side]
        prefix = arm_config.prefix
        base_joint = ET.SubElement(cell_robot, "joint", name=f"{prefix}base_joint", type="fixed")
        ET.SubElement(base_joint, "parent", link=CELL_ROOT_LINK)
        ET.SubElement(base_joint, "child", link=prefix + arm.base_link)
        ET.SubElement(base_joint, "origin", **_origin_attributes(arm_config.base_pose))
        offsets = _measured_offsets(arm, arm_config, cell)
        for element in arm.robot:
            if element.tag in ("link", "joint"):
                prefixed = _prefixed(element, prefix, cell)
                if element.get("name") in offsets:
                    prefixed.find("origin").set("xyz", f"0 0 {offsets[element.get('name')]!r}")
                cell_robot.append(prefixed)
    ET.indent(cell_robot)
    return ET.tostring(cell_robot, encoding="unicode")


def _measured_offsets(arm: ArmUrdf, arm_config: ArmConfig, cell: CellConfig) -> dict[str, float]:
    """URDF joint -> the z offset of its origin that puts it at the cell file's measured distance."""
    offsets = {}
    joints = {joint.get("name"): joint for joint in arm.robot.findall("joint")}
    for (moved, reference), distance, key in ((SHOULDER_JOINTS, arm_config.shoulder_height_m, "shoulder_height_m"),
                                              (TOOL_JOINTS, arm_config.tool_offset_m, "tool_offset_m")):
        if distance is None:
            continue
        # The joints from the moved one up to the reference, every origin on the arm axis (z).
        carrying = {joint.find("child").get("link"): joint for joint in joints.values()}
        chain, joint = [], joints.get(moved)
        while joint is not None and joint.get("name") != reference:
            chain.append(joint)
            joint = carrying.get(joint.find("parent").get("link"))
        if not chain or (reference is not None and joint is None):
            raise ConfigError(str(cell.urdf_path), moved,
                              f"{key}: no joint chain from {reference or 'base_link'} to {moved}")
        for joint in chain:
            origin = joint.find("origin")
            if origin is None or _floats(origin, "xyz")[:2] != [0, 0] or any(_floats(origin, "rpy")):
                raise ConfigError(str(cell.urdf_path), joint.get("name"),
                                  f"{key} needs the joints from {reference or 'base_link'} to {moved} offset "
                                  "along z only")
        fixed = sum(_floats(joint.find("origin"), "xyz")[2] for joint in chain[1:])
        offsets[moved] = distance - fixed
        if offsets[moved] <= 0:
            raise ConfigError(str(cell.source), f"arms.{arm_config.side}.geometry.{key}",
                              f"{distance:g} m is not beyond the URDF's fixed part of it ({fixed:g} m)")
    return offsets


def _floats(origin: ET.Element, key: str) -> list[float]:
    return [float(value) for value in origin.get(key, "0 0 0").split()]


def _check_limits_narrow_the_urdf(cell: CellConfig, arm: ArmUrdf) -> None:
    for name, limit in zip(ARM_JOINTS, cell.joint_limits):
        lower, upper = arm.position_limits[name]
        if limit.lower < lower - _LIMIT_TOLERANCE or limit.upper > upper + _LIMIT_TOLERANCE:
            raise ConfigError(
                str(cell.source),
                f"joint_limits.{name}",
                f"[{limit.lower:g}, {limit.upper:g}] widens the URDF's [{lower:g}, {upper:g}]; "
                "the cell may only narrow the arm's limits",
            )


def _prefixed(element: ET.Element, prefix: str, cell: CellConfig) -> ET.Element:
    element = copy.deepcopy(element)
    element.set("name", prefix + element.get("name"))
    if element.tag == "joint":
        for tag in ("parent", "child"):
            node = element.find(tag)
            node.set("link", prefix + node.get("link"))
        unprefixed = element.get("name")[len(prefix):]
        if unprefixed in ARM_JOINTS:
            limit = cell.joint_limits[ARM_JOINTS.index(unprefixed)]
            node = element.find("limit")
            node.set("lower", repr(limit.lower))
            node.set("upper", repr(limit.upper))
            node.set("velocity", repr(limit.velocity))
        mimic = element.find("mimic")
        if mimic is not None:
            mimic.set("joint", prefix + mimic.get("joint"))
    return element


def _origin_attributes(transform: np.ndarray) -> dict[str, str]:
    # URDF rpy is roll-pitch-yaw about fixed axes, R = Rz(y) Ry(p) Rx(r): the project's extrinsic
    # x-y-z Euler convention, so matrix_to_euler gives it (wrapped degrees are fine for a URDF).
    rpy = np.radians(matrix_to_euler(transform[:3, :3]))
    return {
        "xyz": " ".join(repr(float(v)) for v in transform[:3, 3]),
        "rpy": " ".join(repr(float(v)) for v in rpy),
    }
