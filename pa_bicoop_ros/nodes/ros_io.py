"""What every node of the package shares: QoS profiles, parameters and the process entry point."""

from __future__ import annotations

import signal
import sys
from typing import Callable, Sequence, TypeVar

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.subscription import Subscription
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)

from pa_bicoop_ros.errors import InputError
from pa_bicoop_ros.nodes.parameters import declare, undeclared_overrides
from pa_bicoop_ros.resources import default_cell_file

NodeT = TypeVar("NodeT", bound=Node)

# Cameras and joint states: best effort, keep the latest (REP 2003's sensor data profile).
SENSOR_QOS = qos_profile_sensor_data
# Commands and keyframes: every message must arrive, in order.
COMMAND_QOS = QoSProfile(
    depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST
)
# Streamed joint commands: every one arrives, in order, and a consumer that stalls for up to two
# seconds (at 50 Hz) still finds the whole stream in its queue, so it judges no false gap.
COMMAND_STREAM_QOS = QoSProfile(
    depth=100, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST
)
# Instruction and status: a late subscriber still gets the last value.
LATCHED_QOS = QoSProfile(
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
    history=HistoryPolicy.KEEP_LAST,
)


def declare_cell_parameter(node: Node) -> str:
    """The `cell` parameter every node takes: a cell file path, the shipped default when empty."""
    path = declare(node, "cell", "", "the cell file (config/cell.yaml format); empty: the shipped one")
    return path or str(default_cell_file())


def run_node(
    make_node: Callable[[], NodeT],
    args: Sequence[str] | None = None,
    on_exit: Callable[[NodeT], None] | None = None,
) -> None:
    """Init rclpy, spin one node until Ctrl-C, SIGTERM or shutdown, then tear down cleanly.

    `on_exit` runs before the node is destroyed, also after a signal (e.g. to close a bag). One
    single-threaded executor: a node that needs work off its callbacks runs a thread of its own.
    A bad parameter or cell file ends the process with one line naming it, not a traceback.
    """
    rclpy.init(args=args)
    node = None
    failure = ""
    try:
        node = make_node()
        for name in undeclared_overrides(node):
            node.get_logger().warn(f"parameter {name} is given but this node has no such parameter: ignored")
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except InputError as error:
        failure = str(error)
    except Exception:
        # A signal can shut the context down while the executor builds its wait set; that is an
        # orderly exit, anything else is not.
        if rclpy.ok():
            raise
    finally:
        # A second Ctrl-C (a user's habit) must neither interrupt `on_exit` halfway (a bag being
        # closed) nor print a KeyboardInterrupt traceback: teardown ignores it; SIGKILL still ends it.
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        if node is not None:
            if on_exit is not None:
                on_exit(node)
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    if failure:
        sys.exit(f"error: {failure}")


def drain_subscription(subscription: Subscription, callback: Callable[[object], None]) -> int:
    """Hand every message waiting in a subscription's queue to `callback` now; how many.

    rclpy runs a due timer before the subscriptions that queued up while a process stalled, so a
    control cycle that must judge the newest command drains its queue first."""
    taken = 0
    while True:
        with subscription.handle:
            message = subscription.handle.take_message(subscription.msg_type, subscription.raw)
        if message is None:
            return taken
        callback(message[0])
        taken += 1
