"""The ChArUco calibration board: its spec (layout, sizes, dictionary), its geometry, its printable image.

Board frame (what `--board-pose` places in the cell): origin at the centre of the chessboard, x
along the long side (left to right on the printed page), y towards the printed top edge, z out of
the printed face. OpenCV's own board frame has its origin at the top-left chessboard corner, y down
the page and z into the face; `T_BOARD_OPENCV` maps one onto the other.

A spec is a small YAML file (`pa-bicoop calibrate board` writes one beside the PNG it prints);
the PNG carries the same numbers as a caption and its physical resolution, so printed at 100 %
the squares come out at their size.
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path
from typing import Annotated

import cv2
import numpy as np
import yaml
from pydantic import Field, model_validator

from pa_bicoop_ros.configuration import ConfigSchema, Integer, Name, Positive, key_error, load_config

_MM = 1000.0
PRINT_DPI = 300
_MM_PER_INCH = 25.4


class BoardSpec(ConfigSchema):
    """A ChArUco board: squares along x and y, square and marker side in metres, ArUco dictionary."""

    squares_x: Annotated[Integer, Field(ge=2)] = 7
    squares_y: Annotated[Integer, Field(ge=2)] = 5
    square_m: Positive = 0.035
    marker_m: Positive = 0.026
    dictionary: Name = "DICT_4X4_50"

    @model_validator(mode="after")
    def _printable(self) -> BoardSpec:
        if not self.marker_m < self.square_m:
            raise key_error(f"markers ({self.marker_m} m) must be smaller than the squares ({self.square_m} m)")
        if not self.dictionary.startswith("DICT_") or not hasattr(cv2.aruco, self.dictionary):
            raise key_error(f"unknown ArUco dictionary {self.dictionary!r} (e.g. DICT_4X4_50, DICT_5X5_100)")
        markers = (self.squares_x * self.squares_y) // 2
        capacity = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary)).bytesList.shape[0]
        if markers > capacity:
            raise key_error(
                f"a {self.squares_x}x{self.squares_y} board has {markers} markers, {self.dictionary} only {capacity}")
        return self

    @property
    def size_m(self) -> tuple[float, float]:
        """Chessboard width (x) and height (y) in metres."""
        return self.squares_x * self.square_m, self.squares_y * self.square_m

    def describe(self) -> str:
        return (
            f"ChArUco {self.squares_x}x{self.squares_y} squares of {self.square_m * _MM:g} mm, "
            f"markers {self.marker_m * _MM:g} mm, {self.dictionary}"
        )

    def opencv_board(self) -> cv2.aruco.CharucoBoard:
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard((self.squares_x, self.squares_y), self.square_m, self.marker_m, dictionary)

    def T_board_opencv(self) -> np.ndarray:
        """OpenCV's board frame (top-left corner, y down the page, z into it) in the board frame."""
        width, height = self.size_m
        return np.array([[1.0, 0, 0, -width / 2], [0, -1.0, 0, height / 2], [0, 0, -1.0, 0], [0, 0, 0, 1.0]])

    def texture(self, pixels_per_square: int) -> np.ndarray:
        """The chessboard and markers alone, edge to edge, grey uint8 (rows down the page)."""
        size = (self.squares_x * pixels_per_square, self.squares_y * pixels_per_square)
        return self.opencv_board().generateImage(size, marginSize=0, borderBits=1)

    def save(self, path: Path) -> None:
        data = self.model_dump()
        path.write_text(
            f"# {self.describe()}: the calibration board `pa-bicoop calibrate camera --board` reads.\n"
            + yaml.safe_dump(data, sort_keys=False)
        )


def load_board_spec(path: str | Path) -> BoardSpec:
    """A spec file as `save` writes it; a ConfigError naming the file for a bad one."""
    return load_config(BoardSpec, path)


def square_pixels(spec: BoardSpec, dpi: int) -> int:
    """A square's side in the printable image: a whole number of pixels, near `dpi`."""
    return round(spec.square_m * _MM * dpi / _MM_PER_INCH)


def printable_image(spec: BoardSpec, dpi: int = PRINT_DPI) -> np.ndarray:
    """The board on a white page with a margin and a caption, at about `dpi`, grey uint8."""
    pixels_per_mm = dpi / _MM_PER_INCH
    board = spec.texture(square_pixels(spec, dpi))
    # 8 mm margins and an 11 mm caption: the default board's page (261 x 202 mm) fits A4 landscape.
    margin = round(8 * pixels_per_mm)
    caption = round(11 * pixels_per_mm)
    page = np.full((board.shape[0] + 2 * margin + caption, board.shape[1] + 2 * margin), 255, np.uint8)
    page[margin : margin + board.shape[0], margin : margin + board.shape[1]] = board
    lines = (
        f"{spec.describe()}. Print at 100 % (no fit to page) and check one square measures {spec.square_m * _MM:g} mm.",
        "Lay it flat, this caption towards the camera, the top edge towards the arms (pa-bicoop calibrate camera).",
    )
    scale = 1.1 * dpi / PRINT_DPI
    for row, line in enumerate(lines):
        baseline = margin + board.shape[0] + round((4 + 4.5 * row) * pixels_per_mm)
        cv2.putText(page, line, (margin, baseline), cv2.FONT_HERSHEY_SIMPLEX, scale, 0, max(1, round(2 * scale)),
                    cv2.LINE_AA)
    return page


def write_printable_board(spec: BoardSpec, out: Path, dpi: int = PRINT_DPI) -> Path:
    """The printable PNG at `out` (its physical resolution recorded) and the spec beside it (.yaml)."""
    ok, encoded = cv2.imencode(".png", printable_image(spec, dpi))
    if not ok:
        raise RuntimeError("OpenCV could not encode the board as PNG")
    # The resolution that prints a square, a whole number of pixels, at exactly its size.
    pixels_per_metre = round(square_pixels(spec, dpi) / spec.square_m)
    out.write_bytes(_with_physical_resolution(encoded.tobytes(), pixels_per_metre))
    spec_path = out.with_suffix(".yaml")
    spec.save(spec_path)
    return spec_path


def _with_physical_resolution(png: bytes, pixels_per_metre: int) -> bytes:
    """The PNG with a pHYs chunk after its header, so printers keep the scale."""
    body = b"pHYs" + struct.pack(">IIB", pixels_per_metre, pixels_per_metre, 1)
    chunk = struct.pack(">I", 9) + body + struct.pack(">I", zlib.crc32(body))
    header_end = 8 + 8 + 13 + 4  # signature, IHDR length + type, IHDR data, CRC
    return png[:header_end] + chunk + png[header_end:]
