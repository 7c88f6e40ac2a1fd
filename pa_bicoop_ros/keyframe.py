"""The keyframe: the next target of both arms, the unit the policy predicts and the controller executes.

One keyframe is atomic: both arms' targets are produced together, travel together and are executed
together; the controller never mixes the halves of two keyframes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pa_bicoop_ros.cell.config import ARM_SIDES


@dataclass(frozen=True, eq=False)
class ArmTarget:
    """One arm's next keyframe in the cell frame: tool pose, gripper, collision permission."""

    position: np.ndarray  # (3,) metres
    quaternion_xyzw: np.ndarray  # (4,) unit
    gripper_closed: bool
    ignore_collisions: bool

    def __post_init__(self) -> None:
        position = np.asarray(self.position, dtype=np.float64)
        quaternion = np.asarray(self.quaternion_xyzw, dtype=np.float64)
        if position.shape != (3,) or not np.all(np.isfinite(position)):
            raise ValueError(f"target position must be 3 finite numbers, got {position.tolist()}")
        norm = float(np.linalg.norm(quaternion)) if quaternion.shape == (4,) else math.nan
        if not (math.isfinite(norm) and abs(norm - 1.0) < 1e-3):
            raise ValueError(f"target quaternion must be a unit x y z w, got {quaternion.tolist()}")
        object.__setattr__(self, "position", position)
        object.__setattr__(self, "quaternion_xyzw", quaternion / norm)


@dataclass(frozen=True, eq=False)
class BimanualKeyframe:
    left: ArmTarget
    right: ArmTarget
    primary_arm: str  # "left" or "right": the arm the policy treats as primary for this keyframe
    primary_probability: float
    stamp_ns: int  # the observation this keyframe was predicted from
    frame_id: str

    def __post_init__(self) -> None:
        if self.primary_arm not in ARM_SIDES:
            raise ValueError(f"primary_arm must be one of {ARM_SIDES}, got {self.primary_arm!r}")
        if not 0.0 <= self.primary_probability <= 1.0:
            raise ValueError(f"primary_probability must be in [0, 1], got {self.primary_probability}")

    def arm(self, side: str) -> ArmTarget:
        return {"left": self.left, "right": self.right}[side]
