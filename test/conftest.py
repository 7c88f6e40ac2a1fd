"""Test-wide setup: any ROS process a test starts keeps DDS on this host, in a domain of its own."""

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
# One intra-op thread in every process of the run (this one, the nodes, torchrun's): the machine's two
# cores are shared by three xdist workers and their nodes, and torch threads spinning against each
# other ran the training tests two to five times slower (docs/testing.md).
os.environ.setdefault("OMP_NUM_THREADS", "1")
# One domain per test run (CI sets its own); 1..101 keeps FastDDS's ports in the usual range.
# Under pytest-xdist (`make test` runs three workers) the controller picks the run's domain D before
# it starts the workers, which inherit it; worker gwN then takes D + N, wrapped into 1..101, so that
# no two workers' nodes see each other.
os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 100 + 1))
if os.environ.get("PYTEST_XDIST_WORKER", "").startswith("gw"):
    os.environ["ROS_DOMAIN_ID"] = str(
        (int(os.environ["ROS_DOMAIN_ID"]) - 1 + int(os.environ["PYTEST_XDIST_WORKER"][2:])) % 101 + 1)
# Every participant of the run, this process's and the nodes', on the package's FastDDS profile
# (shared memory + loopback UDP). FastDDS reads it once per process, at the first participant: a
# benchmark that set it later got the default transports here, and lost camera frames depending
# on which test had run first.
from pa_bicoop_ros.resources import fastdds_profile_file  # noqa: E402  (no rclpy import behind it)

os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(fastdds_profile_file()))


import subprocess
import sys
import threading
from pathlib import Path

import pytest
import yaml

from pa_bicoop_ros.cell import load_cell
from pa_bicoop_ros.kinematics.cell_model import CellKinematics
from xdist_order import dealt_to_workers  # test/, on sys.path as this file's folder


@pytest.fixture(scope="session")
def cell():
    """The shipped default cell (treat it as read-only: it is shared by every test)."""
    return load_cell()


@pytest.fixture(scope="session")
def kinematics(cell):
    return CellKinematics(cell)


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


class ProcessGroup:
    """Processes a test starts (environment and ROS settings pass through); stopped after the test."""

    def __init__(self) -> None:
        self.processes: list[subprocess.Popen] = []

    def start(self, command: list[str], **popen) -> subprocess.Popen:
        process = subprocess.Popen(command, text=True, **popen)
        self.processes.append(process)
        return process

    def stop_all(self) -> None:
        """SIGTERM to all at once (they shut down side by side), then up to 10 s each before SIGKILL."""
        running = [process for process in self.processes if process.poll() is None]
        for process in running:
            process.terminate()
        for process in running:
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


@pytest.fixture
def start_cli():
    """Start `pa-bicoop ARGS` as its own process, stdout and stderr piped."""
    group = ProcessGroup()
    yield lambda *args: group.start(
        [sys.executable, "-m", "pa_bicoop_ros.cli.main", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    group.stop_all()


_LOG_TAIL = 60


@pytest.fixture
def start_node(tmp_path):
    """Start a node module (`python -m pa_bicoop_ros.nodes.NAME --ros-args -p key:=value ...`); its
    output goes to tmp_path/NAME.log (a pipe nobody reads could fill up and stall the node)."""
    group = ProcessGroup()
    logs = []

    def start(name: str, node_name: str | None = None, **parameters) -> subprocess.Popen:
        """node_name: the node's name, where two of one kind run side by side (default: its own)."""
        arguments = [arg for key, value in parameters.items() for arg in ("-p", f"{key}:={value}")]
        arguments += ["-r", f"__node:={node_name}"] if node_name else []
        command = [sys.executable, "-m", f"pa_bicoop_ros.nodes.{name}", "--ros-args", *arguments]
        logs.append(tmp_path / f"{node_name or name}.log")
        return group.start(command, stdout=open(logs[-1], "w"), stderr=subprocess.STDOUT)

    yield start
    group.stop_all()
    # pytest shows a test's captured teardown output only when it failed: then the nodes' logs
    # (and their exit codes) say why, in CI too.
    for log, process in zip(logs, group.processes):
        lines = log.read_text(errors="replace").splitlines()
        print(f"--- {log.name} (exit code {process.returncode}), last {min(len(lines), _LOG_TAIL)} lines ---")
        print("\n".join(lines[-_LOG_TAIL:]))


@pytest.fixture
def yaml_variant(tmp_path):
    """write(source, change, name): the YAML file `source` as a dict, edited in place by `change`,
    written to tmp_path/name; returns that path (a config with one bad key, for example)."""
    def write(source, change, name: str = "variant.yaml") -> Path:
        data = yaml.safe_load(Path(source).read_text())
        change(data)
        path = tmp_path / name
        path.write_text(yaml.safe_dump(data))
        return path
    return write


# The slowest tests: each took 9 s or more of `make test` on an idle 2-core machine, two workers
# (`pytest -n 2 --durations=30`, 2026-12-18, 6c85e97), together about 250 of the run's 460 worker
# seconds. Marked `slow` here, by file and function (every parametrisation of it), so their own files
# stay as they are. `make test` runs every test; `make test-quick` (pytest -m "not slow") leaves these
# out for a quick loop.
SLOW_TESTS: dict[str, tuple[str, ...]] = {
    "test/cli/test_cli.py": ("test_demo_runs_a_closed_loop_episode_and_reports_it",),
    "test/data/test_data_benchmark.py": ("test_short_record_benchmark_counts_every_published_message",),
    "test/data/test_data_record_replay_ros.py": ("test_record_replay_record_gives_identical_streams",),
    "test/data/test_data_record_session.py": (
        "test_a_stdin_driven_session_saves_discards_and_refuses_a_changed_camera",
        "test_the_reset_moves_the_arms_to_the_ready_pose_through_trajectory_node",
    ),
    "test/model/test_model_overfit.py": ("test_tiny_model_overfits_four_keyframes",),
    "test/nodes/test_nodes_bag_replay.py": ("test_replayed_demonstration_through_inference_trajectory_and_driver",),
    "test/nodes/test_nodes_foreign_bag_replay.py": (
        "test_a_foreign_bag_replays_into_inference_node_on_the_bags_time",
        "test_replay_holds_back_joint_states_of_a_running_chain_and_names_unheard_topics",
    ),
    "test/sim/test_sim_node.py": ("test_sim_node_publishes_cameras_and_follows_commands",),
    "test/sim/test_sim_record.py": ("test_sim_record_writes_one_bag_per_episode",),
    "test/sim/test_sim_task_registry.py": ("test_a_dummy_task_is_a_cli_choice_and_runs_its_expert",),
    "test/training/test_training_cli.py": ("test_torchrun_runs_two_gloo_processes_as_one_ddp_run",),
}


@pytest.hookimpl(tryfirst=True)  # before `-m` deselects by marker
def pytest_collection_modifyitems(config, items):
    modules = {}
    for item in items:
        path = item.nodeid.partition("::")[0]
        if path in SLOW_TESTS:
            modules[path] = item.module
            if getattr(item, "originalname", item.name) in SLOW_TESTS[path]:
                item.add_marker(pytest.mark.slow)
    missing = [f"{path}::{name}" for path,
               module in modules.items() for name in SLOW_TESTS[path] if not hasattr(module, name)]
    if missing:
        raise pytest.UsageError(f"test/conftest.py SLOW_TESTS names tests that do not exist: {', '.join(missing)}")
    items[:] = dealt_to_workers(items, getattr(config, "workerinput", {}).get("workercount", 1))
