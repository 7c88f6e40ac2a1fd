"""The `pa-bicoop` entry point as a user runs it: a real process, its exit code and its output."""

import subprocess
import sys
from pathlib import Path

import pytest


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "pa_bicoop_ros.cli.main", *args], capture_output=True, text=True, timeout=120
    )


def test_help_lists_the_subcommands():
    result = run_cli("--help")
    assert result.returncode == 0
    assert "cell" in result.stdout and "demo" in result.stdout


def test_starting_the_cli_imports_no_framework_a_command_may_not_need():
    # Every command pays for what the parser imports: torch, rclpy, MuJoCo (the task choices are
    # read from the registry only when asked) and Pinocchio only where a command runs.
    probe = ("import sys; from pa_bicoop_ros.cli.main import build_parser; build_parser(); "
             "print(sorted(name for name in ('torch', 'rclpy', 'mujoco', 'pinocchio') if name in sys.modules))")
    result = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"


def test_cell_show_prints_both_home_tool_poses():
    result = run_cli("cell", "show")
    assert result.returncode == 0, result.stderr
    assert "left arm" in result.stdout and "right arm" in result.stdout
    assert "home tool  xyz [+0.0000, +0.1600, +0.4151]" in result.stdout
    assert "home tool  xyz [+0.0000, -0.1600, +0.4151]" in result.stdout
    assert "camera 'front': 1280x720" in result.stdout


@pytest.mark.parametrize(
    ("content", "expected"),
    [
        ("name: x\narms: [unclosed\n", "not valid YAML"),
        ("name: broken\n", "urdf: required key is missing"),
    ],
)
def test_cell_show_refuses_a_malformed_file_without_a_traceback(tmp_path, content, expected):
    path = tmp_path / "bad.yaml"
    path.write_text(content)
    result = run_cli("cell", "show", "--cell", str(path))
    assert result.returncode == 2
    assert expected in result.stderr and str(path) in result.stderr
    assert "Traceback" not in result.stderr


def test_demo_runs_a_closed_loop_episode_and_reports_it(tmp_path, cell):
    # The small checkpoint fitted to the replay fixtures (an untrained network's targets leave the
    # workspace, and inference_node rightly publishes none of them): the nodes must run the
    # episode end to end and report it, success or failure.
    checkpoint = Path(__file__).resolve().parents[1] / "data" / "replay" / "fitted.pt"
    result = run_cli("demo", "--checkpoint", str(checkpoint), "--out", str(tmp_path / "demo"))
    assert result.returncode == 0, result.stderr
    assert "home tool points left [0.0, 0.16, 0.4152]" in result.stdout
    assert "handover_item seed 100000" in result.stdout and ("SUCCESS" in result.stdout or "FAILURE" in result.stdout)
    assert "inference latency per keyframe" in result.stdout
    assert list((tmp_path / "demo").glob("demo_handover_item_100000.png"))


def test_demo_without_a_checkpoint_says_so(tmp_path):
    result = run_cli("demo", "--checkpoint", str(tmp_path / "missing.pt"))
    assert result.returncode == 2 and "no checkpoint at" in result.stderr
