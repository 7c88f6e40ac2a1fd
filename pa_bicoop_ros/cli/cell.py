"""`pa-bicoop cell show`: validate a cell file and print what it describes."""

from __future__ import annotations

import argparse
from typing import Iterator

import numpy as np

from pa_bicoop_ros.cell import ARM_JOINTS, ARM_SIDES, CellConfig, load_cell
from pa_bicoop_ros.geometry.rotations import matrix_to_euler, matrix_to_quaternion
from pa_bicoop_ros.kinematics.cell_model import CellKinematics


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("cell", help="inspect the cell description")
    actions = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    show = actions.add_parser("show", help="validate a cell file and print its summary")
    add_cell_argument(show)
    show.set_defaults(handler=run_show)


def add_cell_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--cell", metavar="FILE", help="cell file (default: the shipped config/cell.yaml)")


def run_show(args: argparse.Namespace) -> int:
    cell = load_cell(args.cell)
    print("\n".join(summarise_cell(cell, CellKinematics(cell))))
    return 0


def format_pose(transform: np.ndarray) -> str:
    xyz = ", ".join(f"{v:+.4f}" for v in transform[:3, 3])
    quat = ", ".join(f"{v:+.4f}" for v in matrix_to_quaternion(transform[:3, :3]))
    euler = ", ".join(f"{v:.1f}" for v in matrix_to_euler(transform[:3, :3]))
    return f"xyz [{xyz}] m  quat_xyzw [{quat}]  euler_xyz [{euler}] deg"


def summarise_cell(cell: CellConfig, kinematics: CellKinematics) -> Iterator[str]:
    yield f"cell {cell.name!r} from {cell.source}"
    yield f"  arm URDF: {cell.urdf_path}"
    home_poses = kinematics.home_tool_poses()
    home = ", ".join(f"{v:.3f}" for v in cell.home)
    for side in ARM_SIDES:
        arm = cell.arms[side]
        servo = ", ".join(
            f"{arm.servo_calibration[joint].joint_to_servo_deg(q):.1f}" for joint, q in zip(ARM_JOINTS, cell.home)
        )
        yield f"  {side} arm: joints {arm.joint_names[0]} .. {arm.joint_names[-1]}"
        yield f"    base       {format_pose(arm.base_pose)}"
        measured = [f"{label} {value:.4f} m" for label, value in
                    (("shoulder height", arm.shoulder_height_m), ("tool offset", arm.tool_offset_m)) if value is not None]
        if measured:
            yield f"    geometry   {', '.join(measured)} (measured; the rest as the URDF)"
        yield f"    home q     [{home}] rad -> servo [{servo}] deg"
        yield f"    home tool  {format_pose(home_poses[side])}"
    yield "  joint limits (both arms): lower..upper rad, velocity rad/s, acceleration rad/s^2, jerk rad/s^3"
    for joint, limit in zip(ARM_JOINTS, cell.joint_limits):
        yield (
            f"    {joint:<11} {limit.lower:+.4f}..{limit.upper:+.4f}  v {limit.velocity:g}  "
            f"a {limit.acceleration:g}  j {limit.jerk:g}"
        )
    for camera in cell.cameras.values():
        k = camera.intrinsics
        fov_x = 2 * np.degrees(np.arctan2(k.width / 2, k.fx))
        fov_y = 2 * np.degrees(np.arctan2(k.height / 2, k.fy))
        yield f"  camera {camera.name!r}: {k.width}x{k.height}, fx {k.fx:g} fy {k.fy:g} cx {k.cx:g} cy {k.cy:g} (fov {fov_x:.1f} x {fov_y:.1f} deg)"
        yield f"    pose       {format_pose(camera.pose_in_cell)}"
        yield f"    depth      {camera.depth_range[0]:g}..{camera.depth_range[1]:g} m"
        yield f"    topics     {camera.topics.color}, {camera.topics.depth}, {camera.topics.camera_info}"
    lo, hi = cell.workspace.minimum, cell.workspace.maximum
    yield "  workspace: " + ", ".join(f"{axis} {a:+.3f}..{b:+.3f}" for axis, a, b in zip("xyz", lo, hi)) + " m"
