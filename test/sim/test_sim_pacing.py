"""sim_node's pacing: rate_factor x real time, slowed to real time (never below) while the chain lags."""

import pytest

from pa_bicoop_ros.sim.pacing import ChainLag, CyclePacing

PERIOD = 0.02


def firings(pacing: CyclePacing, seconds: float, behind) -> int:
    """Cycles run over `seconds` of wall time of timer firings; behind(t) says whether the chain lags."""
    tick = PERIOD / pacing.rate_factor
    times = [index * tick for index in range(round(seconds / tick))]
    return sum(pacing.cycle_due(t, lambda t=t: behind(t)) for t in times)


@pytest.mark.parametrize("rate_factor", [3.0, 30.0])
def test_a_lagging_chain_slows_the_simulator_to_real_time_and_no_further(rate_factor):
    pacing = CyclePacing(rate_factor, PERIOD)
    assert firings(pacing, 1.0, lambda t: False) == round(rate_factor / PERIOD)  # full speed
    slowed = firings(CyclePacing(rate_factor, PERIOD), 1.0, lambda t: True)
    assert slowed == pytest.approx(1.0 / PERIOD, abs=1)  # one control period a control period: real time


def test_the_simulator_speeds_up_again_once_the_chain_caught_up():
    pacing = CyclePacing(10.0, PERIOD)
    cycles = firings(pacing, 2.0, lambda t: t < 1.0)
    assert cycles == pytest.approx(1.0 / PERIOD + 10.0 / PERIOD, abs=2)
    assert pacing.held_cycles == pytest.approx(9.0 / PERIOD, abs=2)


def test_at_real_time_or_slower_the_simulator_never_waits():
    for rate_factor in (1.0, 0.5):
        pacing = CyclePacing(rate_factor, PERIOD)
        asked = []
        assert firings(pacing, 1.0, lambda t: asked.append(t) or True) == round(rate_factor / PERIOD)
        assert pacing.held_cycles == 0 and not asked  # nor is the chain asked about: no work per cycle


def test_the_chain_is_behind_on_a_pending_report_or_late_commands_of_a_motion():
    allowance = 0.1
    assert ChainLag(True, None, None).behind(allowance)
    assert ChainLag(True, "arrived", 0.0).behind(allowance)
    assert ChainLag(False, "moving", 0.15).behind(allowance)
    assert ChainLag(False, "moving", None).behind(allowance)
    assert not ChainLag(False, "moving", 0.05).behind(allowance)
    for silent in ("idle", "arrived", "aborted", "refused", "stopped", None):  # nothing streams: nothing is late
        assert not ChainLag(False, silent, 5.0).behind(allowance)


def test_pacing_refuses_a_rate_it_cannot_keep():
    with pytest.raises(ValueError, match="positive"):
        CyclePacing(0.0, PERIOD)
