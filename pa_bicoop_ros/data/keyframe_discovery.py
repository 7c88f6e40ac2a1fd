"""Keyframe discovery on a demonstration's joint states: PerAct2's bimanual rule.

Frame i (0 < i < n) of a demonstration of n frames is a keyframe when

* ``gripper``: either arm's gripper changes state (open <-> closed, see :func:`gripper_closed_states`);
* ``stopped``: both arms have stopped (every joint speed of both arms, grippers included, below
  ``stop_speed_rad_s``) after moving: an arm joint (not a gripper: gripper motion is the gripper rule's
  business) was faster than that for at least ``stop_buffer_s`` seconds of frames since the arms
  were last still or the last gripper keyframe. Shorter bursts, such as servo jitter during a pause,
  do not count, so one pause yields one keyframe and stop keyframes lie at least that long apart.
  The buffer is a duration, not a frame count, so one setting serves a demonstration at any rate.
  Not on the last two frames: the last frame follows at once;
* ``last``: i is the last frame.

Speeds come from the joint states' velocities when every frame has them, else from central finite
differences of the positions over the frame times (one-sided at the ends). Frame 0 is the start of
the demonstration, never a keyframe: the dataset observes it and targets the first keyframe.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from pa_bicoop_ros.cell.config import ARM_JOINTS, ARM_SIDES, GRIPPER_INDEX

CELL_JOINTS = len(ARM_JOINTS) * len(ARM_SIDES)  # the columns of a cell joint vector: left 6, right 6
GRIPPER_COLUMNS = np.array([arm * len(ARM_JOINTS) + GRIPPER_INDEX for arm in range(len(ARM_SIDES))])
ARM_JOINT_COLUMNS = np.setdiff1d(np.arange(CELL_JOINTS), GRIPPER_COLUMNS)


@dataclass(frozen=True)
class KeyframeSettings:
    """Parameters of the keyframe rule; the defaults suit the DoFbot (grip_joint 0 open .. 1.57 closed).

    gripper_close_rad: grip_joint at or above this is closed (an open gripper becomes closed).
    gripper_open_rad: grip_joint at or below this is open again; in between the state is kept
        (hysteresis, so servo noise around one threshold never toggles it). The fingers stop on an
        object well short of the 1.57 rad end, so the close threshold sits low.
    stop_speed_rad_s: a joint slower than this counts as still (servo noise is about 0.02 rad/s
        after differencing at 30 Hz; MoveIt's default 0.1 velocity scaling moves at 0.1 rad/s).
    stop_buffer_s: the least arm motion (s) a stop keyframe ends: PerAct2's stop buffer of 4 frames,
        as a duration (each moving frame counts the interval since the frame before). 0.35 s takes
        4 frames at 10 Hz (as the frame count did), 2 at 5 Hz, 11 at 30 Hz.
    """

    gripper_close_rad: float = 0.4
    gripper_open_rad: float = 0.25
    stop_speed_rad_s: float = 0.05
    stop_buffer_s: float = 0.35

    def __post_init__(self) -> None:
        if not self.gripper_open_rad < self.gripper_close_rad:
            raise ValueError(
                f"gripper_open_rad ({self.gripper_open_rad}) must be below gripper_close_rad ({self.gripper_close_rad})"
            )
        if not self.stop_speed_rad_s > 0:
            raise ValueError(f"stop_speed_rad_s must be positive, got {self.stop_speed_rad_s}")
        if not self.stop_buffer_s > 0:
            raise ValueError(f"stop_buffer_s must be positive, got {self.stop_buffer_s!r}")

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Keyframe:
    frame: int
    reasons: tuple[str, ...]  # "gripper", "stopped" and/or "last"


def gripper_closed_states(grip_positions: np.ndarray, settings: KeyframeSettings) -> np.ndarray:
    """Closed flags (n, arms) from grip_joint angles (n, arms), with the settings' hysteresis.

    The first frame is closed when at or above the close threshold, else open.
    """
    grip = np.asarray(grip_positions, dtype=np.float64)
    if grip.ndim != 2:
        raise ValueError(f"grip positions must be (frames, arms), got shape {grip.shape}")
    closed = np.empty(grip.shape, dtype=bool)
    state = grip[0] >= settings.gripper_close_rad
    for frame, angles in enumerate(grip):
        state = np.where(state, angles > settings.gripper_open_rad, angles >= settings.gripper_close_rad)
        closed[frame] = state
    return closed


def joint_velocities(times_s: np.ndarray, positions: np.ndarray, velocities: np.ndarray | None = None) -> np.ndarray:
    """Joint velocities (n, J): the recorded ones when given, else finite differences of positions."""
    if velocities is not None:
        velocities = np.asarray(velocities, dtype=np.float64)
        if velocities.shape != np.shape(positions):
            raise ValueError(f"velocities have shape {velocities.shape}, positions {np.shape(positions)}")
        return velocities
    if len(times_s) < 2:
        return np.zeros(np.shape(positions))
    return np.gradient(np.asarray(positions, dtype=np.float64), np.asarray(times_s, dtype=np.float64), axis=0)


def discover_keyframes(
    times_s: np.ndarray,
    positions: np.ndarray,
    settings: KeyframeSettings = KeyframeSettings(),
    velocities: np.ndarray | None = None,
) -> list[Keyframe]:
    """The keyframes of a demonstration: frame times (n,) strictly increasing, cell joint positions (n, 12)."""
    times_s = np.asarray(times_s, dtype=np.float64)
    positions = np.asarray(positions, dtype=np.float64)
    if positions.ndim != 2 or positions.shape[1] != CELL_JOINTS or len(times_s) != len(positions):
        raise ValueError(f"need times (n,) and positions (n, {CELL_JOINTS}), got {times_s.shape} and {positions.shape}")
    if len(times_s) < 2:
        raise ValueError(f"a demonstration needs at least 2 frames, got {len(times_s)}")
    if np.any(np.diff(times_s) <= 0):
        raise ValueError("frame times must strictly increase")
    closed = gripper_closed_states(positions[:, GRIPPER_COLUMNS], settings)
    speed = np.abs(joint_velocities(times_s, positions, velocities))
    still = np.all(speed < settings.stop_speed_rad_s, axis=1)
    arm_moving = np.any(speed[:, ARM_JOINT_COLUMNS] >= settings.stop_speed_rad_s, axis=1)

    last = len(times_s) - 1
    keyframes: list[Keyframe] = []
    arm_motion_s = 0.0  # time with an arm joint moving since the arms were last still or a gripper keyframe
    for frame in range(1, last + 1):
        reasons = []
        if np.any(closed[frame] != closed[frame - 1]):
            reasons.append("gripper")
            arm_motion_s = 0.0
        if still[frame]:
            if arm_motion_s >= settings.stop_buffer_s and frame < last - 1:
                reasons.append("stopped")
            arm_motion_s = 0.0
        elif arm_moving[frame]:
            arm_motion_s += times_s[frame] - times_s[frame - 1]
        if frame == last:
            reasons.append("last")
        if reasons:
            keyframes.append(Keyframe(frame, tuple(reasons)))
    return keyframes


def observation_frames(
    keyframes: list[Keyframe],
    times_s: np.ndarray,
    positions: np.ndarray,
    settings: KeyframeSettings = KeyframeSettings(),
    velocities: np.ndarray | None = None,
) -> np.ndarray:
    """The frame each keyframe's action is predicted from: frame 0 for the first, then the frame of
    the keyframe before, or, where a gripper was still moving there, the first frame after it
    with both grippers still (below stop_speed_rad_s), and never the keyframe's own frame.

    A gripper keyframe is where the grip joint crosses a threshold, midway through closing or
    opening; the policy acts once the arms (grippers included) have arrived, so it must be trained
    on the scene and proprioception of a finished grip.
    """
    frames = np.array([keyframe.frame for keyframe in keyframes], dtype=np.int64)
    if len(frames) == 0:
        return frames
    speed = np.abs(joint_velocities(np.asarray(times_s, dtype=np.float64), positions, velocities))
    grippers_still = np.all(speed[:, GRIPPER_COLUMNS] < settings.stop_speed_rad_s, axis=1)
    observed = np.zeros(len(frames), dtype=np.int64)
    for index in range(1, len(frames)):
        start, stop = frames[index - 1], frames[index]
        still = np.flatnonzero(grippers_still[start:stop])
        observed[index] = start + still[0] if len(still) else stop - 1
    return observed
