"""A running cell simulation: joint commands in, joint positions and object poses out.

Everything the rest of the project exchanges with the simulator is in the cell's conventions:
twelve joints in `CellConfig.joint_names` order (the joint vector of /joint_states and of the
trajectory planner), poses as 4x4 transforms in the cell frame. Commands are servo set points:
the position actuators track them (mjcf.ServoModel). One control step is `CONTROL_PERIOD_S` of
physics followed by the grasp rule.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import mujoco
import numpy as np

from pa_bicoop_ros.cell.config import ARM_SIDES, CellConfig
from pa_bicoop_ros.geometry.rotations import matrix_to_quaternion, quaternion_to_matrix
from pa_bicoop_ros.geometry.se3 import make_transform
from pa_bicoop_ros.sim.grasping import Graspable, GraspRule, Grasping, add_grasp_welds
from pa_bicoop_ros.sim.mjcf import TIMESTEP_S, TOOL_LINK, build_cell_spec, element_id, mujoco_quaternion

CONTROL_PERIOD_S = 0.02  # the servo bus's update rate (docs/dofbot-arm.md: ~82 Hz sustained, 50 Hz used)


class SceneBuilder(ABC):
    """What a task puts on the table: its bodies and which of them can be grasped."""

    graspables: tuple[Graspable, ...] = ()

    @abstractmethod
    def add_objects(self, spec: mujoco.MjSpec) -> None:
        """Add the scene's bodies to the cell's spec."""


def compile_cell_model(cell: CellConfig, scene: SceneBuilder | None = None) -> mujoco.MjModel:
    """The cell's model with a scene's objects (and their grasp welds) added."""
    spec = build_cell_spec(cell)
    graspables: tuple[Graspable, ...] = ()
    if scene is not None:
        scene.add_objects(spec)
        graspables = scene.graspables
    add_grasp_welds(spec, cell, graspables)
    return spec.compile()


class CellSimulation:
    """One MjData of a compiled cell model, driven one control step at a time."""

    def __init__(self, cell: CellConfig, model: mujoco.MjModel, graspables: tuple[Graspable, ...] = (),
                 rule: GraspRule = GraspRule()) -> None:
        self.cell = cell
        self.model = model
        self.data = mujoco.MjData(model)
        self.grasping = Grasping(model, cell, graspables, rule)
        joints = [element_id(model, mujoco.mjtObj.mjOBJ_JOINT, name) for name in cell.joint_names]
        self._joint_qpos = model.jnt_qposadr[joints]
        self._joint_dof = model.jnt_dofadr[joints]
        self._actuators = np.array([element_id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name) for name in cell.joint_names])
        self._tool_sites = {
            side: element_id(model, mujoco.mjtObj.mjOBJ_SITE, cell.arms[side].prefix + TOOL_LINK) for side in ARM_SIDES
        }
        self._steps_per_control = round(CONTROL_PERIOD_S / TIMESTEP_S)
        self.reset()

    def reset(self) -> None:
        """Both arms at home and at rest, grippers open, objects where the model put them."""
        mujoco.mj_resetData(self.model, self.data)
        home = np.concatenate([self.cell.home, self.cell.home])
        self.data.qpos[self._joint_qpos] = home
        self.data.ctrl[self._actuators] = home
        self.grasping.reset(self.data)
        mujoco.mj_forward(self.model, self.data)

    @property
    def time(self) -> float:
        return float(self.data.time)

    def joint_positions(self) -> np.ndarray:
        """(12,) measured joint angles, cell order."""
        return self.data.qpos[self._joint_qpos].copy()

    def joint_velocities(self) -> np.ndarray:
        return self.data.qvel[self._joint_dof].copy()

    def command(self, positions: np.ndarray) -> None:
        """Servo set points (12,), cell order; the actuators clip them into the joint ranges."""
        positions = np.asarray(positions, dtype=np.float64)
        if positions.shape != (len(self.cell.joint_names),) or not np.all(np.isfinite(positions)):
            raise ValueError(f"a command is {len(self.cell.joint_names)} finite joint positions, got {positions!r}")
        self.data.ctrl[self._actuators] = positions

    def step(self) -> None:
        """One control period of physics, then the grasp rule."""
        mujoco.mj_step(self.model, self.data, nstep=self._steps_per_control)
        self.grasping.update(self.data)

    def tool_pose(self, side: str) -> np.ndarray:
        site = self._tool_sites[side]
        return make_transform(self.data.site_xmat[site].reshape(3, 3), self.data.site_xpos[site])

    def body_pose(self, body: str) -> np.ndarray:
        index = element_id(self.model, mujoco.mjtObj.mjOBJ_BODY, body)
        return make_transform(quaternion_to_matrix(_xyzw(self.data.xquat[index])), self.data.xpos[index])

    def site_position(self, site: str) -> np.ndarray:
        return self.data.site_xpos[element_id(self.model, mujoco.mjtObj.mjOBJ_SITE, site)].copy()

    def place_body(self, body: str, pose: np.ndarray) -> None:
        """Put a free body at a pose (4x4, cell frame), at rest."""
        joint = self.model.body_jntadr[element_id(self.model, mujoco.mjtObj.mjOBJ_BODY, body)]
        if joint < 0 or self.model.jnt_type[joint] != mujoco.mjtJoint.mjJNT_FREE:
            raise ValueError(f"body {body!r} has no free joint: it cannot be placed")
        address, dof = self.model.jnt_qposadr[joint], self.model.jnt_dofadr[joint]
        self.data.qpos[address : address + 3] = pose[:3, 3]
        self.data.qpos[address + 3 : address + 7] = mujoco_quaternion(matrix_to_quaternion(pose[:3, :3]))
        self.data.qvel[dof : dof + 6] = 0.0
        mujoco.mj_forward(self.model, self.data)


def _xyzw(quaternion_wxyz: np.ndarray) -> np.ndarray:
    w, x, y, z = quaternion_wxyz
    return np.array([x, y, z, w])
