"""Test-wide setup: any ROS process a test starts keeps DDS on this host, in a domain of its own."""

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
# One domain per test run (CI sets its own); 1..101 keeps FastDDS's ports in the usual range.
os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 101 + 1))


import subprocess
import sys
import threading

import pytest


@pytest.fixture
def ros_node():
    """A node of its own rclpy context, spun in a background thread; torn down after the test."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("test_harness", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    yield node
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=context)
    thread.join(timeout=5)


@pytest.fixture
def start_cli():
    """Start `pa-bicoop ARGS` as its own process (environment and ROS settings pass through);
    any still running after the test is killed."""
    processes = []

    def start(*args: str) -> subprocess.Popen:
        process = subprocess.Popen(
            [sys.executable, "-m", "pa_bicoop_ros.cli.main", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        processes.append(process)
        return process

    yield start
    for process in processes:
        if process.poll() is None:
            process.kill()
            process.wait()


@pytest.fixture
def start_node():
    """Start a node module (`python -m pa_bicoop_ros.nodes.NAME --ros-args ...`); killed after the test."""
    processes = []

    def start(name: str, **parameters) -> subprocess.Popen:
        arguments = [arg for key, value in parameters.items() for arg in ("-p", f"{key}:={value}")]
        process = subprocess.Popen(
            [sys.executable, "-m", f"pa_bicoop_ros.nodes.{name}", "--ros-args", *arguments],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        processes.append(process)
        return process

    yield start
    for process in processes:
        if process.poll() is None:
            process.terminate()
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
