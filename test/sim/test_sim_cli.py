"""`pa-bicoop sim ...` and `bench sim` as a user runs them."""

import json
import subprocess
import sys

from pa_bicoop_ros.cli.bench import TARGETS, benchmarks
from pa_bicoop_ros.sim.benchmark import sim_benchmark


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pa_bicoop_ros.cli.main", *args], capture_output=True, text=True,
                          timeout=300)


def test_sim_tasks_lists_one_name_a_line():
    result = run_cli("sim", "tasks")
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines() == ["handover_item", "lift_tray", "push_box", "put_item_in_bin"]


def test_sim_expert_reports_the_success_rate_as_json():
    result = run_cli("sim", "expert", "--task", "push_box", "--episodes", "1", "--seed", "4", "--json")
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["task"] == "push_box" and summary["episodes"] == 1
    assert summary["success_rate"] == 1.0 and summary["failures"] == []


def test_sim_expert_refuses_an_unknown_task_in_one_line():
    result = run_cli("sim", "expert", "--task", "fold_towel")
    assert result.returncode == 2
    assert "invalid choice: 'fold_towel'" in result.stderr and "lift_tray" in result.stderr
    assert "Traceback" not in result.stderr


def test_bench_sim_is_registered_and_every_benchmark_is_a_parser_choice():
    assert benchmarks()["sim"] is sim_benchmark
    assert TARGETS == tuple(sorted(benchmarks()))
