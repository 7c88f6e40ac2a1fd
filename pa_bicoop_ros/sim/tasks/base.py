"""What a simulated task is: a scene, its randomisation, instructions, a success test and a time limit.

Tasks follow RLBench2's bimanual categories (the paper's Simulation section), sized to the DoFbot's
reach: the tool point reaches about 0.31 m from the shoulder (z 0.1075) of each arm, whose bases
stand at y = +-0.16 facing +x, and top-down grasps on the table only about 0.15 m from the base
axis, so every object starts in the strip between and in front of the two bases. Success is
computed from the simulator's state alone (object poses and what the grippers hold).
"""

from __future__ import annotations

import math
from abc import abstractmethod
from dataclasses import dataclass

import mujoco
import numpy as np

from pa_bicoop_ros.geometry.rotations import euler_to_matrix
from pa_bicoop_ros.geometry.se3 import make_transform
from pa_bicoop_ros.sim.mjcf import element_id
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


class Task(SceneBuilder):
    """One bimanual task. Subclasses add their bodies to the spec and say what success is."""

    name: str
    instructions: tuple[str, ...]
    time_limit_s: float

    @abstractmethod
    def randomise(self, sim: CellSimulation, rng: np.random.Generator) -> None:
        """Place the task's objects for one episode (the arms are at home)."""

    @abstractmethod
    def success(self, sim: CellSimulation) -> bool:
        """Whether the task is done, from the simulator's state."""


def add_box(
    body: mujoco.MjsBody, half: tuple[float, float, float], position: tuple[float, float, float], rgba: tuple[float, ...], mass: float
) -> mujoco.MjsGeom:
    return body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=list(half), pos=list(position), rgba=list(rgba), mass=mass)


def add_free_body(spec: mujoco.MjSpec, name: str) -> mujoco.MjsBody:
    body = spec.worldbody.add_body(name=name)
    body.add_freejoint(name=f"{name}_free")
    return body


def add_table_marker(spec: mujoco.MjSpec, name: str, half_xy: tuple[float, float], rgba: tuple[float, ...]) -> None:
    """A flat, non-colliding mocap marker on the table top (a target region)."""
    marker = spec.worldbody.add_body(name=name, mocap=True)
    marker.add_geom(
        type=mujoco.mjtGeom.mjGEOM_BOX, size=[half_xy[0], half_xy[1], 0.0005], pos=[0, 0, 0.0005], rgba=list(rgba), contype=0, conaffinity=0
    )


def place_marker(sim: CellSimulation, name: str, position: np.ndarray) -> None:
    mocap = sim.model.body_mocapid[element_id(sim.model, mujoco.mjtObj.mjOBJ_BODY, name)]
    sim.data.mocap_pos[mocap] = position
    mujoco.mj_forward(sim.model, sim.data)


def tilt_deg(pose: np.ndarray) -> float:
    """How far a body's z axis leans from the cell's vertical."""
    return math.degrees(math.acos(float(np.clip(pose[2, 2], -1.0, 1.0))))


def is_held(sim: CellSimulation, body: str) -> bool:
    return bool(sim.grasping.holders(body))


def marker_position(sim: CellSimulation, name: str) -> np.ndarray:
    mocap = sim.model.body_mocapid[element_id(sim.model, mujoco.mjtObj.mjOBJ_BODY, name)]
    return sim.data.mocap_pos[mocap].copy()
