"""The node processes of one run of the simulated cell, started from Python and watched.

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
from pathlib import Path

from pa_bicoop_ros.resources import fastdds_profile_file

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
