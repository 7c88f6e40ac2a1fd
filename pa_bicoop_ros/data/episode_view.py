"""A look at one recorded episode without ROS running: a contact sheet and a joint plot, as PNG.

Contact sheet: the first camera's colour image at each discovered keyframe (data/keyframe_discovery.py),
with both tool points projected in (left blue "L", right orange "R"; the primary arm's ring is
thick; a tool out of the camera's view is a square on the border nearest to it) and the keyframe's
role (xi, data/roles.py: which arm is primary and which rule said so) and reasons written under it.
Joint plot: each arm's six joints over time, the keyframes marked. Drawn with OpenCV (already a
dependency), so no plotting library is needed. The keyframes and roles are those `pa-bicoop dataset
build` finds, from the same functions and settings.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from pa_bicoop_ros.cell import ARM_JOINTS, ARM_SIDES, CellConfig
from pa_bicoop_ros.data.bag_observations import EpisodeTimeline, ObservationTopics, read_camera_frames, read_timeline
from pa_bicoop_ros.data.episodes import EpisodeMetadata, metadata_path
from pa_bicoop_ros.data.keyframe_discovery import (
    GRIPPER_COLUMNS,
    Keyframe,
    KeyframeSettings,
    discover_keyframes,
    gripper_closed_states,
)
from pa_bicoop_ros.data.labels import tool_poses_per_frame
from pa_bicoop_ros.data.roles import label_roles, read_roles_override, roles_override_path
from pa_bicoop_ros.geometry.camera import project
from pa_bicoop_ros.kinematics.cell_model import CellKinematics

_ARM_COLOURS_BGR = {"left": (220, 120, 30), "right": (30, 140, 240)}
_JOINT_COLOURS_BGR = [(180, 119, 31), (14, 127, 255), (44, 160, 44), (40, 39, 214), (189, 103, 148), (75, 86, 140)]
_TILE_WIDTH = 400
_COLUMNS = 3
_FONT = cv2.FONT_HERSHEY_SIMPLEX


@dataclass(frozen=True, eq=False)
class EpisodeView:
    """What both pictures show: the aligned frames, the keyframes and their roles, the tool points."""

    bag: Path
    metadata: EpisodeMetadata
    timeline: EpisodeTimeline
    times_s: np.ndarray  # (n,)
    positions: np.ndarray  # (n, 12)
    keyframes: list[Keyframe]
    primary: np.ndarray  # (K,) index into ARM_SIDES
    role_sources: tuple[str, ...]
    tool_positions: np.ndarray  # (n, 2, 3) in the cell frame


def read_episode_view(bag: Path, cell: CellConfig, topics: ObservationTopics,
                      settings: KeyframeSettings = KeyframeSettings()) -> EpisodeView:
    timeline = read_timeline(bag, cell, topics)
    keyframes = discover_keyframes(timeline.times_s, timeline.joint_positions, settings, timeline.joint_velocities)
    keyframe_frames = np.array([keyframe.frame for keyframe in keyframes])
    observation_frames = np.concatenate([[0], keyframe_frames[:-1]])
    closed = gripper_closed_states(timeline.joint_positions[:, GRIPPER_COLUMNS], settings)
    tool_poses = tool_poses_per_frame(CellKinematics(cell), timeline.joint_positions)
    override = roles_override_path(bag)
    overrides = read_roles_override(override, len(keyframes)) if override.exists() else None
    roles = label_roles(observation_frames, keyframe_frames, closed, tool_poses[:, :, :3, 3], overrides=overrides)
    sidecar = metadata_path(bag)
    return EpisodeView(bag, EpisodeMetadata.read(sidecar) if sidecar.exists() else EpisodeMetadata(), timeline,
                       timeline.times_s, timeline.joint_positions, keyframes, roles.primary, roles.sources,
                       tool_poses[:, :, :3, 3])


def contact_sheet(view: EpisodeView, cell: CellConfig, topics: ObservationTopics) -> np.ndarray:
    """BGR image: one tile per keyframe, the first camera's colour with the tool points and role."""
    frames = [keyframe.frame for keyframe in view.keyframes]
    camera_frames = read_camera_frames(view.timeline, frames, cell, topics)
    tiles = [_tile(view, index, keyframe, cameras[0]) for index, (keyframe, cameras)
             in enumerate(zip(view.keyframes, camera_frames))]
    rows = [tiles[start:start + _COLUMNS] for start in range(0, len(tiles), _COLUMNS)]
    blank = np.full_like(tiles[0], 255)
    grid = np.vstack([np.hstack(row + [blank] * (_COLUMNS - len(row))) for row in rows])
    return np.vstack([_title(view, grid.shape[1]), grid])


def _tile(view: EpisodeView, index: int, keyframe: Keyframe, camera) -> np.ndarray:
    image = cv2.cvtColor(np.ascontiguousarray(camera.rgb), cv2.COLOR_RGB2BGR)
    scale = _TILE_WIDTH / image.shape[1]
    image = cv2.resize(image, (_TILE_WIDTH, round(image.shape[0] * scale)), interpolation=cv2.INTER_AREA)
    cell_to_camera = np.linalg.inv(camera.T_cell_camera)
    primary = ARM_SIDES[view.primary[index]]
    for arm, side in enumerate(ARM_SIDES):
        point = cell_to_camera[:3, :3] @ view.tool_positions[keyframe.frame, arm] + cell_to_camera[:3, 3]
        if point[2] <= 0:
            continue  # behind the camera
        u, v = project(camera.intrinsics, point).uv * scale
        height, width = image.shape[:2]
        inside = 0 <= u < width and 0 <= v < height
        centre = (int(np.clip(round(u), 0, width - 1)), int(np.clip(round(v), 0, height - 1)))
        colour, thickness = _ARM_COLOURS_BGR[side], 4 if side == primary else 1
        if inside:
            cv2.circle(image, centre, 9, colour, thickness, cv2.LINE_AA)
        else:  # out of view: a square on the border, towards where the tool is
            cv2.rectangle(image, (centre[0] - 7, centre[1] - 7), (centre[0] + 7, centre[1] + 7), colour, thickness)
        label = side[0].upper() + ("" if inside else " (out of view)")
        anchor = (min(centre[0] + 11, width - 12 * len(label)), int(np.clip(centre[1] + 5, 14, height - 4)))
        cv2.putText(image, label, anchor, _FONT, 0.5, colour, 2, cv2.LINE_AA)
    caption = np.full((46, _TILE_WIDTH, 3), 255, dtype=np.uint8)
    cv2.putText(caption, f"keyframe {index} (frame {keyframe.frame}, {view.times_s[keyframe.frame]:.1f} s)",
                (6, 18), _FONT, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(caption, f"primary {primary} ({view.role_sources[index]}); {', '.join(keyframe.reasons)}",
                (6, 38), _FONT, 0.45, _ARM_COLOURS_BGR[primary], 1, cv2.LINE_AA)
    return cv2.copyMakeBorder(np.vstack([image, caption]), 4, 4, 4, 4, cv2.BORDER_CONSTANT, value=(255, 255, 255))


def _title(view: EpisodeView, width: int) -> np.ndarray:
    metadata = view.metadata
    success = {True: "success", False: "failure", None: "not judged"}[metadata.success]
    title = np.full((40, width, 3), 255, dtype=np.uint8)
    cv2.putText(title, f"{view.bag.name}: {metadata.task or 'no task'} - \"{metadata.instruction}\" - {success} - "
                f"{len(view.keyframes)} keyframes", (8, 27), _FONT, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
    return title


def joint_plot(view: EpisodeView, width: int = 1200, panel_height: int = 300) -> np.ndarray:
    """BGR image: one panel per arm, its six joints (rad) over time, the keyframes as vertical lines."""
    margin_left, margin_right, margin_top, margin_bottom = 60, 150, 40, 40
    joints = len(ARM_JOINTS)
    height = margin_top + len(ARM_SIDES) * (panel_height + margin_bottom)
    image = np.full((height, width, 3), 255, dtype=np.uint8)
    cv2.putText(image, f"{view.bag.name}: joint positions, keyframes marked", (margin_left, 25), _FONT, 0.6,
                (0, 0, 0), 1, cv2.LINE_AA)
    duration = max(float(view.times_s[-1]), 1e-6)
    plot_width = width - margin_left - margin_right
    low, high = float(view.positions.min()) - 0.1, float(view.positions.max()) + 0.1

    def x_of(t: float) -> int:
        return int(margin_left + t / duration * plot_width)

    for arm, side in enumerate(ARM_SIDES):
        top = margin_top + arm * (panel_height + margin_bottom)

        def y_of(q: float) -> int:
            return int(top + (high - q) / (high - low) * panel_height)

        cv2.rectangle(image, (margin_left, top), (margin_left + plot_width, top + panel_height), (0, 0, 0), 1)
        for tick in np.arange(np.ceil(low * 2) / 2, high, 0.5):  # every half radian
            cv2.line(image, (margin_left - 4, y_of(tick)), (margin_left, y_of(tick)), (0, 0, 0), 1)
            cv2.putText(image, f"{tick + 0.0:.1f}", (8, y_of(tick) + 4), _FONT, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
        for tick in np.arange(0, duration + 1e-9, _time_step(duration)):
            cv2.line(image, (x_of(tick), top + panel_height), (x_of(tick), top + panel_height + 4), (0, 0, 0), 1)
            cv2.putText(image, f"{tick:g} s", (x_of(tick) - 10, top + panel_height + 18), _FONT, 0.4, (0, 0, 0), 1,
                        cv2.LINE_AA)
        for index, keyframe in enumerate(view.keyframes):
            x = x_of(float(view.times_s[keyframe.frame]))
            colour = _ARM_COLOURS_BGR[ARM_SIDES[view.primary[index]]]
            for y in range(top, top + panel_height, 8):  # dashed
                cv2.line(image, (x, y), (x, min(y + 4, top + panel_height)), colour, 1)
            cv2.putText(image, str(index), (x + 2, top + 12), _FONT, 0.4, colour, 1, cv2.LINE_AA)
        for joint in range(joints):
            points = np.stack([[x_of(t) for t in view.times_s],
                               [y_of(q) for q in view.positions[:, arm * joints + joint]]], -1).astype(np.int32)
            cv2.polylines(image, [points], False, _JOINT_COLOURS_BGR[joint], 2, cv2.LINE_AA)
            cv2.putText(image, f"{side} {ARM_JOINTS[joint]}", (margin_left + plot_width + 8, top + 16 + 18 * joint),
                        _FONT, 0.42, _JOINT_COLOURS_BGR[joint], 1, cv2.LINE_AA)
        cv2.putText(image, f"{side} arm (rad)", (margin_left + 6, top + panel_height - 8), _FONT, 0.45, (0, 0, 0), 1,
                    cv2.LINE_AA)
    return image


def _time_step(duration_s: float) -> float:
    """A tick spacing giving 5 to 10 ticks."""
    for step in (0.5, 1, 2, 5, 10, 20, 30, 60, 120, 300):
        if duration_s / step <= 10:
            return step
    return 600.0


def write_png(path: Path, image: np.ndarray) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), image):
        raise OSError(f"cannot write {path}")
