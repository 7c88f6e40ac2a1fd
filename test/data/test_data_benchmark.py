"""A two-second run of `pa-bicoop bench record`: the figures add up and the recorder keeps every message."""

import argparse

from pa_bicoop_ros.data.benchmark import IMAGE_RATE_HZ, JOINT_RATE_HZ, record_benchmark


def test_short_record_benchmark_counts_every_published_message():
    figures = record_benchmark(argparse.Namespace(duration=2.0))
    expected = 2.0 * (2 * IMAGE_RATE_HZ + JOINT_RATE_HZ)
    assert 0.9 * expected <= figures["published"] <= expected + 3
    assert figures["lost"] == figures["published"] - figures["recorded"]
    # Reliable streams with a second of history: nothing may be lost even on a loaded machine.
    assert figures["lost"] == 0, figures
