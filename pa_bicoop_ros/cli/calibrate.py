"""`pa-bicoop calibrate board | camera | arm`: print the ChArUco board; find the camera's pose in the
cell from it; fit an arm's tool offset and base pose by touch (cli/calibrate_arm.py)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pa_bicoop_ros.calibration.board import BoardSpec, load_board_spec, write_printable_board
from pa_bicoop_ros.calibration.cell_file import write_camera_pose
from pa_bicoop_ros.calibration.depth_plane import TablePlaneCheck, check_table_plane, median_depth
from pa_bicoop_ros.calibration.extrinsics import (
    DEFAULT_BOARD_POSE,
    BoardDetector,
    CameraCalibration,
    board_pose,
    calibrate_camera,
    rotation_angle_deg,
)
from pa_bicoop_ros.cell import CellConfig, load_cell
from pa_bicoop_ros.cli.calibrate_arm import add_arm_action
from pa_bicoop_ros.cli.cell import add_camera_source_arguments, add_cell_argument, format_pose
from pa_bicoop_ros.configuration import validated
from pa_bicoop_ros.errors import InputError

if TYPE_CHECKING:
    from pa_bicoop_ros.calibration.recorded_frames import RecordedFrames

BAG_FRAMES = 30
SIMULATED_FRAMES = 3  # each rendering costs a second on a CPU; their noise alone differs


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("calibrate",
                                   help="calibrate the cell: its camera from a ChArUco board, an arm by touch")
    actions = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    add_arm_action(actions)

    board = actions.add_parser("board", help="write a printable ChArUco board (PNG) and its spec (.yaml beside it)")
    board.add_argument("--out", type=Path, required=True, metavar="FILE", help="the PNG to write")
    default = BoardSpec()
    board.add_argument("--squares", type=int, nargs=2, default=(default.squares_x, default.squares_y),
                       metavar=("X", "Y"))
    board.add_argument("--square-mm", type=float, default=default.square_m * 1000)
    board.add_argument("--marker-mm", type=float, default=default.marker_m * 1000)
    board.add_argument("--dictionary", default=default.dictionary,
                       help=f"ArUco dictionary (default {default.dictionary})")
    board.add_argument("--dpi", type=int, default=300)
    board.set_defaults(handler=run_board)

    camera = actions.add_parser("camera", help="the camera's pose in the cell from a board at a known pose")
    add_cell_argument(camera)
    source = add_camera_source_arguments(camera)
    source.add_argument("--simulate", action="store_true",
                        help="self-test: the board in the simulator, the camera moved")
    camera.add_argument("--board", type=Path, metavar="SPEC", help="the board's spec file (default: the default board)")
    camera.add_argument(
        "--board-pose", type=float, nargs=6, default=DEFAULT_BOARD_POSE,
        metavar=("X", "Y", "Z", "ROLL", "PITCH", "YAW"),
        help="the board frame in the cell, m and deg (default %(default)s: centred 18 cm in front of the arms' bases)",
    )
    camera.add_argument("--frames", type=int,
                        help=f"frames to use, spread over the bag (default {BAG_FRAMES}; simulator {SIMULATED_FRAMES})")
    camera.add_argument("--write", action="store_true", help="put the calibrated pose into the cell file")
    camera.add_argument("--json", action="store_true", help="print one JSON object")
    simulated = camera.add_argument_group("simulator self-test (--simulate)")
    simulated.add_argument("--perturb-cm", type=float, default=2.0,
                           help="camera moved this far from the cell file's pose")
    simulated.add_argument("--perturb-deg", type=float, default=3.0, help="and turned this much")
    simulated.add_argument("--width", type=int, help="rendered image width (default: the camera's)")
    simulated.add_argument("--height", type=int, help="rendered image height (default: the camera's)")
    simulated.add_argument("--seed", type=int, default=0, help="the perturbation's and the sensor noise's seed")
    camera.set_defaults(handler=run_camera)


def run_board(args: argparse.Namespace) -> int:
    values = dict(squares_x=args.squares[0], squares_y=args.squares[1], square_m=args.square_mm / 1000,
                  marker_m=args.marker_mm / 1000, dictionary=args.dictionary)
    spec = validated(BoardSpec, values, "calibrate board")
    spec_path = write_printable_board(spec, args.out, args.dpi)
    width, height = spec.size_m
    print(f"wrote {args.out} ({spec.describe()}; the board {width * 1000:g} x {height * 1000:g} mm at {args.dpi} dpi)")
    print(f"wrote {spec_path}: pass it as --board to `pa-bicoop calibrate camera`")
    return 0


def run_camera(args: argparse.Namespace) -> int:
    cell = load_cell(args.cell)
    camera_name = args.camera or next(iter(cell.cameras))
    if camera_name not in cell.cameras:
        raise InputError(f"the cell {cell.name} has no camera {camera_name!r} ({', '.join(cell.cameras)})")
    if args.frames is not None and args.frames < 1:
        raise InputError(f"--frames must be at least 1, got {args.frames}")
    board = load_board_spec(args.board) if args.board else BoardSpec()
    T_cell_board = board_pose(args.board_pose)
    if args.write and not args.cell:
        raise InputError("--write needs --cell FILE: the shipped config/cell.yaml describes no real rig")
    if args.simulate:
        if args.write:
            raise InputError("--write takes a real camera's calibration (--bag), not the simulator's self-test")
        return _run_self_test(args, cell, camera_name, board, T_cell_board)

    recorded = camera_frames(args, cell, camera_name, args.frames or BAG_FRAMES)
    intrinsics = recorded.frames[0].intrinsics
    detector = BoardDetector(board)
    calibration = calibrate_camera([detector.detect(f.rgb) for f in recorded.frames], detector, intrinsics,
                                   T_cell_board)
    plane = check_table_plane(median_depth([f.depth_m for f in recorded.frames]), intrinsics, calibration.T_cell_camera,
                              board, T_cell_board)
    previous = cell.cameras[camera_name].pose_in_cell
    written = None
    if args.write:
        written = write_camera_pose(cell.source, camera_name, calibration.T_cell_camera)
    if args.json:
        print(json.dumps(_report(calibration, plane) | _change(previous, calibration.T_cell_camera) | {
            "camera": camera_name, "frames_available": recorded.aligned,
            "written": str(written[0]) if written else None,
        }))
    else:
        source = "live topics" if args.live else args.bag
        print(f"camera {camera_name!r} from {len(recorded.frames)} of {recorded.aligned} frames of {source}, board "
              f"{board.describe()}")
        _print_calibration(calibration, plane, previous)
        if written:
            path, kept = written
            how = ("comments kept" if kept
                   else "the cell file's layout defeats an edit in place: a new file, without its comments")
            print(f"  wrote the pose into {path} ({how})")
        else:
            print("  (--write puts this pose into the cell file)")
    if not plane.agrees and plane.offset_mm is not None:
        print(f"pa-bicoop: warning: {plane.problem}", file=sys.stderr)
    return 0


def camera_frames(args: argparse.Namespace, cell: CellConfig, camera_name: str, frames: int) -> RecordedFrames:
    """The frames of `--bag` (spread over it), or of `--live` topics (the next ones to arrive)."""
    if args.live:
        from pa_bicoop_ros.nodes.camera_capture import capture_frames  # rclpy only for live topics

        return capture_frames(cell, camera_name, frames, args.timeout)
    from pa_bicoop_ros.calibration.recorded_frames import read_recorded_frames  # torch, behind the bag reader

    return read_recorded_frames(args.bag, cell, camera_name, frames)


def _run_self_test(args, cell, camera_name, board, T_cell_board) -> int:
    from pa_bicoop_ros.calibration.self_test import run_self_test  # MuJoCo only for the self-test

    k = cell.cameras[camera_name].intrinsics
    result = run_self_test(
        cell, camera_name, board, T_cell_board, args.perturb_cm, args.perturb_deg,
        args.width or k.width, args.height or k.height, args.frames or SIMULATED_FRAMES, args.seed,
    )
    errors = {"translation_error_mm": result.translation_error_mm, "rotation_error_deg": result.rotation_error_deg}
    if args.json:
        print(json.dumps(errors | _report(result.calibration, result.table_plane) | {
            "width": args.width or k.width, "height": args.height or k.height,
            "perturb_cm": args.perturb_cm, "perturb_deg": args.perturb_deg, "seed": args.seed,
        }))
    else:
        print(f"simulated camera {camera_name!r} moved {args.perturb_cm:g} cm and turned {args.perturb_deg:g} deg from "
              "the cell file")
        _print_calibration(result.calibration, result.table_plane, cell.cameras[camera_name].pose_in_cell)
        print(f"  against the true pose: {result.translation_error_mm:.2f} mm, {result.rotation_error_deg:.3f} deg")
    return 0


def _report(calibration: CameraCalibration, plane: TablePlaneCheck) -> dict:
    pose = calibration.T_cell_camera
    return calibration.as_dict() | {"T_cell_camera": pose.tolist(), "table_plane": plane.as_dict()}


def _change(previous: np.ndarray, new: np.ndarray) -> dict:
    return {
        "moved_mm": 1000.0 * float(np.linalg.norm(new[:3, 3] - previous[:3, 3])),
        "turned_deg": rotation_angle_deg(previous[:3, :3].T @ new[:3, :3]),
    }


def _print_calibration(calibration: CameraCalibration, plane: TablePlaneCheck, reference: np.ndarray) -> None:
    change = _change(reference, calibration.T_cell_camera)
    print(f"  pose_in_cell {format_pose(calibration.T_cell_camera)}")
    print(f"  vs the cell file: moved {change['moved_mm']:.1f} mm, turned {change['turned_deg']:.2f} deg")
    print(
        f"  reprojection {calibration.reprojection_rms_px:.2f} px RMS (max {calibration.reprojection_max_px:.2f}) over "
        f"{calibration.frames_used} frames, {calibration.corners_per_frame:.0f} corners each"
        + (f", {calibration.frames_skipped} frames with too few corners skipped" if calibration.frames_skipped else "")
    )
    print(f"  spread over frames: {calibration.spread_mm:.2f} mm, {calibration.spread_deg:.3f} deg RMS")
    if plane.offset_mm is None:
        print(f"  depth check: {plane.problem}")
    else:
        verdict = "agrees" if plane.agrees else "DISAGREES"
        print(f"  depth check: the table plane in depth is {plane.offset_mm:+.1f} mm from z = 0, tilted "
              f"{plane.tilt_deg:.2f} deg ({verdict}, {plane.pixels} pixels)")
