"""`pa-bicoop bench node` with the tiny config: every published frame comes back as a keyframe through DDS."""

import argparse

from pa_bicoop_ros.inference.benchmark import node_benchmark


def test_every_frame_gets_its_keyframe_through_real_dds():
    figures = node_benchmark(argparse.Namespace(config="tiny", device=None), frames=10)  # the bench times 30
    assert figures["keyframes"] == figures["frames"] == 10
    assert 0 < figures["latency_ms_median"] <= figures["latency_ms_p90"]
