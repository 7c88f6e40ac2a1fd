"""The task names as argparse choices, read from the task registry only when argparse asks.

The registry imports every task, and so MuJoCo; a choices list built when the parser is built
would make every `pa-bicoop` command pay for that, a recording or a bag replay too. argparse
touches its choices only to check a value given for that option or to print help, so a command
that takes no task never imports the simulator.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cached_property


class TaskNames(Sequence):
    def __init__(self, *extra: str) -> None:
        self._extra = extra  # choices beyond the tasks (e.g. "all")

    @cached_property
    def _names(self) -> tuple[str, ...]:
        # Read once: the registry is complete once imported (a task registers as its class is defined).
        from pa_bicoop_ros.sim.task_registry import TASKS

        return (*TASKS, *self._extra)

    def __getitem__(self, index):
        return self._names[index]

    def __len__(self) -> int:
        return len(self._names)
