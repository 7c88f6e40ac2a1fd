"""What every node of the package shares: QoS profiles, parameters and the process entry point."""

from __future__ import annotations

import signal
from typing import Callable, Sequence, TypeVar

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)

from pa_bicoop_ros.resources import default_cell_file

NodeT = TypeVar("NodeT", bound=Node)

# Cameras and joint states: best effort, keep the latest (REP 2003's sensor data profile).
SENSOR_QOS = qos_profile_sensor_data
# Commands and keyframes: every message must arrive, in order.
COMMAND_QOS = QoSProfile(
    depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST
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
    path = node.declare_parameter("cell", "").value
    return path or str(default_cell_file())


def run_node(
    make_node: Callable[[], NodeT],
    args: Sequence[str] | None = None,
    on_exit: Callable[[NodeT], None] | None = None,
) -> None:
    """Init rclpy, spin one node until Ctrl-C, SIGTERM or shutdown, then tear down cleanly.

    `on_exit` runs before the node is destroyed, also after a signal (e.g. to close a bag).
    """
    rclpy.init(args=args)
    node = None
    try:
        node = make_node()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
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
