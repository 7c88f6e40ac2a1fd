"""First and last camera frames of each task's expert episode, as small PNGs (docs/sim/).

The cell's cameras are resized (same pose and field of view) to the snapshot size, the expert
episode of one seed is run, and the frames before the first and after the last control step are
written as `<task>_first.png` and `<task>_last.png`. `write_seed_grid` shows a task's spread: the
first frame of several seeds as one grid (`<task>_seeds.png`). `write_strip` puts an episode's
frames side by side (the demo's and the evaluation's failure strips).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from pa_bicoop_ros.cell.config import CellConfig
from pa_bicoop_ros.kinematics.cell_model import CellKinematics
from pa_bicoop_ros.sim.controller import KeyframeController
from pa_bicoop_ros.sim.episode import EpisodeResult, run_episode, start_episode
from pa_bicoop_ros.sim.experts import make_expert
from pa_bicoop_ros.sim.rendering import CameraRenderer, resized_camera, with_cameras
from pa_bicoop_ros.sim.simulation import CellSimulation, compile_cell_model
from pa_bicoop_ros.sim.task_registry import make_task

SNAPSHOT_SIZE = (320, 180)


def write_snapshots(cell: CellConfig, task_name: str, seed: int, out: Path,
                    camera: str | None = None) -> tuple[EpisodeResult, list[Path]]:
    """Run the task's expert for `seed` and write its first and last frames under `out`."""
    source = cell.cameras[camera] if camera is not None else next(iter(cell.cameras.values()))
    preview_cell = with_cameras(cell, [resized_camera(source, *SNAPSHOT_SIZE)])
    task = make_task(task_name)
    kinematics = CellKinematics(cell)
    sim = CellSimulation(preview_cell, compile_cell_model(preview_cell, task), task.graspables)
    frames: list[np.ndarray] = []
    with CameraRenderer(sim.model, preview_cell.cameras[source.name]) as renderer:
        def keep_first_and_latest(running: CellSimulation) -> None:
            frame = renderer.render(running.data).rgb
            if len(frames) < 2:
                frames.append(frame)
            else:
                frames[1] = frame

        result = run_episode(
            task, sim, KeyframeController(cell, kinematics), seed, lambda s, _: make_expert(task, s, kinematics),
            keep_first_and_latest
        )
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / f"{task_name}_first.png", out / f"{task_name}_last.png"]
    for path, frame in zip(paths, (frames[0], frames[-1])):
        if not cv2.imwrite(str(path), frame[..., ::-1]):  # OpenCV writes BGR
            raise OSError(f"could not write {path}")
    return result, paths


def write_seed_grid(cell: CellConfig, task_name: str, seeds: list[int], out: Path, columns: int = 3) -> Path:
    """The first camera frame of each seed's scene (objects placed, arms at home), in a grid of
    `columns`, row by row, as `<task>_seeds.png` under `out`."""
    source = next(iter(cell.cameras.values()))
    preview_cell = with_cameras(cell, [resized_camera(source, *SNAPSHOT_SIZE)])
    task = make_task(task_name)
    sim = CellSimulation(preview_cell, compile_cell_model(preview_cell, task), task.graspables)
    with CameraRenderer(sim.model, preview_cell.cameras[source.name]) as renderer:
        frames = []
        for seed in seeds:
            start_episode(task, sim, seed)
            frames.append(renderer.render(sim.data).rgb)
    blank = np.zeros_like(frames[0])
    frames += [blank] * (-len(frames) % columns)
    rows = [np.concatenate(frames[i:i + columns], axis=1) for i in range(0, len(frames), columns)]
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{task_name}_seeds.png"
    if not cv2.imwrite(str(path), cv2.cvtColor(np.concatenate(rows, axis=0), cv2.COLOR_RGB2BGR)):
        raise OSError(f"could not write {path}")
    return path


STRIP_FRAMES = 8


def write_strip(images: list[np.ndarray], path: Path) -> Path | None:
    """RGB images side by side (at most STRIP_FRAMES, evenly chosen), as one PNG; None if no image."""
    if not images:
        return None
    chosen = [images[int(i)] for i in np.linspace(0, len(images) - 1, min(len(images), STRIP_FRAMES))]
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), cv2.cvtColor(np.concatenate(chosen, axis=1), cv2.COLOR_RGB2BGR))
    return path
