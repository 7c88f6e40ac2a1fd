"""The orchestrator's own ROS node beside a running simulated cell: reset, task status, service calls.

`pa-bicoop sim record` and `pa-bicoop demo` start the node processes (node_processes.py) and talk
to them through this node, spun in a thread. Every wait checks that the processes are still alive,
so a dead node ends the run with a SessionFailed naming it instead of a timeout.
"""

from __future__ import annotations

import threading
import time
from typing import Callable

import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.executors import SingleThreadedExecutor
from std_srvs.srv import Trigger

from pa_bicoop_ros.nodes.ros_io import LATCHED_QOS
from pa_bicoop_ros.orchestration.node_processes import NodeProcesses, SessionFailed

SERVICE_TIMEOUT_S = 60.0


class SimSession:
    """The simulator's reset service and task status. Subclasses add their clients and subscriptions
    in `_connect` (called before spinning starts)."""

    def __init__(self, processes: NodeProcesses, node_name: str) -> None:
        self.processes = processes
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(node_name, context=self.context)
        self.reset = self.node.create_client(Trigger, "/sim_node/reset")
        self.lock = threading.Lock()
        self.task_status: dict[str, str] = {}
        self.node.create_subscription(DiagnosticStatus, "/pa_bicoop/sim/task_status", self._on_task_status, LATCHED_QOS)
        self._connect()
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _connect(self) -> None:
        """Create the subclass's clients and subscriptions on self.node."""

    def _on_task_status(self, msg: DiagnosticStatus) -> None:
        with self.lock:
            self.task_status = {value.key: value.value for value in msg.values}

    def reset_simulation(self) -> str:
        """The simulator's ~/reset: the next episode starts."""
        return self.call(self.reset, Trigger.Request())

    def status_is(self, episode: str, done: bool) -> bool:
        """Whether the task status is about `episode` (and, if `done`, says it is done); under the lock."""
        status = self.task_status
        return status.get("episode") == episode and (not done or status.get("done") == "true")

    def wait_for(self, condition: Callable[[], bool], timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.processes.check_alive()
            with self.lock:
                if condition():
                    return
            time.sleep(0.05)
        raise SessionFailed(f"timed out after {timeout_s:g} s waiting for {what}")

    def call(self, client, request) -> str:
        self.wait_for(client.service_is_ready, SERVICE_TIMEOUT_S, f"service {client.srv_name}")
        future = client.call_async(request)
        self.wait_for(future.done, SERVICE_TIMEOUT_S, f"the answer of {client.srv_name}")
        response = future.result()
        if not response.success:
            raise SessionFailed(f"{client.srv_name} failed: {response.message}")
        return response.message

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)
        self.thread.join(timeout=5)
