"""push_box: both arms push a long box across the table into the marked target region (symmetric)."""

from __future__ import annotations

import mujoco
import numpy as np

from pa_bicoop_ros.sim.simulation import CellSimulation
from pa_bicoop_ros.sim.tasks.base import Region, Task, add_box, add_free_body, add_table_marker, marker_position, place_marker, tilt_deg

BOX = "push_box"
TARGET = "push_target"
BOX_HALF = (0.02, 0.085, 0.02)
TARGET_HALF = (0.025, 0.10)  # the region's half size on the table (x, y)
PUSH_Y = 0.07  # each arm pushes this far from the box's centre along its length


class PushBox(Task):
    name = "push_box"
    instructions = (
        "push the box into the target area with both arms",
        "slide the box forward onto the marked region",
        "use both grippers to push the box to the target",
    )
    time_limit_s = 20.0
    region = Region(x=(0.11, 0.12), y=(-0.01, 0.01), yaw_deg=(-5.0, 5.0))
    target_region = Region(x=(0.18, 0.195), y=(-0.01, 0.01))

    def add_objects(self, spec: mujoco.MjSpec) -> None:
        box = add_free_body(spec, BOX)
        geom = add_box(box, BOX_HALF, (0.0, 0.0, 0.0), (0.85, 0.3, 0.2, 1.0), mass=0.08)
        geom.friction = [0.5, 0.005, 0.0001]
        add_table_marker(spec, TARGET, TARGET_HALF, (0.2, 0.75, 0.3, 1.0))

    def randomise(self, sim: CellSimulation, rng: np.random.Generator) -> None:
        sim.place_body(BOX, self.region.sample(rng, BOX_HALF[2]))
        place_marker(sim, TARGET, self.target_region.sample(rng, 0.0)[:3, 3])

    def target_position(self, sim: CellSimulation) -> np.ndarray:
        return marker_position(sim, TARGET)

    def success(self, sim: CellSimulation) -> bool:
        pose = sim.body_pose(BOX)
        offset = np.abs(pose[:2, 3] - self.target_position(sim)[:2])
        inside = offset[0] <= TARGET_HALF[0] and offset[1] <= TARGET_HALF[1] - BOX_HALF[1] + 0.02
        return bool(inside and tilt_deg(pose) <= 10.0)
