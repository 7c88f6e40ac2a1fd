"""The driver core on simulated servo buses: it follows trajectories, and nothing unsafe reaches a bus."""

import numpy as np
import pytest

from pa_bicoop_ros.cell import load_cell
from pa_bicoop_ros.control.trajectory import CellTrajectoryPlanner, MotionState
from pa_bicoop_ros.control.safety import SafetyLayer, SafetyReason, VerdictKind
from pa_bicoop_ros.hardware import DofbotArm, SimulatedServoBus
from pa_bicoop_ros.hardware import dofbot_protocol as protocol
from pa_bicoop_ros.hardware.bimanual_driver import BimanualDriver
from pa_bicoop_ros.hardware.bus_timing import BusTiming
from pa_bicoop_ros.hardware.simulated_bus import SteppedClock
from pa_bicoop_ros.kinematics.cell_model import CellKinematics

PERIOD = 0.02


class RecordingBus(SimulatedServoBus):
    """A simulated bus that also remembers every write, to prove what did (not) go out."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.writes = []

    def write(self, transaction):
        self.writes.append(transaction)
        super().write(transaction)


@pytest.fixture
def rig():
    cell = load_cell()
    clock = SteppedClock()
    buses = {side: RecordingBus(time_constant_s=0.03, clock=clock) for side in ("left", "right")}
    arms = {side: DofbotArm.from_arm_config(buses[side], cell.arms[side]) for side in buses}
    driver = BimanualDriver(arms, SafetyLayer(cell, CellKinematics(cell)))
    return cell, clock, buses, driver


def run(driver, clock, seconds):
    cycles = []
    end = clock.now + seconds
    while clock.now < end - 1e-9:
        cycles.append(driver.cycle(clock.now))
        clock.now += PERIOD
    return cycles


def minimum_jerk(start, goal, times, duration):
    """Positions (n, 6) at times (n,) of the minimum-jerk motion from start to goal over `duration`,
    held at its ends outside it."""
    phase = np.clip(np.asarray(times) / duration, 0.0, 1.0)
    return start + (10 * phase**3 - 15 * phase**4 + 6 * phase**5)[:, None] * (goal - start)


def test_followed_trajectory_is_tracked_by_the_servos(rig):
    cell, clock, buses, driver = rig
    run(driver, clock, 0.1)  # joint states flowing before any command
    start = driver.read(clock.now)
    goal = start[:6] + np.radians([20.0, 15.0, -10.0, 10.0, 30.0, 20.0])
    # Densely sampled minimum-jerk motion (as trajectory_node publishes): smooth within every limit.
    times = np.arange(1, 151) * PERIOD
    positions = minimum_jerk(start[:6], goal, times, times[-1])
    driver.follow_trajectory("left", times, positions, clock.now)
    cycles = run(driver, clock, 3.5)
    refused = [cycle.verdict.message for cycle in cycles if not cycle.verdict.accepted]
    assert not refused, refused[0]
    # Quantised servo read-back within half a degree of the goal; the right arm kept still.
    np.testing.assert_allclose(cycles[-1].measured[:6], goal, atol=np.radians(0.5))
    np.testing.assert_allclose(cycles[-1].measured[6:], start[6:], atol=np.radians(0.5))
    # Tracking during the motion: never far behind the interpolated reference.
    midway = cycles[len(cycles) // 2]
    assert np.max(np.abs(midway.measured[:6] - midway.verdict.target[:6])) < np.radians(3.0)


def test_a_followed_trajectory_is_never_refused_for_late_cycles(rig):
    """A loaded machine: half the cycles come up to 18 ms late, and the next one on its tick, a few
    ms after. Judged at those instants, the dense minimum-jerk trajectory is never refused (joined
    by straight lines, it was: hundreds of rad/s^3 over a few ms), and the arm gets to its goal."""
    cell, clock, buses, driver = rig
    run(driver, clock, 0.1)
    start = driver.read(clock.now)
    goal = start[:6] + np.radians([15.0, 20.0, -10.0, 10.0, 25.0, 0.0])
    times = np.arange(1, 126) * PERIOD
    driver.follow_trajectory("left", times, minimum_jerk(start[:6], goal, times, times[-1]), clock.now)
    rng = np.random.default_rng(7)
    ticks = clock.now + np.arange(1, 176) * PERIOD
    cycles = []
    for tick in ticks:
        clock.now = tick + (rng.uniform(0.0, 0.018) if rng.random() < 0.5 else 0.0)
        cycles.append(driver.cycle(clock.now))
    refused = [cycle.verdict.message for cycle in cycles if not cycle.verdict.accepted]
    assert not refused, refused[0]
    np.testing.assert_allclose(cycles[-1].measured[:6], goal, atol=np.radians(0.5))


def test_unsafe_streamed_command_never_reaches_a_bus(rig):
    cell, clock, buses, driver = rig
    run(driver, clock, 0.1)
    here = driver.read(clock.now)
    writes_before = {side: len(bus.writes) for side, bus in buses.items()}
    bad = here.copy()
    bad[1] = np.nan
    driver.set_joint_command(bad, clock.now)
    cycle = driver.cycle(clock.now)
    assert cycle.verdict.kind is VerdictKind.REFUSED and cycle.verdict.reason is SafetyReason.NON_FINITE
    # What did go out is the hold position, never the NaN command.
    for side, bus in buses.items():
        for write in bus.writes[writes_before[side]:]:
            assert all(np.isfinite(b) for b in write.data)
    jump = here.copy()
    jump[0] += 0.5  # one cycle, far beyond the step limit
    driver.set_joint_command(jump, clock.now)
    cycle = driver.cycle(clock.now)
    assert cycle.verdict.reason is SafetyReason.STEP_LIMIT
    np.testing.assert_allclose(driver.read(clock.now)[0], here[0], atol=np.radians(0.5))


def test_stale_stream_holds_and_estop_stops(rig):
    cell, clock, buses, driver = rig
    run(driver, clock, 0.1)
    driver.set_joint_command(driver.read(clock.now), clock.now)
    assert driver.cycle(clock.now).verdict.accepted
    clock.now += 0.5  # the trajectory node went silent
    assert driver.cycle(clock.now).verdict.reason is SafetyReason.NO_FRESH_COMMAND
    driver.safety.engage_estop()
    driver.set_joint_command(driver.read(clock.now), clock.now)
    assert driver.cycle(clock.now).verdict.kind is VerdictKind.STOPPED


def test_teach_mode_reads_back_hand_motion_without_commanding(rig):
    cell, clock, buses, driver = rig
    run(driver, clock, 0.1)
    driver.set_teach_mode(True)
    writes_before = len(buses["left"].writes)
    buses["left"].move_by_hand(1, 120.0)
    cycles = run(driver, clock, 0.2)
    assert len(buses["left"].writes) == writes_before  # torque off: nothing commanded
    expected = cell.arms["left"].servo_calibration["arm_joint1"].servo_deg_to_joint(120.0)
    assert cycles[-1].measured[0] == pytest.approx(expected, abs=np.radians(0.3))
    target = driver.toggle_gripper("left", 0.0, 1.35)
    assert target == pytest.approx(1.35)


def written_moves(bus, servo_map):
    """(joint positions, move time s) of every six-servo write that went out on a bus."""
    moves = []
    for write in bus.writes:
        if write.register == 0x1D:
            counts = [int.from_bytes(write.data[2 * i:2 * i + 2], "big") for i in range(6)]
            angles = [protocol.count_to_angle(servo, count) for servo, count in zip(range(1, 7), counts)]
            moves.append((servo_map.to_joint_rad(angles), int.from_bytes(write.data[12:], "big") / 1000))
    return moves


def test_full_speed_motion_on_the_timed_i2c_bus_keeps_its_planned_speed():
    cell = load_cell()
    clock = SteppedClock()
    timing = BusTiming.i2c(100_000)
    buses = {side: RecordingBus(time_constant_s=0.03, clock=clock, sleep=clock.sleep, timing=timing)
             for side in ("left", "right")}
    arms = {side: DofbotArm.from_arm_config(buses[side], cell.arms[side]) for side in buses}
    driver = BimanualDriver(arms, SafetyLayer(cell, CellKinematics(cell)))

    def run_timer(seconds):
        """A 50 Hz timer whose callback may overrun: the next cycle starts at the next tick or at once."""
        starts, cycles = [], []
        end = clock.now + seconds
        while clock.now < end:
            starts.append(clock.now)
            cycles.append(driver.cycle(clock.now))
            clock.now = max(clock.now, starts[-1] + PERIOD)
        return np.array(starts), cycles

    run_timer(0.3)
    start = driver.read(clock.now)[:6]
    # Minimum jerk over 1.8 s: arm_joint1 peaks at 1.875 * 0.91 / 1.8 = 0.95 rad/s (its limit: 1),
    # acceleration 1.6 rad/s^2 and jerk 9.4 rad/s^3 within theirs (2, 10). Knots every 5 ms.
    duration, distance = 1.8, np.array([0.912, 0.5, -0.4, 0.4, 0.6, 0.5])
    knots = np.arange(1, 361) * 0.005
    driver.follow_trajectory("left", knots, minimum_jerk(start, start + distance, knots, duration), clock.now)
    motion_start, before = clock.now, len(written_moves(buses["left"], arms["left"].servo_map))
    starts, cycles = run_timer(2.2)
    assert all(c.verdict.accepted for c in cycles), next(c.verdict.message for c in cycles if not c.verdict.accepted)

    # The model's cycle: per servo, two requests, the settle, two answers; then a six-servo write per arm.
    per_servo = timing.request_s(1) + timing.read_settle_s + 2 * timing.fetch_s()
    model_cycle = 6 * per_servo + 2 * timing.write_s(protocol.write_all([90] * 5 + [50], 20))
    assert model_cycle > 1.5 * PERIOD  # the bus cannot carry 50 Hz: the cycle runs as fast as it can
    np.testing.assert_allclose(np.diff(starts), model_cycle, rtol=1e-6)
    statistics = driver.bus_statistics()
    assert statistics["write_rate_hz"] == pytest.approx(1 / model_cycle, rel=0.01)
    assert statistics["read_rate_hz"] == pytest.approx(1 / model_cycle, rel=0.01)
    assert statistics["retried_reads"] == statistics["failed_reads"] == 0

    # What went to the left arm's servos: each step over its move time never beats the planned speed
    # (by more than a count of quantisation); a fixed 20 ms move time would sprint at 1.66 x.
    # Cycle k writes the reference at starts[k]; the write before the motion held the start.
    moves = written_moves(buses["left"], arms["left"].servo_map)[before - 1:]
    command_times = np.concatenate([[motion_start - model_cycle], starts])
    fine = np.arange(-0.1, 2.4, 0.001)
    fine_phase = np.clip(fine / duration, 0, 1)
    planned_speed = np.abs(np.outer(30 * fine_phase**2 * (1 - fine_phase) ** 2 / duration, distance))
    assert len(moves) == len(command_times)
    for (previous, _), (target, move_time), t0, t1 in zip(moves, moves[1:], command_times, command_times[1:]):
        window = (fine >= t0 - motion_start - 1e-9) & (fine <= t1 - motion_start + 1e-9)
        commanded = np.abs(target - previous) / move_time
        assert np.all(commanded <= 1.1 * planned_speed[window].max(axis=0) + np.radians(0.1) / move_time)
    # And the arm tracks the plan, behind it by the pipeline's delay: a target goes out a cycle after
    # it is formed, the servo's ramp takes another, its lag the time constant; the read is mid-cycle.
    delay = 2.5 * model_cycle + 0.03
    delayed_plan = minimum_jerk(start, start + distance, starts - motion_start - delay, duration)
    error = np.array([c.measured[:6] for c in cycles]) - delayed_plan
    assert np.abs(error).max() < np.radians(1.0)
    np.testing.assert_allclose(cycles[-1].measured[:6], start + distance, atol=np.radians(0.5))


def test_a_late_write_moves_no_faster_than_the_joint_velocity_limit(rig):
    """A stream cruising at arm_joint1's 1 rad/s limit, then a cycle 60 ms late: the written target
    moves on by at most 1 rad/s over the write's window (up to two periods) and is reached in that
    window; the stream is caught up as it slows, never by sprinting."""
    cell, clock, buses, driver = rig
    run(driver, clock, 0.1)
    here, t0 = driver.read(clock.now), clock.now
    target = here.copy()
    target[0] += 1.2
    trajectory = CellTrajectoryPlanner(cell).plan(MotionState.at_rest(here), target)
    while clock.now - t0 < 0.9:  # accelerated to 1 rad/s by now
        driver.set_joint_command(trajectory.state_at(clock.now - t0).position, clock.now, clock.now)
        assert driver.cycle(clock.now).verdict.accepted
        clock.now += PERIOD
    clock.now += 3 * PERIOD  # this cycle comes 60 ms late: the stream moved on by four cycles' worth
    driver.set_joint_command(trajectory.state_at(clock.now - t0).position, clock.now, clock.now)
    assert driver.cycle(clock.now).verdict.accepted
    (previous, _), (written, move_time) = written_moves(buses["left"], driver.arms["left"].servo_map)[-2:]
    assert driver.write_rate.typical_interval_s == pytest.approx(PERIOD)
    assert move_time == pytest.approx(2 * PERIOD, abs=0.0015)
    assert written[0] - previous[0] <= 1.0 * 2 * PERIOD + 0.002  # one count of quantisation
    assert written[0] - previous[0] > 0.9 * 2 * PERIOD
