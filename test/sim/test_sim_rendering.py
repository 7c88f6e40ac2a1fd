"""Cameras built from the cell's intrinsics and extrinsics: projection, metric depth, no-return pixels."""

import numpy as np
import pytest

import pa_bicoop_ros.sim  # noqa: F401  (sets the MUJOCO_GL default before mujoco is imported)
import mujoco

from pa_bicoop_ros.cell import load_cell
from pa_bicoop_ros.geometry.camera import PinholeIntrinsics, depth_to_points, project
from pa_bicoop_ros.geometry.se3 import apply, invert
from pa_bicoop_ros.sim.mjcf import build_cell_spec
from pa_bicoop_ros.sim.rendering import CameraRenderer, resized_camera, with_cameras
from pa_bicoop_ros.sim.simulation import CellSimulation, compile_cell_model


@pytest.fixture(scope="module")
def small_cell():
    cell = load_cell()
    return with_cameras(cell, [resized_camera(cell.cameras["front"], 192, 108)])


def _segmentation(model, data, camera):
    renderer = mujoco.Renderer(model, height=camera.intrinsics.height, width=camera.intrinsics.width)
    renderer.enable_segmentation_rendering()
    renderer.update_scene(data, camera=camera.name)
    image = renderer.render().copy()
    renderer.close()
    return image


def test_depth_back_projects_onto_the_table_plane(small_cell):
    camera = small_cell.cameras["front"]
    sim = CellSimulation(small_cell, compile_cell_model(small_cell))
    with CameraRenderer(sim.model, camera) as renderer:
        frame = renderer.render(sim.data)
    assert frame.rgb.dtype == np.uint8 and frame.rgb.shape == (108, 192, 3)
    assert frame.depth_m.dtype == np.float32 and frame.depth_m.shape == (108, 192)
    segmentation = _segmentation(sim.model, sim.data, camera)
    table = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_GEOM, "table")
    table_pixels = (segmentation[..., 0] == table) & (segmentation[..., 1] == mujoco.mjtObj.mjOBJ_GEOM)
    # Only the table's top face: its thin front edge is seen too.
    cloud = depth_to_points(np.where(table_pixels, frame.depth_m, 0.0), camera.intrinsics, camera.pose_in_cell)
    top = cloud.points[:, 0] < sim.model.geom_pos[table, 0] + sim.model.geom_size[table, 0] - 0.01
    assert top.sum() > 0.3 * table_pixels.size
    assert np.abs(cloud.points[top, 2]).max() < 0.005
    # Pixels that see nothing (above the table's far edge) have no return.
    background = segmentation[..., 0] < 0
    assert background.any() and np.all(frame.depth_m[background] == 0.0)


def test_marker_pixels_match_the_projection_of_the_cell_camera():
    cell = load_cell()
    # An off-centre principal point and unequal focal lengths: both must reach MuJoCo exactly.
    camera = cell.cameras["front"]
    camera = type(camera)(
        name=camera.name, topics=camera.topics, depth_range=camera.depth_range, pose_in_cell=camera.pose_in_cell,
        intrinsics=PinholeIntrinsics(fx=300.0, fy=330.0, cx=150.0, cy=110.0, width=320, height=240),
    )
    cell = with_cameras(cell, [camera])
    points = np.array([[0.25, 0.1, 0.15], [0.0, 0.0, 0.1], [0.1, -0.2, 0.0], [0.3, 0.15, 0.05]])
    spec = build_cell_spec(cell)
    for index, point in enumerate(points):
        spec.worldbody.add_geom(
            name=f"marker{index}", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.006, 0, 0], pos=point.tolist(), contype=0,
            conaffinity=0
        )
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    segmentation = _segmentation(model, data, camera)
    expected = project(camera.intrinsics, apply(invert(camera.pose_in_cell), points)).uv
    for index in range(len(points)):
        geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"marker{index}")
        rows, columns = np.nonzero((segmentation[..., 0] == geom) & (segmentation[..., 1] == mujoco.mjtObj.mjOBJ_GEOM))
        assert rows.size > 3
        np.testing.assert_allclose([columns.mean(), rows.mean()], expected[index], atol=0.75)


def test_the_compiled_camera_has_the_cell_cameras_vertical_field_of_view():
    cell = load_cell()
    camera = cell.cameras["front"]
    model = compile_cell_model(cell)
    index = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera.name)
    k = camera.intrinsics
    assert model.cam_fovy[index] == pytest.approx(np.degrees(2 * np.arctan(k.height / 2 / k.fy)), abs=1e-4)
    np.testing.assert_allclose(model.cam_pos[index], camera.pose_in_cell[:3, 3])


def test_resized_camera_keeps_the_field_of_view():
    camera = load_cell().cameras["front"]
    small = resized_camera(camera, 320, 180)
    k, s = camera.intrinsics, small.intrinsics
    assert (s.width, s.height) == (320, 180)
    assert s.fx / s.width == pytest.approx(k.fx / k.width) and s.fy / s.height == pytest.approx(k.fy / k.height)
    # The image's edge pixels (-0.5 and width - 0.5) stay the edges.
    assert (-0.5 - s.cx) / s.fx == pytest.approx((-0.5 - k.cx) / k.fx)
    assert (s.width - 0.5 - s.cx) / s.fx == pytest.approx((k.width - 0.5 - k.cx) / k.fx)
