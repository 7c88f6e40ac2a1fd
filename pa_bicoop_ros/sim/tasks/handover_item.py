"""handover_item: the right arm picks the bar, hands it to the left arm, which places it on the target.

Asymmetric with a role switch: the right arm is primary while it picks and presents the bar, the
left arm while it takes it over and places it.
"""

from __future__ import annotations

import mujoco
import numpy as np

from pa_bicoop_ros.sim.grasping import Graspable
from pa_bicoop_ros.sim.simulation import CellSimulation
from pa_bicoop_ros.sim.tasks.base import Region, Task, add_box, add_free_body, add_table_marker, is_held, marker_position, place_marker

BAR = "handover_bar"
TARGET = "handover_target"
BAR_HALF = (0.075, 0.01, 0.01)  # long along its own x axis
END_X = 0.05  # the grasp points, either side of the centre along the bar
END_SITES = {"right": "handover_bar_end_right", "left": "handover_bar_end_left"}
TARGET_RADIUS = 0.04


class HandoverItem(Task):
    name = "handover_item"
    instructions = (
        "hand the bar from the right arm to the left arm and put it on the target",
        "pass the bar over to the left gripper and place it on the green mark",
        "right arm picks up the bar, left arm takes it and puts it down on the target",
    )
    time_limit_s = 30.0
    # Yaw 90 degrees: the bar lies along the cell's y, its "right" end towards the right arm.
    region = Region(x=(0.10, 0.12), y=(-0.03, -0.01), yaw_deg=(85.0, 95.0))
    target_region = Region(x=(0.11, 0.13), y=(0.04, 0.06))
    graspables = (Graspable(BAR, tuple(END_SITES.values())),)

    def add_objects(self, spec: mujoco.MjSpec) -> None:
        bar = add_free_body(spec, BAR)
        add_box(bar, BAR_HALF, (0.0, 0.0, 0.0), (0.9, 0.75, 0.1, 1.0), mass=0.03)
        bar.add_site(name=END_SITES["right"], pos=[-END_X, 0.0, 0.0])
        bar.add_site(name=END_SITES["left"], pos=[END_X, 0.0, 0.0])
        add_table_marker(spec, TARGET, (TARGET_RADIUS, TARGET_RADIUS), (0.2, 0.75, 0.3, 1.0))

    def randomise(self, sim: CellSimulation, rng: np.random.Generator) -> None:
        sim.place_body(BAR, self.region.sample(rng, BAR_HALF[2]))
        place_marker(sim, TARGET, self.target_region.sample(rng, 0.0)[:3, 3])

    def target_position(self, sim: CellSimulation) -> np.ndarray:
        return marker_position(sim, TARGET)

    def success(self, sim: CellSimulation) -> bool:
        pose = sim.body_pose(BAR)
        on_target = np.linalg.norm(pose[:2, 3] - self.target_position(sim)[:2]) <= TARGET_RADIUS
        on_table = pose[2, 3] <= BAR_HALF[2] + 0.005
        return bool(on_target and on_table and not is_held(sim, BAR))
