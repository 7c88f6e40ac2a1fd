"""The package works from a plain (non-editable) install, as after `pip install .` or `colcon build`.

The files a commit holds are copied to a scratch folder and installed with pip into a scratch
prefix; everything below then runs from outside the checkout, with only that prefix on the path:
every module and data file is there, every console script imports, the CLI finds the shipped cell
and training configs, and every node starts.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.parameter import parameter_value_to_python

PACKAGE = "pa_bicoop_ros"
CHECKOUT = Path(__file__).resolve().parents[2]
# What the code reads at run time, below share/pa_bicoop_ros once installed.
DATA_FOLDERS = ("config", "urdf", "launch", "models")
# Every node has these (rclpy declares them), not in its parameter file.
BUILT_IN_PARAMETERS = {"use_sim_time", "start_type_description_service"}
CONSOLE_SCRIPTS = ("pa-bicoop", "inference_node", "trajectory_node", "dofbot_driver", "recorder_node", "sim_node")


class Install:
    def __init__(self, source: Path, prefix: Path, outside: Path) -> None:
        self.source = source
        self.prefix = prefix
        self.outside = outside  # a working folder outside both the checkout and the source copy
        (self.site_packages,) = prefix.glob("lib/python*/site-packages")
        self.share = prefix / "share" / PACKAGE
        self.env = {
            **{key: value for key, value in os.environ.items() if key != "PYTHONPATH"},
            "PYTHONPATH": str(self.site_packages),
            # The prefix first: the ament index must find this install's share/, not another.
            "AMENT_PREFIX_PATH": os.pathsep.join(filter(None, (str(prefix), os.environ.get("AMENT_PREFIX_PATH")))),
        }

    def script(self, name: str) -> str:
        return str(self.prefix / "bin" / name)

    def run(self, *command: str, timeout: float = 60) -> subprocess.CompletedProcess:
        return subprocess.run(command, cwd=self.outside, env=self.env, capture_output=True, text=True, timeout=timeout)


def _committable_files(root: Path) -> list[str]:
    """The files a commit of the checkout would hold: tracked and untracked ones git does not ignore."""
    listing = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                             cwd=root, capture_output=True, text=True, check=True).stdout
    return sorted(name for name in listing.split("\0") if name and (root / name).is_file())


@pytest.fixture(scope="module")
def install(tmp_path_factory) -> Install:
    scratch = tmp_path_factory.mktemp("install")
    source, prefix, outside = scratch / "source", scratch / "prefix", scratch / "elsewhere"
    for name in _committable_files(CHECKOUT):
        (source / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(CHECKOUT / name, source / name)
    outside.mkdir()
    # --ignore-installed: a --prefix install would otherwise uninstall the package from the running
    # environment (the editable install the other tests run from).
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--disable-pip-version-check", "--no-deps",
                    "--ignore-installed",
                    "--no-build-isolation", "--no-compile", "--prefix", str(prefix), str(source)],
                   cwd=outside, check=True, capture_output=True, timeout=120)
    return Install(source, prefix, outside)


def _files_below(root: Path) -> set[str]:
    return {str(path.relative_to(root)) for path in root.rglob("*")
            if path.is_file() and "__pycache__" not in path.parts}


def test_every_module_is_installed(install):
    source_modules = {name for name in _files_below(install.source / PACKAGE) if name.endswith(".py")}
    installed_modules = {name for name in _files_below(install.site_packages / PACKAGE) if name.endswith(".py")}
    missing = source_modules - installed_modules
    assert missing == set(), "modules missing from the install (a folder without __init__.py?)"


def test_every_data_file_is_installed(install):
    shipped = {name for folder in DATA_FOLDERS for name in _files_below(install.source)
               if name.startswith(folder + "/")}
    assert shipped - _files_below(install.share) == set(), "data files missing from share/"
    assert (install.share / "package.xml").is_file()
    assert (install.prefix / "share/ament_index/resource_index/packages" / PACKAGE).is_file()


def test_every_console_script_imports_from_the_install(install):
    # Each entry point's module (and so everything it imports at the top) loads from the prefix.
    check = (
        "import importlib.metadata as metadata, sys\n"
        f"scripts = metadata.distribution('{PACKAGE}').entry_points.select(group='console_scripts')\n"
        "for script in scripts:\n"
        "    function = script.load()\n"
        "    print(script.name, sys.modules[function.__module__].__file__)\n"
    )
    result = install.run(sys.executable, "-c", check)
    assert result.returncode == 0, result.stderr
    loaded = dict(line.split(" ", 1) for line in result.stdout.splitlines())
    assert set(loaded) == set(CONSOLE_SCRIPTS)
    for name, module_file in loaded.items():
        assert Path(module_file).is_relative_to(install.site_packages), f"{name} loaded {module_file}"
        assert Path(install.script(name)).is_file(), f"no {name} script in {install.prefix / 'bin'}"


def test_the_cli_finds_the_installed_cell_and_training_configs(install):
    shown = install.run(install.script("pa-bicoop"), "cell", "show")
    assert shown.returncode == 0, shown.stderr
    assert f"from {install.share / 'config' / 'cell.yaml'}" in shown.stdout

    # The config (and the shipped cell) load before the dataset does: the only complaint is the dataset.
    missing = install.outside / "no_dataset"
    trained = install.run(install.script("pa-bicoop"), "train", "--config", "tiny",
                          "--data", str(missing), "--out", str(install.outside / "run"))
    assert trained.returncode == 2
    assert str(missing) in trained.stderr and "config" not in trained.stderr.lower(), trained.stderr


# Each node as a robot would start it: its installed parameter file, then `-p` overrides of each
# type it has (an integer for a float and for a string among them); the values it must end up with.
NODE_RUNS = {
    "dofbot_driver": ("dofbot_driver", {"control_rate_hz": "100", "left_bus": "1", "backend": "simulated"},
                      {"control_rate_hz": 100.0, "left_bus": "1", "backend": "simulated", "right_bus": "2"}),
    "trajectory_node": ("trajectory_node", {"control_rate_hz": "100", "publish_controller_trajectories": "true",
                                            "max_pitch_change_deg": "20.5", "status_topic": "/installed/status"},
                        {"control_rate_hz": 100.0, "publish_controller_trajectories": True,
                         "max_pitch_change_deg": 20.5, "status_topic": "/installed/status"}),
    "inference_node": ("inference_node", {"threads": "1", "joint_state_timeout_s": "1", "device": "cpu"},
                       {"threads": 1, "joint_state_timeout_s": 1.0, "device": "cpu", "trigger": "arrived"}),
    "recorder_node": ("recorder", {"topics": "['/joint_states:sensor_msgs/msg/JointState']", "seed": "7",
                                   "autostart": "true", "status_period_s": "1", "task": "lift_tray"},
                      {"topics": ["/joint_states:sensor_msgs/msg/JointState"], "seed": 7, "autostart": True,
                       "status_period_s": 1.0, "task": "lift_tray", "storage": "mcap"}),
    "sim_node": ("sim_node", {"camera_width": "64", "camera_height": "36", "camera_rate_hz": "2",
                              "rate_factor": "1", "expert": "false", "task": "push_box"},
                 {"camera_width": 64, "rate_factor": 1.0, "expert": False, "task": "push_box", "seed": 0}),
}


def test_every_node_starts_from_the_install_with_its_parameter_file_and_overrides(install, ros_node):
    seen: set[str] = set()
    ros_node.create_subscription(DiagnosticArray, "/diagnostics",
                                 lambda msg: seen.update(status.name for status in msg.status), 100)
    processes = {}
    for executable, (node_name, overrides, _) in NODE_RUNS.items():
        arguments = ["--params-file", str(install.share / "config" / "params" / f"{executable}.yaml")]
        arguments += [argument for name, value in overrides.items() for argument in ("-p", f"{name}:={value}")]
        log = open(install.outside / f"{executable}.log", "w")
        processes[executable] = subprocess.Popen(
            [install.script(executable), "--ros-args", *arguments], cwd=install.outside, env=install.env,
            stdout=log, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 120
        names = {node_name for node_name, _, _ in NODE_RUNS.values()}
        while not names <= seen and time.monotonic() < deadline:
            assert all(process.poll() is None for process in processes.values()), _logs(install)
            time.sleep(0.2)
        assert names <= seen, f"no /diagnostics status from {sorted(names - seen)}; {_logs(install)}"

        def call(service_type, service, request):
            client = ros_node.create_client(service_type, service)
            assert client.wait_for_service(timeout_sec=30), service
            future = client.call_async(request)
            end = time.monotonic() + 30
            while not future.done() and time.monotonic() < end:
                time.sleep(0.05)
            ros_node.destroy_client(client)
            assert future.done(), service
            return future.result()

        for executable, (node_name, _, expected) in NODE_RUNS.items():
            declared = set(call(ListParameters, f"/{node_name}/list_parameters", ListParameters.Request()).result.names)
            shipped = yaml.safe_load((install.share / "config" / "params" / f"{executable}.yaml").read_text())
            assert set(shipped[node_name]["ros__parameters"]) == declared - BUILT_IN_PARAMETERS, executable
            values = call(GetParameters, f"/{node_name}/get_parameters", GetParameters.Request(names=list(expected)))
            got = dict(zip(expected, (parameter_value_to_python(value) for value in values.values)))
            assert got == expected, executable
        assert all(process.poll() is None for process in processes.values()), _logs(install)
    finally:
        for process in processes.values():
            process.terminate()
        for process in processes.values():
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


def _logs(install: Install) -> str:
    return "\n".join(f"--- {path.name}\n{path.read_text()[-2000:]}" for path in sorted(install.outside.glob("*.log")))


def test_colcon_build_installs_a_package_that_runs(install, ros_node):
    """`colcon build` (colcon-core with colcon-ros, as on a robot) of the same files: the CLI and a node
    run from its install/ folder, the executables where `ros2 run` looks for them (lib/pa_bicoop_ros)."""
    pytest.importorskip("colcon_ros", reason="colcon-core and colcon-ros come with requirements.lock")
    workspace = install.outside.parent / "colcon"
    workspace.mkdir()
    colcon = [sys.executable, "-c", "import sys; from colcon_core.command import main; sys.exit(main())"]
    build = subprocess.run(
        [*colcon, "build", "--base-paths", str(install.source), "--event-handlers", "console_direct-"],
        cwd=workspace, env={**os.environ, "COLCON_HOME": str(workspace / "colcon_home")},
        capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stdout + build.stderr
    prefix = workspace / "install" / PACKAGE
    (site_packages,) = prefix.glob("lib/python*/site-packages")
    # As after `source install/setup.bash` in an activated venv (the executables run `env python3`).
    env = {**install.env, "PYTHONPATH": str(site_packages),
           "AMENT_PREFIX_PATH": os.pathsep.join((str(prefix), os.environ.get("AMENT_PREFIX_PATH", ""))),
           "PATH": os.pathsep.join((str(Path(sys.executable).parent), os.environ["PATH"]))}
    executables = prefix / "lib" / PACKAGE
    assert {path.name for path in executables.iterdir()} == set(CONSOLE_SCRIPTS)
    assert (executables / "trajectory_node").read_text().startswith("#!/usr/bin/env python3\n")

    shown = subprocess.run([str(executables / "pa-bicoop"), "cell", "show"], cwd=install.outside, env=env,
                           capture_output=True, text=True, timeout=60)
    assert shown.returncode == 0, shown.stderr
    assert f"from {prefix / 'share' / PACKAGE / 'config' / 'cell.yaml'}" in shown.stdout

    seen: set[str] = set()
    ros_node.create_subscription(DiagnosticArray, "/diagnostics",
                                 lambda msg: seen.update(status.name for status in msg.status), 100)
    log = open(install.outside / "colcon_trajectory_node.log", "w")
    node = subprocess.Popen([str(executables / "trajectory_node"), "--ros-args", "-r",
                             "__node:=colcon_trajectory_node"],
                            cwd=install.outside, env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 60
        while "colcon_trajectory_node" not in seen and node.poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)
        assert "colcon_trajectory_node" in seen, _logs(install)
    finally:
        node.terminate()
        node.wait(timeout=10)


def test_the_install_leaves_the_running_environment_alone(install):
    """pip's --prefix install must not uninstall the package from the environment the tests run in
    (it did: every later test that started a script outside the checkout lost the package)."""
    probe = subprocess.run([sys.executable, "-c", "import pa_bicoop_ros; print(pa_bicoop_ros.__file__)"],
                           cwd=install.outside, capture_output=True, text=True, timeout=60)
    assert probe.returncode == 0, probe.stderr
    assert Path(probe.stdout.strip()).resolve().is_relative_to(CHECKOUT.resolve())
