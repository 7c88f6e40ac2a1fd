"""handover_item: one arm picks the bar, hands it to the other, which places it on the target.

Asymmetric with a role switch, in either direction: each episode draws the giver. The bar lies
across the cell's centre line on the giver's side, the mark on the taker's side. The giver is
primary while it picks and presents the bar, the taker while it takes it over and places it.
"""

from __future__ import annotations

import mujoco
import numpy as np

from pa_bicoop_ros.sim.grasping import Graspable
from pa_bicoop_ros.sim.simulation import CellSimulation
from pa_bicoop_ros.sim.tasks.base import (
    Region, Task, add_box, add_free_body, add_table_marker, draw_side, is_held, marker_pose, other_side, place_marker,
)

BAR = "handover_bar"
TARGET = "handover_target"
BAR_HALF = (0.075, 0.01, 0.01)  # long along its own x axis
END_X = 0.05  # the grasp points, either side of the centre along the bar
# At a yaw near 90 degrees the bar lies along the cell's y: its "right" end towards the right arm.
END_SITES = {"right": "handover_bar_end_right", "left": "handover_bar_end_left"}
TARGET_RADIUS = 0.04


class HandoverItem(Task):
    name = "handover_item"
    instructions = (
        "hand the bar from the {giver} arm to the {taker} arm and put it on the target",
        "pass the bar over to the {taker} gripper and place it on the green mark",
        "{giver} arm picks up the bar, {taker} arm takes it and puts it down on the target",
    )
    time_limit_s = 30.0
    # For a right-arm giver; a left-arm giver's regions are these mirrored across the centre line.
    region = Region(x=(0.10, 0.16), y=(-0.045, -0.005), yaw_deg=(70.0, 110.0))
    target_region = Region(x=(0.10, 0.16), y=(0.02, 0.07))
    graspables = (Graspable(BAR, tuple(END_SITES.values())),)

    def add_objects(self, spec: mujoco.MjSpec) -> None:
        bar = add_free_body(spec, BAR)
        add_box(bar, BAR_HALF, (0.0, 0.0, 0.0), (0.9, 0.75, 0.1, 1.0), mass=0.03)
        bar.add_site(name=END_SITES["right"], pos=[-END_X, 0.0, 0.0])
        bar.add_site(name=END_SITES["left"], pos=[END_X, 0.0, 0.0])
        add_table_marker(spec, TARGET, (TARGET_RADIUS, TARGET_RADIUS), (0.2, 0.75, 0.3, 1.0))

    def randomise(self, sim: CellSimulation, rng: np.random.Generator) -> None:
        giver = draw_side(rng)
        bar_region, target_region = (self.region, self.target_region) if giver == "right" else (
            self.region.mirrored(), self.target_region.mirrored())
        sim.place_body(BAR, bar_region.sample(rng, BAR_HALF[2]))
        place_marker(sim, TARGET, target_region.sample(rng, 0.0))

    def regions(self) -> dict[str, Region]:
        return {"bar (right arm gives; mirrored in y for the left)": self.region, "mark (right arm gives)": self.target_region}

    def giver(self, sim: CellSimulation) -> str:
        """The arm that picks the bar up: the one whose side the mark is not on."""
        return "right" if self.target_position(sim)[1] > 0.0 else "left"

    def episode_instructions(self, sim: CellSimulation) -> tuple[str, ...]:
        giver = self.giver(sim)
        return tuple(text.format(giver=giver, taker=other_side(giver)) for text in self.instructions)

    def target_position(self, sim: CellSimulation) -> np.ndarray:
        return marker_pose(sim, TARGET)[:3, 3]

    def success(self, sim: CellSimulation) -> bool:
        pose = sim.body_pose(BAR)
        on_target = np.linalg.norm(pose[:2, 3] - self.target_position(sim)[:2]) <= TARGET_RADIUS
        on_table = pose[2, 3] <= BAR_HALF[2] + 0.005
        return bool(on_target and on_table and not is_held(sim, BAR))
