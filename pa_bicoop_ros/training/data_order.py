"""Which samples go where: the train / validation split by episode, and the order of the batches.

Both are pure functions of the seed (and the iteration), never of state carried from step to step:
a resumed run at iteration i draws exactly the batches an uninterrupted run draws there.

Batches: every epoch is a seeded permutation of the training pool: the training samples, each
first keyframe of an episode `first_keyframe_repeats` times (`training_pool`); under DDP it is padded (by
repeating its first samples) to a multiple of the world size and rank r takes every world-size-th
sample from r, as torch's DistributedSampler does. Each rank reads its own stream of samples,
batch_size at a time; a batch may straddle two epochs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pa_bicoop_ros.errors import InputError


@dataclass(frozen=True)
class EpisodeSplit:
    train: tuple[int, ...]  # sample indices
    validation: tuple[int, ...]
    validation_episodes: tuple[str, ...]


def split_by_episode(
    episodes: Sequence[str], fraction: float, seed: int, tasks: Sequence[str] | None = None
) -> EpisodeSplit:
    """Hold out round(fraction * episodes) whole episodes (at least 1 when fraction > 0, never all).

    With `tasks` (each sample's task), per task: every task with two episodes or more keeps at
    least one out, so the validation errors speak for every task, not only for the drawn ones.
    """
    names = sorted(set(episodes))
    if fraction > 0 and len(names) < 2:
        raise InputError(
            f"a validation split needs at least 2 episodes, the data has {len(names)}: "
            "record more or set validation.fraction to 0"
        )
    task_of = dict(zip(episodes, tasks)) if tasks is not None else {name: "" for name in names}
    groups = sorted(set(task_of.values()))
    validation_episodes: set[str] = set()
    for number, group in enumerate(groups):
        members = [name for name in names if task_of[name] == group]
        held_out = 0
        if fraction > 0 and len(members) >= 2:
            held_out = min(max(1, round(fraction * len(members))), len(members) - 1)
        stream = [seed, 0x5B117] if tasks is None else [seed, 0x5B117, number]
        order = np.random.default_rng(stream).permutation(len(members))
        validation_episodes |= {members[i] for i in order[:held_out]}
    if fraction > 0 and not validation_episodes:  # every task has one episode: hold out one anyway
        validation_episodes = {names[np.random.default_rng([seed, 0x5B117]).integers(len(names))]}
    train = tuple(i for i, episode in enumerate(episodes) if episode not in validation_episodes)
    validation = tuple(i for i, episode in enumerate(episodes) if episode in validation_episodes)
    return EpisodeSplit(train, validation, tuple(sorted(validation_episodes)))


def training_pool(train: Sequence[int], keyframe_index: Sequence[int], first_keyframe_repeats: int) -> tuple[int, ...]:
    """The sample indices one epoch draws from: `train`, with every first keyframe repeated.

    The first keyframe is the one step whose target the policy can only read from the scene (both
    arms start at home); it is one sample in 6-13 of an episode, so it gets too little of the
    gradient unless repeated (models/pa_bicoop_cpu.md, #15)."""
    return tuple(
        index for index in train for _ in range(first_keyframe_repeats if keyframe_index[index] == 0 else 1)
    )


class BatchOrder:
    def __init__(self, count: int, batch_size: int, seed: int, rank: int = 0, world_size: int = 1) -> None:
        if count < 1:
            raise InputError("there are no training samples")
        self.count = count
        self.batch_size = batch_size
        self.seed = seed
        self.rank = rank
        self.world_size = world_size
        self.per_rank = math.ceil(count / world_size)  # samples of one epoch that each rank reads

    def _epoch(self, epoch: int) -> np.ndarray:
        order = np.random.default_rng([self.seed, epoch]).permutation(self.count)
        padded = np.resize(order, self.per_rank * self.world_size)  # repeats the start when short
        return padded[self.rank :: self.world_size]

    def batch(self, iteration: int) -> list[int]:
        """Positions (into the training samples) of this rank's batch at `iteration`."""
        positions = range(iteration * self.batch_size, (iteration + 1) * self.batch_size)
        epochs: dict[int, np.ndarray] = {}
        chosen = []
        for position in positions:
            epoch, offset = divmod(position, self.per_rank)
            if epoch not in epochs:
                epochs[epoch] = self._epoch(epoch)
            chosen.append(int(epochs[epoch][offset]))
        return chosen
