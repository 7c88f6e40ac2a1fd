"""put_item_in_bin: the left arm lifts and holds the bin while the right arm drops the cube into it.

A longer task with role switches: left primary (takes the bin), right primary (picks the cube and
puts it in), left primary again (sets the bin down). The item must end inside the bin, the bin
upright on the table, nothing held.
"""

from __future__ import annotations

import mujoco
import numpy as np

from pa_bicoop_ros.geometry.se3 import invert
from pa_bicoop_ros.sim.grasping import Graspable
from pa_bicoop_ros.sim.simulation import CellSimulation
from pa_bicoop_ros.sim.tasks.base import Region, Task, add_box, add_free_body, is_held, tilt_deg

BIN = "bin"
ITEM = "bin_item"
BIN_HALF = (0.045, 0.045, 0.02)  # outer half size; walls and floor WALL thick
WALL = 0.004
BIN_HANDLE_SITE = "bin_wall_left"  # the top of the wall nearer the left arm
ITEM_HALF = 0.0125
ITEM_SITE = "bin_item_centre"
BIN_LIFT = 0.03


class PutItemInBin(Task):
    name = "put_item_in_bin"
    instructions = (
        "hold the bin up with the left arm and put the cube in it with the right arm",
        "lift the bin and drop the cube into it",
        "put the red cube into the bin while the other arm holds the bin",
    )
    time_limit_s = 40.0
    bin_region = Region(x=(0.11, 0.13), y=(-0.01, 0.01), yaw_deg=(-5.0, 5.0))
    item_region = Region(x=(0.11, 0.13), y=(-0.10, -0.08), yaw_deg=(-20.0, 20.0))
    graspables = (Graspable(BIN, (BIN_HANDLE_SITE,)), Graspable(ITEM, (ITEM_SITE,)))

    def add_objects(self, spec: mujoco.MjSpec) -> None:
        colour = (0.3, 0.6, 0.35, 1.0)
        hx, hy, hz = BIN_HALF
        container = add_free_body(spec, BIN)
        add_box(container, (hx, hy, WALL / 2), (0.0, 0.0, -hz + WALL / 2), colour, mass=0.02)
        for sign in (1.0, -1.0):
            add_box(container, (WALL / 2, hy, hz), (sign * (hx - WALL / 2), 0.0, 0.0), colour, mass=0.01)
            add_box(container, (hx - WALL, WALL / 2, hz), (0.0, sign * (hy - WALL / 2), 0.0), colour, mass=0.01)
        container.add_site(name=BIN_HANDLE_SITE, pos=[0.0, hy - WALL / 2, hz - 0.008])
        item = add_free_body(spec, ITEM)
        add_box(item, (ITEM_HALF,) * 3, (0.0, 0.0, 0.0), (0.85, 0.15, 0.15, 1.0), mass=0.02)
        item.add_site(name=ITEM_SITE)

    def randomise(self, sim: CellSimulation, rng: np.random.Generator) -> None:
        sim.place_body(BIN, self.bin_region.sample(rng, BIN_HALF[2]))
        sim.place_body(ITEM, self.item_region.sample(rng, ITEM_HALF))

    def success(self, sim: CellSimulation) -> bool:
        bin_pose = sim.body_pose(BIN)
        item_in_bin = (invert(bin_pose) @ sim.body_pose(ITEM))[:3, 3]
        inside = np.all(np.abs(item_in_bin[:2]) <= BIN_HALF[0] - WALL) and item_in_bin[2] <= BIN_HALF[2]
        bin_down = bin_pose[2, 3] <= BIN_HALF[2] + 0.005 and tilt_deg(bin_pose) <= 10.0
        return bool(inside and bin_down and not is_held(sim, BIN) and not is_held(sim, ITEM))
