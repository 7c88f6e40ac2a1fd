"""Recording demonstrations: raw (still serialised) messages of chosen topics -> one rosbag2 per episode.

The subscriber side hands over CDR bytes untouched (no deserialisation: images are large), and a
writer thread does the disk I/O so a slow write never stalls the executor that receives them.
A message is *acknowledged* once `on_message` returns True: from then on it reaches the bag, also
when the episode is stopped or the process is interrupted (stop/close drain the queue first).
Only a full queue (the disk cannot keep up) refuses a message, and every refusal is counted.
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

from pa_bicoop_ros.data.episodes import EpisodeMetadata, metadata_path, next_episode_path

STORAGE_PLUGINS = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
_BAG_FORMAT_VERSION = 9  # rosbag2 metadata version of Jazzy
_LATCHED_QOS = Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL, QosTime(0, 0),
                   QosTime(0, 0), QosLiveliness.AUTOMATIC, QosTime(0, 0), False)
_STOP = object()


class RecorderError(RuntimeError):
    """A recorder request that cannot be carried out (e.g. stop while not recording)."""


@dataclass
class TopicCounts:
    received: int = 0
    recorded: int = 0  # acknowledged: queued for this episode's bag
    dropped: int = 0  # refused because the writer queue was full
    ignored: int = 0  # arrived while no episode was being recorded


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
    ) -> None:
        if storage not in STORAGE_PLUGINS:
            raise ValueError(f"storage must be one of {', '.join(STORAGE_PLUGINS)}, got {storage!r}")
        if not topics:
            raise ValueError("no topics to record")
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
        # Topics whose publishers latch (transient local: an instruction, a status): the bag says
        # so, and a replay latches them too, or a latched subscriber would never match it.
        self.latched_topics: set[str] = set()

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
            self._counts = {topic: TopicCounts() for topic in self.topics}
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
            if self._queued_bytes + len(data) > self.queue_limit_bytes or self._write_error is not None:
                counts.dropped += 1
                return False
            self._queued_bytes += len(data)
            counts.recorded += 1
            self._queue.put((topic, timestamp_ns, data))
            return True

    def stop(self, success: bool | None = None, notes: str | None = None) -> Path:
        """Finish the episode: every acknowledged message written, the bag closed, metadata beside it."""
        episode, metadata = self._finish()
        if success is not None:
            metadata.success = success
        if notes is not None:
            metadata.notes = notes
        metadata.write(metadata_path(episode))
        return episode

    def discard(self) -> Path:
        """Finish the episode and delete it: its number is reused by the next one."""
        episode, _ = self._finish()
        shutil.rmtree(episode)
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

    def _finish(self) -> tuple[Path, EpisodeMetadata]:
        with self._lock:
            if self._episode is None:
                raise RecorderError("not recording")
            episode, metadata, thread = self._episode, self._metadata, self._thread
            self._episode = None  # from here on, arriving messages are ignored, not queued
        self._queue.put(_STOP)
        thread.join()
        metadata.end_time_ns = time.time_ns()
        metadata.message_counts = {topic: counts.recorded for topic, counts in self._counts.items()}
        if self._write_error is not None:
            raise RecorderError(f"writing {episode} failed: {self._write_error}") from self._write_error
        return episode, metadata

    def _write_loop(self, episode: Path, opened: threading.Event) -> None:
        try:
            writer = Writer(episode, version=_BAG_FORMAT_VERSION, storage_plugin=STORAGE_PLUGINS[self.storage])
            writer.open()
        except Exception as error:  # reported by start()
            self._write_error = error
            return
        finally:
            opened.set()
        # A topic's connection is added with its first message: by then its subscription exists
        # and whether its publisher latches is known (one may start after the episode).
        connections = {}
        try:
            while (item := self._queue.get()) is not _STOP:
                topic, timestamp_ns, data = item
                try:
                    if self._write_error is None:
                        if topic not in connections:
                            latched = [_LATCHED_QOS] if topic in self.latched_topics else []
                            connections[topic] = writer.add_connection(topic, self.topics[topic], typestore=self._typestore,
                                                                       offered_qos_profiles=latched)
                        writer.write(connections[topic], timestamp_ns, data)
                except Exception as error:  # surfaced by stop(); never swallowed
                    self._write_error = error
                finally:
                    with self._lock:
                        self._queued_bytes -= len(data)
        finally:
            try:
                writer.close()
            except Exception as error:
                self._write_error = self._write_error or error
