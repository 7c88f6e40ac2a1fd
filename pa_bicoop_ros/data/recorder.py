"""Recording demonstrations: raw (still serialised) messages of chosen topics -> one rosbag2 per episode.

The subscriber side hands over CDR bytes untouched (no deserialisation: images are large), and a
writer thread does the disk I/O so a slow write never stalls the executor that receives them.
A message is *acknowledged* once `on_message` returns True: from then on it reaches the bag, also
when the episode is stopped or the process is interrupted (stop/close drain the queue first).
Only a full queue (the disk cannot keep up) refuses a message, and every refusal is counted.

Crash safety (MCAP storage): the episode's sidecar is written when it starts, and the bag's data
reaches the file while recording (data/mcap_storage.py: a chunk at least every 0.25 s, fsynced),
so after a SIGKILL or a power cut `pa-bicoop bag recover` rebuilds a bag missing at most the
last fraction of a second. Chunk compression (lz4, zstd) runs in the writer thread, never in the
receiving one. A per-topic rate limit (`max_rates`) keeps one message per period, by choice: every
message it leaves out is counted as rate-limited. With `depth_millimetres`, 32FC1 depth images are
stored as 16UC1 millimetres (data/depth_storage.py: half the bytes, what a RealSense driver sends
itself), converted in the writer thread; the episode metadata records the rule and the count.
"""

from __future__ import annotations

import queue
import shutil
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from pa_bicoop_ros.data import depth_storage
from pa_bicoop_ros.data.episodes import EpisodeMetadata, metadata_path, next_episode_path
from pa_bicoop_ros.data.mcap_storage import COMPRESSIONS, DurableWriter

STORAGE_PLUGINS = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
_BAG_FORMAT_VERSION = 9  # rosbag2 metadata version of Jazzy
_STOP = object()
_WRITER_TICK_S = 0.05  # the writer thread wakes at least this often to flush a chunk that is due


class RecorderError(RuntimeError):
    """A recorder request that cannot be carried out (e.g. stop while not recording)."""


@dataclass
class TopicCounts:
    received: int = 0
    recorded: int = 0  # acknowledged: queued for this episode's bag
    dropped: int = 0  # refused because the writer queue was full
    ignored: int = 0  # arrived while no episode was being recorded
    rate_limited: int = 0  # left out by the topic's chosen maximum rate


@dataclass
class RecorderStatus:
    recording: bool
    episode: Path | None
    queued_bytes: int
    topics: dict[str, TopicCounts] = field(default_factory=dict)


class EpisodeRecorder:
    """Records the configured topics ({topic: "pkg/msg/Type"}) into numbered episode bags in `directory`."""

    def __init__(
        self,
        directory: str | Path,
        topics: dict[str, str],
        storage: str = "mcap",
        queue_limit_bytes: int = 1 << 30,
        compression: str = "",
        max_rates: dict[str, float] | None = None,
        depth_millimetres: bool = False,
    ) -> None:
        if storage not in STORAGE_PLUGINS:
            raise ValueError(f"storage must be one of {', '.join(STORAGE_PLUGINS)}, got {storage!r}")
        if not topics:
            raise ValueError("no topics to record")
        if compression not in COMPRESSIONS or (compression and storage != "mcap"):
            raise ValueError(f"compression must be one of {', '.join(c or 'none' for c in COMPRESSIONS)} "
                             f"(mcap storage only), got {compression or 'none'!r} with {storage}")
        max_rates = dict(max_rates or {})
        for topic, rate in max_rates.items():
            if topic not in topics:
                raise ValueError(f"a maximum rate for {topic}, which is not recorded")
            if not rate > 0:
                raise ValueError(f"the maximum rate of {topic} must be positive, got {rate}")
        self.compression = compression
        self.depth_millimetres = depth_millimetres
        self._converted: dict[str, int] = {}  # the writer thread's: depth images stored as millimetres
        self._min_periods_ns = {topic: int(1e9 / rate) for topic, rate in max_rates.items()}
        self._last_kept_ns: dict[str, int] = {}
        self.directory = Path(directory)
        self.topics = dict(topics)
        self.storage = storage
        self.queue_limit_bytes = queue_limit_bytes
        self._typestore = get_typestore(Stores.ROS2_JAZZY)
        self._lock = threading.Lock()
        self._counts = {topic: TopicCounts() for topic in self.topics}
        self._queued_bytes = 0
        self._queue: queue.Queue = queue.Queue()
        self._thread: threading.Thread | None = None
        self._write_error: BaseException | None = None
        self._episode: Path | None = None
        self._metadata: EpisodeMetadata | None = None
        # How each topic's publishers offer it (the node fills these in as it subscribes): the bag
        # records the QoS, and a replay latches what latched (an instruction, a status), or a
        # latched subscriber would never match it.
        self.latched_topics: set[str] = set()
        self.best_effort_topics: set[str] = set()

    @property
    def recording(self) -> bool:
        return self._episode is not None

    def start(self, metadata: EpisodeMetadata | None = None) -> Path:
        """Open the next episode's bag; messages are recorded from now on."""
        with self._lock:
            if self._episode is not None:
                raise RecorderError(f"already recording {self._episode}")
            self.directory.mkdir(parents=True, exist_ok=True)
            episode = next_episode_path(self.directory)
            self._write_error = None
            opened = threading.Event()
            # The writer thread owns the bag from open to close: sqlite3 storage refuses use from
            # another thread, and open errors (an existing path) must still reach the caller.
            self._thread = threading.Thread(
                target=self._write_loop, args=(episode, opened), name="bag-writer", daemon=True
            )
            self._thread.start()
            opened.wait()
            if self._write_error is not None:
                self._thread.join()
                raise RecorderError(f"cannot open {episode}: {self._write_error}") from self._write_error
            self._metadata = metadata or EpisodeMetadata()
            self._metadata.start_time_ns = time.time_ns()
            self._metadata.depth_conversion = depth_storage.CONVERSION if self.depth_millimetres else ""
            # Written now, so a recorder that dies still leaves what the episode is (recovery marks it).
            self._metadata.write(metadata_path(episode))
            self._counts = {topic: TopicCounts() for topic in self.topics}
            self._last_kept_ns.clear()
            self._episode = episode
            return episode

    def on_message(self, topic: str, data: bytes, timestamp_ns: int) -> bool:
        """Hand over one serialised message; True when it is acknowledged (it will be in the bag)."""
        with self._lock:
            counts = self._counts[topic]
            counts.received += 1
            if self._episode is None:
                counts.ignored += 1
                return False
            if not self._within_rate(topic, timestamp_ns):
                counts.rate_limited += 1
                return False
            if self._queued_bytes + len(data) > self.queue_limit_bytes or self._write_error is not None:
                counts.dropped += 1
                return False
            self._queued_bytes += len(data)
            counts.recorded += 1
            self._queue.put((topic, timestamp_ns, data))
            return True

    def stop(self, success: bool | None = None, notes: str | None = None) -> Path:
        """Finish the episode: every acknowledged message written, the bag closed, metadata beside it
        and in the bag's custom_data."""
        episode, metadata = self._finish(success, notes)
        metadata.write(metadata_path(episode))
        return episode

    def discard(self) -> Path:
        """Finish the episode and delete it: its number is reused by the next one."""
        episode, _ = self._finish()
        shutil.rmtree(episode)
        metadata_path(episode).unlink(missing_ok=True)
        return episode

    def close(self) -> Path | None:
        """Stop a running episode (keeping it), e.g. on SIGINT/SIGTERM; None when idle."""
        return self.stop() if self.recording else None

    def status(self) -> RecorderStatus:
        with self._lock:
            return RecorderStatus(
                recording=self._episode is not None,
                episode=self._episode,
                queued_bytes=self._queued_bytes,
                topics={topic: TopicCounts(**vars(counts)) for topic, counts in self._counts.items()},
            )

    def _within_rate(self, topic: str, timestamp_ns: int) -> bool:
        """Whether a message of `topic` may be kept under its maximum rate (kept ones then count)."""
        period = self._min_periods_ns.get(topic)
        if period is None:
            return True
        last = self._last_kept_ns.get(topic)
        # A tenth of a period of slack: a 30 Hz stream limited to 10 Hz keeps every third frame
        # even when the stamps jitter.
        if last is not None and timestamp_ns - last < period * 0.9:
            return False
        self._last_kept_ns[topic] = timestamp_ns
        return True

    def _stored(self, topic: str, data: bytes) -> bytes | memoryview:
        """The bytes that go to the bag for a message of `topic` (the writer thread's)."""
        if not self.depth_millimetres or self.topics[topic] != depth_storage.IMAGE_TYPE:
            return data
        converted = depth_storage.millimetre_depth_message(data)
        if converted is None:
            return data
        self._converted[topic] = self._converted.get(topic, 0) + 1
        return converted

    def _finish(self, success: bool | None = None, notes: str | None = None) -> tuple[Path, EpisodeMetadata]:
        with self._lock:
            if self._episode is None:
                raise RecorderError("not recording")
            episode, metadata, thread = self._episode, self._metadata, self._thread
            self._episode = None  # from here on, arriving messages are ignored, not queued
            metadata.message_counts = {topic: counts.recorded for topic, counts in self._counts.items()}
        if success is not None:
            metadata.success = success
        if notes is not None:
            metadata.notes = notes
        metadata.end_time_ns = time.time_ns()
        self._queue.put((_STOP, metadata))
        thread.join()
        if self._write_error is not None:
            raise RecorderError(f"writing {episode} failed: {self._write_error}") from self._write_error
        return episode, metadata

    def _write_loop(self, episode: Path, opened: threading.Event) -> None:
        try:
            if self.storage == "mcap":
                writer = DurableWriter(episode, compression=self.compression)
            else:
                writer = Writer(episode, version=_BAG_FORMAT_VERSION, storage_plugin=STORAGE_PLUGINS[self.storage])
            writer.open()
        except Exception as error:  # reported by start()
            self._write_error = error
            return
        finally:
            opened.set()
        flush_if_due = getattr(writer, "flush_if_due", lambda: None)  # sqlite3: written at close
        self._converted = {}
        # A topic's connection is added with its first message: by then its subscription exists
        # and whether its publisher latches is known (one may start after the episode).
        connections = {}
        try:
            while True:
                try:
                    item = self._queue.get(timeout=_WRITER_TICK_S)
                except queue.Empty:
                    item = None
                if item is not None and item[0] is _STOP:
                    item[1].converted_depth = dict(self._converted)
                    for key, value in item[1].custom_data().items():
                        writer.set_custom_data(key, value)
                    break
                try:
                    if item is not None and self._write_error is None:
                        topic, timestamp_ns, data = item
                        if topic not in connections:
                            offered = _offered_qos(topic in self.latched_topics, topic not in self.best_effort_topics)
                            connections[topic] = writer.add_connection(topic, self.topics[topic],
                                                                       typestore=self._typestore,
                                                                       offered_qos_profiles=[offered])
                        writer.write(connections[topic], timestamp_ns, self._stored(topic, data))
                    if self._write_error is None:
                        flush_if_due()
                except Exception as error:  # surfaced by stop(); never swallowed
                    self._write_error = error
                finally:
                    if item is not None:
                        with self._lock:
                            self._queued_bytes -= len(item[2])
        finally:
            try:
                writer.close()
            except Exception as error:
                self._write_error = self._write_error or error


def _offered_qos(latched: bool, reliable: bool) -> Qos:
    """The QoS profile a topic's publishers offered, as rosbag2 records it."""
    zero = QosTime(0, 0)
    return Qos(QosHistory.KEEP_LAST, 1 if latched else 10,
               QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
               QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE,
               zero, zero, QosLiveliness.AUTOMATIC, zero, False)
