"""The rclpy side of bag replay: publishers for a bag's topics, fed raw bytes by data.player.BagPlayer.

Before it publishes, the node looks at the graph: the bag's /joint_states is held back when a live
node (a driver, the simulator) already publishes /joint_states, so a replay never mixes recorded
joints into a running chain unless the user names the topic (`--topic /joint_states`) or remaps it.
"""

from __future__ import annotations

import time

from builtin_interfaces.msg import Time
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
_GRAPH_DISCOVERY_S = 1.0  # for the live publishers of /joint_states to show up in the graph


class PlayerNode(Node):
    """Reliable publishers (they match reliable and best-effort subscribers alike), and /clock."""

    def __init__(self, player: BagPlayer, publish_clock: bool = False) -> None:
        super().__init__("bag_player")
        self.player = player
        self.withheld: list[str] = []
        if JOINT_STATES_TOPIC in player.topics and JOINT_STATES_TOPIC not in player.requested_topics:
            time.sleep(_GRAPH_DISCOVERY_S)  # the graph fills in in the background
            if self.count_publishers(JOINT_STATES_TOPIC) > 0:
                player.withhold(JOINT_STATES_TOPIC)
                self.withheld.append(JOINT_STATES_TOPIC)
        self._topic_publishers = {
            topic: self.create_publisher(message_class(type_name), topic,
                                         _LATCHED_REPLAY_QOS if topic in player.latched_topics else _REPLAY_QOS)
            for topic, type_name in player.topics.items()
        }
        self._clock = self.create_publisher(Clock, "/clock", _REPLAY_QOS) if publish_clock else None

    def wait_for_subscribers(self, timeout_s: float) -> list[str]:
        """Wait until every topic has a subscriber (discovery takes a moment), at most timeout_s;
        the topics still without one."""
        deadline = time.monotonic() + timeout_s
        while True:
            unheard = [topic for topic, publisher in self._topic_publishers.items()
                       if publisher.get_subscription_count() == 0]
            if not unheard:
                time.sleep(_SETTLE_S)  # discovery finishes on the subscribers' side too
                return []
            if time.monotonic() >= deadline:
                return unheard
            time.sleep(0.05)

    def publish(self, topic: str, data: bytes, timestamp_ns: int) -> None:
        if self._clock is not None:
            seconds, nanoseconds = divmod(timestamp_ns, _NS)
            self._clock.publish(Clock(clock=Time(sec=seconds, nanosec=nanoseconds)))
        self._topic_publishers[topic].publish(data)
