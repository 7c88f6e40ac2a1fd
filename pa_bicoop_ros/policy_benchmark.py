"""`pa-bicoop bench model --config NAME`: the network's size and speed, from raw RGB-D to keyframe.

End to end is what inference costs per camera frame: a 1280x720 RGB-D pair as numpy arrays (the
default cell's camera, a synthetic table scene with boxes on it) -> point cloud -> virtual views
-> network -> decoded keyframe, batch 1, on this machine's CPU (or CUDA with --device cuda).
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np
import torch

from pa_bicoop_ros.cell import load_cell
from pa_bicoop_ros.model.config import load_model_config
from pa_bicoop_ros.policy import Policy, synthetic_observation

_WARMUP = 3
_RUNS = 30


def model_benchmark(args: argparse.Namespace) -> dict:
    config = load_model_config(args.config or "cpu")
    device = getattr(args, "device", None) or "cpu"
    cell = load_cell()
    policy = Policy.untrained(config, cell, device)
    observation = synthetic_observation(cell)
    for _ in range(_WARMUP):
        policy.predict(observation)
    totals, stages = [], []
    for _ in range(_RUNS):
        started = time.perf_counter()
        policy.predict(observation)
        if policy.device.type == "cuda":
            torch.cuda.synchronize()
        totals.append((time.perf_counter() - started) * 1e3)
        stages.append(policy.last_timings)
    return {
        "config": config.name,
        "params": sum(p.numel() for p in policy.network.parameters()),
        "cloud_ms_median": float(np.median([s.cloud_ms for s in stages])),
        "render_ms_median": float(np.median([s.render_ms for s in stages])),
        "forward_ms_median": float(np.median([s.forward_ms for s in stages])),
        "decode_ms_median": float(np.median([s.decode_ms for s in stages])),
        "e2e_ms_median": float(np.median(totals)),
        "e2e_ms_p90": float(np.percentile(totals, 90)),
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "device": str(policy.device),
        "threads": torch.get_num_threads(),
    }
