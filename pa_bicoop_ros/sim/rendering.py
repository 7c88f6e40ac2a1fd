"""RGB and metric depth images from the cell's cameras, as the RGB-D drivers of the real rig give them.

RGB is uint8 (H, W, 3); depth is float32 metres along the optical axis (MuJoCo's depth renderer
linearises the z-buffer into metres itself), with 0 where the camera sees nothing inside its
`depth_range`, the "no return" value of the real sensors. The image size is the camera's own
(intrinsics width x height): MuJoCo's camera was built from those intrinsics, so any other size
would change the projection.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass

import mujoco
import numpy as np

from pa_bicoop_ros.cell.config import CameraConfig, CellConfig
from pa_bicoop_ros.geometry.camera import PinholeIntrinsics
from pa_bicoop_ros.sim.mjcf import element_id

GL_BACKENDS = ("egl", "osmesa")  # the headless backends MuJoCo offers on Linux


class RenderingUnavailable(RuntimeError):
    """No OpenGL context could be created for offscreen rendering."""


@dataclass(frozen=True, eq=False)
class RGBDFrame:
    rgb: np.ndarray  # (H, W, 3) uint8
    depth_m: np.ndarray  # (H, W) float32, 0 = no return


def resized_camera(camera: CameraConfig, width: int, height: int) -> CameraConfig:
    """The same camera (pose, field of view) imaging onto `width` x `height` pixels.

    Each axis scales on its own, so a different aspect ratio changes the pixels' shape, not the
    view. Pixel centres sit at integers: a pixel edge at -0.5 stays at -0.5.
    """
    k = camera.intrinsics
    sx, sy = width / k.width, height / k.height
    intrinsics = PinholeIntrinsics(
        fx=k.fx * sx, fy=k.fy * sy, cx=(k.cx + 0.5) * sx - 0.5, cy=(k.cy + 0.5) * sy - 0.5, width=width, height=height
    )
    return dataclasses.replace(camera, intrinsics=intrinsics)


def with_cameras(cell: CellConfig, cameras: list[CameraConfig]) -> CellConfig:
    """The cell with its cameras replaced (e.g. by resized ones for previews and benchmarks)."""
    return dataclasses.replace(cell, cameras={camera.name: camera for camera in cameras})


class CameraRenderer:
    """Renders one cell camera of a compiled cell model; reuse it for every frame (the GL context is costly)."""

    def __init__(self, model: mujoco.MjModel, camera: CameraConfig) -> None:
        self.camera = camera
        self._camera_id = element_id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera.name)
        width, height = camera.intrinsics.width, camera.intrinsics.height
        backend = os.environ.get("MUJOCO_GL", "")
        if backend not in GL_BACKENDS:
            raise RenderingUnavailable(
                f"MUJOCO_GL={backend!r}: offscreen rendering here needs MUJOCO_GL=egl (Mesa's libEGL) "
                "or MUJOCO_GL=osmesa (Debian's libosmesa6), set before mujoco is first imported"
            )
        try:
            self._renderer = mujoco.Renderer(model, height=height, width=width)
        except Exception as error:  # the backends raise assorted types (ImportError, RuntimeError, GLError)
            raise RenderingUnavailable(
                f"MUJOCO_GL={backend}: cannot create an OpenGL context ({error}); install Mesa's libEGL for "
                "MUJOCO_GL=egl, or Debian's libosmesa6 for MUJOCO_GL=osmesa"
            ) from error

    def render(self, data: mujoco.MjData) -> RGBDFrame:
        # One scene, drawn twice: colour, then the depth buffer.
        self._renderer.update_scene(data, camera=self._camera_id)
        rgb = self._renderer.render().copy()
        self._renderer.enable_depth_rendering()
        depth = self._renderer.render().astype(np.float32)
        self._renderer.disable_depth_rendering()
        near, far = self.camera.depth_range
        depth[(depth < near) | (depth > far)] = 0.0
        return RGBDFrame(rgb=rgb, depth_m=depth)

    def close(self) -> None:
        self._renderer.close()

    def __enter__(self) -> CameraRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
