"""One camera's RGB-D frames (camera_info intrinsics) and the joint states beside them, from a bag.

A thin use of data.bag_observations: the same time alignment the dataset builder uses, for one
camera of the cell, with a clear word for the stream calibration cannot do without.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pa_bicoop_ros.calibration.extrinsics import CalibrationError
from pa_bicoop_ros.cell.config import CellConfig
from pa_bicoop_ros.data.bag_observations import ObservationTopics, read_camera_frames, read_timeline
from pa_bicoop_ros.data.player import open_bag
from pa_bicoop_ros.perception.point_cloud import CameraFrame


@dataclass(frozen=True, eq=False)
class RecordedFrames:
    frames: list[CameraFrame]  # the chosen frames, in time order
    joint_positions: np.ndarray  # (n, 12) cell order, the joint state nearest each frame
    stamps_ns: np.ndarray
    aligned: int  # how many frames the bag had aligned


def camera_topics(cell: CellConfig, camera_name: str) -> ObservationTopics:
    if camera_name not in cell.cameras:
        raise CalibrationError(f"the cell {cell.name} has no camera {camera_name!r} ({', '.join(cell.cameras)})")
    return ObservationTopics({camera_name: cell.cameras[camera_name].topics})


def read_recorded_frames(bag: Path, cell: CellConfig, camera_name: str, frames: int) -> RecordedFrames:
    """`frames` frames spread evenly over the bag (all of them when it has no more)."""

    def spread(count: int) -> list[int]:
        return list(range(count)) if frames >= count else sorted({round(i) for i in np.linspace(0, count - 1, frames)})

    return _read(Path(bag), cell, camera_name, spread)


def read_recorded_frame(bag: Path, cell: CellConfig, camera_name: str, index: int | None = None) -> RecordedFrames:
    """The one aligned frame `index` (negative: from the end; None: the middle one)."""

    def one(count: int) -> list[int]:
        if index is None:
            return [count // 2]
        if not -count <= index < count:
            raise CalibrationError(f"{bag} has {count} aligned frames, no frame {index}")
        return [index % count]

    return _read(Path(bag), cell, camera_name, one)


def _read(bag: Path, cell: CellConfig, camera_name: str, choose: Callable[[int], list[int]]) -> RecordedFrames:
    topics = camera_topics(cell, camera_name)
    info_topic = topics.cameras[camera_name].camera_info
    with open_bag(bag) as reader:
        if info_topic not in {connection.topic for connection in reader.connections}:
            raise CalibrationError(
                f"{bag} has no camera_info on {info_topic}: the camera's intrinsics come from it; "
                "record it with the colour and depth images"
            )
    timeline = read_timeline(bag, cell, topics)
    count = len(timeline.stamps_ns)
    chosen = choose(count)
    camera_frames = [cameras[0] for cameras in read_camera_frames(timeline, chosen, cell, topics)]
    return RecordedFrames(camera_frames, timeline.joint_positions[chosen], timeline.stamps_ns[chosen], count)
