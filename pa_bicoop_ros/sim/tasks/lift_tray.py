"""lift_tray: both arms grasp the tray's two handles and lift it together, level (symmetric, synchronous)."""

from __future__ import annotations

from collections.abc import Iterator

import mujoco
import numpy as np

from pa_bicoop_ros.cell.config import ARM_SIDES
from pa_bicoop_ros.keyframe import BimanualKeyframe
from pa_bicoop_ros.sim.experts import ScriptedExpert, both_arms, lifted
from pa_bicoop_ros.sim.grasping import Graspable
from pa_bicoop_ros.sim.simulation import CellSimulation
from pa_bicoop_ros.sim.tasks.base import Region, Task, add_box, add_free_body, tilt_deg

TRAY = "tray"
PLATE_HALF = (0.04, 0.105, 0.005)
HANDLE_HALF = (0.012, 0.008, 0.014)
HANDLE_Y = 0.09  # handle centres on the tray's y axis, either side
HANDLE_SITES = {"left": "tray_handle_left", "right": "tray_handle_right"}  # the handle nearer each arm
LIFT_HEIGHT = 0.04  # the tray's rise the expert aims for
SUCCESS_RISE = 0.025  # the plate must be this much above its resting height
SUCCESS_TILT_DEG = 12.0


class LiftTrayExpert(ScriptedExpert):
    def plan(self) -> Iterator[BimanualKeyframe]:
        tray = self.sim.body_pose(TRAY)
        across_handle = tray[:3, 0]
        poses = {}
        for side in ARM_SIDES:
            handle = self.sim.site_position(HANDLE_SITES[side])
            # The approach from above needs its own tilt only: the carried waypoints share one.
            above = self.reachable_pose(side, lifted(handle, 0.05), across_handle)
            carried = [handle, lifted(handle, LIFT_HEIGHT)]
            poses[side] = [above, *self.reachable_poses(side, carried, across_handle)]
        yield self.keyframe("left", **both_arms(poses, 0, closed=False))
        yield self.keyframe("left", **both_arms(poses, 1, closed=False, ignore_collisions=True))
        yield self.keyframe("left", **both_arms(poses, 1, closed=True, ignore_collisions=True))
        # One lift, not two halves of 2 cm: a step as large as a policy's error cannot be told
        # from the one before it (#15, ninth pass).
        yield self.keyframe("left", **both_arms(poses, 2, closed=True, ignore_collisions=True))


class LiftTray(Task):
    name = "lift_tray"
    instructions = (
        "lift the tray with both arms",
        "pick up the tray together",
        "raise the tray off the table, keeping it level",
    )
    time_limit_s = 20.0
    expert = LiftTrayExpert
    placed_body = TRAY
    # Each handle must stay inside its own arm's reach: the yaw swings them +-0.04 m in x.
    region = Region(x=(0.17, 0.23), y=(-0.04, 0.04), yaw_deg=(-20.0, 20.0))
    graspables = (Graspable(TRAY, tuple(HANDLE_SITES.values())),)

    def add_objects(self, spec: mujoco.MjSpec) -> None:
        tray = add_free_body(spec, TRAY)
        add_box(tray, PLATE_HALF, (0.0, 0.0, 0.0), (0.2, 0.45, 0.8, 1.0), mass=0.06)
        for site, sign in ((HANDLE_SITES["left"], 1.0), (HANDLE_SITES["right"], -1.0)):
            centre = (0.0, sign * HANDLE_Y, PLATE_HALF[2] + HANDLE_HALF[2])
            add_box(tray, HANDLE_HALF, centre, (0.1, 0.3, 0.6, 1.0), mass=0.01)
            tray.add_site(name=site, pos=list(centre))

    def randomise(self, sim: CellSimulation, rng: np.random.Generator) -> None:
        sim.place_body(TRAY, self.region.sample(rng, PLATE_HALF[2]))

    def regions(self) -> dict[str, Region]:
        return {"tray": self.region}

    def success(self, sim: CellSimulation) -> bool:
        pose = sim.body_pose(TRAY)
        return bool(pose[2, 3] - PLATE_HALF[2] >= SUCCESS_RISE and tilt_deg(pose) <= SUCCESS_TILT_DEG)
