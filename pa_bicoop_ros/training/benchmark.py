"""`pa-bicoop bench train --config tiny|cpu [--device cpu|cuda] --json`: training throughput.

Runs the real training loop (training.trainer.train: batching, augmentation, rendering, network,
loss, LAMB) with the shipped training config config/train/NAME.yaml, on synthetic samples of the
shipped cell (training.synthetic_samples, 4096 points per cloud), validation off, in a temporary
run folder. Figures after WARMUP_STEPS: samples/s = batch size / median step time.
"""

from __future__ import annotations

import argparse
import resource
import tempfile
from pathlib import Path

import numpy as np
import torch

from pa_bicoop_ros.cell import load_cell
from pa_bicoop_ros.errors import InputError
from pa_bicoop_ros.training.config import load_training_config
from pa_bicoop_ros.training.synthetic_samples import synthetic_samples
from pa_bicoop_ros.training.trainer import train

WARMUP_STEPS = 3
MEASURED_STEPS = 10
POINTS_PER_CLOUD = 4096


def train_benchmark(args: argparse.Namespace) -> dict[str, float | int | str]:
    name = args.config or "tiny"
    if name not in ("tiny", "cpu", "paper"):
        raise InputError(f"bench train --config: expected tiny, cpu or paper, got {name!r}")
    device = getattr(args, "device", None) or "cpu"
    config = load_training_config(name)
    steps = WARMUP_STEPS + MEASURED_STEPS
    config = config.changed(
        iterations=steps, num_workers=0, validation=dict(fraction=0.0),
        log_interval=steps, checkpoint_interval=steps, schedule=dict(warmup_iterations=1),
    )
    cell = load_cell()
    samples = synthetic_samples(cell, episodes=4, keyframes=max(1, config.batch_size // 2), points=POINTS_PER_CLOUD)
    with tempfile.TemporaryDirectory(prefix="pa-bicoop-bench-train-") as folder:
        result = train(config, samples, cell, Path(folder) / "run", device=device, show_progress=False)
    step_ms = np.array(result.step_seconds[WARMUP_STEPS:]) * 1000
    median = float(np.median(step_ms))
    return {
        "config": name,
        "batch_size": config.batch_size,
        "samples_per_s": config.batch_size / (median / 1000),
        "step_ms_median": median,
        "step_ms_p90": float(np.percentile(step_ms, 90)),
        "steps": MEASURED_STEPS,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "device": torch.cuda.get_device_name() if device == "cuda" else "cpu",
        "threads": torch.get_num_threads(),
    }
