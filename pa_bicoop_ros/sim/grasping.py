"""Grasping as RLBench does it: a closing gripper attaches the object between its fingers.

Physics decides everything else (pushing, resting, falling, a handed-over object's swing), but a
grasp is not left to friction between two plastic fingers and a simulated box, which would make
every expert hostage to contact parameters. The rule, checked once per control step:

* attach: an arm's gripper is at least `closed_fraction` closed (measured grip_joint angle over
  its range) and a grasp point of a graspable object lies inside the grasp box, a box around
  the tool point in the tool frame (x across the fingers' width, y the closing direction, z the
  approach axis). The object is welded to the tool at its current relative pose, so it does not
  jump. Grasp points are sites: an item's centre, a tray's two handles.
* release: that arm's gripper opens below `closed_fraction`; the weld is switched off and the
  object falls or rests under physics.

An object may be held by both arms at once (a tray lifted together, an item during a handover).
The welds are MuJoCo weld equalities, one per (arm, object), inactive until a grasp.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from pa_bicoop_ros.cell.config import ARM_JOINTS, ARM_SIDES, CellConfig
from pa_bicoop_ros.sim.mjcf import GRIP_JOINT, TOOL_LINK, element_id


@dataclass(frozen=True)
class GraspRule:
    half_extents: tuple[float, float, float] = (0.02, 0.03, 0.02)  # metres, tool frame x y z
    closed_fraction: float = 0.5


@dataclass(frozen=True)
class Graspable:
    """An object body with a free joint and the sites at which it can be grasped."""

    body: str
    grasp_sites: tuple[str, ...]


def weld_name(prefix: str, body: str) -> str:
    return f"{prefix}grasp_{body}"


def add_grasp_welds(spec: mujoco.MjSpec, cell: CellConfig, graspables: tuple[Graspable, ...]) -> None:
    """One inactive weld per arm and graspable object, tool body to object body."""
    for side in ARM_SIDES:
        prefix = cell.arms[side].prefix
        for graspable in graspables:
            weld = spec.add_equality(
                name=weld_name(prefix, graspable.body),
                type=mujoco.mjtEq.mjEQ_WELD,
                objtype=mujoco.mjtObj.mjOBJ_BODY,
                name1=prefix + TOOL_LINK,
                name2=graspable.body,
            )
            weld.active = False


class Grasping:
    """Applies the grasp rule to a running simulation (one instance per MjData)."""

    def __init__(self, model: mujoco.MjModel, cell: CellConfig, graspables: tuple[Graspable, ...],
                 rule: GraspRule = GraspRule()) -> None:
        self.model = model
        self.rule = rule
        self.graspables = graspables
        grip = cell.joint_limits[ARM_JOINTS.index(GRIP_JOINT)]
        self._grip_range = (grip.lower, grip.upper)
        self._arms = {}
        for side in ARM_SIDES:
            prefix = cell.arms[side].prefix
            self._arms[side] = _ArmIds(
                tool_body=element_id(model, mujoco.mjtObj.mjOBJ_BODY, prefix + TOOL_LINK),
                grip_qpos=model.jnt_qposadr[element_id(model, mujoco.mjtObj.mjOBJ_JOINT, prefix + GRIP_JOINT)],
                welds={g.body: element_id(model, mujoco.mjtObj.mjOBJ_EQUALITY,
                                          weld_name(prefix, g.body)) for g in graspables},
            )
        self._sites = {g.body: [element_id(model, mujoco.mjtObj.mjOBJ_SITE,
                                           s) for s in g.grasp_sites] for g in graspables}
        self._bodies = {g.body: element_id(model, mujoco.mjtObj.mjOBJ_BODY, g.body) for g in graspables}
        self._held: dict[str, str | None] = dict.fromkeys(ARM_SIDES)

    def reset(self, data: mujoco.MjData) -> None:
        for side in ARM_SIDES:
            self._release(data, side)

    def held_by(self, side: str) -> str | None:
        """The object the arm holds, or None."""
        return self._held[side]

    def holders(self, body: str) -> tuple[str, ...]:
        return tuple(side for side in ARM_SIDES if self._held[side] == body)

    def closed_fraction(self, data: mujoco.MjData, side: str) -> float:
        lower, upper = self._grip_range
        return float((data.qpos[self._arms[side].grip_qpos] - lower) / (upper - lower))

    def update(self, data: mujoco.MjData) -> None:
        """Attach and release by the rule; call after each control step's physics."""
        for side in ARM_SIDES:
            closed = self.closed_fraction(data, side) >= self.rule.closed_fraction
            if not closed and self._held[side] is not None:
                self._release(data, side)
            elif closed and self._held[side] is None:
                body = self._object_between_fingers(data, side)
                if body is not None:
                    self._attach(data, side, body)

    def _object_between_fingers(self, data: mujoco.MjData, side: str) -> str | None:
        tool = self._arms[side].tool_body
        rotation = data.xmat[tool].reshape(3, 3)
        half = np.asarray(self.rule.half_extents)
        best, best_distance = None, np.inf
        for body, sites in self._sites.items():
            for site in sites:
                local = rotation.T @ (data.site_xpos[site] - data.xpos[tool])
                if np.all(np.abs(local) <= half) and np.linalg.norm(local) < best_distance:
                    best, best_distance = body, float(np.linalg.norm(local))
        return best

    def _attach(self, data: mujoco.MjData, side: str, body: str) -> None:
        arm = self._arms[side]
        weld = arm.welds[body]
        tool, item = arm.tool_body, self._bodies[body]
        # The weld holds the object at its pose relative to the tool now (eq_data: anchor 3,
        # relative position 3, relative quaternion 4, torque scale 1).
        tool_quaternion_inverse = np.empty(4)
        mujoco.mju_negQuat(tool_quaternion_inverse, data.xquat[tool])
        relative_position = np.empty(3)
        mujoco.mju_rotVecQuat(relative_position, data.xpos[item] - data.xpos[tool], tool_quaternion_inverse)
        relative_quaternion = np.empty(4)
        mujoco.mju_mulQuat(relative_quaternion, tool_quaternion_inverse, data.xquat[item])
        self.model.eq_data[weld, 0:3] = 0.0
        self.model.eq_data[weld, 3:6] = relative_position
        self.model.eq_data[weld, 6:10] = relative_quaternion
        self.model.eq_data[weld, 10] = 1.0
        data.eq_active[weld] = 1
        self._held[side] = body

    def _release(self, data: mujoco.MjData, side: str) -> None:
        for weld in self._arms[side].welds.values():
            data.eq_active[weld] = 0
        self._held[side] = None


@dataclass(frozen=True)
class _ArmIds:
    tool_body: int
    grip_qpos: int
    welds: dict[str, int]
