"""`pa-bicoop sim record`: expert demonstrations of a task, one rosbag2 per episode, through the real stack.

Processes (node_processes.py): sim_node in expert mode, `pa-bicoop record` (the recorder node; its
bags' log times are its wall clock, the messages' header stamps the simulated clock) and
trajectory_node on the simulated clock (use_sim_time). Per episode: the previous trajectory_node
stopped (it holds the previous episode's pose and would plan from it), ~/reset of the simulator,
recorder ~/start, a fresh trajectory_node (it first sees the reset arms; the expert starts once it
reports idle, so each bag begins with a few still seconds), wait for the task status to say done,
recorder ~/stop with the episode's success. Metadata: the recorder writes the YAML beside the bag at
~/stop (success, times, message counts); task, instruction, seed and the expert's recovery detours
are written into it right after, from the simulator's task status (the one way this command sets
them). Process logs go to OUT/logs/. Any process that dies ends the run with an error.
"""

from __future__ import annotations

import signal
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from std_srvs.srv import SetBool, Trigger

from pa_bicoop_ros.cell import CellConfig, load_cell
from pa_bicoop_ros.data.episodes import EpisodeMetadata, metadata_path
from pa_bicoop_ros.data.record_session import cell_topics
from pa_bicoop_ros.orchestration.node_processes import NodeProcesses
from pa_bicoop_ros.orchestration.sim_session import SERVICE_TIMEOUT_S, SimSession
from pa_bicoop_ros.sim.recovery_detours import DetourSettings

_TRAJECTORY_STATUS_TOPIC = "/pa_bicoop/trajectory_status"


@dataclass(frozen=True)
class RecordSettings:
    task: str
    episodes: int
    seed: int
    out: Path
    camera_width: int = 640
    camera_height: int = 360
    camera_rate_hz: float = 10.0
    rate_factor: float = 1.0
    cell: str = ""
    compression: str = ""  # MCAP chunk compression of the bags (data/mcap_storage.COMPRESSIONS)
    episode_timeout_s: float = 600.0  # wall time per episode
    detours: DetourSettings = DetourSettings()  # the expert's recovery detours (none by default)


@dataclass(frozen=True)
class RecordedEpisode:
    bag: Path
    seed: int
    success: bool
    reason: str
    keyframes: int
    sim_duration_s: float
    wall_s: float
    bag_bytes: int
    frames: int  # colour images of the first camera in the bag
    expected_frames: int  # sim duration x camera rate

    def line(self) -> str:
        return (f"{self.bag.name} seed {self.seed}: {'success' if self.success else 'FAILED'} ({self.reason}); "
                f"{self.keyframes} keyframes, {self.sim_duration_s:.1f} s simulated in {self.wall_s:.1f} s, "
                f"bag {self.bag_bytes / 1e6:.1f} MB, {self.frames}/{self.expected_frames} frames")


def recorded_topics(cell: CellConfig) -> list[str]:
    """The recorder's `topics` entries (typed, so nothing waits for discovery): a demonstration's
    topics, and the expert's keyframes and trajectory statuses (the dataset's keyframe labels)."""
    return cell_topics(cell) + ["/pa_bicoop/keyframe:trajectory_msgs/msg/JointTrajectory",
                                f"{_TRAJECTORY_STATUS_TOPIC}:diagnostic_msgs/msg/DiagnosticStatus"]


class RecordingSession(SimSession):
    """The simulator session plus the recorder's start and stop services."""

    def __init__(self, processes: NodeProcesses) -> None:
        super().__init__(processes, "sim_record")

    def _connect(self) -> None:
        self.start = self.node.create_client(Trigger, "/recorder/start")
        self.stop = self.node.create_client(SetBool, "/recorder/stop")

    def start_recording(self) -> Path:
        """The recorder's ~/start: the path of the new episode's bag."""
        return Path(self.call(self.start, Trigger.Request()))

    def stop_recording(self, success: bool) -> None:
        """The recorder's ~/stop, with the episode's success for its metadata."""
        self.call(self.stop, SetBool.Request(data=success))


def record_expert_episodes(settings: RecordSettings, report: Callable[[str], None] = print) -> list[RecordedEpisode]:
    """Record `settings.episodes` expert episodes; `report` gets one line per episode."""
    cell_parameter = {"cell": settings.cell} if settings.cell else {}
    cell = load_cell(settings.cell or None)  # a bad cell file fails here, before any process starts
    topic_entries = recorded_topics(cell)
    color_topic = next(iter(cell.cameras.values())).topics.color
    processes = NodeProcesses(settings.out / "logs")
    observer = None
    # SIGTERM ends the run like Ctrl-C: the node processes are stopped and the open bag closed.
    previous_handler = signal.signal(signal.SIGTERM, _raise_keyboard_interrupt)
    try:
        processes.start_node("sim_node", {
            **cell_parameter, "task": settings.task, "seed": settings.seed, "expert": "true",
            "camera_width": settings.camera_width, "camera_height": settings.camera_height,
            "camera_rate_hz": float(settings.camera_rate_hz), "rate_factor": float(settings.rate_factor),
            "expert_detour_share": float(settings.detours.share),
            "expert_detour_cm": float(settings.detours.noise.position_cm),
            "expert_detour_deg": float(settings.detours.noise.rotation_deg)})
        topics = [argument for topic in topic_entries for argument in ("--topic", topic)]
        compression = ["--compression", settings.compression] if settings.compression else []
        processes.start("recorder", ["-m", "pa_bicoop_ros.cli.main", "record", "--out", str(settings.out),
                                     *compression, *topics])
        observer = RecordingSession(processes)
        # The recorder subscribes to a topic once it sees its publisher; sim_node publishes all but
        # the trajectory status from the start, so the first episode waits for those subscriptions.
        names = [entry.partition(":")[0] for entry in topic_entries]
        simulator_topics = [name for name in names if name != _TRAJECTORY_STATUS_TOPIC]
        observer.wait_for(lambda: all(observer.node.count_subscribers(topic) > 0 for topic in simulator_topics),
                          SERVICE_TIMEOUT_S, "the recorder's subscriptions")
        episodes = []
        for index in range(settings.episodes):
            episodes.append(_record_episode(settings, processes, observer, cell_parameter, color_topic, index))
            report(episodes[-1].line())
        return episodes
    finally:
        if observer is not None:
            observer.close()
        processes.stop_all()
        signal.signal(signal.SIGTERM, previous_handler)


def _raise_keyboard_interrupt(_signal: int, _frame: object) -> None:
    raise KeyboardInterrupt


def _record_episode(settings: RecordSettings, processes: NodeProcesses, observer: RecordingSession,
                    cell_parameter: dict[str, str], color_topic: str, index: int) -> RecordedEpisode:
    """One episode; `color_topic`: the first camera's colour images, whose count is reported."""
    started = time.monotonic()
    if "trajectory_node" in processes.processes:
        processes.stop("trajectory_node")
    observer.reset_simulation()
    episode_number = str(index + 1)  # sim_node counts its resets from 1
    observer.wait_for(lambda: observer.status_is(episode_number, done=False), SERVICE_TIMEOUT_S,
                      f"the task status of episode {episode_number}")
    # Recording starts before the expert can move: it waits for the trajectory node started next.
    bag = observer.start_recording()
    processes.start_node("trajectory_node", {**cell_parameter, "use_sim_time": "true"})
    observer.wait_for(lambda: observer.status_is(episode_number, done=True), settings.episode_timeout_s,
                      f"episode {episode_number} to finish")
    with observer.lock:
        status = dict(observer.task_status)
    success = status["success"] == "true"
    observer.stop_recording(success)
    metadata_file = metadata_path(bag)
    metadata = EpisodeMetadata.read(metadata_file)
    metadata.task, metadata.instruction, metadata.seed = status["task"], status["instruction"], int(status["seed"])
    metadata.detours_ns = [tuple(int(stamp) for stamp in span.split(":")) for span in status["detours_ns"].split()]
    metadata.write(metadata_file)
    sim_duration = float(status["sim_time"])
    return RecordedEpisode(
        bag=bag, seed=int(status["seed"]), success=success, reason=status["reason"], keyframes=int(status["keyframes"]),
        sim_duration_s=sim_duration, wall_s=time.monotonic() - started,
        bag_bytes=sum(path.stat().st_size for path in bag.rglob("*") if path.is_file()),
        frames=metadata.message_counts.get(color_topic, 0),
        expected_frames=round(sim_duration * settings.camera_rate_hz))
