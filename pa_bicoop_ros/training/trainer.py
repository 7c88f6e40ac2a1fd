"""The training loop behind `pa-bicoop train`: data -> views -> network -> loss -> LAMB, with
validation, checkpoints, exact resume, logs and curves.

RUN folder::

    run.json               the recipe (training config with its model config), data, split, world size
    log.jsonl              one object per logged iteration ({"kind": "train", ...}) and per
                           validation ({"kind": "validation", ...}: the held-out episodes' loss and
                           open-loop errors per arm role, and "fit_..." the same errors on as many
                           training samples; without validation episodes {"kind": "fit", ...}
                           holds the fit_... errors on a tenth of the training samples)
    curves.png             training and validation loss and the open-loop errors (training.curves),
                           redrawn at each validation
    tensorboard/           the same entries as log.jsonl, as TensorBoard event files
                           (training.tensorboard_events)
    checkpoints/last.pt    every checkpoint_interval iterations and at the end, with training state
    checkpoints/best.pt    the weights of the lowest validation loss so far (no training state)

Exact resume: the batches and their augmentation are functions of (seed, iteration, rank) alone
(training.data_order, and a generator seeded per iteration), and last.pt restores the weights,
LAMB's moments, the schedule, the iteration, the global RNG states and the AMP scaler; so a run
stopped at iteration k and resumed gives the same losses after k as an uninterrupted one (bit for
bit on the CPU with the same thread count). A resume refuses a changed recipe.
Fine-tuning (`init`): a new run whose network starts from a checkpoint's weights (the same model
config and scene), with a fresh optimizer and schedule; its checkpoints' provenance adds the
episode seeds and instructions the initial checkpoint was trained on, so an evaluation still
refuses every seed the network has seen.
AMP: only on CUDA, bf16 autocast where the GPU supports it, else fp16 with a GradScaler; the
renderer and the targets stay float32.
"""

from __future__ import annotations

import json
import random
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.nn.parallel import DistributedDataParallel
from tqdm import tqdm

from pa_bicoop_ros.cell.config import CellConfig
from pa_bicoop_ros.data.dataset import KeyframeSample
from pa_bicoop_ros.errors import InputError
from pa_bicoop_ros.kinematics.cell_model import CellKinematics
from pa_bicoop_ros.model.checkpoint import SceneSpec, load_checkpoint, save_checkpoint
from pa_bicoop_ros.model.decoding import decode_keyframes
from pa_bicoop_ros.model.losses import LossBreakdown, pabicoop_loss
from pa_bicoop_ros.model.network import PABiCoopNetwork
from pa_bicoop_ros.model.targets import build_targets
from pa_bicoop_ros.perception.virtual_views import VirtualViews
from pa_bicoop_ros.training.augmentation import augment_sample
from pa_bicoop_ros.training.batching import SampleBatch, collate_samples, network_inputs
from pa_bicoop_ros.training.config import TrainingConfig
from pa_bicoop_ros.training.curves import draw_loss_curves, read_log
from pa_bicoop_ros.training.data_order import BatchOrder, split_by_episode, training_pool
from pa_bicoop_ros.training.distributed import (
    ProcessContext,
    barrier,
    mean_across_processes,
    start_processes,
    stop_processes,
)
from pa_bicoop_ros.training.lamb import Lamb, lamb_parameter_groups
from pa_bicoop_ros.training.metrics import ValidationMetrics
from pa_bicoop_ros.training.mirroring import CellMirror
from pa_bicoop_ros.training.rng_state import capture_rng_states, restore_rng_states
from pa_bicoop_ros.training.schedule import WarmupCosine
from pa_bicoop_ros.training.tensorboard_events import TensorBoardEvents

LOG_NAME = "log.jsonl"
CURVES_NAME = "curves.png"
TENSORBOARD_NAME = "tensorboard"
RUN_NAME = "run.json"
_AUGMENTATION_STREAM = 0xA06  # keeps the augmentation generator apart from other seeded streams


@dataclass
class TrainingResult:
    iteration: int  # iterations done in total (resumed ones included)
    losses: list[float]  # total loss of every iteration this call ran (this rank's batch)
    step_seconds: list[float]  # wall time of each of those iterations, batch loading included
    validation: dict[str, float] | None  # the last validation's figures
    best_validation_loss: float | None
    rank: int  # of this process (0 without torchrun)


class TrainingBatches(torch.utils.data.Dataset):
    """Item k = the collated, augmented batch of iteration start + k (for a DataLoader whose
    workers then build batches ahead, in order)."""

    def __init__(self, samples, pool: tuple[int, ...], order: BatchOrder, config: TrainingConfig,
                 cell: CellConfig, start: int, stop: int) -> None:
        self.samples = samples
        self.pool = pool
        self.order = order
        self.config = config
        self.workspace = cell.workspace
        mirrored = config.augmentation.mirror_probability > 0
        self.mirror = CellMirror.from_kinematics(cell, CellKinematics(cell)) if mirrored else None
        self.start = start
        self.stop = stop

    def __len__(self) -> int:
        return self.stop - self.start

    def __getitem__(self, k: int) -> SampleBatch:
        iteration = self.start + k
        generator = np.random.default_rng([self.config.seed, _AUGMENTATION_STREAM, iteration, self.order.rank])
        chosen = [self.samples[self.pool[position]] for position in self.order.batch(iteration)]
        return collate_samples(
            [augment_sample(sample, self.config.augmentation, self.workspace, generator, self.mirror)
             for sample in chosen]
        )


def _unbatched(batch: SampleBatch) -> SampleBatch:
    return batch


def train(
    config: TrainingConfig,
    samples: Sequence[KeyframeSample],
    cell: CellConfig,
    out: str | Path,
    *,
    cameras: tuple[str, ...] | None = None,
    device: str = "cpu",
    resume: bool = False,
    stop_after: int | None = None,
    show_progress: bool = True,
    data_source: str = "",
    init: str | Path | None = None,
) -> TrainingResult:
    """Train on `samples` (a KeyframeDataset or any sequence of KeyframeSample) for the cell
    `cell`, writing the RUN folder `out`. stop_after: stop (with a checkpoint) once that many
    iterations are done, to be resumed later; the schedule still spans config.iterations. init: a
    checkpoint whose weights the network starts from (a new run only: a resumed one has its own)."""
    if init is not None and resume:
        raise InputError("--init starts a run from a checkpoint's weights; --resume continues RUN from its own")
    context = start_processes(device)
    try:
        return _Trainer(config, samples, cell, Path(out), cameras, context, data_source, init).run(
            resume, stop_after, show_progress
        )
    finally:
        stop_processes(context)


class _Trainer:
    def __init__(self, config, samples, cell, out, cameras, context: ProcessContext, data_source: str,
                 init: str | Path | None = None) -> None:
        self.config = config
        self.model_config = config.model
        self.samples = samples
        self.cell = cell
        self.out = out
        self.context = context
        self.data_source = data_source
        self.scene = SceneSpec.from_cell(cell, cameras)
        self.renderer: VirtualViews = self.scene.renderer(self.model_config)
        labels = [(sample.episode, sample.task, sample.keyframe_index) for sample in samples]  # one read each
        self.split = split_by_episode([episode for episode, _, _ in labels], config.validation.fraction, config.seed,
                                      [task for _, task, _ in labels])
        self.pool = training_pool(self.split.train, [index for _, _, index in labels], config.first_keyframe_repeats)
        self.provenance = training_provenance(samples, data_source)
        self.init = None if init is None else Path(init)
        self.log_path = out / LOG_NAME
        self.checkpoints = out / "checkpoints"

    # ------------------------------------------------------------------ set-up
    def _build(self) -> None:
        config, device = self.config, self.context.device
        random.seed(config.seed)
        np.random.seed(config.seed)
        torch.manual_seed(config.seed)
        limits = (np.tile(self.cell.lower_limits, 2), np.tile(self.cell.upper_limits, 2))
        self.network = PABiCoopNetwork(
            self.model_config, self.renderer, torch.as_tensor(limits[0]), torch.as_tensor(limits[1])
        ).to(device)
        settings = config.optimizer
        self.optimizer = Lamb(
            lamb_parameter_groups(self.network, settings.weight_decay),
            lr=settings.lr, betas=settings.betas, eps=settings.eps, max_trust_norm=settings.max_trust_norm,
        )
        self.scheduler = torch.optim.lr_scheduler.LambdaLR(
            self.optimizer,
            WarmupCosine(config.iterations, config.schedule.warmup_iterations, config.schedule.final_lr_fraction),
        )
        self.amp_dtype = None
        if device.type == "cuda":
            self.amp_dtype = torch.bfloat16 if torch.cuda.is_bf16_supported() else torch.float16
        self.scaler = torch.amp.GradScaler("cuda", enabled=self.amp_dtype == torch.float16)
        if self.init is not None:
            self._start_from(self.init)
        self.model = self.network
        if self.context.distributed:
            ids = [device.index] if device.type == "cuda" else None
            self.model = DistributedDataParallel(self.network, device_ids=ids)

    def _start_from(self, path: Path) -> None:
        """The network's weights from checkpoint `path`, which must be of this run's model and scene."""
        checkpoint = load_checkpoint(path, expected_cell=self.cell)
        changed = differing_keys(checkpoint.config.model_dump(), self.model_config.model_dump())
        if changed:
            raise InputError(f"--init {path}: the checkpoint's model config differs from the run's in "
                             f"{', '.join(changed)}")
        if checkpoint.scene != self.scene:
            raise InputError(f"--init {path}: trained on scene {checkpoint.scene}, this run's is {self.scene}")
        self.network.load_state_dict(checkpoint.network.state_dict())
        self.provenance = provenance_with(self.provenance, checkpoint.provenance, path)

    def _prepare_out(self, resume: bool) -> tuple[int, float | None]:
        """The iteration to start from and the best validation loss so far."""
        if not resume:
            if self.out.exists() and (not self.out.is_dir() or any(self.out.iterdir())):
                raise InputError(f"{self.out} must be a new or empty folder (use --resume to continue a run)")
            barrier(self.context)  # every rank checked before rank 0 starts writing
            if self.context.is_main:
                self.checkpoints.mkdir(parents=True, exist_ok=True)
                self._write_run_file()
            return 0, None
        last = self.checkpoints / "last.pt"
        if not last.exists():
            raise InputError(f"--resume: {last} does not exist: nothing to resume")
        checkpoint = load_checkpoint(last, expected_cell=self.cell)
        state = checkpoint.training
        if state is None:
            raise InputError(f"--resume: {last} holds no training state")
        changed = differing_keys(state["recipe"], self.config.recipe())
        if changed:
            raise InputError(f"--resume: the training config differs from the run's in {', '.join(changed)}")
        if tuple(state["validation_episodes"]) != self.split.validation_episodes:
            raise InputError("--resume: the data gives another train / validation split than the run's")
        if state["world_size"] != self.context.world_size:
            raise InputError(
                f"--resume: the run used {state['world_size']} process(es), this one {self.context.world_size}: "
                "the batches would differ"
            )
        self.network.load_state_dict(checkpoint.network.state_dict())
        self.optimizer.load_state_dict(state["optimizer"])
        self.scheduler.load_state_dict(state["scheduler"])
        if state["scaler"]:
            self.scaler.load_state_dict(state["scaler"])
        restore_rng_states(state["rng"])
        self.provenance = checkpoint.provenance or self.provenance  # a fine-tuned run's includes its start
        iteration = int(state["iteration"])
        if self.context.is_main:  # lines logged after the checkpoint belong to the lost part of the run
            kept = [entry for entry in read_log(self.log_path) if entry["iteration"] <= iteration]
            self.log_path.write_text("".join(json.dumps(entry) + "\n" for entry in kept))
        barrier(self.context)
        return iteration, state["best_validation_loss"]

    def _write_run_file(self) -> None:
        content = {
            "recipe": self.config.recipe(),
            "config_file": self.config.source,
            "data": self.data_source,
            "samples": {"train": len(self.split.train), "validation": len(self.split.validation),
                        "epoch": len(self.pool)},  # the training samples, first keyframes repeated
            "validation_episodes": list(self.split.validation_episodes),
            "world_size": self.context.world_size,
            "init": None if self.init is None else str(self.init),
            "scene": {"cell": self.scene.cell_name, "cameras": list(self.scene.cameras)},
        }
        (self.out / RUN_NAME).write_text(json.dumps(content, indent=2))

    # ------------------------------------------------------------------ the loop
    def run(self, resume: bool, stop_after: int | None, show_progress: bool) -> TrainingResult:
        self._build()
        start, best = self._prepare_out(resume)
        config = self.config
        stop = config.iterations if stop_after is None else min(config.iterations, stop_after)
        order = BatchOrder(len(self.pool), config.batch_size, config.seed, self.context.rank,
                           self.context.world_size)
        loader = torch.utils.data.DataLoader(
            TrainingBatches(self.samples, self.pool, order, config, self.cell, start, stop),
            batch_size=None, shuffle=False, num_workers=config.num_workers, collate_fn=_unbatched,
            # Its own generator: the loader draws a worker seed from it on every start, which must not
            # advance the global torch RNG (restored on resume) differently from an uninterrupted run.
            generator=torch.Generator().manual_seed(config.seed),
        )
        main = self.context.is_main
        self.events = TensorBoardEvents(self.out / TENSORBOARD_NAME, start) if main else None
        # On stderr; rate and ETA over this call's iterations (a resumed run starts at `start`).
        progress = None
        if show_progress and main:
            progress = tqdm(total=config.iterations, initial=start, unit="it", mininterval=0.25)
        losses: list[float] = []
        step_seconds: list[float] = []
        validation: dict[str, float] | None = None
        started = time.perf_counter()
        step_started = started
        self.network.train()
        for iteration, batch in enumerate(loader, start=start):
            lr = self.optimizer.param_groups[0]["lr"]
            breakdown = self._step(batch.to(self.context.device))
            done = iteration + 1
            losses.append(float(breakdown.total.detach()))  # also waits for the GPU
            step_seconds.append(time.perf_counter() - step_started)
            if done % config.log_interval == 0 or done == stop:
                parts = {name: mean_across_processes(value, self.context)
                         for name, value in breakdown.as_floats().items()}
                elapsed = time.perf_counter() - started
                self._log({
                    "kind": "train", "iteration": done, "loss": parts.pop("total"), **parts, "lr": lr,
                    "samples_per_s": (done - start) * config.batch_size * self.context.world_size / elapsed,
                })
            if main and not self.split.validation and (done % config.validation.interval == 0 or done == stop):
                self._fit_only(done)
            if self.split.validation and (done % config.validation.interval == 0 or done == stop):
                validation = self._validate(done) if main else None
                if main and (best is None or validation["loss"] < best):
                    best = validation["loss"]
                    save_checkpoint(self.checkpoints / "best.pt", self.network, self.scene, provenance=self.provenance)
            if done % config.checkpoint_interval == 0 or done == stop:
                if main:
                    self._save_last(done, best)
            if progress is not None:
                progress.set_postfix_str(f"loss {losses[-1]:.4g}", refresh=False)
                progress.update()
            step_started = time.perf_counter()
        if progress is not None:
            progress.close()
        if main:
            self.events.close()
        barrier(self.context)
        return TrainingResult(max(stop, start), losses, step_seconds, validation, best, self.context.rank)

    def _step(self, batch: SampleBatch) -> LossBreakdown:
        config = self.model_config
        images, proprioception, token_ids, padding = network_inputs(batch, self.renderer, self.network.tokenize)
        with torch.no_grad():
            targets = build_targets(batch.labels, self.renderer, config)
        with torch.autocast("cuda", dtype=self.amp_dtype, enabled=self.amp_dtype is not None):
            output = self.model(images, proprioception, token_ids, padding)
            breakdown = pabicoop_loss(output, targets, config)
        self.optimizer.zero_grad(set_to_none=True)
        self.scaler.scale(breakdown.total).backward()
        self.scaler.step(self.optimizer)
        self.scaler.update()
        self.scheduler.step()
        return breakdown

    @torch.no_grad()
    def _validate(self, iteration: int) -> dict[str, float]:
        """The validation episodes' loss and open-loop errors, and the same errors on a fixed,
        unaugmented subset of the training samples ("fit_..."): the two together tell
        underfitting (both high) from overfitting (only validation high)."""
        self.network.eval()
        loss, figures = self._evaluate(self.split.validation)
        _, fit = self._evaluate(fit_subset(self.split.train, len(self.split.validation)))
        self.network.train()
        figures = {"loss": loss, **figures, **{f"fit_{name}": value for name, value in fit.items()}}
        self._log({"kind": "validation", "iteration": iteration, **figures})
        draw_loss_curves(read_log(self.log_path), self.out / CURVES_NAME)
        return figures

    @torch.no_grad()
    def _fit_only(self, iteration: int) -> None:
        """Without validation episodes, still the open-loop errors on a fixed subset of the
        training samples (as many as a tenth of the data would hold out): is it fitting?"""
        self.network.eval()
        _, fit = self._evaluate(fit_subset(self.split.train, max(1, len(self.split.train) // 10)))
        self.network.train()
        self._log({"kind": "fit", "iteration": iteration, **{f"fit_{name}": value for name, value in fit.items()}})
        draw_loss_curves(read_log(self.log_path), self.out / CURVES_NAME)

    def _evaluate(self, indices: Sequence[int]) -> tuple[float, dict[str, float]]:
        """(mean loss, ValidationMetrics.summary()) of the samples at `indices`, as they are."""
        metrics = ValidationMetrics()
        total = 0.0
        size = self.config.validation.batch_size
        for first in range(0, len(indices), size):
            batch = collate_samples([self.samples[i] for i in indices[first : first + size]]).to(self.context.device)
            images, proprioception, token_ids, padding = network_inputs(batch, self.renderer, self.network.tokenize)
            with torch.autocast("cuda", dtype=self.amp_dtype, enabled=self.amp_dtype is not None):
                output = self.network(images, proprioception, token_ids, padding)
                targets = build_targets(batch.labels, self.renderer, self.model_config)
                loss = pabicoop_loss(output, targets, self.model_config)
            total += float(loss.total) * len(batch)
            metrics.add(decode_keyframes(output, self.renderer, self.model_config), batch.labels)
        return total / len(indices), metrics.summary()

    def _save_last(self, iteration: int, best: float | None) -> None:
        state: dict[str, Any] = {
            "iteration": iteration,
            "recipe": self.config.recipe(),
            "optimizer": self.optimizer.state_dict(),
            "scheduler": self.scheduler.state_dict(),
            "scaler": self.scaler.state_dict() if self.scaler.is_enabled() else {},
            "rng": capture_rng_states(),
            "best_validation_loss": best,
            "validation_episodes": list(self.split.validation_episodes),
            "world_size": self.context.world_size,
        }
        save_checkpoint(self.checkpoints / "last.pt", self.network, self.scene, training=state,
                        provenance=self.provenance)
        draw_loss_curves(read_log(self.log_path), self.out / CURVES_NAME)

    def _log(self, entry: dict) -> None:
        if self.context.is_main:
            with open(self.log_path, "a") as file:
                file.write(json.dumps(entry) + "\n")
            self.events.add(entry)


def fit_subset(train: Sequence[int], count: int) -> list[int]:
    """`count` training samples spread evenly over the training set (all of them if it is smaller)."""
    if count >= len(train):
        return list(train)
    return [train[i] for i in np.linspace(0, len(train) - 1, count).round().astype(int)]


def differing_keys(before: dict, now: dict) -> list[str]:
    """The top-level keys whose values differ between the two (one lacking a key counts), sorted."""
    return sorted(key for key in before.keys() | now.keys() if before.get(key) != now.get(key))


def _seed_lists(seeds: dict[str, set[int]]) -> dict[str, list[int]]:
    return {task: sorted(values) for task, values in sorted(seeds.items())}


def provenance_with(run: dict, start: dict, start_file: Path) -> dict:
    """A fine-tuned run's provenance: its own data, and every episode seed and instruction the
    starting checkpoint had seen as well."""
    seeds = {task: set(values) for task, values in run["episode_seeds"].items()}
    for task, values in start.get("episode_seeds", {}).items():
        seeds.setdefault(task, set()).update(values)
    return {**run, "episode_seeds": _seed_lists(seeds),
            "instructions": sorted(set(run["instructions"]) | set(start.get("instructions", []))),
            "initialised_from": {"file": str(start_file), "data": start.get("data")}}


def training_provenance(samples, data_source: str) -> dict:
    """What a checkpoint was trained on: the dataset, each task's episode seeds (validation
    episodes included: an evaluation must not reuse any seed the network has seen), and the
    instructions."""
    seeds: dict[str, set[int]] = {}
    for sample in samples:
        if sample.seed is not None:
            seeds.setdefault(sample.task, set()).add(int(sample.seed))
    instructions = sorted({sample.instruction for sample in samples})  # inference_node warns outside them
    return {"data": data_source, "episode_seeds": _seed_lists(seeds),
            "instructions": instructions}
