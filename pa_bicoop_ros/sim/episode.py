"""Running one episode: a task's seeded scene, a keyframe policy, the controller, the success test.

The loop is the one a closed-loop evaluation runs: whenever the controller reports the current
keyframe arrived (or before the first), the task's success is checked and the policy is asked
for its next keyframe; every control step the controller's command (after the safety layer) goes
to the servos and physics advances one control period. The episode ends on success, when the
policy has no more keyframes, at the task's time limit, or after `MAX_REFUSALS_IN_A_ROW` refusals
in a row. A refusal (of a keyframe, or of a command mid-motion) does not end it: the safety layer
holds the arms where they are, and the policy is asked again from the new observation (a policy
with `on_refused(keyframe, reason)` is told first). Every refusal's reason and every near-miss the
executor projected into what it can do (`projected: ...`) are kept in the result. A policy is
anything with `next_keyframe(sim) -> BimanualKeyframe | None`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from pa_bicoop_ros.keyframe import BimanualKeyframe
from pa_bicoop_ros.control.keyframe_solver import KeyframeRefused
from pa_bicoop_ros.control.safety import VerdictKind
from pa_bicoop_ros.sim.controller import KeyframeController
from pa_bicoop_ros.sim.simulation import CellSimulation
from pa_bicoop_ros.sim.tasks.base import Task


MAX_REFUSALS_IN_A_ROW = 3


class PolicyGaveUp(RuntimeError):
    """A policy that cannot go on (a scripted expert finding no reachable step); ends the episode."""


class KeyframePolicy(Protocol):
    def next_keyframe(self, sim: CellSimulation) -> BimanualKeyframe | None: ...


class DoNothing:
    """The baseline policy: never moves."""

    def next_keyframe(self, sim: CellSimulation) -> BimanualKeyframe | None:
        return None


@dataclass
class EpisodeResult:
    task: str
    seed: int
    instruction: str
    success: bool
    duration_s: float
    keyframes: list[BimanualKeyframe] = field(default_factory=list)  # the keyframes executed
    failure: str | None = None  # why the episode stopped early, if it did
    refusals: list[str] = field(default_factory=list)  # every refusal's reason, in order
    projections: list[str] = field(default_factory=list)  # "projected: ..." of every projected keyframe
    # The primary arm of every keyframe the policy proposed, in order: "L"/"R", lower case where the
    # keyframe was refused. Where the roles flip shows in one line beside the expert's for the seed.
    roles: str = ""


MAX_SCENE_DRAWS = 20


def start_episode(task: Task, sim: CellSimulation, seed: int) -> str:
    """Reset the simulation to the seed's scene; returns the seed's instruction.

    A draw that is already solved (handover_item's bar can land within reach of its mark) is drawn
    again from the same generator: a seed's scene stays the same, and no episode succeeds before
    anything moved (handover_item seeds 23, 100037, 200024 did)."""
    rng = np.random.default_rng(seed)
    sim.reset()
    for _ in range(MAX_SCENE_DRAWS):
        task.randomise(sim, rng)
        if not task.success(sim):
            break
    else:
        raise RuntimeError(f"{task.name} seed {seed}: {MAX_SCENE_DRAWS} scenes drawn, every one already solved")
    instructions = task.episode_instructions(sim)
    return str(instructions[int(rng.integers(len(instructions)))])


def run_episode(
    task: Task,
    sim: CellSimulation,
    controller: KeyframeController,
    seed: int,
    make_policy: Callable[[CellSimulation, str], KeyframePolicy],
    on_step: Callable[[CellSimulation], None] | None = None,
) -> EpisodeResult:
    """One episode of `task` from `seed`; the policy is made (from the scene and the episode's
    instruction) after the scene is set up."""
    instruction = start_episode(task, sim, seed)
    controller.reset(sim.joint_positions(), sim.time)
    policy = make_policy(sim, instruction)
    result = EpisodeResult(task.name, seed, instruction, success=False, duration_s=0.0)
    in_a_row = 0  # refusals since the last keyframe that was accepted

    def refused(reason: str, keyframe: BimanualKeyframe | None) -> bool:
        """Keeps the reason, tells the policy; True when the episode has to end."""
        nonlocal in_a_row
        in_a_row += 1
        result.refusals.append(reason)
        if hasattr(policy, "on_refused"):
            policy.on_refused(keyframe, reason)
        if in_a_row >= MAX_REFUSALS_IN_A_ROW:
            result.failure = f"{in_a_row} refusals in a row, the last: {reason}"
            return True
        return False

    if on_step is not None:
        on_step(sim)
    while sim.time < task.time_limit_s:
        if controller.arrived(sim.time, sim.joint_positions()):
            if task.success(sim):
                break
            try:
                keyframe = policy.next_keyframe(sim)
            except PolicyGaveUp as error:
                result.failure = f"policy gave up: {error}"
                break
            if keyframe is None:
                break
            role = keyframe.primary_arm[0].upper()
            try:
                projected = controller.execute(keyframe, sim.time)
            except KeyframeRefused as error:
                result.roles += role.lower()
                if refused(f"keyframe {len(result.keyframes) + len(result.refusals)} refused: {error}", keyframe):
                    break
            else:
                result.roles += role
                in_a_row = 0
                result.keyframes.append(keyframe)
                if projected:
                    result.projections.append(projected)
        verdict = controller.step(sim.time, sim.joint_positions())
        if verdict.target is not None:
            sim.command(verdict.target)
        # A hold (nothing to command after a refusal) keeps the arms still; a refused command is a refusal.
        if verdict.kind is VerdictKind.REFUSED:
            if refused(f"safety refused ({verdict.reason.value}): {verdict.message}", result.keyframes[-1]):
                break
        sim.step()
        if on_step is not None:
            on_step(sim)
    else:
        result.failure = f"time limit {task.time_limit_s:g} s reached"
    result.success = task.success(sim)
    result.duration_s = sim.time
    return result
