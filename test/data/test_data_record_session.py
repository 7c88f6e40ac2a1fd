"""`pa-bicoop record --session` driven by stdin lines over the simulated cell (sim_node as the driver):
three episodes saved (one a failure), one discarded and recorded again, teach mode through the
driver's service; a resume into the folder with another camera size is refused, nothing recorded."""

import queue
import re
import subprocess
import sys
import threading
import time

import pytest
import yaml
from rosbags.highlevel import AnyReader

from pa_bicoop_ros.data.episodes import EpisodeMetadata, list_episodes, metadata_path
from pa_bicoop_ros.data.session_profile import PROFILE_FILE, SessionProfile

_WAIT_S = 120.0  # for one prompt, on a loaded machine (sim_node compiles its model first)


class Session:
    """A session process whose stdout lines are read as they come and whose stdin takes commands."""

    def __init__(self, out, episodes, log, *options):
        self.process = subprocess.Popen(
            [sys.executable, "-m", "pa_bicoop_ros.cli.main", "record", "--session", "--out", str(out),
             "--episodes", str(episodes), "--task", "lift_tray", "--instruction", "lift the tray",
             "--driver", "sim_node", "--warmup", "600", "--reset-time", "600", *options],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1)
        self.lines: queue.Queue = queue.Queue()
        self.log = log
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.process.stdout:
            self.log.append(line.rstrip("\n"))
            self.lines.put(line)
        self.lines.put(None)

    def expect(self, pattern):
        deadline = time.monotonic() + _WAIT_S
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=1.0)
            except queue.Empty:
                continue
            assert line is not None, f"the session ended before {pattern!r}:\n" + "\n".join(self.log)
            if re.search(pattern, line):
                return line
        raise AssertionError(f"no {pattern!r} in {_WAIT_S} s:\n" + "\n".join(self.log))

    def send(self, line):
        self.process.stdin.write(line + "\n")
        self.process.stdin.flush()

    def finish(self):
        self.process.stdin.close()
        return self.wait()

    def wait(self):
        """The exit code, or AssertionError with the session's output if it does not end."""
        try:
            return self.process.wait(timeout=_WAIT_S)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"the session did not end in {_WAIT_S:g} s:\n" + "\n".join(self.log)) from None


@pytest.fixture
def sessions():
    """Start sessions (Session's arguments); any still running at teardown is killed, so that its
    recorder cannot answer the next test's services."""
    started = []

    def start(*args):
        started.append(Session(*args))
        return started[-1]

    yield start
    for session in started:
        if session.process.poll() is None:
            session.process.kill()
            session.process.wait()


def _record_one(session, name, key, saved_as, settle_s=1.5):
    session.expect(r"get ready")
    session.send("")  # Enter: start now
    session.expect(rf"recording {name}")
    time.sleep(settle_s)  # a few camera frames and joint states in the bag
    session.send(key)
    if saved_as is None:
        session.expect(rf"discarded {name}; it is recorded again")
    else:
        session.expect(rf"saved {name} as {saved_as}")


def test_a_stdin_driven_session_saves_discards_and_refuses_a_changed_camera(sessions, start_node, tmp_path):
    out = tmp_path / "demos"
    sim = start_node("sim_node", task="lift_tray", camera_width=96, camera_height=54, camera_rate_hz=10.0)
    log = []
    session = sessions(out, 3, log)
    _record_one(session, "episode_0000", "", "a success")
    session.expect(r"reset the scene")
    session.send("enter")  # the reset phase ended early
    _record_one(session, "episode_0001", "f", "a failure")
    session.expect(r"reset the scene")
    session.send("")
    _record_one(session, "episode_0002", "left", None)
    session.expect(r"reset the scene")  # the discarded episode's scene is reset too
    session.send("bogus")  # reported, ignored
    session.expect(r"unknown input 'bogus'")
    session.send("")
    _record_one(session, "episode_0002", "right", "a success")
    session.expect(r"session: 3 episode\(s\) saved \(episode_0000, episode_0001, episode_0002\), 1 discarded")
    assert session.finish() == 0, "\n".join(log)

    episodes = list_episodes(out)
    assert [bag.name for bag in episodes] == ["episode_0000", "episode_0001", "episode_0002"]
    assert sorted(path.name for path in out.iterdir()) == [
        "episode_0000", "episode_0000.yaml", "episode_0001", "episode_0001.yaml", "episode_0002",
        "episode_0002.yaml", PROFILE_FILE]
    for bag, success in zip(episodes, (True, False, True)):
        metadata = EpisodeMetadata.read(metadata_path(bag))
        assert (metadata.task, metadata.instruction, metadata.success) == ("lift_tray", "lift the tray", success)
        with AnyReader([bag]) as reader:
            counts = {connection.topic: connection.msgcount for connection in reader.connections}
        assert counts["/camera/color/image_raw"] >= 3 and counts["/joint_states"] >= 10, counts
        assert counts == {topic: count for topic, count in metadata.message_counts.items() if count}
    profile = SessionProfile.read(out)
    assert (profile.cameras["front"].width, profile.cameras["front"].height) == (96, 54)
    assert abs(profile.cameras["front"].rate_hz - 10.0) < 1.0  # the camera's own rate, from its stamps
    assert "teach mode" in "\n".join(log)

    # The same folder, the camera now 128x72: refused before anything is recorded.
    sim.terminate()
    sim.wait(timeout=30)
    start_node("sim_node", task="lift_tray", camera_width=128, camera_height=72, camera_rate_hz=10.0)
    resumed_log = []
    resumed = sessions(out, 1, resumed_log)
    assert resumed.finish() != 0
    text = "\n".join(resumed_log)
    assert "camera front size: 96x54 before, 128x72 now" in text, text
    assert [bag.name for bag in list_episodes(out)] == ["episode_0000", "episode_0001", "episode_0002"]
    assert yaml.safe_load((out / PROFILE_FILE).read_text())["cameras"]["front"]["width"] == 96


def test_the_reset_moves_the_arms_to_the_ready_pose_through_trajectory_node(sessions, start_node, tmp_path):
    start_node("sim_node", task="lift_tray", camera_width=96, camera_height=54, camera_rate_hz=10.0)
    log = []
    session = sessions(tmp_path / "demos", 2, log, "--reset-to-ready")
    _record_one(session, "episode_0000", "", "a success")
    session.expect(r"reset: moving the arms to the ready pose")
    # Started only now: the session waits for it to listen before it sends the ready pose.
    start_node("trajectory_node", use_sim_time="true")
    session.expect(r"reset the scene")  # only once trajectory_node reported the arms arrived
    session.send("")
    _record_one(session, "episode_0001", "", "a success")
    assert session.finish() == 0, "\n".join(log)


def test_ctrl_c_during_an_episode_keeps_it(sessions, start_node, tmp_path):
    import signal

    start_node("sim_node", task="lift_tray", camera_width=96, camera_height=54, camera_rate_hz=10.0)
    log = []
    session = sessions(tmp_path / "demos", 2, log)
    session.expect(r"get ready")
    session.send("")
    session.expect(r"recording episode_0000")
    time.sleep(1.5)
    session.process.send_signal(signal.SIGINT)
    assert session.wait() == 1
    session.expect(r"session interrupted: an open episode is kept")
    (bag,) = list_episodes(tmp_path / "demos")
    assert EpisodeMetadata.read(metadata_path(bag)).success is None  # kept, not judged
    with AnyReader([bag]) as reader:
        assert sum(connection.msgcount for connection in reader.connections) > 10


def test_esc_during_an_episode_asks_and_ends_the_session(sessions, start_node, tmp_path):
    start_node("sim_node", task="lift_tray", camera_width=96, camera_height=54, camera_rate_hz=10.0)
    log = []
    session = sessions(tmp_path / "demos", 3, log)
    session.expect(r"get ready")
    session.send("p")  # the countdown paused: it waits for the key
    session.expect(r"paused")
    session.send("")
    session.expect(r"recording episode_0000")
    time.sleep(1.0)
    session.send("esc")
    session.expect(r"end of session: the episode in progress\?")
    session.send("f")
    session.expect(r"saved episode_0000 as a failure")
    session.expect(r"session: 1 episode\(s\) saved \(episode_0000\), 0 discarded, ended early")
    assert session.finish() == 0, "\n".join(log)
    (bag,) = list_episodes(tmp_path / "demos")
    assert EpisodeMetadata.read(metadata_path(bag)).success is False
