"""torchrun / DistributedDataParallel setup: which process this is, on which device.

Under torchrun (RANK, WORLD_SIZE and LOCAL_RANK in the environment) the default process group is
started with gloo on the CPU and nccl on CUDA, each rank on its own GPU (cuda:LOCAL_RANK). Without
torchrun the run is a single process of rank 0. Only rank 0 writes logs and checkpoints.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist

from pa_bicoop_ros.errors import InputError


@dataclass(frozen=True)
class ProcessContext:
    rank: int
    world_size: int
    device: torch.device

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.world_size > 1


def start_processes(device: str) -> ProcessContext:
    """The context of this process; starts the process group when run under torchrun."""
    if device not in ("cpu", "cuda"):
        raise InputError(f"--device must be cpu or cuda, got {device!r}")
    if device == "cuda" and not torch.cuda.is_available():
        raise InputError("--device cuda: no CUDA device is available to this process")
    world_size = int(os.environ.get("WORLD_SIZE", "1"))
    if world_size <= 1:
        return ProcessContext(0, 1, torch.device(device))
    rank = int(os.environ["RANK"])
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    if device == "cuda":
        torch.cuda.set_device(local_rank)
        selected = torch.device("cuda", local_rank)
    else:
        selected = torch.device("cpu")
    if not dist.is_initialized():
        dist.init_process_group("nccl" if device == "cuda" else "gloo")
    return ProcessContext(rank, world_size, selected)


def stop_processes(context: ProcessContext) -> None:
    if context.distributed and dist.is_initialized():
        dist.destroy_process_group()


def barrier(context: ProcessContext) -> None:
    if context.distributed:
        dist.barrier()


def mean_across_processes(value: float, context: ProcessContext) -> float:
    """The mean of `value` over all ranks (the global batch's loss); `value` itself in one process."""
    if not context.distributed:
        return value
    tensor = torch.tensor([value], dtype=torch.float64, device=context.device)
    dist.all_reduce(tensor)
    return float(tensor) / context.world_size
