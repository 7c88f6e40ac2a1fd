"""push_box: both arms push a long box across the table into the marked target region (symmetric).

The box lies across the arms' front (long along its own y) and is pushed along its own x, so its
goal is drawn in the box's own frame: some centimetres ahead and a little to either side, the mark
turned with the box. The box's yaw turns the push, so the goal moves in both x and y of the cell.
"""

from __future__ import annotations

import mujoco
import numpy as np

from pa_bicoop_ros.geometry.se3 import invert
from pa_bicoop_ros.sim.simulation import CellSimulation
from pa_bicoop_ros.sim.tasks.base import Region, Task, add_box, add_free_body, add_table_marker, marker_pose, place_marker, tilt_deg

BOX = "push_box"
TARGET = "push_target"
BOX_HALF = (0.02, 0.085, 0.02)
TARGET_HALF = (0.025, 0.10)  # the region's half size on the table, in the mark's own frame (x, y)
PUSH_Y = 0.07  # each arm pushes this far from the box's centre along its length


class PushBox(Task):
    name = "push_box"
    instructions = (
        "push the box into the target area with both arms",
        "slide the box forward onto the marked region",
        "use both grippers to push the box to the target",
    )
    time_limit_s = 20.0
    region = Region(x=(0.13, 0.19), y=(-0.03, 0.03), yaw_deg=(-20.0, 20.0))
    # The mark's centre in the box's start frame: how far ahead (x) and aside (y) it is pushed.
    goal_region = Region(x=(0.04, 0.07), y=(-0.01, 0.01))

    def add_objects(self, spec: mujoco.MjSpec) -> None:
        box = add_free_body(spec, BOX)
        geom = add_box(box, BOX_HALF, (0.0, 0.0, 0.0), (0.85, 0.3, 0.2, 1.0), mass=0.08)
        geom.friction = [0.5, 0.005, 0.0001]
        add_table_marker(spec, TARGET, TARGET_HALF, (0.2, 0.75, 0.3, 1.0))

    def randomise(self, sim: CellSimulation, rng: np.random.Generator) -> None:
        box = self.region.sample(rng, BOX_HALF[2])
        sim.place_body(BOX, box)
        goal = box @ self.goal_region.sample(rng, -BOX_HALF[2])  # the mark lies on the table
        place_marker(sim, TARGET, goal)

    def regions(self) -> dict[str, Region]:
        return {"box": self.region, "mark (in the box's frame)": self.goal_region}

    def target_pose(self, sim: CellSimulation) -> np.ndarray:
        return marker_pose(sim, TARGET)

    def target_position(self, sim: CellSimulation) -> np.ndarray:
        return self.target_pose(sim)[:3, 3]

    def success(self, sim: CellSimulation) -> bool:
        pose = sim.body_pose(BOX)
        offset = np.abs((invert(self.target_pose(sim)) @ pose)[:2, 3])
        inside = offset[0] <= TARGET_HALF[0] and offset[1] <= TARGET_HALF[1] - BOX_HALF[1] + 0.02
        return bool(inside and tilt_deg(pose) <= 10.0)
