"""A folder of recorded episodes -> a LeRobot dataset (format v2.1), for LeRobot's own policies.

The layout (one file per episode, chunks of 1000 episodes):

    meta/info.json               codebase_version, fps, totals, path templates, every feature's
                                 dtype, shape and names
    meta/tasks.jsonl             {"task_index", "task"}: the episodes' instructions
    meta/episodes.jsonl          {"episode_index", "tasks", "length", "source_episode"}
    meta/episodes_stats.jsonl    per episode and feature: min, max, mean, std, count
    data/chunk-000/episode_000000.parquet
    videos/chunk-000/observation.images.<camera>/episode_000000.mp4

One row per aligned frame (data/bag_observations.py, as `dataset build` and `dataset show` read
it: the reference camera's rate): observation.state is both arms' 12 joint positions in cell order
(names from the cell file); action is the next frame's joint positions, because a recording holds
no teleoperation command, only where the arms went (the last frame repeats its own);
observation.images.<camera> is the colour image, one mp4 per camera and episode (yuv420p);
timestamp is frame_index / fps (what LeRobot's loader expects); keyframe marks the frames where
keyframe discovery (data/keyframe_discovery.py) finds one and primary_arm is the primary arm (0
left, 1 right, data/roles.py) of the keyframe a frame leads to. Depth is not exported.

Refused, with nothing written: a folder without episodes, unfinished bags (`pa-bicoop bag recover`
first), an episode that cannot be aligned, a camera whose image size changes within or between
episodes, or episodes recorded at different frame rates. Failed episodes (metadata success: false)
are left out unless asked for. The dataset is written beside OUT and renamed to OUT when complete.
"""

from __future__ import annotations

import json
import math
import shutil
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path

import numpy as np

from pa_bicoop_ros.cell import ARM_SIDES, CellConfig
from pa_bicoop_ros.data.bag_observations import ObservationTopics, read_camera_frames
from pa_bicoop_ros.data.bag_recovery import unfinished_bags
from pa_bicoop_ros.data.episode_view import EpisodeView, read_episode_view
from pa_bicoop_ros.data.episodes import EpisodeMetadata, list_episodes, metadata_path
from pa_bicoop_ros.errors import InputError
from pa_bicoop_ros.messages.joint_state import cell_joint_names

CODEBASE_VERSION = "v2.1"
CHUNK_SIZE = 1000
DATA_PATH = "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet"
VIDEO_PATH = "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4"
# Encoders tried in order; av's wheels carry at least one. Value: the codec name a reader reports.
VIDEO_CODECS = {"libx264": "h264", "libopenh264": "h264", "mpeg4": "mpeg4"}
# Colour and depth images of this many bytes at most are read from a bag at once.
_BATCH_BYTES = 1 << 30


class LeRobotExportError(InputError):
    """The folder cannot be exported as asked; nothing was written."""


@dataclass
class ExportSummary:
    out: Path
    fps: int
    codec: str
    exported: list[tuple[Path, int]] = field(default_factory=list)  # (bag, frames)
    left_out: list[tuple[Path, str]] = field(default_factory=list)  # (bag, why)
    tasks: list[str] = field(default_factory=list)

    @property
    def frames(self) -> int:
        return sum(frames for _, frames in self.exported)


@dataclass(eq=False)
class _Episode:
    view: EpisodeView
    task: str
    fps: int
    sizes: dict[str, tuple[int, int]]  # camera -> (width, height)


def video_key(camera: str) -> str:
    return f"observation.images.{camera}"


def export_lerobot(directory: Path, out: Path, cell: CellConfig, topics: ObservationTopics,
                   include_failures: bool = False) -> ExportSummary:
    """Write the LeRobot dataset of `directory`'s episodes to `out` (new, or an empty folder)."""
    directory, out = Path(directory), Path(out)
    _require_packages()
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise LeRobotExportError(f"--out {out} exists and is not an empty folder; nothing written")
    episodes, left_out = _read_episodes(directory, cell, topics, include_failures)
    codec = _video_codec()
    summary = ExportSummary(out, episodes[0].fps, codec, left_out=left_out)
    partial = out.with_name(f".{out.name}.partial")
    shutil.rmtree(partial, ignore_errors=True)
    try:
        _write_dataset(partial, episodes, cell, topics, summary)
        if out.exists():
            out.rmdir()
        partial.rename(out)
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise
    return summary


def _require_packages() -> None:
    try:
        import av  # noqa: F401
        import pyarrow  # noqa: F401
    except ImportError as error:
        raise LeRobotExportError(f"the LeRobot export needs pyarrow and av ({error}): "
                                 "pip install 'pa_bicoop_ros[lerobot]', or install requirements.lock") from None


def _read_episodes(directory: Path, cell: CellConfig, topics: ObservationTopics,
                   include_failures: bool) -> tuple[list[_Episode], list[tuple[Path, str]]]:
    """Pass one over every episode: aligned, judged, and the same sizes and rate throughout."""
    if not directory.is_dir():
        raise LeRobotExportError(f"{directory} is not a folder of episodes")
    unfinished = unfinished_bags(directory)
    if unfinished:
        raise LeRobotExportError(f"{directory}: unfinished episode(s) {', '.join(bag.name for bag in unfinished)}: "
                                 f"`pa-bicoop bag recover {directory}` first; nothing written")
    bags = list_episodes(directory)
    if not bags:
        raise LeRobotExportError(f"{directory} holds no episodes (episode_NNNN folders); nothing written")
    episodes, left_out = [], []
    for bag in bags:
        sidecar = metadata_path(bag)
        metadata = EpisodeMetadata.read(sidecar) if sidecar.exists() else EpisodeMetadata()
        if metadata.success is False and not include_failures:
            left_out.append((bag, "a failure (--include-failures keeps it)"))
            continue
        try:
            view = read_episode_view(bag, cell, topics)
        except (InputError, ValueError) as error:
            raise LeRobotExportError(f"{bag.name}: {error}; nothing written") from None
        episodes.append(_Episode(view, _task_of(view), _frame_rate(view), _camera_sizes(view)))
    if not episodes:
        raise LeRobotExportError(f"{directory}: all {len(bags)} episode(s) are failures "
                                 "(--include-failures exports them); nothing written")
    first = episodes[0]
    for episode in episodes[1:]:
        for camera, size in episode.sizes.items():
            if size != first.sizes[camera]:
                raise LeRobotExportError(
                    f"{episode.view.bag.name}: camera {camera} is {_size_text(size)}, {first.view.bag.name}'s "
                    f"{_size_text(first.sizes[camera])}: a dataset has one size per camera; nothing written")
        if episode.fps != first.fps:
            raise LeRobotExportError(f"{episode.view.bag.name} was recorded at {episode.fps} frames/s, "
                                     f"{first.view.bag.name} at {first.fps}: a dataset has one rate; nothing written")
    return episodes, left_out


def _task_of(view: EpisodeView) -> str:
    """The instruction (the sidecar's, else the bag's), else the task name."""
    task = view.metadata.instruction or view.timeline.instruction or view.metadata.task
    if not task:
        raise LeRobotExportError(f"{view.bag.name} has no instruction nor task name; nothing written")
    return task


def _frame_rate(view: EpisodeView) -> int:
    """Frames per second of the aligned frames, to the nearest whole number (LeRobot's fps is one)."""
    return max(1, round(1e9 / float(np.median(np.diff(view.timeline.stamps_ns)))))


def _camera_sizes(view: EpisodeView) -> dict[str, tuple[int, int]]:
    sizes = {}
    for camera, intrinsics in view.timeline.intrinsics.items():
        seen = sorted({(each.width, each.height) for each in intrinsics})
        if len(seen) != 1:
            raise LeRobotExportError(f"{view.bag.name}: camera {camera} changes size within the episode "
                                     f"({', '.join(map(_size_text, seen))}); nothing written")
        if seen[0][0] % 2 or seen[0][1] % 2:
            raise LeRobotExportError(f"{view.bag.name}: camera {camera} is {_size_text(seen[0])}; yuv420p video "
                                     "needs an even width and height; nothing written")
        sizes[camera] = seen[0]
    return sizes


def _size_text(size: tuple[int, int]) -> str:
    return f"{size[0]}x{size[1]}"


def _video_codec() -> str:
    import av

    for codec in VIDEO_CODECS:
        try:
            av.Codec(codec, "w")
            return codec
        except av.codec.codec.UnknownCodecError:
            continue
    raise LeRobotExportError(f"this av build has none of the encoders {', '.join(VIDEO_CODECS)}")


def _write_dataset(root: Path, episodes: list[_Episode], cell: CellConfig, topics: ObservationTopics,
                   summary: ExportSummary) -> None:
    tasks: dict[str, int] = {}
    episode_lines, stats_lines = [], []
    index = 0
    for episode_index, episode in enumerate(episodes):
        task_index = tasks.setdefault(episode.task, len(tasks))
        columns = _frame_columns(episode, episode_index, task_index, index, summary.fps)
        chunk = episode_index // CHUNK_SIZE
        parquet = root / DATA_PATH.format(episode_chunk=chunk, episode_index=episode_index)
        _write_parquet(parquet, columns)
        stats = {name: _stats(np.asarray(values, dtype=np.float64).reshape(len(values), -1))
                 for name, values in columns.items()}
        paths = {video_key(camera): root / VIDEO_PATH.format(episode_chunk=chunk, video_key=video_key(camera),
                                                             episode_index=episode_index)
                 for camera in topics.cameras}
        stats.update(_write_videos(episode, paths, cell, topics, summary.fps, summary.codec))
        length = len(episode.view.times_s)
        episode_lines.append({"episode_index": episode_index, "tasks": [episode.task], "length": length,
                              "source_episode": episode.view.bag.name})
        stats_lines.append({"episode_index": episode_index, "stats": stats})
        index += length
        summary.exported.append((episode.view.bag, length))
    summary.tasks = list(tasks)
    meta = root / "meta"
    _write_jsonl(meta / "tasks.jsonl", [{"task_index": i, "task": task} for task, i in tasks.items()])
    _write_jsonl(meta / "episodes.jsonl", episode_lines)
    _write_jsonl(meta / "episodes_stats.jsonl", stats_lines)
    info = _info(episodes, cell, summary.fps, summary.codec, total_frames=index, total_tasks=len(tasks))
    (meta / "info.json").write_text(json.dumps(info, indent=4) + "\n")


def _frame_columns(episode: _Episode, episode_index: int, task_index: int, first_index: int,
                   fps: int) -> dict[str, np.ndarray]:
    view = episode.view
    n = len(view.times_s)
    state = view.positions.astype(np.float32)
    action = np.concatenate([state[1:], state[-1:]])  # where the arms went next; the last frame holds
    frame_index = np.arange(n, dtype=np.int64)
    keyframe_frames = np.array([keyframe.frame for keyframe in view.keyframes])
    # The keyframe each frame leads to: the first at or after it (every episode ends in one).
    upcoming = np.minimum(np.searchsorted(keyframe_frames, frame_index), len(keyframe_frames) - 1)
    return {
        "observation.state": state,
        "action": action,
        "timestamp": (frame_index / fps).astype(np.float32),
        "frame_index": frame_index,
        "episode_index": np.full(n, episode_index, dtype=np.int64),
        "index": first_index + frame_index,
        "task_index": np.full(n, task_index, dtype=np.int64),
        "keyframe": np.isin(frame_index, keyframe_frames),
        "primary_arm": np.asarray(view.primary, dtype=np.int64)[upcoming],
    }


def _write_parquet(path: Path, columns: dict[str, np.ndarray]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    arrays = {}
    for name, values in columns.items():
        if values.ndim == 2:  # a vector per frame: a fixed-size list, as LeRobot's own files hold it
            arrays[name] = pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1)), values.shape[1])
        else:
            arrays[name] = pa.array(values)
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.table(arrays), path)


def _write_videos(episode: _Episode, paths: dict[str, Path], cell: CellConfig, topics: ObservationTopics,
                  fps: int, codec: str) -> dict[str, dict]:
    """Encode each camera's colour frames; returns their per-channel stats (0..1, shape (3, 1, 1))."""
    import av

    view = episode.view
    frame_bytes = sum(width * height * 7 for width, height in episode.sizes.values())  # rgb8 + 32-bit depth
    batch = max(1, _BATCH_BYTES // frame_bytes)
    containers, streams, sums = {}, {}, {}
    try:
        for camera in topics.cameras:
            path = paths[video_key(camera)]
            path.parent.mkdir(parents=True, exist_ok=True)
            container = containers[camera] = av.open(str(path), "w")
            stream = streams[camera] = container.add_stream(codec, rate=fps)
            stream.width, stream.height = episode.sizes[camera]
            stream.pix_fmt = "yuv420p"
            stream.time_base = Fraction(1, fps)
            if codec == "libx264":
                stream.options = {"crf": "18"}
            elif codec == "mpeg4":
                stream.options = {"qscale": "2"}
            sums[camera] = _ChannelStats()
        n = len(view.times_s)
        for start in range(0, n, batch):
            frames = list(range(start, min(start + batch, n)))
            for frame, cameras in zip(frames, read_camera_frames(view.timeline, frames, cell, topics)):
                for camera, image in zip(topics.cameras, cameras):
                    rgb = np.ascontiguousarray(image.rgb, dtype=np.uint8)
                    sums[camera].add(rgb)
                    video_frame = av.VideoFrame.from_ndarray(rgb, format="rgb24")
                    video_frame.pts = frame
                    containers[camera].mux(streams[camera].encode(video_frame))
        for camera in topics.cameras:
            containers[camera].mux(streams[camera].encode())
    finally:
        for container in containers.values():
            container.close()
    return {video_key(camera): sums[camera].as_dict() for camera in topics.cameras}


class _ChannelStats:
    """Running per-channel min, max, mean and std of uint8 RGB images, in 0..1 as LeRobot keeps them."""

    def __init__(self) -> None:
        self.count, self.pixels = 0, 0
        self.total, self.squares = np.zeros(3), np.zeros(3)
        self.low, self.high = np.full(3, 255.0), np.zeros(3)

    def add(self, rgb: np.ndarray) -> None:
        values = rgb.reshape(-1, 3).astype(np.float64) / 255.0
        self.count += 1
        self.pixels += len(values)
        self.total += values.sum(0)
        self.squares += (values * values).sum(0)
        self.low = np.minimum(self.low, values.min(0))
        self.high = np.maximum(self.high, values.max(0))

    def as_dict(self) -> dict:
        mean = self.total / self.pixels
        std = np.sqrt(np.maximum(self.squares / self.pixels - mean * mean, 0.0))

        def per_channel(values: np.ndarray) -> list:
            return [[[float(value)]] for value in values]

        return {"min": per_channel(self.low), "max": per_channel(self.high), "mean": per_channel(mean),
                "std": per_channel(std), "count": [self.count]}


def _stats(values: np.ndarray) -> dict:
    """min, max, mean, std per dimension of (n, d) values, and the count of frames."""
    return {"min": values.min(0).tolist(), "max": values.max(0).tolist(), "mean": values.mean(0).tolist(),
            "std": values.std(0).tolist(), "count": [len(values)]}


def _info(episodes: list[_Episode], cell: CellConfig, fps: int, codec: str, total_frames: int,
          total_tasks: int) -> dict:
    names = [name for side in ARM_SIDES for name in cell_joint_names(cell)[side]]
    joints = {"dtype": "float32", "shape": [len(names)], "names": names}
    scalar = {"shape": [1], "names": None}
    features = {"observation.state": joints, "action": dict(joints)}
    for camera, (width, height) in episodes[0].sizes.items():
        features[video_key(camera)] = {
            "dtype": "video", "shape": [height, width, 3], "names": ["height", "width", "channels"],
            "info": {"video.fps": float(fps), "video.height": height, "video.width": width, "video.channels": 3,
                     "video.codec": VIDEO_CODECS[codec], "video.pix_fmt": "yuv420p", "video.is_depth_map": False,
                     "has_audio": False},
        }
    features.update({
        "timestamp": {"dtype": "float32", **scalar},
        "frame_index": {"dtype": "int64", **scalar},
        "episode_index": {"dtype": "int64", **scalar},
        "index": {"dtype": "int64", **scalar},
        "task_index": {"dtype": "int64", **scalar},
        "keyframe": {"dtype": "bool", **scalar},
        "primary_arm": {"dtype": "int64", **scalar},  # an index into ARM_SIDES: 0 left, 1 right
    })
    count = len(episodes)
    return {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": cell.name,
        "total_episodes": count,
        "total_frames": total_frames,
        "total_tasks": total_tasks,
        "total_videos": count * len(episodes[0].sizes),
        "total_chunks": math.ceil(count / CHUNK_SIZE),
        "chunks_size": CHUNK_SIZE,
        "fps": fps,
        "splits": {"train": f"0:{count}"},
        "data_path": DATA_PATH,
        "video_path": VIDEO_PATH,
        "features": features,
    }


def _write_jsonl(path: Path, lines: list[dict]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(json.dumps(line) + "\n" for line in lines))
