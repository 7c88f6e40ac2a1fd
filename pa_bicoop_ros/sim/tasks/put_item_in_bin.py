"""put_item_in_bin: one arm lifts and holds the bin while the other drops the cube into it.

A longer task with role switches: the holder primary (takes the bin), the picker primary (picks
the cube and puts it in), the holder primary again (sets the bin down). Each episode draws the
picker: the cube lies on its side of the table, the bin between the arms, and the holder takes
the bin by its wall nearer to it. The item must end inside the bin, the bin upright on the table,
nothing held.
"""

from __future__ import annotations

from collections.abc import Iterator

import mujoco
import numpy as np

from pa_bicoop_ros.geometry.se3 import invert
from pa_bicoop_ros.keyframe import BimanualKeyframe
from pa_bicoop_ros.sim.experts import ArmGoal, ScriptedExpert, lifted
from pa_bicoop_ros.sim.grasping import Graspable
from pa_bicoop_ros.sim.simulation import CellSimulation
from pa_bicoop_ros.sim.tasks.base import Region, Task, add_box, add_free_body, draw_side, is_held, other_side, tilt_deg

BIN = "bin"
ITEM = "bin_item"
BIN_HALF = (0.045, 0.045, 0.02)  # outer half size; walls and floor WALL thick
WALL = 0.004
# The tops of the bin's two walls along its y axis, by the arm they are nearer to.
BIN_HANDLE_SITES = {"left": "bin_wall_left", "right": "bin_wall_right"}
ITEM_HALF = 0.0125
ITEM_SITE = "bin_item_centre"
BIN_LIFT = 0.03


class PutItemInBinExpert(ScriptedExpert):
    DROP_HEIGHT = 0.075  # above the rim
    DROP_OFFSET = 0.035  # from the bin's centre towards the picker, away from the holder's gripper on the wall

    def plan(self) -> Iterator[BimanualKeyframe]:
        sim = self.sim
        picker = self.task.picker(sim)
        holder = other_side(picker)
        wall = sim.site_position(BIN_HANDLE_SITES[holder])
        bin_pose = sim.body_pose(BIN)
        above_wall, at_wall = (self.reachable_pose(holder, p, bin_pose[:3, 1]) for p in (lifted(wall, 0.04), wall))
        wall_lifted = self.reachable_pose(holder, lifted(wall, BIN_LIFT), carrying_from=at_wall)
        item = sim.site_position(ITEM_SITE)
        item_pose = sim.body_pose(ITEM)
        above_item, at_item = (self.reachable_pose(picker, p, item_pose[:3, 0]) for p in (lifted(item, 0.04), item))
        item_lifted = self.reachable_pose(picker, lifted(item, 0.08), carrying_from=at_item)

        yield self.keyframe(holder, **{holder: ArmGoal(above_wall, False)})
        yield self.keyframe(holder, **{holder: ArmGoal(at_wall, False, True)})
        yield self.keyframe(holder, **{holder: ArmGoal(at_wall, True, True)})
        yield self.keyframe(holder, **{holder: ArmGoal(wall_lifted, True, True), picker: ArmGoal(above_item, False)})
        yield self.keyframe(picker, **{picker: ArmGoal(at_item, False, True)})
        yield self.keyframe(picker, **{picker: ArmGoal(at_item, True, True)})
        yield self.keyframe(picker, **{picker: ArmGoal(item_lifted, True)})

        bin_pose = sim.body_pose(BIN)
        towards_picker = bin_pose[:3, 1] * (1.0 if picker == "left" else -1.0)
        drop = bin_pose[:3,
                        3] + self.DROP_OFFSET * towards_picker + np.array([0.0, 0.0, BIN_HALF[2] + self.DROP_HEIGHT])
        over_bin = self.reachable_pose(picker, drop)
        yield self.keyframe(picker, **{picker: ArmGoal(over_bin, True)})
        yield self.keyframe(picker, **{picker: ArmGoal(over_bin, False)})
        yield self.keyframe(holder,
                            **{holder: ArmGoal(at_wall, True, True),
                               picker: ArmGoal(self.raised(picker, over_bin, 0.03), False)})
        yield self.keyframe(holder, **{holder: ArmGoal(at_wall, False, True)})
        yield self.keyframe(holder, **{holder: ArmGoal(above_wall, False)})


class PutItemInBin(Task):
    name = "put_item_in_bin"
    instructions = (
        "hold the bin up with the {holder} arm and put the cube in it with the {picker} arm",
        "lift the bin and drop the cube into it",
        "put the red cube into the bin while the other arm holds the bin",
    )
    time_limit_s = 40.0
    expert = PutItemInBinExpert
    placed_body = BIN
    draws_roles = True
    region = Region(x=(0.10, 0.16), y=(-0.03, 0.03), yaw_deg=(-20.0, 20.0))
    # For a right-arm picker; a left-arm picker's cube lies in this region mirrored.
    item_region = Region(x=(0.10, 0.16), y=(-0.11, -0.07), yaw_deg=(-45.0, 45.0))
    graspables = (Graspable(BIN, tuple(BIN_HANDLE_SITES.values())), Graspable(ITEM, (ITEM_SITE,)))

    def add_objects(self, spec: mujoco.MjSpec) -> None:
        colour = (0.3, 0.6, 0.35, 1.0)
        hx, hy, hz = BIN_HALF
        container = add_free_body(spec, BIN)
        add_box(container, (hx, hy, WALL / 2), (0.0, 0.0, -hz + WALL / 2), colour, mass=0.02)
        for sign in (1.0, -1.0):
            add_box(container, (WALL / 2, hy, hz), (sign * (hx - WALL / 2), 0.0, 0.0), colour, mass=0.01)
            add_box(container, (hx - WALL, WALL / 2, hz), (0.0, sign * (hy - WALL / 2), 0.0), colour, mass=0.01)
        for side, sign in (("left", 1.0), ("right", -1.0)):
            container.add_site(name=BIN_HANDLE_SITES[side], pos=[0.0, sign * (hy - WALL / 2), hz - 0.008])
        item = add_free_body(spec, ITEM)
        add_box(item, (ITEM_HALF,) * 3, (0.0, 0.0, 0.0), (0.85, 0.15, 0.15, 1.0), mass=0.02)
        item.add_site(name=ITEM_SITE)

    def randomise(self, sim: CellSimulation, rng: np.random.Generator) -> None:
        picker = draw_side(rng)
        sim.place_body(BIN, self.region.sample(rng, BIN_HALF[2]))
        item_region = self.item_region if picker == "right" else self.item_region.mirrored()
        sim.place_body(ITEM, item_region.sample(rng, ITEM_HALF))

    def regions(self) -> dict[str, Region]:
        return {"bin": self.region, "cube (right arm picks; mirrored in y for the left)": self.item_region}

    def picker(self, sim: CellSimulation) -> str:
        """The arm that puts the cube in: the one on whose side the cube starts."""
        return "right" if sim.body_pose(ITEM)[1, 3] < 0.0 else "left"

    def episode_instructions(self, sim: CellSimulation) -> tuple[str, ...]:
        picker = self.picker(sim)
        return tuple(text.format(holder=other_side(picker), picker=picker) for text in self.instructions)

    def success(self, sim: CellSimulation) -> bool:
        bin_pose = sim.body_pose(BIN)
        item_in_bin = (invert(bin_pose) @ sim.body_pose(ITEM))[:3, 3]
        inside = np.all(np.abs(item_in_bin[:2]) <= BIN_HALF[0] - WALL) and item_in_bin[2] <= BIN_HALF[2]
        bin_down = bin_pose[2, 3] <= BIN_HALF[2] + 0.005 and tilt_deg(bin_pose) <= 10.0
        return bool(inside and bin_down and not is_held(sim, BIN) and not is_held(sim, ITEM))
