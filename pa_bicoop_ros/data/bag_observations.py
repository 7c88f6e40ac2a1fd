"""Time alignment of one episode bag: RGB-D images, camera info and joint states -> aligned frames.

A frame is one colour image of the reference camera (the first camera of the topics) with the
messages data.alignment pairs with it (the rule inference uses too): every other camera's nearest
colour image, each camera's nearest depth and camera info, the nearest joint state. Nearest, not
interpolated: a frame's joints are exactly a recorded message, so labels are FK of recorded joints.

Frames that miss any part, or repeat the previous frame's stamp, are dropped and counted by reason.
The instruction is the last std_msgs/String on the instruction topic (the episode metadata's when
there is none).

Reading takes two passes so that a long bag never sits in memory: :func:`read_timeline` keeps the
joint states, intrinsics and image stamps of every frame; :func:`read_camera_frames` then
deserialises only the images of the frames asked for.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from rclpy.serialization import deserialize_message

from pa_bicoop_ros.cell.config import ARM_SIDES, CameraTopics, CellConfig
from pa_bicoop_ros.data.alignment import NS_PER_S, AlignmentSettings, nearest_indices
from pa_bicoop_ros.data.player import BagError, open_bag
from pa_bicoop_ros.errors import InputError
from pa_bicoop_ros.geometry.camera import PinholeIntrinsics
from pa_bicoop_ros.messages.camera_info import intrinsics_from_camera_info
from pa_bicoop_ros.messages.camera_frame import camera_frame_from_messages
from pa_bicoop_ros.messages.joint_state import cell_joint_names, joint_state_to_arms
from pa_bicoop_ros.messages.types import message_class
from pa_bicoop_ros.perception.point_cloud import CameraFrame

IMAGE_TYPE = "sensor_msgs/msg/Image"
CAMERA_INFO_TYPE = "sensor_msgs/msg/CameraInfo"
JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
STRING_TYPE = "std_msgs/msg/String"
_NS = NS_PER_S


class EpisodeError(InputError):
    """An episode bag that is readable but cannot become samples (missing topics, bad messages)."""


@dataclass(frozen=True)
class ObservationTopics:
    """Every topic the builder reads; cameras in order, the first is the reference camera."""

    cameras: dict[str, CameraTopics]
    joint_states: str = "/joint_states"
    instruction: str = "/instruction"

    @classmethod
    def from_cell(cls, cell: CellConfig, joint_states: str = "/joint_states",
                  instruction: str = "/instruction") -> ObservationTopics:
        return cls({name: camera.topics for name, camera in cell.cameras.items()}, joint_states, instruction)

    def required(self) -> dict[str, str]:
        """{topic: message type} of the topics a bag must have (the instruction is optional)."""
        topics = {self.joint_states: JOINT_STATE_TYPE}
        for camera in self.cameras.values():
            topics.update({camera.color: IMAGE_TYPE, camera.depth: IMAGE_TYPE, camera.camera_info: CAMERA_INFO_TYPE})
        return topics

    def as_dict(self) -> dict:
        return asdict(self) | {"cameras": {name: topics.model_dump() for name, topics in self.cameras.items()}}


@dataclass(frozen=True)
class ImageRefs:
    """A frame's messages of one camera, as their message numbers within each topic (bag order)."""

    color: int
    depth: int
    camera_info: int


@dataclass(frozen=True, eq=False)
class EpisodeTimeline:
    """The aligned frames of one bag, everything but the images."""

    bag: Path
    stamps_ns: np.ndarray  # (n,) reference colour stamps, strictly increasing
    joint_positions: np.ndarray  # (n, 12) cell order: left arm_joint1..5, grip, right ...
    joint_velocities: np.ndarray | None  # (n, 12), None unless every matched joint state had velocities
    images: tuple[dict[str, ImageRefs], ...]  # per frame, camera -> its messages
    intrinsics: dict[str, tuple[PinholeIntrinsics, ...]]  # camera -> per camera_info message
    instruction: str | None  # None: no instruction message in the bag
    dropped: dict[str, int]  # reason -> frames dropped

    @property
    def times_s(self) -> np.ndarray:
        return (self.stamps_ns - self.stamps_ns[0]) / _NS


def read_timeline(
    bag: Path, cell: CellConfig, topics: ObservationTopics, settings: AlignmentSettings = AlignmentSettings()
) -> EpisodeTimeline:
    """Pass one: align the bag's streams. BagError for an unreadable bag, EpisodeError for bad content."""
    bag = Path(bag)
    unknown = [name for name in topics.cameras if name not in cell.cameras]
    if unknown:
        raise ValueError(f"camera(s) {', '.join(unknown)} are not in the cell {cell.name} ({', '.join(cell.cameras)})")
    names = cell_joint_names(cell)
    stamps: dict[str, list[int]] = {}
    joint_rows: list[tuple[np.ndarray, np.ndarray | None]] = []
    intrinsics: dict[str, list[PinholeIntrinsics]] = {name: [] for name in topics.cameras}
    info_camera = {camera.camera_info: name for name, camera in topics.cameras.items()}
    instruction = None
    with open_bag(bag) as reader:
        connections = _connections(reader, bag, topics)
        for topic, number, message in _messages(reader, bag, connections):
            if topic == topics.instruction:
                instruction = message.data
                continue
            stamps.setdefault(topic, []).append(_stamp_ns(message.header.stamp))
            try:
                if topic == topics.joint_states:
                    state = joint_state_to_arms(message, names["left"], names["right"])
                    arms = [getattr(state, side) for side in ARM_SIDES]
                    velocity = (None if any(arm.velocity is None for arm in arms)
                                else np.concatenate([arm.velocity for arm in arms]))
                    joint_rows.append((np.concatenate([arm.position for arm in arms]), velocity))
                elif topic in info_camera:
                    intrinsics[info_camera[topic]].append(intrinsics_from_camera_info(message))
            except ValueError as error:
                raise EpisodeError(f"{bag}: {topic} message {number}: {error}") from None
    return _align(bag, topics, settings, stamps, joint_rows, intrinsics, instruction)


def read_camera_frames(
    timeline: EpisodeTimeline, frames: Sequence[int], cell: CellConfig, topics: ObservationTopics
) -> list[list[CameraFrame]]:
    """Pass two: the CameraFrames (in camera order) of the timeline frames asked for.

    Intrinsics come from each frame's camera_info (the stream's actual resolution), the camera's
    pose and depth range from the cell file.
    """
    wanted: dict[tuple[str, int], list[tuple[int, str, str]]] = {}
    for slot, frame in enumerate(frames):
        for camera, refs in timeline.images[frame].items():
            for kind in ("color", "depth"):
                topic = getattr(topics.cameras[camera], kind)
                wanted.setdefault((topic, getattr(refs, kind)), []).append((slot, camera, kind))
    pixels: list[dict[str, dict[str, object]]] = [{camera: {} for camera in topics.cameras} for _ in frames]
    image_topics = {topic for topic, _ in wanted}
    with open_bag(timeline.bag) as reader:
        connections = [c for c in reader.connections if c.topic in image_topics]
        for topic, number, message in _messages(reader, timeline.bag, connections, only=wanted.keys()):
            for slot, camera, kind in wanted[(topic, number)]:
                pixels[slot][camera][kind] = message
    result = []
    for slot, frame in enumerate(frames):
        cameras = []
        for name, refs in timeline.images[frame].items():
            messages = pixels[slot][name]
            try:
                intrinsics = timeline.intrinsics[name][refs.camera_info]
                cameras.append(camera_frame_from_messages(messages["color"], messages["depth"], intrinsics,
                                                          cell.cameras[name]))
            except (KeyError, ValueError) as error:
                raise EpisodeError(f"{timeline.bag}: camera {name} at frame {frame}: {error}") from None
        result.append(cameras)
    return result


def _connections(reader, bag: Path, topics: ObservationTopics) -> list:
    recorded = {connection.topic for connection in reader.connections}
    required = topics.required()
    missing = [topic for topic in required if topic not in recorded]
    if missing:
        raise EpisodeError(f"{bag} lacks topic(s) {', '.join(missing)}; it has {', '.join(sorted(recorded)) or 'none'}")
    expected = {**required, topics.instruction: STRING_TYPE}
    connections = [connection for connection in reader.connections if connection.topic in expected]
    for connection in connections:
        if connection.msgtype != expected[connection.topic]:
            raise EpisodeError(f"{bag}: {connection.topic} has type {connection.msgtype}, expected "
                               f"{expected[connection.topic]}")
    return connections


def _messages(reader, bag: Path, connections: list, only=None) -> Iterator[tuple[str, int, object]]:
    """(topic, message number in its topic, deserialised message); with `only`, just those
    (topic, number) pairs are deserialised. A damaged bag becomes a BagError, also one whose
    storage silently ends before the message counts its summary records."""
    classes = {c.topic: message_class(c.msgtype) for c in connections}
    numbers: Counter[str] = Counter()
    messages = reader.messages(connections=connections)
    while True:
        try:
            connection, _, data = next(messages)
        except StopIteration:
            expected: Counter[str] = Counter()
            for c in connections:
                expected[c.topic] += c.msgcount
            short = [f"{topic} {numbers[topic]} of {count}" for topic,
                     count in expected.items() if numbers[topic] != count]
            if short:
                raise BagError(f"bag {bag} is truncated or corrupt: read {', '.join(short)} messages") from None
            return
        except Exception as error:  # rosbags/mcap raise assorted types for a truncated or corrupt file
            raise BagError(
                f"bag {bag} is truncated or corrupt after {sum(numbers.values())} messages: {error}") from None
        topic = connection.topic
        number = numbers[topic]
        numbers[topic] += 1
        if only is not None and (topic, number) not in only:
            continue
        try:
            message = deserialize_message(bytes(data), classes[topic])
        except Exception as error:  # rclpy raises plain exceptions for undecodable CDR
            raise BagError(f"bag {bag}: {topic} message {number} cannot be deserialised: {error}") from None
        yield topic, number, message


def _stamp_ns(stamp) -> int:
    return stamp.sec * _NS + stamp.nanosec


def _align(bag, topics, settings, stamps, joint_rows, intrinsics, instruction) -> EpisodeTimeline:
    def stamps_of(topic: str) -> np.ndarray:
        return np.asarray(stamps.get(topic, []), dtype=np.int64)

    camera_ns = settings.camera_tolerance_ns
    reference = next(iter(topics.cameras.values()))
    reference_stamps = stamps_of(reference.color)
    frames = np.argsort(reference_stamps, kind="stable")
    query = reference_stamps[frames]
    keep = np.ones(len(frames), dtype=bool)
    dropped: Counter[str] = Counter()

    def require(found: np.ndarray, reason: str) -> None:
        missing = keep & (found < 0)
        dropped[reason] += int(missing.sum())
        keep[missing] = False

    matches: dict[str, dict[str, np.ndarray]] = {}
    for name, camera in topics.cameras.items():
        color = frames if camera is reference else nearest_indices(stamps_of(camera.color), query, camera_ns)
        require(color, f"{name}: no colour image within {settings.camera_tolerance_s} s")
        # Where no colour image matched, the frame is dropped already; the query stands in.
        color_topic = stamps_of(camera.color)
        color_stamps = np.where(color >= 0, color_topic[np.maximum(color, 0)], query) if len(color_topic) else query
        matches[name] = {"color": color}
        for kind in ("depth", "camera_info"):
            found = nearest_indices(stamps_of(getattr(camera, kind)), color_stamps, camera_ns)
            require(found, f"{name}: no {kind.replace('_', ' ')} within {settings.camera_tolerance_s} s")
            matches[name][kind] = found
    joints = nearest_indices(stamps_of(topics.joint_states), query, settings.joint_tolerance_ns)
    require(joints, f"no joint state within {settings.joint_tolerance_s} s")
    repeated = np.concatenate([[False], np.diff(query) == 0])
    require(np.where(repeated, -1, 0), "repeated colour stamp")

    kept = np.flatnonzero(keep)
    if len(kept) < 2:
        raise EpisodeError(f"{bag}: {len(kept)} of {len(frames)} frames could be aligned, need at least 2 "
                           f"({dict(dropped)})")
    positions = np.array([joint_rows[joints[i]][0] for i in kept])
    velocity_rows = [joint_rows[joints[i]][1] for i in kept]
    velocities = None if any(v is None for v in velocity_rows) else np.array(velocity_rows)
    images = tuple(
        {
            name: ImageRefs(int(m["color"][i]), int(m["depth"][i]), int(m["camera_info"][i]))
            for name, m in matches.items()
        }
        for i in kept
    )
    return EpisodeTimeline(
        bag=bag,
        stamps_ns=query[kept],
        joint_positions=positions,
        joint_velocities=velocities,
        images=images,
        intrinsics={name: tuple(values) for name, values in intrinsics.items()},
        instruction=instruction,
        dropped={reason: count for reason, count in dropped.items() if count},
    )
