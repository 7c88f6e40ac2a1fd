"""One registry of tasks: a task is one class (with its expert), and `pa-bicoop sim tasks`, the CLI's
task choices and the evaluation suite's task list all come from it."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from pa_bicoop_ros.errors import InputError
from pa_bicoop_ros.sim import tasks as task_package
from pa_bicoop_ros.sim.task_registry import TASKS, make_task
from pa_bicoop_ros.sim.tasks.base import Task
from pa_bicoop_ros.sim.tasks.lift_tray import LiftTray, LiftTrayExpert

ROOT = Path(__file__).resolve().parents[2]

# The whole addition: one class in a module of its own, a second tray task that keeps the lift's
# scene, success test and expert. Nothing in the repository is edited.
DUMMY_TASK = """
from pa_bicoop_ros.sim.tasks.lift_tray import LiftTray


class LiftTrayOnceMore(LiftTray):
    name = "lift_tray_once_more"
    instructions = ("lift the tray once more",)
"""
# `pa-bicoop` with that module imported first, as if it lay in sim/tasks/.
CLI = """#!{python}
import sys

import dummy_task
from pa_bicoop_ros.cli.main import main

sys.exit(main())
"""


@pytest.fixture(scope="module")
def cli_with_a_dummy_task(tmp_path_factory):
    folder = tmp_path_factory.mktemp("dummy_task")
    (folder / "dummy_task.py").write_text(DUMMY_TASK)
    cli = folder / "pa-bicoop"
    cli.write_text(CLI.format(python=sys.executable))
    cli.chmod(0o755)
    environment = {**os.environ,
                   "PYTHONPATH": os.pathsep.join(filter(None, [str(folder), os.environ.get("PYTHONPATH")])),
                   "PA_BICOOP": str(cli)}

    def run(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([*args], capture_output=True, text=True, env=environment, cwd=ROOT, timeout=300)

    return cli, run


def test_every_module_of_sim_tasks_is_in_the_registry():
    modules = {path.stem for path in Path(task_package.__path__[0]).glob("*.py")} - {"__init__", "base"}
    assert {TASKS[name].__module__.rpartition(".")[2] for name in TASKS} == modules
    assert all(TASKS[name].name == name and isinstance(make_task(name), TASKS[name]) for name in TASKS)


def test_a_dummy_task_appears_in_sim_tasks(cli_with_a_dummy_task):
    cli, run = cli_with_a_dummy_task
    result = run(str(cli), "sim", "tasks")
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines() == sorted([*TASKS, "lift_tray_once_more"])


def test_a_dummy_task_is_a_cli_choice_and_runs_its_expert(cli_with_a_dummy_task):
    cli, run = cli_with_a_dummy_task
    for command in (("sim", "record"), ("demo",), ("eval",)):
        result = run(str(cli), *command, "--help")
        assert result.returncode == 0 and "lift_tray_once_more" in result.stdout, (command, result.stdout)
    result = run(str(cli), "sim", "expert", "--task", "lift_tray_once_more", "--episodes", "1", "--json")
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["success_rate"] == 1.0


def test_a_dummy_task_is_in_the_suites_task_list(cli_with_a_dummy_task):
    _, run = cli_with_a_dummy_task
    result = run("bash", "tools/run_suite.sh", "--plan")
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines()[0] == "tasks: " + " ".join(sorted([*TASKS, "lift_tray_once_more"]))


def test_a_task_without_its_expert_or_with_a_taken_name_is_refused():
    with pytest.raises(InputError, match=r"task 'no_expert' \(.*NoExpert\) does not set expert, placed_body, region"):
        type("NoExpert", (Task,), {"name": "no_expert", "instructions": ("wave",), "time_limit_s": 5.0})
    with pytest.raises(InputError, match="task name 'lift_tray' is taken by .*lift_tray.LiftTray"):
        type("AnotherLift", (LiftTray,), {"name": "lift_tray"})
    assert TASKS["lift_tray"] is LiftTray and LiftTray.expert is LiftTrayExpert
