"""`pa-bicoop cell show | check`: validate a cell file and print what it describes; draw it over a recorded frame."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import TYPE_CHECKING, Iterator

import numpy as np

from pa_bicoop_ros.cell import ARM_JOINTS, ARM_SIDES, CellConfig, load_cell
from pa_bicoop_ros.errors import InputError
from pa_bicoop_ros.geometry.rotations import matrix_to_euler, matrix_to_quaternion

if TYPE_CHECKING:
    from pa_bicoop_ros.kinematics.cell_model import CellKinematics


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("cell", help="inspect the cell description")
    actions = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    show = actions.add_parser("show", help="validate a cell file and print its summary")
    add_cell_argument(show)
    show.set_defaults(handler=run_show)
    check = actions.add_parser("check", help="draw the arms' links and the workspace over a recorded colour image")
    add_cell_argument(check)
    add_camera_source_arguments(check)
    check.add_argument("--out", type=Path, required=True, metavar="PNG", help="the image to write")
    check.add_argument("--frame", type=int,
                       help="with --bag: which aligned frame (default: the middle one; -1: the last)")
    check.set_defaults(handler=run_check)


def add_cell_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--cell", metavar="FILE", help="cell file (default: the shipped config/cell.yaml)")


LIVE_TIMEOUT_S = 15.0


def add_camera_source_arguments(parser: argparse.ArgumentParser) -> argparse._MutuallyExclusiveGroup:
    """--camera, and where its frames come from: --bag or --live (with --timeout); the group, for more sources."""
    parser.add_argument("--camera", help="which camera of the cell (default: its first)")
    parser.add_argument("--timeout", type=float, default=LIVE_TIMEOUT_S, metavar="S",
                        help="with --live: give up after this long")
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--bag", type=Path, help="a bag of the camera's colour, depth, camera_info and /joint_states")
    source.add_argument("--live", action="store_true",
                        help="the next frames on the cell file's camera topics and /joint_states")
    return source


def run_show(args: argparse.Namespace) -> int:
    from pa_bicoop_ros.kinematics.cell_model import CellKinematics

    cell = load_cell(args.cell)
    print("\n".join(summarise_cell(cell, CellKinematics(cell))))
    return 0


def run_check(args: argparse.Namespace) -> int:
    import cv2

    from pa_bicoop_ros.calibration.overlay import CellOverlay
    from pa_bicoop_ros.calibration.recorded_frames import read_recorded_frame

    cell = load_cell(args.cell)
    camera_name = args.camera or next(iter(cell.cameras))
    if args.live:
        from pa_bicoop_ros.nodes.camera_capture import capture_frames  # rclpy only for live topics

        recorded = capture_frames(cell, camera_name, 1, args.timeout)
    else:
        recorded = read_recorded_frame(args.bag, cell, camera_name, args.frame)
    frame = recorded.frames[0]
    # The stream's own intrinsics (camera_info), the cell file's pose: what the policy would use.
    camera = dataclasses.replace(cell.cameras[camera_name], intrinsics=frame.intrinsics)
    image = CellOverlay(cell, camera).draw(frame.rgb, recorded.joint_positions[0])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(args.out), image[..., ::-1]):
        raise InputError(f"cannot write {args.out}")
    q = ", ".join(f"{v:+.3f}" for v in recorded.joint_positions[0])
    print(f"wrote {args.out}: camera {camera_name!r}, frame stamped {recorded.stamps_ns[0] / 1e9:.3f} s, "
          f"joints [{q}] rad")
    print("  links: left arm cyan, right arm magenta; workspace box green. Where a link misses its arm, check the")
    print("  base pose, the servo calibration (zero, sign) and the camera pose (`pa-bicoop calibrate camera`).")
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
                    (("shoulder height", arm.shoulder_height_m),
                     ("tool offset", arm.tool_offset_m)) if value is not None]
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
        yield (f"  camera {camera.name!r}: {k.width}x{k.height}, fx {k.fx:g} fy {k.fy:g} cx {k.cx:g} cy {k.cy:g} "
               f"(fov {fov_x:.1f} x {fov_y:.1f} deg)")
        yield f"    pose       {format_pose(camera.pose_in_cell)}"
        yield f"    depth      {camera.depth_range[0]:g}..{camera.depth_range[1]:g} m"
        yield f"    topics     {camera.topics.color}, {camera.topics.depth}, {camera.topics.camera_info}"
    yield f"  workspace (the policy's scene): {_box(cell.workspace)}"
    safety = cell.safety
    yield f"  safety: tools inside {_box(safety.workspace)}"
    yield (f"    max step {', '.join(f'{step:g}' for step in safety.max_step_rad)} rad/cycle, "
           f"limit tolerance {safety.limit_tolerance_rad:g} rad, dynamics margin {safety.dynamics_margin:.0%}")
    yield (f"    arms >= {safety.min_arm_distance_m:g} m apart, tools >= {safety.tool_floor_margin_m:g} m above the "
           f"table, gripper radius {safety.gripper_radius_m:g} m")
    yield (f"    hold after joint states older than {safety.joint_state_timeout_s:g} s or no command for "
           f"{safety.command_timeout_s:g} s")


def _box(bounds) -> str:
    return ", ".join(f"{axis} {a:+.3f}..{b:+.3f}" for axis, a, b in zip("xyz", bounds.minimum, bounds.maximum)) + " m"
