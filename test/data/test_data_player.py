"""The player core: order, timing scaled by the rate, filters, remaps, offsets, loops, bad bags."""

import pytest
from rclpy.serialization import serialize_message
from std_msgs.msg import String

from pa_bicoop_ros.data.player import BagError, BagPlayer, PlaybackOptions
from pa_bicoop_ros.data.recorder import EpisodeRecorder

TOPICS = {"/a": "std_msgs/msg/String", "/b": "std_msgs/msg/String"}
SECOND = 1_000_000_000


@pytest.fixture
def bag(tmp_path):
    recorder = EpisodeRecorder(tmp_path, TOPICS)
    recorder.start()
    # /a at 0, 1, 2 s; /b at 0.5, 1.5 s (bag time).
    for index in range(5):
        topic = "/a" if index % 2 == 0 else "/b"
        recorder.on_message(topic, serialize_message(String(data=str(index))), 10 * SECOND + index * SECOND // 2)
    return recorder.stop()


class FakeClock:
    """Time advances only when the player sleeps: timing is checked exactly, without waiting."""

    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now

    def sleep(self, seconds):
        self.now += seconds


def play(bag, **options):
    clock = FakeClock()
    published = []
    player = BagPlayer(bag, PlaybackOptions(**options))
    count = player.play(lambda topic, data, stamp: published.append((topic, data, round(clock() - 100.0, 6))),
                        clock=clock, sleep=clock.sleep)
    assert count == len(published)
    return player, published


def test_plays_every_message_in_order_with_original_timing(bag):
    _, published = play(bag)
    assert [topic for topic, _, _ in published] == ["/a", "/b", "/a", "/b", "/a"]
    assert [t for _, _, t in published] == [0.0, 0.5, 1.0, 1.5, 2.0]
    assert published[1][1] == serialize_message(String(data="1"))


def test_rate_filter_remap_offset_and_loop(bag):
    _, fast = play(bag, rate=2.0)
    assert [t for _, _, t in fast] == [0.0, 0.25, 0.5, 0.75, 1.0]
    player, only_b = play(bag, topics=("/b",), remap={"/b": "/renamed"})
    assert player.topics == {"/renamed": "std_msgs/msg/String"}
    assert [topic for topic, _, _ in only_b] == ["/renamed", "/renamed"]
    _, late = play(bag, start_offset_s=1.0)
    assert [t for _, _, t in late] == [0.0, 0.5, 1.0]
    clock = FakeClock()
    looped = []
    player = BagPlayer(bag, PlaybackOptions(loop=True))
    player.play(lambda *message: looped.append(message), should_stop=lambda: len(looped) >= 12,
                clock=clock, sleep=clock.sleep)
    assert len(looped) == 12


def test_bad_bags_and_options_are_refused(bag, tmp_path):
    with pytest.raises(BagError, match="cannot read bag"):
        BagPlayer(tmp_path / "missing")
    with pytest.raises(BagError, match="has no topic"):
        BagPlayer(bag, PlaybackOptions(topics=("/c",)))
    with pytest.raises(ValueError, match="rate must be positive"):
        PlaybackOptions(rate=0.0)
    mcap = next(bag.glob("*.mcap"))
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    with pytest.raises(BagError):
        play(bag)
