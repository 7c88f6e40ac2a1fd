"""push_box: both arms push a long box across the table into the marked target region (symmetric).

The box lies across the arms' front (long along its own y) and is pushed along its own x, so its
goal is drawn in the box's own frame: some centimetres ahead and a little to either side, the mark
turned with the box. The box's yaw turns the push, so the goal moves in both x and y of the cell.
"""

from __future__ import annotations

from collections.abc import Iterator

import mujoco
import numpy as np

from pa_bicoop_ros.geometry.se3 import invert
from pa_bicoop_ros.keyframe import BimanualKeyframe
from pa_bicoop_ros.sim.experts import ScriptedExpert, both_arms, lifted
from pa_bicoop_ros.sim.mjcf import FingerGeometry
from pa_bicoop_ros.sim.simulation import CellSimulation
from pa_bicoop_ros.sim.tasks.base import (
    Region,
    Task,
    add_box,
    add_free_body,
    add_table_marker,
    marker_pose,
    place_marker,
    tilt_deg,
)

BOX = "push_box"
TARGET = "push_target"
BOX_HALF = (0.02, 0.085, 0.02)
TARGET_HALF = (0.025, 0.10)  # the region's half size on the table, in the mark's own frame (x, y)
PUSH_Y = 0.07  # each arm pushes this far from the box's centre along its length


class PushBoxExpert(ScriptedExpert):
    TOOL_HEIGHT = 0.022
    # From the box's back face to the tool point: half a finger's width (the fingers close along
    # the box, so they meet it side by side) and a gap.
    CLEARANCE = 0.02

    def plan(self) -> Iterator[BimanualKeyframe]:
        box = self.sim.body_pose(BOX)
        target = self.task.target_position(self.sim)
        push_axis, length_axis = box[:3, 0], box[:3, 1]
        # The fingers start a gap behind the box: push that much further.
        gap = self.CLEARANCE - FingerGeometry().half_size[0]
        distance = float((target - box[:3, 3])[:2] @ push_axis[:2]) + gap
        poses = {}
        for side, sign in (("left", 1.0), ("right", -1.0)):
            contact = box[:3, 3] + sign * PUSH_Y * length_axis - (BOX_HALF[0] + self.CLEARANCE) * push_axis
            contact[2] = self.TOOL_HEIGHT
            pushed = contact + distance * push_axis
            waypoints = [lifted(contact, 0.03), contact, pushed, lifted(pushed, 0.05)]
            poses[side] = [self.reachable_pose(side, waypoint, length_axis) for waypoint in waypoints]
        # The grippers close on the way down and push closed, side by side along the box, in one
        # push to the mark: a policy can aim at the mark it sees, where pushes of a third (2 cm each,
        # as large as its error) left it unable to tell one from the next (#15, ninth pass).
        yield self.keyframe("left", **both_arms(poses, 0, closed=True))
        for index in (1, 2):
            yield self.keyframe("left", **both_arms(poses, index, closed=True, ignore_collisions=True))
        yield self.keyframe("left", **both_arms(poses, 3, closed=True))


class PushBox(Task):
    name = "push_box"
    instructions = (
        "push the box into the target area with both arms",
        "slide the box forward onto the marked region",
        "use both grippers to push the box to the target",
    )
    time_limit_s = 20.0
    expert = PushBoxExpert
    placed_body = BOX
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
