"""handover_item: one arm picks the bar, hands it to the other, which places it on the target.

Asymmetric with a role switch, in either direction: each episode draws the giver. The bar lies
across the cell's centre line on the giver's side, the mark on the taker's side. The giver is
primary while it picks and presents the bar, the taker while it takes it over and places it.
"""

from __future__ import annotations

from collections.abc import Iterator

import mujoco
import numpy as np

from pa_bicoop_ros.keyframe import BimanualKeyframe
from pa_bicoop_ros.sim.experts import ArmGoal, ScriptedExpert, lifted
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


class HandoverItemExpert(ScriptedExpert):
    # Where the giver presents its end of the bar: in front of the cell's centre, on its own side.
    HANDOVER_POINT = np.array([0.13, 0.06, 0.04])  # for the left arm; y mirrored for the right
    PLACE_CLEARANCE = 0.004  # the bar is let go this far above the table

    def plan(self) -> Iterator[BimanualKeyframe]:
        sim = self.sim
        giver = self.task.giver(sim)
        taker = other_side(giver)
        bar = sim.body_pose(BAR)
        giver_end = sim.site_position(END_SITES[giver])
        across_bar = bar[:3, 1]
        above, at = (self.reachable_pose(giver, p, across_bar) for p in (lifted(giver_end, 0.04), giver_end))
        yield self.keyframe(giver, **{giver: ArmGoal(above, False)})
        yield self.keyframe(giver, **{giver: ArmGoal(at, False, True)})
        yield self.keyframe(giver, **{giver: ArmGoal(at, True, True)})
        point = self.HANDOVER_POINT * np.array([1.0, 1.0 if giver == "left" else -1.0, 1.0])
        presented = self.reachable_pose(giver, point, carrying_from=at)
        yield self.keyframe(giver, **{giver: ArmGoal(presented, True)})

        # Take the bar where it really is now, fingers across it.
        bar = sim.body_pose(BAR)
        taker_end = sim.site_position(END_SITES[taker])
        before, grasp = (self.reachable_pose(taker, p, bar[:3, 1]) for p in (lifted(taker_end, 0.04), taker_end))
        yield self.keyframe(taker, **{taker: ArmGoal(before, False)})
        yield self.keyframe(taker, **{taker: ArmGoal(grasp, False, True)})
        yield self.keyframe(taker, **{taker: ArmGoal(grasp, True, True)})
        yield self.keyframe(giver, **{giver: ArmGoal(presented, False, True)})
        retreat = self.raised(giver, presented, 0.04)
        yield self.keyframe(giver, **{giver: ArmGoal(retreat, False)})

        # Place: the bar's centre over the target, at its resting height.
        bar = sim.body_pose(BAR)
        tool_to_centre = bar[:3, 3] - sim.tool_pose(taker)[:3, 3]
        target = self.task.target_position(sim)
        centre = np.array([target[0], target[1], BAR_HALF[2] + self.PLACE_CLEARANCE])
        place_tool_position = centre - tool_to_centre
        above_place, place = (
            self.reachable_pose(taker, p, carrying_from=grasp) for p in (lifted(place_tool_position, 0.04),
                                                                         place_tool_position)
        )
        yield self.keyframe(taker, **{taker: ArmGoal(above_place, True)})
        yield self.keyframe(taker, **{taker: ArmGoal(place, True, True)})
        yield self.keyframe(taker, **{taker: ArmGoal(place, False, True)})
        yield self.keyframe(taker, **{taker: ArmGoal(self.raised(taker, place, 0.04), False)})


class HandoverItem(Task):
    name = "handover_item"
    instructions = (
        "hand the bar from the {giver} arm to the {taker} arm and put it on the target",
        "pass the bar over to the {taker} gripper and place it on the green mark",
        "{giver} arm picks up the bar, {taker} arm takes it and puts it down on the target",
    )
    time_limit_s = 30.0
    expert = HandoverItemExpert
    placed_body = BAR
    draws_roles = True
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
        return {"bar (right arm gives; mirrored in y for the left)": self.region,
                "mark (right arm gives)": self.target_region}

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
