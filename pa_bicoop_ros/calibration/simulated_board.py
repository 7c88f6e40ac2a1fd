"""A printed ChArUco board lying on the simulated table, for the camera calibration's self-test.

The board is a textured plane drawn just above the table top (it does not collide), its texture
the same image `pa-bicoop calibrate board` prints, so the calibration sees in the simulator what
it sees on the rig.
"""

from __future__ import annotations

import numpy as np

import pa_bicoop_ros.sim  # noqa: F401  (the MUJOCO_GL default, set before mujoco is imported)
import mujoco

from pa_bicoop_ros.calibration.board import BoardSpec
from pa_bicoop_ros.geometry.rotations import matrix_to_quaternion
from pa_bicoop_ros.sim.mjcf import VISUAL_GROUP, mujoco_quaternion

BOARD_GEOM = "calibration_board"
# The plane floats this far above the table top so the two never fight over the depth buffer.
BOARD_LIFT_M = 0.0005
TEXTURE_PIXELS_PER_SQUARE = 160


def add_calibration_board(spec: mujoco.MjSpec, board: BoardSpec, T_cell_board: np.ndarray) -> np.ndarray:
    """The board, printed face up, at `T_cell_board` (board frame: see calibration.board).

    Returns the pose it is drawn at: `T_cell_board` lifted by BOARD_LIFT_M.
    """
    # A plane's texture runs along its x and y axes as the page's columns and rows do.
    image = board.texture(TEXTURE_PIXELS_PER_SQUARE)
    rgb = np.repeat(image[..., None], 3, axis=-1)
    spec.add_texture(
        name=BOARD_GEOM,
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        width=rgb.shape[1],
        height=rgb.shape[0],
        nchannel=3,
        data=rgb.ravel(),
    )
    material = spec.add_material(name=BOARD_GEOM, texrepeat=[1.0, 1.0], texuniform=False)
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = BOARD_GEOM
    width, height = board.size_m
    drawn = T_cell_board.copy()
    drawn[2, 3] += BOARD_LIFT_M
    spec.worldbody.add_geom(
        name=BOARD_GEOM,
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[width / 2, height / 2, 0.01],
        pos=drawn[:3, 3].tolist(),
        quat=mujoco_quaternion(matrix_to_quaternion(T_cell_board[:3, :3])),
        material=BOARD_GEOM,
        group=VISUAL_GROUP,
        contype=0,
        conaffinity=0,
    )
    return drawn
