"""Every simulated task, by name: the one list the CLI, the nodes, the evaluation, the tests and
tools/run_suite.sh (through `pa-bicoop sim tasks`) read.

A task registers itself when its class is defined (sim.tasks.base.Task); importing this module
imports every module of sim/tasks/, so a task added there is listed with nothing else edited.
"""

from __future__ import annotations

import importlib
import pkgutil

from pa_bicoop_ros.errors import InputError
from pa_bicoop_ros.sim import tasks
from pa_bicoop_ros.sim.tasks.base import REGISTERED_TASKS, Task

for _module in pkgutil.iter_modules(tasks.__path__, prefix=f"{tasks.__name__}."):
    importlib.import_module(_module.name)

# Task name -> class, by name: the tasks of sim/tasks/ and any other module imported before this one.
TASKS: dict[str, type[Task]] = dict(sorted(REGISTERED_TASKS.items()))


def make_task(name: str) -> Task:
    if name not in TASKS:
        raise InputError(f"unknown task {name!r}; the tasks are: {', '.join(TASKS)}")
    return TASKS[name]()
