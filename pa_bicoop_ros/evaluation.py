"""Closed-loop evaluation of a policy in the simulated cell: success rate per task with a 95 % interval.

The policy is a checkpoint, or one of the references it is compared with (sim/baselines.py): the
scripted expert, optionally with noise (how precise a policy must be), and the blind replay of the
experts' mean keyframes (what a policy that does not look achieves).

Each episode is the same loop the nodes run (sim/episode.py: render the cameras, predict a
keyframe, IK + one synchronised trajectory through the safety layer, physics), from a seed that
fixes the scene and the instruction. Evaluation seeds must not be seeds the policy was trained
on: `check_disjoint_seeds` refuses any overlap it can see.

Open loop (`open_loop=True`): the clean scripted expert drives every episode, and at each of its
keyframes the evaluated policy predicts from the same state (the same rendered cameras), without
acting. Its errors against the expert's keyframe, per arm role and for the first keyframe apart
(both arms at home: the one keyframe that must be read from the scene alone), are the figures the
training log gives on held-out episodes (training/metrics.py), here on evaluation seeds and on the
observations the closed loop renders. The role of each keyframe is the one a demonstration of the
expert's episode would be labelled with (data/roles.py, from the joints at every control period),
not the role the expert's plan names: a policy learns the dataset's labels, and the two differ
where an arm holds still while the other travels, and where both arms move alike (a tie).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

from pa_bicoop_ros.cell.config import ARM_SIDES, CellConfig
from pa_bicoop_ros.data.keyframe_discovery import GRIPPER_COLUMNS, KeyframeSettings, gripper_closed_states
from pa_bicoop_ros.data.labels import tool_poses_per_frame
from pa_bicoop_ros.data.roles import label_roles
from pa_bicoop_ros.errors import InputError
from pa_bicoop_ros.keyframe import BimanualKeyframe
from pa_bicoop_ros.kinematics.cell_model import CellKinematics
from pa_bicoop_ros.policy import Policy
from pa_bicoop_ros.sim.controller import KeyframeController
from pa_bicoop_ros.sim.baselines import MeanKeyframes, Noise, NoisyExpert, expert_keyframes, mean_keyframes
from pa_bicoop_ros.sim.episode import EpisodeResult, KeyframePolicy, run_episode
from pa_bicoop_ros.sim.experts import make_expert
from pa_bicoop_ros.sim.learned_policy import LearnedPolicy
from pa_bicoop_ros.sim.rendering import CameraRenderer, resized_camera, with_cameras
from pa_bicoop_ros.sim.simulation import CellSimulation, compile_cell_model
from pa_bicoop_ros.sim.snapshots import write_strip
from pa_bicoop_ros.sim.task_registry import make_task
from pa_bicoop_ros.training.metrics import ValidationMetrics


class SeedOverlapError(InputError):
    """Evaluation seeds that the policy was trained on."""


@dataclass
class TaskScore:
    task: str
    results: list[EpisodeResult] = field(default_factory=list)
    open_loop: dict[str, ValidationMetrics] = field(default_factory=dict)  # OPEN_LOOP_GROUPS -> errors

    def add_open_loop(self, index: int, predicted: BimanualKeyframe, truth: BimanualKeyframe, primary: int) -> None:
        """The evaluated policy's keyframe against the expert's, the `index`-th of its episode, whose
        primary arm is ARM_SIDES[primary]."""
        groups = ("all", "first_keyframe" if index == 0 else "later_keyframes")
        arms = [truth.arm(side) for side in ARM_SIDES]
        for group in groups:
            self.open_loop.setdefault(group, ValidationMetrics()).add_sample(
                predicted,
                predicted.primary_arm,
                np.array([arm.position for arm in arms]),
                np.array([arm.quaternion_xyzw for arm in arms]),
                np.array([arm.gripper_closed for arm in arms]),
                primary,
            )

    @property
    def successes(self) -> int:
        return sum(result.success for result in self.results)

    @property
    def success_rate(self) -> float:
        return self.successes / len(self.results) if self.results else float("nan")

    def summary(self) -> dict:
        low, high = wilson_interval(self.successes, len(self.results))
        failures: dict[str, int] = {}
        for result in self.results:
            if not result.success:
                reason = (result.failure or "ended without success").split(":")[0]
                failures[reason] = failures.get(reason, 0) + 1
        return {
            "success_rate": self.success_rate,
            "episodes": len(self.results),
            "ci95": [low, high],
            "seeds": [result.seed for result in self.results],
            "failures": failures,
            "refusals": sum(len(result.refusals) for result in self.results),
            "projections": sum(len(result.projections) for result in self.results),
            "roles": [result.roles for result in self.results],
            **({"open_loop": {group: self.open_loop[group].summary() for group in OPEN_LOOP_GROUPS
                              if group in self.open_loop}} if self.open_loop else {}),
        }


OPEN_LOOP_GROUPS = ("all", "first_keyframe", "later_keyframes")


class ExpertLed:
    """Open loop: `expert` drives; at each of its keyframes `evaluated` predicts from the same
    state first (it is never executed). `on_step` keeps the joints at every control period, and
    `score` labels each keyframe's role from them as a demonstration would be (data/roles.py)."""

    def __init__(self, expert: KeyframePolicy, evaluated: KeyframePolicy) -> None:
        self.expert = expert
        self.evaluated = evaluated
        self._joints: list[np.ndarray] = []  # cell joint positions after each control period
        self._asked_at: list[int] = []  # the period at which each of the expert's keyframes was asked for
        self._pairs: list[tuple[int, BimanualKeyframe, BimanualKeyframe]] = []  # (index, predicted, truth)

    def on_step(self, sim: CellSimulation) -> None:
        self._joints.append(sim.joint_positions())

    def next_keyframe(self, sim: CellSimulation) -> BimanualKeyframe | None:
        predicted = self.evaluated.next_keyframe(sim)
        truth = self.expert.next_keyframe(sim)
        if truth is None:
            return None
        if predicted is not None:  # a replay shorter than the expert's episode has nothing more to score
            self._pairs.append((len(self._asked_at), predicted, truth))
        self._asked_at.append(len(self._joints) - 1)
        return truth

    def score(self, score: TaskScore, kinematics: CellKinematics) -> None:
        """Adds every pair to `score`, with the role its keyframe's motion is labelled with: from the
        state it was asked in to the state the next keyframe was asked in (the last: the episode's end)."""
        joints = np.array(self._joints)
        asked = np.array(self._asked_at)
        reached = np.append(asked[1:], len(joints) - 1)
        moved = asked < reached  # a keyframe asked for in the episode's last period never moved
        closed = gripper_closed_states(joints[:, GRIPPER_COLUMNS], KeyframeSettings())
        tools = tool_poses_per_frame(kinematics, joints)[:, :, :3, 3]
        roles = label_roles(asked[moved], reached[moved], closed, tools).primary
        primary = dict(zip(np.flatnonzero(moved), roles))
        for index, predicted, truth in self._pairs:
            if index in primary:
                score.add_open_loop(index, predicted, truth, int(primary[index]))


def wilson_interval(successes: int, trials: int, z: float = 1.959964) -> tuple[float, float]:
    """The Wilson score interval of a success rate (sensible at 0 % and 100 %, unlike the normal one)."""
    if trials == 0:
        return (float("nan"), float("nan"))
    rate = successes / trials
    centre = (rate + z * z / (2 * trials)) / (1 + z * z / trials)
    half = z * math.sqrt(rate * (1 - rate) / trials + z * z / (4 * trials * trials)) / (1 + z * z / trials)
    return (max(0.0, centre - half), min(1.0, centre + half))


def check_disjoint_seeds(evaluation: dict[str, list[int]], training: dict[str, Iterable[int]]) -> None:
    for task, seeds in evaluation.items():
        overlap = sorted(set(seeds) & set(training.get(task, ())))
        if overlap:
            raise SeedOverlapError(
                f"task {task}: evaluation seeds {overlap[:10]}{' ...' if len(overlap) > 10 else ''} were "
                "training seeds of this policy; choose another --seed-base"
            )


@dataclass(frozen=True)
class PolicySpec:
    """What an evaluation runs: a checkpoint, the scripted expert (with noise), or the blind
    replay of the experts' mean keyframes over `train_seeds` (sim/baselines.py)."""

    kind: str  # one of POLICY_KINDS
    checkpoint: Policy | None = None
    noise: Noise = Noise()
    train_seeds: tuple[int, ...] = ()

    def describe(self) -> dict:
        if self.kind == "expert":
            return {"kind": "expert", "noise_cm": self.noise.position_cm, "noise_deg": self.noise.rotation_deg}
        if self.kind == "mean-keyframes":
            return {"kind": "mean-keyframes", "train_seeds": list(self.train_seeds)}
        return {"kind": "checkpoint"}


POLICY_KINDS = ("checkpoint", "expert", "mean-keyframes")
# The expert's noise is drawn from (episode seed, NOISE_STREAM): reproducible, apart from the scene's draws.
NOISE_STREAM = 14


def evaluate(
    spec: PolicySpec,
    cell: CellConfig,
    tasks: list[str],
    episodes: int,
    seed_base: int,
    camera_size: tuple[int, int],
    on_episode: Callable[[EpisodeResult, float], None] | None = None,
    failure_strips: Path | None = None,
    project_near_misses: bool = True,
    open_loop: bool = False,
) -> dict[str, TaskScore]:
    """`episodes` closed-loop episodes per task from seeds seed_base, seed_base + 1, ...; with
    failure_strips, a PNG of the first camera at each keyframe (a checkpoint's) and at the end of
    every failed episode goes there as TASK_SEED.png. open_loop: the expert drives and the policy
    is scored against it (the module notes); the episodes' results are then the expert's."""
    if spec.kind not in POLICY_KINDS:
        raise InputError(f"unknown policy {spec.kind!r}; the policies are: {', '.join(POLICY_KINDS)}")
    cameras = [resized_camera(camera, *camera_size) for camera in cell.cameras.values()]
    render_cell = with_cameras(cell, cameras)
    kinematics = CellKinematics(cell)
    renders = spec.kind == "checkpoint" or failure_strips is not None
    scores = {}
    for name in tasks:
        task = make_task(name)
        model = compile_cell_model(render_cell, task)
        sim = CellSimulation(render_cell, model, task.graspables)
        renderers = [CameraRenderer(model, camera) for camera in cameras] if renders else []
        replay = mean_keyframes(expert_keyframes(task, sim, cell, kinematics,
                                                 spec.train_seeds)) if spec.kind == "mean-keyframes" else []
        score = TaskScore(name)
        try:
            for seed in range(seed_base, seed_base + episodes):
                started = time.perf_counter()
                made: list[KeyframePolicy] = []
                led: list[ExpertLed] = []  # open loop: what drives the episode

                def make_policy(sim_: CellSimulation, instruction: str) -> KeyframePolicy:
                    if spec.kind == "expert":
                        made.append(NoisyExpert(task, sim_, kinematics, spec.noise,
                                                np.random.default_rng([seed, NOISE_STREAM])))
                    elif spec.kind == "mean-keyframes":
                        made.append(MeanKeyframes(replay))
                    else:
                        made.append(LearnedPolicy(spec.checkpoint, renderers, instruction))
                    if open_loop:
                        led.append(ExpertLed(make_expert(task, sim_, kinematics), made[-1]))
                        return led[-1]
                    return made[-1]

                controller = KeyframeController(cell, kinematics, project_near_misses)
                result = run_episode(task, sim, controller, seed, make_policy,
                                     on_step=(lambda sim_: led[-1].on_step(sim_)) if open_loop else None)
                if open_loop:
                    led[-1].score(score, kinematics)
                if failure_strips is not None and not result.success:
                    final = renderers[0].render(sim.data).rgb
                    seen = getattr(made[-1], "images", [])  # a checkpoint's camera at each keyframe
                    write_strip([*seen, final], failure_strips / f"{name}_{seed}.png")
                score.results.append(result)
                if on_episode is not None:
                    on_episode(result, time.perf_counter() - started)
        finally:
            for renderer in renderers:
                renderer.close()
        scores[name] = score
    return scores


def evaluation_report(scores: dict[str, TaskScore], policy: dict, seed_base: int, project_near_misses: bool = True,
                      open_loop: bool = False) -> dict:
    """The JSON report; `policy` names what ran (PolicySpec.describe, plus the checkpoint's path).
    Open loop: each task's success figures are the driving expert's, and "open_loop" holds the
    policy's errors."""
    tasks = {name: score.summary() for name, score in scores.items()}
    rates = [summary["success_rate"] for summary in tasks.values()]
    return {
        "tasks": tasks,
        "average_success": float(np.mean(rates)) if rates else float("nan"),
        "policy": policy,
        "projection": project_near_misses,
        "seed_base": seed_base,
        "open_loop": open_loop,
    }
