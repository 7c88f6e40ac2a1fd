"""The rclpy side of bag replay: publishers for a bag's topics, fed raw bytes by data.player.BagPlayer.

The node watches the graph while it waits for subscribers and while it plays: the bag's
/joint_states stops being played as soon as another node (a driver, the simulator) publishes
/joint_states, so a replay does not mix recorded joints into a running chain unless the user
names the topic (`--topic /joint_states`) or remaps it.
"""

from __future__ import annotations

import time

from builtin_interfaces.msg import Time
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from pa_bicoop_ros.data.player import BagPlayer
from pa_bicoop_ros.messages.types import message_class

_NS = 1_000_000_000
JOINT_STATES_TOPIC = "/joint_states"
# Reliable with a deep history: a subscriber whose side of discovery completes a moment after ours
# still gets the first messages instead of finding them overwritten.
_REPLAY_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
# A topic replayed latched (data.player decides which) matches latched subscribers (an
# instruction, a status) and volatile ones, and one that joins late still gets the message.
_LATCHED_REPLAY_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
_SETTLE_S = 0.5  # after every topic has a subscriber, before the first message
_DELIVERY_TIMEOUT_S = 2.0  # after the last message, for the subscribers to have it
_LINGER_S = 0.5
_GRAPH_CHECK_S = 0.2  # how often the graph is looked at for a live /joint_states publisher
# Before the first /joint_states is played: time for the live publishers to show up in the graph
# (discovery of the nodes already running takes a moment, longer on a loaded machine).
_GRAPH_DISCOVERY_S = 2.0


class PlayerNode(Node):
    """Reliable publishers (they match reliable and best-effort subscribers alike), and /clock."""

    def __init__(self, player: BagPlayer, publish_clock: bool = False) -> None:
        super().__init__("bag_player")
        self.player = player
        # Played only while no other node publishes it (the graph fills in in the background).
        self._guarded = JOINT_STATES_TOPIC in player.topics and JOINT_STATES_TOPIC not in player.requested_topics
        self._graph_checked = 0.0
        self._topic_publishers = {
            topic: self.create_publisher(message_class(type_name), topic,
                                         _LATCHED_REPLAY_QOS if topic in player.latched_topics else _REPLAY_QOS)
            for topic, type_name in player.topics.items()
        }
        self._clock = self.create_publisher(Clock, "/clock", _REPLAY_QOS) if publish_clock else None

    def wait_for_subscribers(self, timeout_s: float) -> list[str]:
        """Wait until every topic has a subscriber (discovery takes a moment), at most timeout_s;
        the topics still without one."""
        started = time.monotonic()
        # While the bag's /joint_states may still clash with a live publisher, nothing plays before
        # the graph has had time to show it.
        earliest = started + (_GRAPH_DISCOVERY_S if self._guarded else 0.0)
        deadline = max(started + timeout_s, earliest)
        while True:
            self._withhold_live_joint_states()
            unheard = [topic for topic, publisher in self._topic_publishers.items()
                       if publisher.get_subscription_count() == 0]
            now = time.monotonic()
            if not unheard and now >= earliest:
                time.sleep(_SETTLE_S)  # discovery finishes on the subscribers' side too
                return []
            if now >= deadline:
                return unheard
            time.sleep(0.05)

    def publish(self, topic: str, data: bytes, timestamp_ns: int) -> None:
        if self._clock is not None:
            seconds, nanoseconds = divmod(timestamp_ns, _NS)
            self._clock.publish(Clock(clock=Time(sec=seconds, nanosec=nanoseconds)))
        if topic == JOINT_STATES_TOPIC:
            self._withhold_live_joint_states()
        publisher = self._topic_publishers.get(topic)
        if publisher is not None:
            publisher.publish(data)

    def wait_until_delivered(self, timeout_s: float = _DELIVERY_TIMEOUT_S) -> bool:
        """Until every reliable subscriber has acknowledged what was played (or timeout_s), and at
        least _LINGER_S for best-effort ones, which acknowledge nothing: a player that exits at once
        takes the bag's last messages with it (a replayed episode's last joint state was lost so)."""
        deadline = time.monotonic() + timeout_s
        time.sleep(_LINGER_S)
        return all(publisher.wait_for_all_acked(Duration(seconds=max(deadline - time.monotonic(), 0.0)))
                   for publisher in self._topic_publishers.values())

    def _withhold_live_joint_states(self) -> None:
        """Stop playing /joint_states once another node publishes it (checked every _GRAPH_CHECK_S)."""
        now = time.monotonic()
        if not self._guarded or now - self._graph_checked < _GRAPH_CHECK_S:
            return
        self._graph_checked = now
        if self.count_publishers(JOINT_STATES_TOPIC) > 1:  # ours and a live one
            self._guarded = False
            self.destroy_publisher(self._topic_publishers.pop(JOINT_STATES_TOPIC))
            self.get_logger().warning(
                f"not playing the bag's {JOINT_STATES_TOPIC}: a live node publishes {JOINT_STATES_TOPIC} "
                f"(--topic {JOINT_STATES_TOPIC} plays it anyway, "
                f"--remap {JOINT_STATES_TOPIC}:=NAME under another name)")
