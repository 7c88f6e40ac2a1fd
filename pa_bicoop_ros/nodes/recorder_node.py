"""recorder_node: records chosen topics, raw, into one rosbag2 per episode (pa_bicoop_ros.data.recorder).

Parameters: output_dir, topics (entries `name` or `name:pkg/msg/Type`; a bare name takes its type
from the publishers in the graph), storage (mcap | sqlite3), compression ("" | lz4 | zstd, MCAP
chunks), max_rates (entries `name:HZ`: at most HZ messages a second of that topic, the rest counted
as rate-limited), depth_millimetres (32FC1 depth images stored as 16UC1 millimetres, half the
bytes; data/depth_storage.py), task, instruction, seed, autostart, status_period_s. Services (std_srvs):
~/start (Trigger), ~/stop (SetBool: data = episode success), ~/discard (Trigger). Its status
(idle or recording, each topic's counts) goes to /diagnostics (diagnostic_msgs/DiagnosticArray) on
change and at 1 Hz. A topic is subscribed once it has a publisher, matching its reliability, so a reliable stream
is recorded reliably and a best-effort one is still received.

On SIGINT or SIGTERM the node goes on receiving for `_DRAIN_S` before it closes the episode: the
messages DDS already carries (published before the signal) still reach the bag, where rclpy's own
handler would drop them with the context (the last ~170 ms of a 100 Hz stream). Then it takes
whatever is still queued on its subscriptions (a stalled process has a backlog), and closes.
"""

from __future__ import annotations

import signal
import sys
import time
from dataclasses import dataclass, field
from typing import Sequence

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import SetBool, Trigger

from pa_bicoop_ros.data.episodes import EpisodeMetadata
from pa_bicoop_ros.data.mcap_storage import COMPRESSIONS
from pa_bicoop_ros.data.recorder import STORAGE_PLUGINS, EpisodeRecorder, RecorderError, RecorderStatus
from pa_bicoop_ros.messages.types import message_class
from pa_bicoop_ros.nodes.diagnostics import Diagnostics
from pa_bicoop_ros.nodes.parameters import ParameterError, declare
from pa_bicoop_ros.nodes.ros_io import drain_subscription, run_node

_TYPE_DISCOVERY_TIMEOUT_S = 10.0
_SUBSCRIBE_POLL_S = 0.1
_DRAIN_S = 0.5  # receiving after a stop signal, before the episode is closed


@dataclass
class RecorderSettings:
    output_dir: str = "recordings"
    topics: list[str] = field(default_factory=list)
    storage: str = "mcap"
    compression: str = ""
    max_rates: list[str] = field(default_factory=list)
    depth_millimetres: bool = False
    task: str = ""
    instruction: str = ""
    seed: int = -1  # -1: none
    autostart: bool = False
    status_period_s: float = 2.0


# Each setting's parameter: its description and its constraints.
_PARAMETERS = {
    "output_dir": ("folder of the episodes' bags", {}),
    "topics": ("the topics to record: name, or name:pkg/msg/Type", {}),
    "storage": ("bag storage plugin", {"choices": tuple(STORAGE_PLUGINS)}),
    "compression": ("MCAP chunk compression, in the writer's threads; empty: none", {"choices": COMPRESSIONS}),
    "max_rates": ("at most HZ messages a second of a topic: name:HZ entries; the rest is counted", {}),
    "depth_millimetres": ("store 32FC1 depth images as 16UC1 millimetres (invalid -> 0), as the metadata says", {}),
    "task": ("task name, in each episode's metadata", {}),
    "instruction": ("instruction, in each episode's metadata", {}),
    "seed": ("episode seed, in its metadata; -1: none", {"minimum": -1}),
    "autostart": ("start an episode at once", {}),
    "status_period_s": ("seconds between status lines in the log", {"minimum": 0.1, "maximum": 3600.0}),
}


class RecorderNode(Node):
    def __init__(self, defaults: RecorderSettings = RecorderSettings()) -> None:
        super().__init__("recorder")
        settings = RecorderSettings(**{name: declare(self, name, value, _PARAMETERS[name][0], **_PARAMETERS[name][1])
                                       for name, value in vars(defaults).items()})
        self.settings = settings
        topic_types = self._resolve_topic_types(settings.topics)
        self.recorder = EpisodeRecorder(settings.output_dir, topic_types, storage=settings.storage,
                                        compression=settings.compression, max_rates=parse_max_rates(settings.max_rates),
                                        depth_millimetres=settings.depth_millimetres)
        self._unsubscribed = dict(topic_types)
        self._recorded_subscriptions: list = []  # (subscription, its callback), for the last drain
        self._subscribe_to_published_topics()
        self.create_timer(_SUBSCRIBE_POLL_S, self._poll)
        self._stop_signal_at: float | None = None
        self.create_service(Trigger, "~/start", self._on_start)
        self.create_service(SetBool, "~/stop", self._on_stop)
        self.create_service(Trigger, "~/discard", self._on_discard)
        self._last_status = (time.monotonic(), self.recorder.status())
        self.create_timer(settings.status_period_s, self._log_status)
        self.diagnostics = Diagnostics(self, hardware_id=str(settings.output_dir), refresh=self._diagnose)
        self._diagnose()
        if settings.autostart:
            self._start()

    def _resolve_topic_types(self, entries: Sequence[str]) -> dict[str, str]:
        if not entries:
            raise ParameterError("parameter topics is empty: name the topics to record")
        types = {}
        for entry in entries:
            topic, _, type_name = entry.partition(":")
            types[topic] = type_name or self._discover_type(topic)
        return types

    def _discover_type(self, topic: str) -> str:
        deadline = time.monotonic() + _TYPE_DISCOVERY_TIMEOUT_S
        while time.monotonic() < deadline:
            kinds = {info.topic_type for info in self.get_publishers_info_by_topic(topic)}
            if len(kinds) == 1:
                return kinds.pop()
            if len(kinds) > 1:
                raise ValueError(f"topic {topic} has publishers of several types: {sorted(kinds)}")
            time.sleep(0.1)
        raise ValueError(f"no publisher on {topic} within {_TYPE_DISCOVERY_TIMEOUT_S:g} s: give its type as "
                         f"{topic}:pkg/msg/Type")

    def drain_on_stop_signals(self) -> None:
        """Handle SIGINT and SIGTERM by draining, then closing (main thread only; replaces rclpy's
        handlers, which end the spin at once)."""
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, self._on_stop_signal)

    def _on_stop_signal(self, signum: int, _frame) -> None:
        """Note the signal only (it may interrupt anything); _poll ends the spin after the drain."""
        if self._stop_signal_at is None:
            self._stop_signal_at = time.monotonic()
            print(f"recorder: {signal.Signals(signum).name}: receiving {_DRAIN_S:g} s more, then closing",
                  file=sys.stderr)

    def _poll(self) -> None:
        if self._stop_signal_at is not None and time.monotonic() - self._stop_signal_at >= _DRAIN_S:
            # rclpy runs a due timer before the subscriptions that queued up while the process
            # stalled: what is already queued goes into the bag before the episode closes.
            for subscription, callback in self._recorded_subscriptions:
                drain_subscription(subscription, callback)
            raise KeyboardInterrupt  # run_node's orderly exit: close() runs, then teardown
        self._subscribe_to_published_topics()

    def _subscribe_to_published_topics(self) -> None:
        """Subscribe to each topic once it has a publisher, matching that publisher's reliability."""
        for topic, type_name in list(self._unsubscribed.items()):
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue
            def record(data, topic=topic) -> None:
                self.recorder.on_message(topic, data, self.get_clock().now().nanoseconds)

            subscription = self.create_subscription(
                message_class(type_name), topic, record, _matching_qos(publishers), raw=True)
            self._recorded_subscriptions.append((subscription, record))
            if any(info.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for info in publishers):
                self.recorder.latched_topics.add(topic)
            if any(info.qos_profile.reliability != ReliabilityPolicy.RELIABLE for info in publishers):
                self.recorder.best_effort_topics.add(topic)
            del self._unsubscribed[topic]


    def _start(self) -> str:
        seed = self.settings.seed
        metadata = EpisodeMetadata(
            task=self.settings.task,
            instruction=self.settings.instruction,
            seed=None if seed < 0 else seed,
        )
        episode = self.recorder.start(metadata)
        self.get_logger().info(f"recording {episode}")
        return str(episode)

    def _on_start(self, _request, response):
        return self._diagnosed(_answer(response, self._start))

    def _on_stop(self, request, response):
        return self._diagnosed(_answer(response, lambda: str(self.recorder.stop(success=request.data))))

    def _on_discard(self, _request, response):
        return self._diagnosed(_answer(response, lambda: f"discarded {self.recorder.discard()}"))

    def _diagnosed(self, response):
        self._diagnose()
        return response

    def _diagnose(self) -> None:
        """Idle or recording (warned when messages were dropped), each topic's counts, for /diagnostics."""
        status = self.recorder.status()
        dropped = sum(counts.dropped for counts in status.topics.values())
        message = f"recording {status.episode.name}" if status.recording else "idle"
        values = {"queued_mb": status.queued_bytes / 1e6, "dropped": dropped}
        for topic, counts in status.topics.items():
            values[f"{topic} recorded"], values[f"{topic} dropped"] = counts.recorded, counts.dropped
            if counts.rate_limited:
                values[f"{topic} rate-limited"] = counts.rate_limited  # by choice: not a warning
        level = DiagnosticStatus.WARN if dropped else DiagnosticStatus.OK
        self.diagnostics.report(level, message, values)

    def _log_status(self) -> None:
        now, status = time.monotonic(), self.recorder.status()
        previous_time, previous = self._last_status
        self._last_status = (now, status)
        self.get_logger().info(format_status(status, previous, now - previous_time))

    def close(self) -> None:
        episode = self.recorder.close()
        if episode is not None:
            # After SIGINT the context is already shut down: the logger could not reach /rosout.
            print(f"recorder: closed {episode}: {format_totals(self.recorder.status())}", file=sys.stderr)


def parse_max_rates(entries: Sequence[str]) -> dict[str, float]:
    """`name:HZ` entries -> {name: HZ}; a malformed one is a ParameterError naming it. Empty entries
    are skipped: a params file says "none" as [""] (ROS has no typed empty list)."""
    rates = {}
    for entry in filter(None, entries):
        topic, _, rate = entry.rpartition(":")
        try:
            rates[topic] = float(rate)
        except ValueError:
            topic = ""
        if not topic:
            raise ParameterError(f"max_rates entry {entry!r}: expected TOPIC:HZ, e.g. /camera/color/image_raw:10")
    return rates


def _matching_qos(publishers) -> QoSProfile:
    """Reliable when every publisher is (nothing lost), else best effort (matches any publisher).

    Reliable subscriptions keep all samples: with a bounded history a recorder that fell behind
    (a loaded machine, a slow disk) would overwrite samples it had already acknowledged, losing
    them silently; keeping all, it acknowledges only what it has room for, and the publisher's
    own history holds the rest until it catches up."""
    reliable = all(info.qos_profile.reliability == ReliabilityPolicy.RELIABLE for info in publishers)
    return QoSProfile(
        depth=100,
        history=HistoryPolicy.KEEP_ALL if reliable else HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.VOLATILE,
    )


def format_status(status: RecorderStatus, previous: RecorderStatus, elapsed_s: float) -> str:
    """One line: what is being recorded, each topic's rate since the last line, drops.

    The counts start again at each episode, so across an episode's start the rate counts only the
    new episode's messages (before, it went negative)."""
    head = f"recording {status.episode.name}" if status.recording else "idle"
    parts = []
    for topic, counts in status.topics.items():
        before = previous.topics.get(topic) if previous.episode == status.episode else None
        rate = (counts.received - (before.received if before else 0)) / elapsed_s if elapsed_s > 0 else 0.0
        limited = f" {counts.rate_limited} rate-limited" if counts.rate_limited else ""
        parts.append(f"{topic} {rate:.1f} Hz {counts.recorded} rec {counts.dropped} drop{limited}")
    return f"{head} | " + " | ".join(parts) + f" | queue {status.queued_bytes / 1e6:.1f} MB"


def format_totals(status: RecorderStatus) -> str:
    """Each topic's counts over the episode: what came, what is in the bag, what was left out and why."""
    return " | ".join(f"{topic} {counts.received} received {counts.recorded} recorded {counts.dropped} dropped "
                      f"{counts.rate_limited} rate-limited" for topic, counts in status.topics.items())


def _answer(response, action):
    try:
        response.message = action()
        response.success = True
    except RecorderError as error:
        response.message = str(error)
        response.success = False
    return response


def start_recorder(settings: RecorderSettings = RecorderSettings()) -> RecorderNode:
    """The node as a recorder process runs it: a stop signal drains before the episode closes."""
    node = RecorderNode(settings)
    node.drain_on_stop_signals()
    return node


def main(args: Sequence[str] | None = None) -> None:
    run_node(start_recorder, args, on_exit=RecorderNode.close)


if __name__ == "__main__":
    main()
