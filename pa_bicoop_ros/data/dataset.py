"""Episode bags -> a keyframe dataset on disk (shards + manifest), and reading it back as samples.

Building (:func:`build_dataset`), per episode bag: align its streams (bag_observations), find the
keyframes (keyframes), label them (labels, roles), fuse the point cloud of each keyframe's
observation (perception.point_cloud.fuse_point_cloud, at most ``max_points`` points) and append the
samples to compressed ``.npz`` shards of ``shard_size`` samples. A bag that cannot be read or used is
reported and skipped; so is an episode whose metadata says ``success: false`` unless failed episodes
are included. A malformed roles override file stops the build: it is a person's explicit intent.
A keyframe inside one of the scripted expert's recovery detours (``EpisodeMetadata.detours_ns``,
sim/recovery_detours.py) is not a keyframe to learn: its sample is labelled with the keyframe the
detour went before (the next one), like the sample observed where the detour ended, so both the
state before the detour and the one it led to lead to the expert's keyframe (DART's labels). A
detour the episode ended in gives no sample.

Layout of DIR::

    manifest.json       format version, cell (name, sha256), cameras and topics, every setting,
                        shards (file, samples), episodes (bag, success, keyframes ...), skipped bags
    shard_0000.npz ...  the samples, arrays with the sample as first axis (see SHARD_ARRAYS)

Reading (:func:`load_dataset`) gives a :class:`KeyframeDataset`: ``len(dataset)`` samples,
``dataset[i]`` a :class:`KeyframeSample` of numpy arrays. It needs neither torch nor rclpy, and it
is a map-style dataset, so ``torch.utils.data.DataLoader(dataset, collate_fn=...)`` takes it as is;
clouds differ in size, so batch them with perception.point_cloud.batch_point_clouds.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
import zlib
from collections import OrderedDict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from pa_bicoop_ros.cell.config import ARM_SIDES, CellConfig
from pa_bicoop_ros.data.alignment import AlignmentSettings
from pa_bicoop_ros.data.bag_observations import (
    EpisodeError,
    ObservationTopics,
    read_camera_frames,
    read_timeline,
)
from pa_bicoop_ros.data.episodes import EpisodeMetadata, list_episodes, metadata_path
from pa_bicoop_ros.data.keyframe_discovery import (
    GRIPPER_COLUMNS,
    KeyframeSettings,
    discover_keyframes,
    gripper_closed_states,
    observation_frames,
)
from pa_bicoop_ros.data.labels import keyframe_actions, tool_poses_per_frame
from pa_bicoop_ros.data.player import BagError
from pa_bicoop_ros.data.roles import RoleSettings, label_roles, read_roles_override, roles_override_path
from pa_bicoop_ros.errors import InputError
from pa_bicoop_ros.kinematics.cell_model import CellKinematics
from pa_bicoop_ros.perception.point_cloud import CLOUD_POINTS, fuse_point_cloud

# 2: observations after a gripper keyframe are taken once the grippers are still (keyframes.observation_frames)
DATASET_FORMAT_VERSION = 2
MANIFEST_NAME = "manifest.json"

# name -> what it holds, per sample (S = samples in the shard, N = max_points, arm axis = left, right).
SHARD_ARRAYS = {
    "points": "(S, N, 3) float16, cell frame, metres (rounded by at most 0.12 mm within 0.5 m); first point_count rows",
    "colors": "(S, N, 3) uint8 RGB",
    "point_count": "(S,) int32",
    "proprioception": "(S, 12) float32, joint positions at the observation, cell joint order",
    "tool_poses": "(S, 2, 4, 4) float64, target tool poses in the cell frame",
    "gripper_closed": "(S, 2) bool, target gripper states",
    "ignore_collisions": "(S, 2) bool, always False (not observable from joint states)",
    "primary": "(S,) int8, xi: 0 = left arm primary, 1 = right",
    "role_source": "(S,) str, which step of the xi rule decided (data.roles)",
    "auxiliary_euler_pc_deg": "(S, 3) float64, auxiliary rotation relative to the primary, [0, 360)",
    "auxiliary_pose_pc": "(S, 4, 4) float64, auxiliary tool pose in the primary's tool frame",
    "instruction": "(S,) str",
    "episode": "(S,) str, the episode id (parent folder/bag folder)",
    "keyframe_index": "(S,) int32, index of the keyframe within its episode",
    "observation_frame": "(S,) int32, aligned frame index of the observation",
    "keyframe_frame": "(S,) int32, aligned frame index of the keyframe (the action)",
    "stamp_ns": "(S,) int64, header stamp of the observation",
    "task": "(S,) str",
    "seed": "(S,) int64, -1 when the episode has none",
}


class DatasetError(InputError):
    """A dataset folder that cannot be written or read (bad manifest, version mismatch, missing shard)."""


@dataclass(frozen=True)
class DatasetSettings:
    """max_points: fixed upper bound of a sample's cloud (a seeded uniform subset beyond it);
    stride: image subsampling before lifting (perception.point_cloud); shard_size: samples per shard."""

    keyframes: KeyframeSettings = KeyframeSettings()
    roles: RoleSettings = RoleSettings()
    alignment: AlignmentSettings = AlignmentSettings()
    max_points: int = CLOUD_POINTS  # the policy's budget too
    stride: int = 1
    shard_size: int = 256

    def __post_init__(self) -> None:
        for name in ("max_points", "stride", "shard_size"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class EpisodeReport:
    bag: str
    episode: str
    success: bool | None = None
    skipped: str | None = None  # the reason, when the episode is not in the dataset
    frames: int = 0  # aligned frames
    dropped: dict[str, int] = field(default_factory=dict)
    # {"frame", "reasons", "primary", "role_source", "detour"}; detour: inside a recovery detour (labelled
    # with the next keyframe's action)
    keyframes: list[dict] = field(default_factory=list)
    samples: int = 0
    seconds: float = 0.0


@dataclass
class BuildSummary:
    out: Path
    episodes: list[EpisodeReport]
    seconds: float

    @property
    def built(self) -> list[EpisodeReport]:
        return [episode for episode in self.episodes if episode.skipped is None]

    @property
    def skipped(self) -> list[EpisodeReport]:
        return [episode for episode in self.episodes if episode.skipped is not None]

    @property
    def samples(self) -> int:
        return sum(episode.samples for episode in self.built)

    @property
    def frames(self) -> int:
        return sum(episode.frames for episode in self.built)

    @property
    def frames_per_s(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else 0.0


def expand_bag_paths(paths: Iterable[str | Path]) -> list[Path]:
    """Bag folders as given; a folder of episodes (see data.episodes) stands for all its episodes."""
    bags = []
    for path in map(Path, paths):
        episodes = list_episodes(path) if path.is_dir() and not (path / "metadata.yaml").exists() else []
        bags.extend(episodes or [path])
    return bags


def episode_id(bag: Path) -> str:
    resolved = Path(bag).resolve()
    return f"{resolved.parent.name}/{resolved.name}"


def build_dataset(
    bags: Sequence[str | Path],
    out: str | Path,
    cell: CellConfig,
    settings: DatasetSettings = DatasetSettings(),
    topics: ObservationTopics | None = None,
    include_failed: bool = False,
    progress: Callable[[str], None] = lambda line: print(line, file=sys.stderr, flush=True),
) -> BuildSummary:
    """Build the dataset of `bags` (see expand_bag_paths) into the new or empty folder `out`.

    Returns what was built and what was skipped, and why; progress lines go to `progress`.
    """
    started = time.perf_counter()
    topics = topics or ObservationTopics.from_cell(cell)
    bags = expand_bag_paths(bags)
    ids = [episode_id(bag) for bag in bags]
    duplicated = sorted({identifier for identifier in ids if ids.count(identifier) > 1})
    if duplicated:
        raise DatasetError(f"bags given twice (or with the same episode id): {', '.join(duplicated)}")
    out = Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise DatasetError(f"{out} must be a new or empty folder: a dataset is never written over another")
    out.mkdir(parents=True, exist_ok=True)
    kinematics = CellKinematics(cell)
    writer = _ShardWriter(out, settings)
    reports = []
    for number, (bag, identifier) in enumerate(zip(bags, ids), start=1):
        report = EpisodeReport(bag=str(bag), episode=identifier)
        episode_started = time.perf_counter()
        try:
            metadata = _read_metadata(bag)
            report.success = metadata.success
            if metadata.success is False and not include_failed:
                report.skipped = "metadata says success: false (include failed episodes to keep it)"
            else:
                samples = _episode_samples(bag, identifier, metadata, cell, kinematics, topics, settings, report)
                writer.add(samples)
        except (BagError, EpisodeError) as error:
            report.skipped = str(error)
        report.seconds = time.perf_counter() - episode_started
        reports.append(report)
        outcome = f"skipped: {report.skipped}" if report.skipped else (
            f"{report.frames} frames, {len(report.keyframes)} keyframes, {report.samples} samples"
        )
        progress(f"[{number}/{len(bags)}] {identifier}: {outcome} ({report.seconds:.1f} s)")
    writer.flush()
    summary = BuildSummary(out=out, episodes=reports, seconds=time.perf_counter() - started)
    _write_json(out / MANIFEST_NAME, _manifest(cell, topics, settings, include_failed, writer.shards, reports))
    return summary


def _read_metadata(bag: Path) -> EpisodeMetadata:
    """The episode's metadata beside the bag; defaults (success unknown) when there is none."""
    path = metadata_path(bag)
    if not path.exists():
        return EpisodeMetadata()
    try:
        return EpisodeMetadata.read(path)
    except InputError as error:
        raise EpisodeError(f"episode metadata: {error}") from None


def _episode_samples(bag, identifier, metadata, cell, kinematics, topics, settings, report) -> dict[str, np.ndarray]:
    timeline = read_timeline(bag, cell, topics, settings.alignment)
    positions = timeline.joint_positions
    report.frames, report.dropped = len(positions), timeline.dropped
    keyframes = discover_keyframes(timeline.times_s, positions, settings.keyframes, timeline.joint_velocities)
    keyframe_frames = np.array([keyframe.frame for keyframe in keyframes])
    observed = observation_frames(keyframes, timeline.times_s, positions, settings.keyframes, timeline.joint_velocities)
    closed = gripper_closed_states(positions[:, GRIPPER_COLUMNS], settings.keyframes)
    tool_poses = tool_poses_per_frame(kinematics, positions)
    override_file = roles_override_path(bag)
    overrides = read_roles_override(override_file, len(keyframes)) if override_file.exists() else None
    count = len(keyframes)
    stamps = timeline.stamps_ns[keyframe_frames] if count else np.zeros(0, dtype=np.int64)
    in_detour = np.array([any(start <= stamp < end for start, end in metadata.detours_ns) for stamp in stamps],
                         dtype=bool)
    label_frames = keyframe_frames.copy()  # the frame each sample's action is read at
    relabelled = in_detour & (np.arange(count) + 1 < count)
    label_frames[relabelled] = keyframe_frames[np.flatnonzero(relabelled) + 1]  # the keyframe it went before
    unlabelled = in_detour & ~relabelled
    roles = label_roles(observed, label_frames, closed, tool_poses[:, :, :3, 3], settings.roles, overrides)
    actions = keyframe_actions(label_frames, tool_poses, closed, roles.primary)
    camera_frames = read_camera_frames(timeline, observed.tolist(), cell, topics)

    points = np.zeros((count, settings.max_points, 3), dtype=np.float16)
    colors = np.zeros((count, settings.max_points, 3), dtype=np.uint8)
    point_count = np.zeros(count, dtype=np.int32)
    for index, frames in enumerate(camera_frames):
        if unlabelled[index]:
            continue  # no sample
        # Seeded by episode and keyframe: a rebuild draws the same subset.
        generator = np.random.default_rng([zlib.crc32(identifier.encode()), index])
        cloud, cloud_colors = fuse_point_cloud(frames, cell.workspace, settings.max_points, settings.stride, generator)
        point_count[index] = len(cloud)
        points[index, : len(cloud)] = cloud
        colors[index, : len(cloud)] = np.round(cloud_colors * 255)
    report.keyframes = [
        {"frame": keyframe.frame, "reasons": list(keyframe.reasons), "primary": ARM_SIDES[role], "role_source": source,
         "detour": bool(detour)}
        for keyframe, role, source, detour in zip(keyframes, roles.primary, roles.sources, in_detour)
    ]
    report.samples = int(count - unlabelled.sum())
    instruction = timeline.instruction if timeline.instruction is not None else metadata.instruction
    samples = {
        "points": points,
        "colors": colors,
        "point_count": point_count,
        "proprioception": positions[observed].astype(np.float32),
        "tool_poses": actions.tool_poses,
        "gripper_closed": actions.gripper_closed,
        "ignore_collisions": actions.ignore_collisions,
        "primary": actions.primary.astype(np.int8),
        "role_source": np.array(roles.sources),
        "auxiliary_euler_pc_deg": actions.auxiliary_euler_pc_deg,
        "auxiliary_pose_pc": actions.auxiliary_pose_pc,
        "instruction": np.array([instruction] * count),
        "episode": np.array([identifier] * count),
        "keyframe_index": np.arange(count, dtype=np.int32),
        "observation_frame": observed.astype(np.int32),
        "keyframe_frame": label_frames.astype(np.int32),
        "stamp_ns": timeline.stamps_ns[observed],
        "task": np.array([metadata.task] * count),
        "seed": np.full(count, -1 if metadata.seed is None else metadata.seed, dtype=np.int64),
    }
    return {name: array[~unlabelled] for name, array in samples.items()}


class _ShardWriter:
    """Collects samples and writes them as shard_NNNN.npz files of shard_size samples."""

    def __init__(self, out: Path, settings: DatasetSettings) -> None:
        self.out = out
        self.shard_size = settings.shard_size
        self.shards: list[dict] = []
        self._pending: list[dict[str, np.ndarray]] = []
        self._pending_count = 0

    def add(self, samples: dict[str, np.ndarray]) -> None:
        self._pending.append(samples)
        self._pending_count += len(samples["primary"])
        while self._pending_count >= self.shard_size:
            self._write(self.shard_size)

    def flush(self) -> None:
        if self._pending_count:
            self._write(self._pending_count)

    def _write(self, count: int) -> None:
        merged = {name: np.concatenate([batch[name] for batch in self._pending]) for name in SHARD_ARRAYS}
        rest = {name: values[count:] for name, values in merged.items()}
        name = f"shard_{len(self.shards):04d}.npz"
        temporary = self.out / f".{name}.partial"
        with open(temporary, "wb") as file:
            np.savez_compressed(file, **{key: values[:count] for key, values in merged.items()})
        os.replace(temporary, self.out / name)
        self.shards.append({"file": name, "samples": count})
        self._pending_count -= count
        self._pending = [rest] if self._pending_count else []


def _manifest(cell, topics, settings, include_failed, shards, reports) -> dict:
    return {
        "format_version": DATASET_FORMAT_VERSION,
        "cell": {"name": cell.name, "file": str(cell.source),
                 "sha256": hashlib.sha256(Path(cell.source).read_bytes()).hexdigest()},
        "cameras": list(topics.cameras),
        "topics": topics.as_dict(),
        "joint_order": list(cell.joint_names),
        "settings": settings.as_dict(),
        "include_failed": include_failed,
        "arrays": SHARD_ARRAYS,
        "samples": sum(shard["samples"] for shard in shards),
        "shards": shards,
        "episodes": [asdict(report) for report in reports if report.skipped is None],
        "skipped": [{"bag": report.bag, "episode": report.episode,
                     "reason": report.skipped} for report in reports if report.skipped],
    }


def _write_json(path: Path, content: dict) -> None:
    temporary = path.with_name(f".{path.name}.partial")
    temporary.write_text(json.dumps(content, indent=2))
    os.replace(temporary, path)


@dataclass(frozen=True, eq=False)
class KeyframeSample:
    """One training sample: the observation at a keyframe's observation frame and the keyframe's action.

    Arm axes are (left, right). Rotations of tool_poses in the cell frame; geometry.se3.pose_from_transform
    gives (position, quaternion x y z w), geometry.rotations.matrix_to_euler the RVT Euler angles.
    """

    points: np.ndarray  # (N, 3) float32, fused cloud in the cell frame, cropped to the workspace
    colors: np.ndarray  # (N, 3) float32 RGB in [0, 1]
    proprioception: np.ndarray  # (12,) float32 joint positions at the observation
    instruction: str
    tool_poses: np.ndarray  # (2, 4, 4) the action: target tool poses in the cell frame
    gripper_closed: np.ndarray  # (2,) bool
    ignore_collisions: np.ndarray  # (2,) bool
    primary: int  # xi: 0 = left arm primary, 1 = right
    role_source: str
    auxiliary_euler_pc_deg: np.ndarray  # (3,) auxiliary rotation relative to the primary, degrees
    auxiliary_pose_pc: np.ndarray  # (4, 4) auxiliary tool pose in the primary's tool frame
    episode: str
    keyframe_index: int
    observation_frame: int
    keyframe_frame: int
    stamp_ns: int
    task: str
    seed: int | None


class KeyframeDataset:
    """The samples of a built dataset, in shard order. Shards are loaded on demand and kept, least
    recently used out first, up to cache_bytes decompressed: training draws samples from every
    shard in random order, and decompressing a shard per draw would cost more than the step."""

    def __init__(self, directory: Path, manifest: dict, cache_bytes: int = 2 << 30) -> None:
        self.directory = directory
        self.manifest = manifest
        self.cache_bytes = cache_bytes
        counts = [shard["samples"] for shard in manifest["shards"]]
        self._starts = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        self._cache: OrderedDict[int, dict[str, np.ndarray]] = OrderedDict()

    def __len__(self) -> int:
        return int(self._starts[-1])

    def __getitem__(self, index: int) -> KeyframeSample:
        """Sample `index`; its arrays are the caller's own (augmenting them in place is safe)."""
        if not -len(self) <= index < len(self):
            raise IndexError(f"sample {index} out of range for a dataset of {len(self)}")
        index %= len(self)
        shard = int(np.searchsorted(self._starts, index, side="right")) - 1
        arrays = self._shard(shard)
        row = index - int(self._starts[shard])
        count = int(arrays["point_count"][row])
        seed = int(arrays["seed"][row])
        return KeyframeSample(
            points=arrays["points"][row, :count].astype(np.float32),
            colors=arrays["colors"][row, :count].astype(np.float32) / 255,
            proprioception=arrays["proprioception"][row].copy(),
            instruction=str(arrays["instruction"][row]),
            tool_poses=arrays["tool_poses"][row].copy(),
            gripper_closed=arrays["gripper_closed"][row].copy(),
            ignore_collisions=arrays["ignore_collisions"][row].copy(),
            primary=int(arrays["primary"][row]),
            role_source=str(arrays["role_source"][row]),
            auxiliary_euler_pc_deg=arrays["auxiliary_euler_pc_deg"][row].copy(),
            auxiliary_pose_pc=arrays["auxiliary_pose_pc"][row].copy(),
            episode=str(arrays["episode"][row]),
            keyframe_index=int(arrays["keyframe_index"][row]),
            observation_frame=int(arrays["observation_frame"][row]),
            keyframe_frame=int(arrays["keyframe_frame"][row]),
            stamp_ns=int(arrays["stamp_ns"][row]),
            task=str(arrays["task"][row]),
            seed=None if seed < 0 else seed,
        )

    def _shard(self, shard: int) -> dict[str, np.ndarray]:
        if shard in self._cache:
            self._cache.move_to_end(shard)
        else:
            entry = self.manifest["shards"][shard]
            path = self.directory / entry["file"]
            try:
                with np.load(path, allow_pickle=False) as file:
                    arrays = {name: file[name] for name in SHARD_ARRAYS}
            except (OSError, KeyError, ValueError, zlib.error) as error:
                raise DatasetError(f"cannot read shard {path}: {error}") from None
            wrong = [name for name, values in arrays.items() if len(values) != entry["samples"]]
            if wrong:
                raise DatasetError(
                    f"shard {path} does not hold the manifest's {entry['samples']} samples in {', '.join(wrong)}")
            self._cache[shard] = arrays
            while len(self._cache) > 1 and sum(_nbytes(cached) for cached in self._cache.values()) > self.cache_bytes:
                self._cache.popitem(last=False)
        return self._cache[shard]


def _nbytes(arrays: dict[str, np.ndarray]) -> int:
    return sum(values.nbytes for values in arrays.values())


def load_dataset(directory: str | Path) -> KeyframeDataset:
    """Open a built dataset; DatasetError when its manifest is missing, malformed or of another version."""
    directory = Path(directory)
    path = directory / MANIFEST_NAME
    try:
        manifest = json.loads(path.read_text())
    except OSError as error:
        raise DatasetError(f"{directory} is not a dataset: cannot read {path}: {error.strerror or error}") from None
    except json.JSONDecodeError as error:
        raise DatasetError(f"{path} is not valid JSON: {error}") from None
    if not isinstance(manifest, dict):
        raise DatasetError(f"{path}: expected a JSON object")
    version = manifest.get("format_version")
    if version != DATASET_FORMAT_VERSION:
        raise DatasetError(
            f"{path}: dataset format version {version!r}, this code reads version {DATASET_FORMAT_VERSION}: "
            "rebuild the dataset"
        )
    shards = manifest.get("shards")
    valid = isinstance(shards, list) and all(
        isinstance(shard, dict) and isinstance(shard.get("file"), str) and isinstance(shard.get("samples"), int)
        and not isinstance(shard.get("samples"), bool) and shard["samples"] >= 0
        for shard in shards
    )
    if not valid:
        raise DatasetError(f"{path}: shards must be a list of {{file, samples}}")
    missing = [shard["file"] for shard in shards if not (directory / shard["file"]).is_file()]
    if missing:
        raise DatasetError(f"{path}: shard file(s) missing: {', '.join(missing)}")
    return KeyframeDataset(directory, manifest)
