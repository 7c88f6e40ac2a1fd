"""The simulated bimanual tasks, by name."""

from pa_bicoop_ros.errors import InputError
from pa_bicoop_ros.sim.tasks.base import Region, Task
from pa_bicoop_ros.sim.tasks.handover_item import HandoverItem
from pa_bicoop_ros.sim.tasks.lift_tray import LiftTray
from pa_bicoop_ros.sim.tasks.push_box import PushBox
from pa_bicoop_ros.sim.tasks.put_item_in_bin import PutItemInBin

TASKS: dict[str, type[Task]] = {task.name: task for task in (LiftTray, PushBox, HandoverItem, PutItemInBin)}


def make_task(name: str) -> Task:
    if name not in TASKS:
        raise InputError(f"unknown task {name!r}; the tasks are: {', '.join(TASKS)}")
    return TASKS[name]()


__all__ = ["TASKS", "Region", "Task", "make_task"]
