"""The on-disk layout of recorded demonstrations: one rosbag2 per episode, its metadata beside it.

    DIR/episode_0000/          the rosbag2 bag (metadata.yaml + the .mcap or .db3 file)
    DIR/episode_0000.yaml      the episode's metadata (task, instruction, seed, success, notes, counts,
                               how depth was stored),
                               written when the episode starts and again when it ends (or is recovered)

The bag's own metadata (rosbag2 custom_data) carries the same task, instruction, seed and success,
so a bag copied without its sidecar still says what it shows.

Episode numbers resume after the highest one present and an existing episode is never overwritten.
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass, field
from pathlib import Path

import yaml
from pydantic import ConfigDict

from pa_bicoop_ros.configuration import load_config

_EPISODE_NAME = re.compile(r"^episode_(\d{4,})$")


@dataclass
class EpisodeMetadata:
    __pydantic_config__ = ConfigDict(extra="forbid")

    task: str = ""
    instruction: str = ""
    seed: int | None = None
    success: bool | None = None  # None: not judged (e.g. a demonstration recorded by hand)
    notes: str = ""
    start_time_ns: int = 0
    end_time_ns: int = 0
    message_counts: dict[str, int] = field(default_factory=dict)
    recovered: bool = False  # rebuilt by `pa-bicoop bag recover` after the recorder died
    # The recorder's rule for 32FC1 depth stored as 16UC1 millimetres (data/depth_storage.py), "" when
    # depth is stored as it came; written at the start, so a recovered episode says it too.
    depth_conversion: str = ""
    converted_depth: dict[str, int] = field(default_factory=dict)  # per topic, the images converted
    # The scripted expert's recovery detours (sim/recovery_detours.py): [start, end) header stamps of
    # each; the dataset labels a keyframe inside one with the keyframe after it (data/dataset.py).
    detours_ns: list[tuple[int, int]] = field(default_factory=list)

    def write(self, path: Path) -> None:
        temporary = path.with_name(path.name + ".tmp")  # a crash mid-write keeps the previous version
        temporary.write_text(yaml.safe_dump(asdict(self), sort_keys=False))
        temporary.replace(path)

    def custom_data(self) -> dict[str, str]:
        """The bag's rosbag2 custom_data: strings only, "" for what is not known (the depth
        conversion only when there was one)."""
        data = {"task": self.task, "instruction": self.instruction, "seed": _text(self.seed),
                "success": _text(self.success), "notes": self.notes, "recovered": _text(self.recovered)}
        return data | ({"depth_conversion": self.depth_conversion} if self.depth_conversion else {})

    @classmethod
    def read(cls, path: Path) -> "EpisodeMetadata":
        return load_config(cls, path)


def _text(value: bool | int | None) -> str:
    if value is None:
        return ""
    return str(value).lower() if isinstance(value, bool) else str(value)


def episode_number(name: str) -> int | None:
    """The number in `episode_NNNN` (a bag folder) or `episode_NNNN.yaml` (its metadata)."""
    match = _EPISODE_NAME.match(name.removesuffix(".yaml"))
    return int(match.group(1)) if match else None


def next_episode_path(directory: Path) -> Path:
    """The bag path of the next episode in `directory`: one past the highest number present."""
    entries = directory.iterdir() if directory.is_dir() else ()
    numbers = [number for entry in entries if (number := episode_number(entry.name)) is not None]
    return directory / f"episode_{max(numbers, default=-1) + 1:04d}"


def metadata_path(bag_path: Path) -> Path:
    return bag_path.with_name(bag_path.name + ".yaml")


def list_episodes(directory: Path) -> list[Path]:
    """The bag directories of all episodes in `directory`, in episode order."""
    bags = [entry for entry in directory.iterdir() if entry.is_dir() and episode_number(entry.name) is not None]
    return sorted(bags, key=lambda bag: episode_number(bag.name))
