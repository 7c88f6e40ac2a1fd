"""`cell check`: the links drawn from the joint states fall on the arms the camera sees."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import pa_bicoop_ros.sim  # noqa: F401  (the MUJOCO_GL default before mujoco is imported)
import mujoco

from pa_bicoop_ros.calibration.overlay import ARM_COLOURS, CellOverlay
from pa_bicoop_ros.cli.main import main
from pa_bicoop_ros.geometry.rotations import euler_to_matrix
from pa_bicoop_ros.geometry.se3 import compose, make_transform
from pa_bicoop_ros.sim.rendering import CameraRenderer, resized_camera, with_cameras
from pa_bicoop_ros.sim.simulation import CellSimulation, compile_cell_model

# Both arms reaching forward and to the side, grippers half closed: links spread over the image.
POSED = np.array([0.4, 0.5, 0.6, 0.5, 0.3, 0.5, -0.5, 0.6, 0.4, 0.7, -0.2, 0.8])


@pytest.fixture(scope="module")
def posed_frame(cell):
    """The simulator's colour image of the posed arms at 320x180 and its segmentation of the arms."""
    small = with_cameras(cell, [resized_camera(cell.cameras["front"], 320, 180)])
    camera = small.cameras["front"]
    sim = CellSimulation(small, compile_cell_model(small))
    for _ in range(100):  # settle at the pose through the servos, as the arms would stand
        sim.command(POSED)
        sim.step()
    with CameraRenderer(sim.model, camera) as renderer:
        rgb = renderer.render(sim.data).rgb
    segmenter = mujoco.Renderer(sim.model, height=180, width=320)
    segmenter.enable_segmentation_rendering()
    segmenter.update_scene(sim.data, camera=camera.name)
    segmentation = segmenter.render().copy()
    segmenter.close()
    body_names = [mujoco.mj_id2name(sim.model, mujoco.mjtObj.mjOBJ_BODY, b) for b in sim.model.geom_bodyid]
    prefixes = tuple(arm.prefix for arm in small.arms.values())
    arm_geoms = [geom for geom, name in enumerate(body_names) if name.startswith(prefixes)]
    arms = (segmentation[..., 1] == mujoco.mjtObj.mjOBJ_GEOM) & np.isin(segmentation[..., 0], arm_geoms)
    return small, camera, rgb, arms, sim.joint_positions()


def _overlap(links: np.ndarray, arms: np.ndarray) -> float:
    return float((links & arms).sum() / links.sum())


def test_the_drawn_links_lie_on_the_simulators_arms(posed_frame):
    cell, camera, rgb, arms, measured = posed_frame
    overlay = CellOverlay(cell, camera)
    links = overlay.links_mask(measured)
    assert links.sum() > 300
    assert _overlap(links, arms) >= 0.8
    image = overlay.draw(rgb, measured)
    painted = np.any([np.all(image == colour, axis=-1) for colour in ARM_COLOURS.values()], axis=0)
    assert np.array_equal(painted & links, links)  # every link pixel in an arm's colour
    assert np.array_equal(image[~links & ~overlay.workspace_mask()], rgb[~links & ~overlay.workspace_mask()])


def test_a_wrong_camera_pose_or_servo_zero_moves_the_links_off_the_arms(posed_frame):
    cell, camera, _, arms, measured = posed_frame
    # 5 cm and 5 deg off: what `cell check` is there to show.
    offset = make_transform(euler_to_matrix(np.array([0.0, 5.0, 0.0])), np.array([0.05, 0.0, 0.0]))
    moved = dataclasses.replace(camera, pose_in_cell=compose(camera.pose_in_cell, offset))
    assert _overlap(CellOverlay(cell, moved).links_mask(measured), arms) < 0.6
    shoulder_off = measured + np.array([0, 0.35, 0, 0, 0, 0] * 2)
    assert _overlap(CellOverlay(cell, camera).links_mask(shoulder_off), arms) < 0.6


def test_cell_check_draws_a_recorded_frame(tmp_path, capsys):
    import cv2

    bag = Path(__file__).parents[1] / "data" / "replay" / "lift_tray" / "episode_0000"
    out = tmp_path / "check.png"
    assert main(["cell", "check", "--bag", str(bag), "--frame", "-1", "--out", str(out)]) == 0
    assert "frame stamped" in capsys.readouterr().out
    image = cv2.imread(str(out))[..., ::-1]
    assert image.shape == (54, 96, 3)
    for colour in ARM_COLOURS.values():
        assert np.all(image == colour, axis=-1).sum() > 10
    assert main(["cell", "check", "--bag", str(bag), "--frame", "5000", "--out", str(out)]) == 2
    assert "aligned frames, no frame 5000" in capsys.readouterr().err
