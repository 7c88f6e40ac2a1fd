"""The role label xi of each keyframe, decided from the demonstration itself, never from the task.

For keyframe j, the motion it labels runs from its observation frame (the previous keyframe, or the
first frame for j = 0) to the keyframe's own frame. The primary arm is, in this order:

1. ``gripper``: the only arm whose gripper state differs between those two frames (it grasps or
   releases: it acts on the object);
2. ``motion``: when both or neither gripper changed, the arm whose tool travelled the longer path
   (the sum of its tool position steps, frame by frame, from forward kinematics), if the two paths
   differ by more than ``path_tie_m`` and by more than ``path_tie_fraction`` of the longer one (two
   arms lifting a tray together travel 50 cm each and differ by 1-2 cm with the tray's placement:
   that says nothing about which arm leads);
3. ``previous``: otherwise the previous keyframe's primary arm; ``default`` (``first_primary``)
   while no keyframe of the episode has been decided by steps 1-2 or an override. A ``default``
   label says only that the demonstration did not tell: the left-right mirror
   (training/mirroring.py) keeps it, where it flips every label the demonstration decided.

An optional override file beside the bag wins for the keyframes it names (``override``); indices are
those of the dataset manifest's ``episodes[].keyframes`` (they follow from the keyframe settings)::

    # DIR/episode_0003.roles.yaml
    primary:        # keyframe index -> the primary arm
      0: left
      4: right

Role class numbering follows the model (model.outputs): 0 = left arm primary, 1 = right arm primary.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import StrictInt, ValidationInfo, field_validator

from pa_bicoop_ros.cell.config import ARM_SIDES
from pa_bicoop_ros.configuration import ConfigSchema, key_error, load_config

ROLE_SOURCES = ("gripper", "motion", "previous", "default", "override")


@dataclass(frozen=True)
class RoleSettings:
    """path_tie_m: tool path lengths closer than this are a tie (1 cm: below any deliberate motion).
    path_tie_fraction: and so are paths closer than this fraction of the longer one. At 10 %, the
    symmetric tasks' joint motions tie (1.2-1.7 cm apart on 50-54 cm paths in the simulator's
    demonstrations), while a handover's motions stay decided (the closest pair: 3.2 cm against 0).
    first_primary: the primary arm when keyframe 0 is a tie (the right arm: most demonstrators'
    dominant hand)."""

    path_tie_m: float = 0.01
    path_tie_fraction: float = 0.1
    first_primary: str = "right"

    def __post_init__(self) -> None:
        if not self.path_tie_m >= 0:
            raise ValueError(f"path_tie_m must be >= 0, got {self.path_tie_m}")
        if not 0 <= self.path_tie_fraction < 1:
            raise ValueError(f"path_tie_fraction must be in [0, 1), got {self.path_tie_fraction}")
        if self.first_primary not in ARM_SIDES:
            raise ValueError(f"first_primary must be one of {', '.join(ARM_SIDES)}, got {self.first_primary!r}")

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True, eq=False)
class RoleLabels:
    primary: np.ndarray  # (K,) int: 0 = left, 1 = right, per keyframe
    sources: tuple[str, ...]  # which step of the rule decided each keyframe (ROLE_SOURCES)


def roles_override_path(bag_path: Path) -> Path:
    """DIR/episode_NNNN.roles.yaml beside the bag DIR/episode_NNNN."""
    bag_path = Path(bag_path)
    return bag_path.with_name(bag_path.name + ".roles.yaml")


class RolesOverride(ConfigSchema):
    """An override file: keyframe index -> the primary arm."""

    primary: dict[StrictInt, Literal[ARM_SIDES]]

    @field_validator("primary")
    @classmethod
    def _existing_keyframes(cls, primary: dict[int, str], info: ValidationInfo) -> dict[int, str]:
        count = info.context["keyframe_count"]
        for index in primary:
            if not 0 <= index < count:
                raise key_error(f"no such keyframe: the episode has keyframes 0..{count - 1}", str(index))
        return primary


def read_roles_override(path: Path, keyframe_count: int) -> dict[int, int]:
    """{keyframe index: role class} from an override file; ConfigError naming file and key if malformed."""
    override = load_config(RolesOverride, path, {"keyframe_count": keyframe_count})
    return {index: ARM_SIDES.index(side) for index, side in override.primary.items()}


def label_roles(
    observation_frames: np.ndarray,
    keyframe_frames: np.ndarray,
    gripper_closed: np.ndarray,
    tool_positions: np.ndarray,
    settings: RoleSettings = RoleSettings(),
    overrides: dict[int, int] | None = None,
) -> RoleLabels:
    """xi of each keyframe (see the module docstring).

    observation_frames, keyframe_frames: (K,) frame indices, each observation before its keyframe;
    gripper_closed: (n, 2) per frame and arm (left, right); tool_positions: (n, 2, 3) in metres.
    """
    observation_frames = np.asarray(observation_frames, dtype=np.intp)
    keyframe_frames = np.asarray(keyframe_frames, dtype=np.intp)
    if observation_frames.shape != keyframe_frames.shape or np.any(observation_frames >= keyframe_frames):
        raise ValueError("each keyframe needs one observation frame before it")
    overrides = overrides or {}
    steps = np.linalg.norm(np.diff(np.asarray(tool_positions, dtype=np.float64), axis=0), axis=-1)  # (n-1, 2)
    path_to = np.concatenate([np.zeros((1, len(ARM_SIDES))), np.cumsum(steps, axis=0)])  # path length up to each frame
    primary = np.empty(len(keyframe_frames), dtype=np.int64)
    sources = []
    previous = ARM_SIDES.index(settings.first_primary)
    decided = False  # whether an earlier keyframe was decided (steps 1-2, an override)
    for index, (start, end) in enumerate(zip(observation_frames, keyframe_frames)):
        changed = gripper_closed[end] != gripper_closed[start]
        path = path_to[end] - path_to[start]
        if index in overrides:
            role, source = overrides[index], "override"
        elif changed.sum() == 1:
            role, source = int(np.argmax(changed)), "gripper"
        elif abs(path[0] - path[1]) > max(settings.path_tie_m, settings.path_tie_fraction * path.max()):
            role, source = int(np.argmax(path)), "motion"
        else:
            role, source = previous, "previous" if decided else "default"
        decided |= source != "default"
        primary[index] = previous = role
        sources.append(source)
    return RoleLabels(primary=primary, sources=tuple(sources))
