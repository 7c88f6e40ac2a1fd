"""The printable board and its spec; the calibrated pose written back into a cell file."""

import struct

import cv2
import numpy as np
import pytest
import yaml

from pa_bicoop_ros.calibration.board import BoardSpec, load_board_spec
from pa_bicoop_ros.calibration.cell_file import write_camera_pose
from pa_bicoop_ros.calibration.extrinsics import BoardDetector
from pa_bicoop_ros.cell import load_cell
from pa_bicoop_ros.cli.main import main
from pa_bicoop_ros.configuration import ConfigError
from pa_bicoop_ros.geometry.rotations import euler_to_matrix
from pa_bicoop_ros.geometry.se3 import make_transform


def test_the_printed_board_is_detectable_at_its_size_and_its_spec_reads_back(tmp_path, capsys):
    out = tmp_path / "board.png"
    assert main(["calibrate", "board", "--out", str(out), "--squares", "5", "3", "--square-mm", "40", "--marker-mm",
                 "30", "--dpi", "150"]) == 0
    assert "board 200 x 120 mm at 150 dpi" in capsys.readouterr().out
    spec = load_board_spec(tmp_path / "board.yaml")
    assert spec == BoardSpec(squares_x=5, squares_y=3, square_m=0.040, marker_m=0.030, dictionary="DICT_4X4_50")
    png = out.read_bytes()
    at = png.index(b"pHYs")
    x_per_m, y_per_m, unit = struct.unpack(">IIB", png[at + 4 : at + 13])
    assert x_per_m == y_per_m and unit == 1  # pixels per metre
    assert x_per_m == pytest.approx(150 / 0.0254, rel=0.005)
    page = cv2.imread(str(out), cv2.IMREAD_GRAYSCALE)
    detection = BoardDetector(spec).detect(page)
    assert len(detection.corner_ids) == (5 - 1) * (3 - 1)
    square_px = np.linalg.norm(np.diff(detection.image_points[np.argsort(detection.corner_ids)][:2], axis=0))
    assert 1000 * square_px / x_per_m == pytest.approx(40.0, abs=0.05)  # printed at its size, mm


def test_a_bad_board_spec_names_the_file_and_the_problem(tmp_path):
    spec = tmp_path / "board.yaml"
    spec.write_text(yaml.safe_dump({"squares_x": 7, "squares_y": 5, "square_m": 0.03, "marker_m": 0.035}))
    with pytest.raises(ConfigError, match=r"board.yaml: markers \(0.035 m\) must be smaller than the squares"):
        load_board_spec(spec)
    spec.write_text(yaml.safe_dump({"squares_x": 7, "squares_y": 5, "square_m": 0.03, "marker_m": 0.02,
                                    "dictionary": "DICT_9X9"}))
    with pytest.raises(ConfigError, match="unknown ArUco dictionary 'DICT_9X9'"):
        load_board_spec(spec)
    assert main(["calibrate", "board", "--out", str(tmp_path / "b.png"), "--squares", "20", "20"]) == 2


def _new_pose() -> np.ndarray:
    return make_transform(euler_to_matrix(np.array([-120.0, 1.0, 92.0])), np.array([0.7012345, -0.012, 0.47]))


def test_writing_the_pose_keeps_every_other_line_of_the_cell_file(tmp_path):
    shipped = load_cell()
    cell_file = tmp_path / "cell.yaml"
    original = shipped.source.read_text().replace("urdf: urdf/dofbot.urdf", f"urdf: {shipped.urdf_path}")
    cell_file.write_text(original)
    written, kept = write_camera_pose(cell_file, "front", _new_pose())
    assert written == cell_file and kept
    changed = [(a, b) for a, b in zip(original.splitlines(), cell_file.read_text().splitlines()) if a != b]
    assert [a.split(":")[0].strip() for a, _ in changed] == ["xyz", "quat_xyzw"]
    np.testing.assert_allclose(load_cell(cell_file).cameras["front"].pose_in_cell, _new_pose(), atol=2e-5)


def test_a_cell_file_it_cannot_edit_in_place_gets_a_new_file_beside_it(tmp_path):
    shipped = load_cell()
    data = yaml.safe_load(shipped.source.read_text())
    data["urdf"] = str(shipped.urdf_path)
    cell_file = tmp_path / "cell.yaml"
    cell_file.write_text(yaml.safe_dump(data, default_flow_style=False))  # block-style lists: no [...] to edit
    before = cell_file.read_text()
    written, kept = write_camera_pose(cell_file, "front", _new_pose())
    assert written == tmp_path / "cell.calibrated.yaml" and not kept
    assert cell_file.read_text() == before
    np.testing.assert_allclose(load_cell(written).cameras["front"].pose_in_cell, _new_pose(), atol=2e-5)
