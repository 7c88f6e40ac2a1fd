"""RateMeter: the typical interval rides out a late tick, the rate counts every tick."""

import pytest

from pa_bicoop_ros.hardware.rate_meter import RateMeter


def test_typical_interval_and_rate():
    meter = RateMeter(0.02)
    assert meter.typical_interval_s == 0.02 and meter.rate_hz == 0.0  # nothing measured yet
    for t in (0.0, 0.03, 0.06, 0.15, 0.18):  # three 30 ms intervals and one 90 ms late tick
        meter.tick(t)
    assert meter.typical_interval_s == pytest.approx(0.03)
    assert meter.rate_hz == pytest.approx(4 / 0.18)
    meter.restart()  # a pause (teach mode) is no interval
    meter.tick(5.0)
    meter.tick(5.03)
    assert meter.rate_hz == pytest.approx(5 / 0.21)
    with pytest.raises(ValueError, match="positive number of seconds"):
        RateMeter(0.0)
