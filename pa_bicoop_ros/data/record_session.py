"""A recording session: N demonstrations one after another, each a warm-up, the episode and a reset.

    warm-up  "episode k/N starts in S s": Enter starts at once, p pauses the countdown, Esc ends
    episode  the arms go limp (the driver's teach mode) and the recorder records; Enter / right
             arrow saves it as a success, f as a failure, left arrow discards it (the same number is
             recorded again), p pauses the time limit, Esc ends the session after asking whether to
             keep the episode; at the optional time limit it is saved, its success not judged
    reset    the arms hold where they are (teach mode off) and, optionally, move to the ready pose;
             "reset the scene": the next warm-up follows after S s or at Enter

The session runs over a `SessionCell` (the rig, the simulator: nodes/record_session_node.py) and
`SessionKeys` (data/session_keys.py), and shows its progress through `SessionDisplay`: one status
line with the episode, the phase, the elapsed time, each topic's rate against the expected rate and
the disk use. Before the first episode it checks the folder (data/session_profile.py): numbering
resumes after the episodes there, and a folder recorded differently is refused.
"""

from __future__ import annotations

import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, TextIO

from pa_bicoop_ros.cell import CellConfig
from pa_bicoop_ros.data.episodes import EpisodeMetadata, list_episodes, next_episode_path
from pa_bicoop_ros.data.recorder import RecorderStatus
from pa_bicoop_ros.data.session_keys import Key, SessionKeys
from pa_bicoop_ros.data.session_profile import SessionProfile, check_folder

_TICK_S = 0.25  # how often the status line is refreshed and the phases' clocks are checked


@dataclass(frozen=True)
class SessionSettings:
    out: Path
    episodes: int
    task: str = ""
    instruction: str = ""
    warmup_s: float = 3.0
    episode_time_s: float = 0.0  # 0: no limit
    reset_s: float = 10.0
    teach_mode: bool = True
    reset_to_ready: bool = False

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise ValueError(f"episodes must be at least 1, got {self.episodes}")
        for name in ("warmup_s", "episode_time_s", "reset_s"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must not be negative, got {getattr(self, name)}")


def cell_topics(cell: CellConfig, joint_states: str = "/joint_states", instruction: str = "/instruction") -> list[str]:
    """What a demonstration needs recorded: each camera's colour, depth and info, joints, instruction."""
    topics = []
    for camera in cell.cameras.values():
        topics += [f"{camera.topics.color}:sensor_msgs/msg/Image", f"{camera.topics.depth}:sensor_msgs/msg/Image",
                   f"{camera.topics.camera_info}:sensor_msgs/msg/CameraInfo"]
    return topics + [f"{joint_states}:sensor_msgs/msg/JointState", f"{instruction}:std_msgs/msg/String"]


class SessionCell(Protocol):
    """What a session needs of the rig."""

    def profile(self) -> SessionProfile: ...  # measured now: waits for every camera
    def expected_rates(self) -> dict[str, float]: ...  # topic -> Hz, for the status line
    def start_episode(self, metadata: EpisodeMetadata) -> Path: ...
    def stop_episode(self, success: bool | None, notes: str) -> Path: ...
    def discard_episode(self) -> Path: ...
    def set_teach_mode(self, enabled: bool) -> None: ...
    def move_to_ready(self) -> None: ...
    def status(self) -> RecorderStatus: ...


class SessionDisplay:
    """Lines for what happens, one status line refreshed in place (a terminal) or every few
    seconds (a pipe, so a log stays readable)."""

    PIPE_STATUS_PERIOD_S = 2.0

    def __init__(self, stream: TextIO = sys.stdout, terminal: bool | None = None) -> None:
        self.stream = stream
        self.terminal = stream.isatty() if terminal is None else terminal
        self._status_shown = False
        self._last_pipe_status = 0.0

    def say(self, text: str) -> None:
        if self._status_shown:
            self.stream.write("\r\x1b[K")
            self._status_shown = False
        self.stream.write(text + "\n")
        self.stream.flush()

    def status(self, text: str) -> None:
        if self.terminal:
            self.stream.write("\r\x1b[K" + text)
            self._status_shown = True
        elif time.monotonic() - self._last_pipe_status >= self.PIPE_STATUS_PERIOD_S:
            self._last_pipe_status = time.monotonic()
            self.stream.write("  " + text + "\n")
        self.stream.flush()


@dataclass
class SessionResult:
    saved: list[Path]
    discarded: int
    ended_early: bool


class RecordingSession:
    def __init__(self, settings: SessionSettings, cell: SessionCell, keys: SessionKeys,
                 display: SessionDisplay) -> None:
        self.settings, self.cell, self.keys, self.display = settings, cell, keys, display
        self._rates: tuple[float, RecorderStatus] | None = None
        self._ended = False  # Esc or the end of input

    def run(self) -> SessionResult:
        settings, out = self.settings, self.settings.out
        self.display.say(f"session: measuring the topics and cameras before {out} is touched ...")
        profile = self.cell.profile()
        existing = list_episodes(out) if out.is_dir() else []
        check_folder(out, profile, bool(existing))
        first = next_episode_path(out).name
        self.display.say(f"session: {settings.episodes} episode(s) of {settings.task or 'no task'} into {out}"
                         + (f", resuming after {len(existing)} episode(s) there" if existing else "")
                         + f"; the first is {first}")
        result = SessionResult([], 0, False)
        while len(result.saved) < settings.episodes:
            number = len(result.saved) + 1
            if not self._countdown(f"episode {number}/{settings.episodes}: get ready", settings.warmup_s,
                                   "Enter: start now, p: pause, Esc: end the session"):
                result.ended_early = True
                break
            saved = self._record_episode(number)
            if saved is None:
                result.discarded += 1
            else:
                result.saved.append(saved)
            if self._ended or len(result.saved) == settings.episodes:
                result.ended_early = self._ended and len(result.saved) < settings.episodes
                break
            if settings.reset_to_ready:
                self.display.say("reset: moving the arms to the ready pose ...")
                self.cell.move_to_ready()
            if not self._countdown("reset the scene", settings.reset_s,
                                   "Enter: next episode now, p: pause, Esc: end the session"):
                result.ended_early = True
                break
        self.display.say(f"session: {len(result.saved)} episode(s) saved ({', '.join(p.name for p in result.saved)}"
                         f"), {result.discarded} discarded" + (", ended early" if result.ended_early else ""))
        return result

    def _countdown(self, what: str, duration_s: float, keys: str) -> bool:
        """A timed phase: True when it ran out or Enter cut it short, False when the session ends."""
        self.display.say(f"{what}: {duration_s:g} s ({keys})")
        remaining, paused = duration_s, False
        while remaining > 0 or paused:
            started = time.monotonic()
            key = self.keys.next(min(_TICK_S, remaining) if not paused else _TICK_S)
            if not paused:
                remaining -= time.monotonic() - started
            if key is Key.SAVE:
                return True
            if key in (Key.END, Key.EOF):
                self._ended = True
                return False
            if key is Key.PAUSE:
                paused = not paused
                self.display.say("paused (p: go on)" if paused else "going on")
            self.display.status(f"{what}: {'paused' if paused else f'{max(remaining, 0):.0f} s'}")
        return True

    def _record_episode(self, number: int) -> Path | None:
        """One episode: its path when saved, None when discarded."""
        settings = self.settings
        if settings.teach_mode:
            self.cell.set_teach_mode(True)
        episode = self.cell.start_episode(EpisodeMetadata(task=settings.task, instruction=settings.instruction))
        self.display.say(f"recording {episode.name} ({number}/{settings.episodes})"
                         + (" - arms in teach mode" if settings.teach_mode else "")
                         + ": Enter/right: save, f: failure, left: discard, p: pause, Esc: end")
        started, elapsed, paused = time.monotonic(), 0.0, False
        self._rates = (started, self.cell.status())
        decision: tuple[bool | None, str] | None = None
        while decision is None:
            tick = time.monotonic()
            key = self.keys.next(_TICK_S)
            if not paused:
                elapsed += time.monotonic() - tick
            if key is Key.SAVE:
                decision = (True, "")
            elif key is Key.FAIL:
                decision = (False, "")
            elif key is Key.DISCARD:
                decision = (None, "discard")
            elif key is Key.PAUSE:
                paused = not paused
                self.display.say("time limit paused (p: go on); still recording" if paused else "going on")
            elif key in (Key.END, Key.EOF):
                self._ended = True
                decision = self._ask_at_end(key)
            elif settings.episode_time_s and elapsed >= settings.episode_time_s:
                decision = (None, "time limit")
            self.display.status(self._status_line(episode, time.monotonic() - started))
        if settings.teach_mode:
            self.cell.set_teach_mode(False)
        success, notes = decision
        if notes == "discard":
            self.cell.discard_episode()
            self.display.say(f"discarded {episode.name}" + ("" if self._ended else "; it is recorded again"))
            return None
        saved = self.cell.stop_episode(success, notes)
        judged = {True: "a success", False: "a failure", None: "not judged"}[success]
        self.display.say(f"saved {saved.name} as {judged}" + (f" ({notes})" if notes else "")
                         + f", {time.monotonic() - started:.1f} s")
        return saved

    def _ask_at_end(self, key: Key) -> tuple[bool | None, str]:
        """Ending during an episode: keep it (as a success or failure) or discard it."""
        if key is Key.EOF:
            return None, "session ended by the end of input"
        self.display.say("end of session: the episode in progress? Enter: save as a success, f: as a failure, "
                         "left: discard")
        while True:
            answer = self.keys.next(3600.0)
            if answer is Key.SAVE:
                return True, ""
            if answer is Key.FAIL:
                return False, ""
            if answer is Key.DISCARD:
                return None, "discard"
            if answer is Key.EOF:
                return None, "session ended by the end of input"

    def _status_line(self, episode: Path, elapsed_s: float) -> str:
        now, status = time.monotonic(), self.cell.status()
        since, before = self._rates
        rates = []
        if now - since >= 1.0:
            self._rates = (now, status)
        expected = self.cell.expected_rates()
        for topic, counts in status.topics.items():
            previous = before.topics.get(topic)
            rate = (counts.received - previous.received) / (now - since) if previous and now > since else 0.0
            target = expected.get(topic)
            drop = f" {counts.dropped} DROPPED" if counts.dropped else ""
            rates.append(f"{'/'.join(topic.split('/')[-2:])} {rate:.0f}"
                         + (f"/{target:.0f}" if target else "") + f" Hz{drop}")
        size = sum(path.stat().st_size for path in episode.rglob("*") if path.is_file()) if episode.exists() else 0
        free = shutil.disk_usage(self.settings.out).free
        limit = f"/{self.settings.episode_time_s:g}" if self.settings.episode_time_s else ""
        return (f"{episode.name} {elapsed_s:.0f}{limit} s | " + " | ".join(rates)
                + f" | {size / 1e6:.0f} MB, {free / 1e9:.0f} GB free")
