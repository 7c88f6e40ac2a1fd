"""`pa-bicoop bench dataset`: how fast does `dataset build` turn a bag into samples?

A synthetic episode (data.synthetic_episode) of the cell's cameras at 640 pixels wide (the default
front camera's 1280x720 view at half resolution), 30 Hz, both arms moving in turn, is recorded to
MCAP; then the dataset is built from it once and timed. `--duration S` sets the episode length
(default 10 s). frames_per_s counts aligned RGB-D + joint-state frames per second of the whole
build; align_frames_per_s the alignment pass alone (every frame's messages deserialised);
per_sample_ms the rest per sample (reading its images again, fusing its cloud, writing the shard).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from pa_bicoop_ros.cell import load_cell
from pa_bicoop_ros.data.bag_observations import ObservationTopics, read_timeline
from pa_bicoop_ros.data.dataset import build_dataset
from pa_bicoop_ros.data.episodes import EpisodeMetadata
from pa_bicoop_ros.data.synthetic_episode import segment_trajectory, write_synthetic_episode

RATE_HZ = 30.0
IMAGE_WIDTH = 640


def dataset_benchmark(args: argparse.Namespace) -> dict:
    duration_s = args.duration if args.duration is not None else 10.0
    cell = load_cell(args.config) if args.config else load_cell()
    positions = _pick_and_pass(round(duration_s * RATE_HZ))
    with tempfile.TemporaryDirectory(prefix="pa_bicoop_bench_dataset_") as folder:
        folder = Path(folder)
        bag = write_synthetic_episode(
            folder / "demos", cell, positions,
            EpisodeMetadata(task="bench", instruction="pass the block", success=True),
            image_width=IMAGE_WIDTH, rate_hz=RATE_HZ,
        )
        bag_bytes = sum(file.stat().st_size for file in bag.iterdir())
        started = time.perf_counter()
        read_timeline(bag, cell, ObservationTopics.from_cell(cell))  # the alignment pass alone
        align_seconds = time.perf_counter() - started
        started = time.perf_counter()
        summary = build_dataset([bag], folder / "dataset", cell, progress=lambda line: None)
        seconds = time.perf_counter() - started
        dataset_bytes = sum(file.stat().st_size for file in (folder / "dataset").iterdir())
    return {
        "frames": summary.frames,
        "keyframes": sum(len(episode.keyframes) for episode in summary.built),
        "samples": summary.samples,
        "build_s": seconds,
        "frames_per_s": summary.frames / seconds,
        "align_frames_per_s": summary.frames / align_seconds,
        "per_sample_ms": 1000 * (seconds - align_seconds) / summary.samples,
        "bag_mb": bag_bytes / 1e6,
        "dataset_mb": dataset_bytes / 1e6,
    }


def _pick_and_pass(frames: int) -> np.ndarray:
    """Left arm reaches and grasps, right arm reaches and grasps, left releases, both return home;
    repeated to fill `frames`."""
    home = np.zeros(12)
    reach_left = home.copy()
    reach_left[[0, 1, 2]] = 0.5, 0.4, 0.3
    grasp_left = reach_left.copy()
    grasp_left[5] = 1.2
    reach_right = grasp_left.copy()
    reach_right[[6, 7, 8]] = -0.5, 0.4, 0.3
    grasp_right = reach_right.copy()
    grasp_right[11] = 1.2
    release_left = grasp_right.copy()
    release_left[5] = 0.0
    cycle = [(reach_left, 30), (reach_left, 10), (grasp_left, 15), (reach_right, 30), (reach_right, 10),
             (grasp_right, 15), (release_left, 15), (home, 30), (home, 10)]
    positions = segment_trajectory(home, cycle)
    repeats = -(-frames // len(positions))
    return np.concatenate([positions] * repeats)[:frames]
