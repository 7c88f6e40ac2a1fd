"""Replaying a rosbag2: the recorded bytes, in order, with the original timing (scaled by a rate).

The player never deserialises: it hands each message's CDR bytes to a publish callback (the node
shell publishes them raw). Timing follows the bag's receive timestamps relative to the first
message played, divided by the rate factor.

Any rosbag2 bag plays, also one written by another tool: a topic is replayed latched (reliable,
transient local) when its recorded publisher latched, when this package's nodes latch it (the
instruction, the statuses), or when the bag has no QoS for it, since a latched publisher reaches
latched and volatile subscribers alike.
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator

from rosbags.interfaces import QosDurability
from rosbags.rosbag2 import Reader

from pa_bicoop_ros.data.bag_recovery import is_unfinished
from pa_bicoop_ros.errors import InputError

_NS = 1e9
# What this package's nodes publish latched: a bag that lost their QoS still replays them so.
PACKAGE_LATCHED_TOPICS = frozenset({
    "/instruction", "/pa_bicoop/trajectory_status", "/pa_bicoop/inference_status", "/pa_bicoop/sim/task_status",
})


class BagError(InputError):
    """A bag that cannot be read (missing, truncated or corrupt)."""


@dataclass(frozen=True)
class PlaybackOptions:
    rate: float = 1.0  # 2.0 plays twice as fast
    loop: bool = False
    topics: tuple[str, ...] = ()  # only these (recorded names); empty: all
    remap: dict[str, str] = field(default_factory=dict)  # recorded name -> published name
    start_offset_s: float = 0.0  # skip this much of the bag's beginning

    def __post_init__(self) -> None:
        if not self.rate > 0:
            raise ValueError(f"rate must be positive, got {self.rate}")
        if self.start_offset_s < 0:
            raise ValueError(f"start offset must be >= 0, got {self.start_offset_s}")


@dataclass(frozen=True)
class PlaybackProgress:
    played: int
    total: int
    bag_time_s: float  # position in the bag, from its start


@contextmanager
def open_bag(path: str | Path) -> Iterator[Reader]:
    """An open bag reader; every kind of unreadable bag becomes one clear BagError."""
    try:
        reader = Reader(Path(path))
        reader.open()
    except Exception as error:  # rosbags raises several types for missing/corrupt metadata or storage
        hint = (f"; it was never closed (its recorder died?): `pa-bicoop bag recover {path}` makes it readable"
                if is_unfinished(Path(path)) else "")
        raise BagError(f"cannot read bag {path}: {error}{hint}") from None
    try:
        yield reader
    finally:
        reader.close()


class BagPlayer:
    def __init__(self, path: str | Path, options: PlaybackOptions = PlaybackOptions()) -> None:
        self.path = Path(path)
        self.options = options
        with open_bag(self.path) as reader:
            recorded = {connection.topic: connection.msgtype for connection in reader.connections}
            latched = {connection.topic for connection in reader.connections
                       if _replayed_latched(connection.topic, getattr(connection.ext, "offered_qos_profiles", ()))}
            self.bag_start_ns = reader.start_time
            self.bag_duration_s = reader.duration / _NS
        unknown = [topic for topic in options.topics if topic not in recorded]
        if unknown:
            raise BagError(f"{self.path} has no topic(s) {', '.join(unknown)}; it has {', '.join(sorted(recorded))}")
        selected = options.topics or tuple(recorded)
        # published topic -> message type
        self.topics = {options.remap.get(topic, topic): recorded[topic] for topic in selected}
        # published topics replayed latched (transient local)
        self.latched_topics = {options.remap.get(topic, topic) for topic in selected if topic in latched}
        self.requested_topics = {options.remap.get(topic, topic) for topic in options.topics}  # named by the user
        self._selected = set(selected)

    def play(
        self,
        publish: Callable[[str, bytes, int], None],
        on_progress: Callable[[PlaybackProgress], None] | None = None,
        should_stop: Callable[[], bool] = lambda: False,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> int:
        """Publish every selected message as publish(topic, bytes, bag_timestamp_ns); returns the count."""
        played = 0
        while True:
            played += self._play_once(publish, on_progress, should_stop, clock, sleep, played)
            if not self.options.loop or should_stop():
                return played

    def _play_once(self, publish, on_progress, should_stop, clock, sleep, played_before: int) -> int:
        start_ns = self.bag_start_ns + int(self.options.start_offset_s * _NS)
        played = 0
        with open_bag(self.path) as reader:
            connections = [c for c in reader.connections if c.topic in self._selected]
            total = sum(c.msgcount for c in connections)
            wall_start = clock()
            messages = reader.messages(connections=connections, start=start_ns)
            while (message := _next_message(messages, self.path, played)) is not None:
                connection, timestamp_ns, data = message
                due = wall_start + (timestamp_ns - start_ns) / _NS / self.options.rate
                while (remaining := due - clock()) > 0 and not should_stop():
                    sleep(min(remaining, 0.05))
                if should_stop():
                    break
                publish(self.options.remap.get(connection.topic, connection.topic), data, timestamp_ns)
                played += 1
                if on_progress is not None:
                    bag_time_s = (timestamp_ns - self.bag_start_ns) / _NS
                    on_progress(PlaybackProgress(played_before + played, total, bag_time_s))
        return played


def _replayed_latched(topic: str, offered_qos_profiles) -> bool:
    """Latched when the package latches it, its recorded publisher did, or the bag does not say."""
    return (topic in PACKAGE_LATCHED_TOPICS or not offered_qos_profiles
            or any(qos.durability == QosDurability.TRANSIENT_LOCAL for qos in offered_qos_profiles))


def _next_message(messages, path: Path, played: int):
    """The next (connection, timestamp, bytes) of a bag, None at its end; a damaged bag is a BagError."""
    try:
        return next(messages)
    except StopIteration:
        return None
    except Exception as error:  # rosbags/mcap raise assorted types for a truncated or corrupt file
        raise BagError(f"bag {path} is truncated or corrupt after {played} messages: {error}") from None
