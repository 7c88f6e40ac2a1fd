"""`pa-bicoop bench sim`: physics and rendering speed of the simulated cell, and one expert episode.

Figures (medians over repeated runs): physics steps per second of the put_item_in_bin scene (the
largest: both arms, bin and cube) with the arms moving; RGB + depth frames per second of the
cell's first camera resized to 128x128 and to 640x480; and one lift_tray expert episode: its
wall time, simulated duration and wall time per control step.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from pa_bicoop_ros.cell import load_cell
from pa_bicoop_ros.cell.config import CameraConfig
from pa_bicoop_ros.control.gripper import ARM_JOINT_DOFS
from pa_bicoop_ros.kinematics.cell_model import CellKinematics
from pa_bicoop_ros.sim.controller import KeyframeController
from pa_bicoop_ros.sim.episode import run_episode
from pa_bicoop_ros.sim.experts import make_expert
from pa_bicoop_ros.sim.mjcf import TIMESTEP_S
from pa_bicoop_ros.sim.rendering import CameraRenderer, resized_camera, with_cameras
from pa_bicoop_ros.sim.simulation import CONTROL_PERIOD_S, CellSimulation, compile_cell_model
from pa_bicoop_ros.sim.task_registry import make_task

_PHYSICS_CONTROL_STEPS = 250  # x 10 physics steps, 5 s simulated
_FRAMES = 30
_REPEATS = 3


def sim_benchmark(args: argparse.Namespace) -> dict[str, float]:
    cell = load_cell()
    kinematics = CellKinematics(cell)
    task = make_task("put_item_in_bin")
    sim = CellSimulation(cell, compile_cell_model(cell, task), task.graspables)
    figures: dict[str, float] = {"physics_steps_per_s": _physics_steps_per_s(sim)}
    camera = next(iter(cell.cameras.values()))
    for label, size in (("128", (128, 128)), ("640x480", (640, 480))):
        resized = resized_camera(camera, *size)
        preview = with_cameras(cell, [resized])
        preview_sim = CellSimulation(preview, compile_cell_model(preview, task), task.graspables)
        figures[f"rgbd_fps_{label}"] = _rgbd_fps(preview_sim, resized)
    lift = make_task("lift_tray")
    lift_sim = CellSimulation(cell, compile_cell_model(cell, lift), lift.graspables)
    started = time.perf_counter()
    result = run_episode(lift, lift_sim, KeyframeController(cell, kinematics), 0, lambda s,
                         _: make_expert(lift, s, kinematics))
    wall = time.perf_counter() - started
    figures["expert_episode_wall_s"] = wall
    figures["expert_episode_sim_s"] = result.duration_s
    # Per control step: executor (trajectory sample, safety check), physics, grasp rule, and the
    # keyframe planning (IK, Ruckig, the collision check of every sample) spread over the steps.
    figures["episode_control_step_ms"] = 1e3 * wall / (result.duration_s / CONTROL_PERIOD_S)
    figures["timestep_s"] = TIMESTEP_S
    return figures


def _physics_steps_per_s(sim: CellSimulation) -> float:
    rates = []
    for _ in range(_REPEATS):
        sim.reset()
        started = time.perf_counter()
        for step in range(_PHYSICS_CONTROL_STEPS):
            # A slow sweep of every joint keeps contacts and constraints changing.
            command = np.tile(sim.cell.home, 2)
            command[ARM_JOINT_DOFS] += 0.3 * np.sin(step * CONTROL_PERIOD_S * 2.0)
            sim.command(command)
            sim.step()
        rates.append(_PHYSICS_CONTROL_STEPS * round(CONTROL_PERIOD_S / TIMESTEP_S) / (time.perf_counter() - started))
    return statistics.median(rates)


def _rgbd_fps(sim: CellSimulation, camera: CameraConfig) -> float:
    with CameraRenderer(sim.model, camera) as renderer:
        renderer.render(sim.data)  # the first frame sets up GL buffers
        rates = []
        for _ in range(_REPEATS):
            started = time.perf_counter()
            for _ in range(_FRAMES):
                renderer.render(sim.data)
            rates.append(_FRAMES / (time.perf_counter() - started))
    return statistics.median(rates)
