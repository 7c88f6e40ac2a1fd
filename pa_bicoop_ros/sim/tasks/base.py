"""What a simulated task is: a scene, its randomisation, instructions, a success test and a time limit.

Tasks follow RLBench2's bimanual categories (the paper's Simulation section), sized to the DoFbot's
reach: the tool point reaches about 0.31 m from the shoulder (z 0.1075) of each arm, whose bases
stand at y = +-0.16 facing +x; with the approach tilted inside the arm's plane (the experts'
grasps), a tool point on the table is reachable with joint margin from about x 0.06 to 0.22 in
front of the bases and up to about 0.08 past the cell's centre line (docs/tasks.md has the map).
Every task draws its objects and targets from regions as wide as that reach allows for the arms
that must serve them (a policy that does not look cannot succeed), and an asymmetric task also
draws which arm plays which role. Success is computed from the simulator's state alone (object
poses and what the grippers hold).

A task owns its scripted expert (`expert`, a sim.experts.ScriptedExpert subclass, in the same
module). Defining a Task subclass that sets `name` registers it (`REGISTERED_TASKS`, read through
sim/task_registry.py), so a new task is one module in sim/tasks/ and nothing else lists it.
"""

from __future__ import annotations

import math
from abc import abstractmethod
from dataclasses import dataclass

import mujoco
import numpy as np

from pa_bicoop_ros.cell.config import ARM_SIDES
from pa_bicoop_ros.errors import InputError
from pa_bicoop_ros.geometry.rotations import euler_to_matrix, matrix_to_quaternion, quaternion_to_matrix
from pa_bicoop_ros.geometry.se3 import make_transform
from pa_bicoop_ros.sim.mjcf import element_id, mujoco_quaternion
from pa_bicoop_ros.sim.simulation import CellSimulation, SceneBuilder


@dataclass(frozen=True)
class Region:
    """A box of object placements: centre x y ranges (metres) and yaw range (degrees) on the table."""

    x: tuple[float, float]
    y: tuple[float, float]
    yaw_deg: tuple[float, float] = (0.0, 0.0)

    def sample(self, rng: np.random.Generator, height: float) -> np.ndarray:
        """A 4x4 pose resting at `height` (the body origin's z)."""
        x, y = rng.uniform(*self.x), rng.uniform(*self.y)
        yaw = rng.uniform(*self.yaw_deg)
        return make_transform(euler_to_matrix(np.array([0.0, 0.0, yaw])), np.array([x, y, height]))

    def mirrored(self) -> Region:
        """The region reflected across the cell's x axis (y -> -y), for the other arm's side.
        Yaw ranges are kept: the tasks' are symmetric under the reflection (about 0 or 90 deg)."""
        return Region(self.x, (-self.y[1], -self.y[0]), self.yaw_deg)

    def describe(self) -> str:
        """E.g. 'x 0.17..0.23 m, y -0.045..-0.005 m, yaw -20..20 deg'."""
        text = f"x {self.x[0]:g}..{self.x[1]:g} m, y {self.y[0]:g}..{self.y[1]:g} m"
        return text + (f", yaw {self.yaw_deg[0]:g}..{self.yaw_deg[1]:g} deg" if self.yaw_deg != (0.0, 0.0) else "")


class Task(SceneBuilder):
    """One bimanual task. Subclasses add their bodies to the spec and say what success is."""

    name: str
    instructions: tuple[str, ...]
    time_limit_s: float
    expert: type  # the ScriptedExpert subclass that solves the task (sim.experts.make_expert builds it)
    placed_body: str  # the body `randomise` places from `region` (mirrored in y for the other role)
    region: Region
    draws_roles: bool = False  # whether each episode draws which arm plays which role

    def __init_subclass__(cls, **kwargs: object) -> None:
        super().__init_subclass__(**kwargs)
        if "name" in vars(cls):
            _register(cls)

    @abstractmethod
    def randomise(self, sim: CellSimulation, rng: np.random.Generator) -> None:
        """Place the task's objects (and draw its arms' roles) for one episode (the arms are at home)."""

    def regions(self) -> dict[str, Region]:
        """What `randomise` draws from, by name (for the documentation and the tests)."""
        return {}

    def episode_instructions(self, sim: CellSimulation) -> tuple[str, ...]:
        """The instructions that fit the scene `randomise` set up (which arm does what)."""
        return self.instructions

    @abstractmethod
    def success(self, sim: CellSimulation) -> bool:
        """Whether the task is done, from the simulator's state."""


REGISTERED_TASKS: dict[str, type[Task]] = {}
_REQUIRED = ("instructions", "time_limit_s", "expert", "placed_body", "region")


def _register(task: type[Task]) -> None:
    missing = [attribute for attribute in _REQUIRED if not hasattr(task, attribute)]
    if missing:
        raise InputError(
            f"task {task.name!r} ({task.__module__}.{task.__qualname__}) does not set {', '.join(missing)}")
    known = REGISTERED_TASKS.get(task.name)
    if known is not None and known is not task:
        raise InputError(f"task name {task.name!r} is taken by {known.__module__}.{known.__qualname__}")
    REGISTERED_TASKS[task.name] = task


def draw_side(rng: np.random.Generator) -> str:
    """One of the two arms, evenly (the side of an asymmetric task's first role)."""
    return ARM_SIDES[int(rng.integers(len(ARM_SIDES)))]


def other_side(side: str) -> str:
    return ARM_SIDES[1 - ARM_SIDES.index(side)]


def add_box(
    body: mujoco.MjsBody, half: tuple[float, float, float], position: tuple[float, float, float],
    rgba: tuple[float, ...], mass: float
) -> mujoco.MjsGeom:
    return body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=list(half), pos=list(position), rgba=list(rgba),
                         mass=mass)


def add_free_body(spec: mujoco.MjSpec, name: str) -> mujoco.MjsBody:
    body = spec.worldbody.add_body(name=name)
    body.add_freejoint(name=f"{name}_free")
    return body


def add_table_marker(spec: mujoco.MjSpec, name: str, half_xy: tuple[float, float], rgba: tuple[float, ...]) -> None:
    """A flat, non-colliding mocap marker on the table top (a target region)."""
    marker = spec.worldbody.add_body(name=name, mocap=True)
    marker.add_geom(
        type=mujoco.mjtGeom.mjGEOM_BOX, size=[half_xy[0], half_xy[1], 0.0005], pos=[0, 0, 0.0005], rgba=list(rgba),
        contype=0, conaffinity=0
    )


def place_marker(sim: CellSimulation, name: str, pose: np.ndarray) -> None:
    """Put a target marker at a pose on the table (4x4, cell frame; its yaw turns the mark)."""
    mocap = sim.model.body_mocapid[element_id(sim.model, mujoco.mjtObj.mjOBJ_BODY, name)]
    sim.data.mocap_pos[mocap] = pose[:3, 3]
    sim.data.mocap_quat[mocap] = mujoco_quaternion(matrix_to_quaternion(pose[:3, :3]))
    mujoco.mj_forward(sim.model, sim.data)


def tilt_deg(pose: np.ndarray) -> float:
    """How far a body's z axis leans from the cell's vertical."""
    return math.degrees(math.acos(float(np.clip(pose[2, 2], -1.0, 1.0))))


def is_held(sim: CellSimulation, body: str) -> bool:
    return bool(sim.grasping.holders(body))


def marker_pose(sim: CellSimulation, name: str) -> np.ndarray:
    """A target marker's pose (4x4, cell frame)."""
    mocap = sim.model.body_mocapid[element_id(sim.model, mujoco.mjtObj.mjOBJ_BODY, name)]
    w, x, y, z = sim.data.mocap_quat[mocap]
    return make_transform(quaternion_to_matrix(np.array([x, y, z, w])), sim.data.mocap_pos[mocap].copy())
