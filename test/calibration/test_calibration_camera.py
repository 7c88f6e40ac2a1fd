"""The camera calibration in the simulator: a camera moved off the cell file is found again; bad input is named."""

import json

import numpy as np
import pytest

import pa_bicoop_ros.sim  # noqa: F401  (the MUJOCO_GL default before mujoco is imported)
from calibration_support import render_perturbed, write_camera_bag
from pa_bicoop_ros.calibration.board import BoardSpec
from pa_bicoop_ros.calibration.depth_plane import check_table_plane
from pa_bicoop_ros.calibration.extrinsics import (
    DEFAULT_BOARD_POSE,
    BoardDetector,
    CalibrationError,
    board_pose,
    calibrate_camera,
    rotation_angle_deg,
)
from pa_bicoop_ros.calibration.self_test import run_self_test
from pa_bicoop_ros.cell import load_cell
from pa_bicoop_ros.cli.main import main


def _errors(estimate: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    return 1000 * float(np.linalg.norm(estimate[:3, 3] - truth[:3, 3])), rotation_angle_deg(truth[:3,
                                                                                                  :3].T @ estimate[:3,
                                                                                                                   :3])


@pytest.fixture(scope="module")
def vga_board(cell):
    """The board seen at 640x480 by a camera 2 cm and 3 deg off the cell file's pose."""
    return render_perturbed(cell, 640, 480, frames=3, seed=1)


def _calibrate(board_view, spec=BoardSpec()):
    detector = BoardDetector(spec)
    return calibrate_camera([detector.detect(f.rgb) for f in board_view.frames], detector, board_view.intrinsics,
                            board_view.T_cell_board)


def test_a_camera_moved_2_cm_and_3_deg_is_found_within_3_mm_and_0_3_deg_at_720p(cell):
    result = run_self_test(cell, "front", BoardSpec(), board_pose(DEFAULT_BOARD_POSE), 2.0, 3.0, 1280, 720, frames=2,
                           seed=3)
    moved_mm, turned_deg = _errors(cell.cameras["front"].pose_in_cell, result.T_cell_camera_true)
    assert moved_mm == pytest.approx(20.0) and turned_deg == pytest.approx(3.0)
    assert result.translation_error_mm < 3.0 and result.rotation_error_deg < 0.3
    assert result.calibration.reprojection_rms_px < 0.5 and result.table_plane.agrees


def test_the_self_test_command_prints_one_json_object_within_5_mm_at_vga():
    # In-process: the CLI's argument handling and report, without a second interpreter's start-up.
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(["calibrate", "camera", "--simulate", "--perturb-cm", "2", "--perturb-deg", "3",
                     "--width", "640", "--height", "480", "--frames", "2", "--json"])
    assert code == 0
    report = json.loads(out.getvalue())
    assert report["width"] == 640 and report["height"] == 480
    assert report["translation_error_mm"] < 5.0
    assert report["table_plane"]["agrees"]


def test_a_board_out_of_view_is_named(cell):
    hidden = board_pose((-0.6, 0.0, 0.0, 0.0, 0.0, 90.0))  # behind the arms, off the table
    view = render_perturbed(cell, 320, 240, frames=1, T_cell_board=hidden)
    with pytest.raises(CalibrationError, match="no DICT_4X4_50 marker in any of 1 frames: is the board in view"):
        _calibrate(view)


def test_a_wrong_board_spec_is_named(vga_board):
    # Fewer squares than the printed board: markers it does not carry are in view.
    with pytest.raises(CalibrationError,
                       match=r"markers \[.*\] of DICT_4X4_50 are in view but not on the board ChArUco 5x4"):
        _calibrate(vga_board, BoardSpec(squares_x=5, squares_y=4))
    # Another dictionary: none of its markers is found.
    with pytest.raises(CalibrationError, match="no DICT_5X5_50 marker"):
        _calibrate(vga_board, BoardSpec(dictionary="DICT_5X5_50"))


def test_the_depth_check_catches_depth_scaled_by_1_1(vga_board):
    calibration = _calibrate(vga_board)
    depth = vga_board.frames[0].depth_m
    args = (vga_board.intrinsics, calibration.T_cell_camera, BoardSpec(), vga_board.T_cell_board)
    exact = check_table_plane(depth, *args)
    assert exact.agrees and abs(exact.offset_mm) < 1.0 and exact.tilt_deg < 0.2
    scaled = check_table_plane(depth * 1.1, *args)
    # 10 % further: the board, ~0.6 m away, seen ~6 cm below the table.
    assert not scaled.agrees and scaled.offset_mm < -30.0
    assert "wrong depth scale" in scaled.problem


def test_calibrating_from_a_bag_finds_the_pose_and_writes_it_into_the_cell_file(tmp_path, vga_board, capsys):
    cell_file = tmp_path / "my_cell.yaml"
    shipped = load_cell()
    cell_file.write_text(shipped.source.read_text().replace("urdf: urdf/dofbot.urdf", f"urdf: {shipped.urdf_path}"))
    bag = write_camera_bag(tmp_path / "bags", shipped, vga_board, np.zeros(12))
    assert main(["calibrate", "camera", "--cell", str(cell_file), "--bag", str(bag), "--write", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["written"] == str(cell_file) and report["frames_used"] == 3
    recalibrated = load_cell(cell_file)
    moved_mm, _ = _errors(recalibrated.cameras["front"].pose_in_cell, vga_board.T_cell_camera_true)
    assert moved_mm < 5.0
    text = cell_file.read_text()
    assert "# pose_in_cell is the optical frame (z forward, x right, y down)" in text  # comments kept
    assert len(text.splitlines()) == len(shipped.source.read_text().splitlines())


def test_a_bag_with_scaled_depth_warns_and_one_without_camera_info_is_refused(tmp_path, vga_board, capsys):
    cell = load_cell()
    scaled = write_camera_bag(tmp_path / "scaled", cell, vga_board, np.zeros(12), depth_scale=1.1)
    assert main(["calibrate", "camera", "--bag", str(scaled)]) == 0
    captured = capsys.readouterr()
    assert "DISAGREES" in captured.out and "warning: the depth image's table plane is" in captured.err
    no_info = write_camera_bag(tmp_path / "no_info", cell, vga_board, np.zeros(12), camera_info=False)
    assert main(["calibrate", "camera", "--bag", str(no_info)]) == 2
    assert "has no camera_info on /camera/color/camera_info" in capsys.readouterr().err
    # The shipped cell file is nobody's rig: --write refuses to touch it.
    assert main(["calibrate", "camera", "--bag", str(scaled), "--write"]) == 2
    assert "--write needs --cell FILE" in capsys.readouterr().err
