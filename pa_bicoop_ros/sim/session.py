"""Running the simulated cell as ROS processes from Python: node processes and the orchestrator's node.

Used by `pa-bicoop sim record` and `pa-bicoop demo`. Every process gets this environment, plus
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST unless set and the project's FastDDS profile (images go
through shared memory instead of lossy UDP); each logs to LOG_DIR/NAME.log. Any process that dies
ends the run with a SessionFailed naming it.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Callable

from pa_bicoop_ros.resources import fastdds_profile_file

SERVICE_TIMEOUT_S = 60.0
_STOP_TIMEOUT_S = 20.0


class SessionFailed(RuntimeError):
    """A process died, a service failed or something never happened; the message says which."""


def process_environment() -> dict[str, str]:
    environment = dict(os.environ)
    environment.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    environment["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(fastdds_profile_file())
    return environment


class NodeProcesses:
    """The node processes of one run, by name; stopped with SIGINT (bags closed), killed if they hang."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.processes: dict[str, subprocess.Popen] = {}
        log_dir.mkdir(parents=True, exist_ok=True)

    def start_node(self, module: str, parameters: dict[str, object]) -> None:
        """`python -m pa_bicoop_ros.nodes.MODULE --ros-args -p ...`, named after the module."""
        arguments = [arg for key, value in parameters.items() for arg in ("-p", f"{key}:={value}")]
        self.start(module, ["-m", f"pa_bicoop_ros.nodes.{module}", "--ros-args", *arguments])

    def start(self, name: str, python_arguments: list[str]) -> None:
        with open(self.log_dir / f"{name}.log", "a") as log:
            self.processes[name] = subprocess.Popen(
                [sys.executable, *python_arguments], stdout=log, stderr=subprocess.STDOUT, env=process_environment())

    def check_alive(self) -> None:
        for name, process in self.processes.items():
            if process.poll() is not None:
                raise SessionFailed(f"{name} exited with status {process.returncode}; see {self.log_dir / name}.log")

    def stop(self, name: str) -> None:
        process = self.processes.pop(name)
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
            try:
                process.wait(timeout=_STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()

    def stop_all(self) -> None:
        for name in list(self.processes):
            self.stop(name)


class SimSession:
    """The orchestrator's ROS side: the simulator's reset service and task status, spun in a thread.

    Subclasses add their clients and subscriptions in `_connect` (called before spinning starts).
    """

    def __init__(self, processes: NodeProcesses, node_name: str) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticStatus
        from rclpy.executors import SingleThreadedExecutor
        from std_srvs.srv import Trigger

        from pa_bicoop_ros.nodes.ros_io import LATCHED_QOS

        self.processes = processes
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(node_name, context=self.context)
        self.reset = self.node.create_client(Trigger, "/sim_node/reset")
        self.Trigger = Trigger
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

    def _on_task_status(self, msg) -> None:
        with self.lock:
            self.task_status = {value.key: value.value for value in msg.values}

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
        import rclpy

        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)
        self.thread.join(timeout=5)


