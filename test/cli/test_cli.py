"""The `pa-bicoop` entry point as a user runs it: a real process, its exit code and its output."""

import subprocess
import sys

import pytest


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "pa_bicoop_ros.cli.main", *args], capture_output=True, text=True, timeout=120
    )


def test_help_lists_the_subcommands():
    result = run_cli("--help")
    assert result.returncode == 0
    assert "cell" in result.stdout and "demo" in result.stdout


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


def test_demo_solves_forward_kinematics_of_both_arms():
    result = run_cli("demo")
    assert result.returncode == 0, result.stderr
    assert "reach forward" in result.stdout
    assert "front pixel" in result.stdout
    assert "us median" in result.stdout
