"""The driver core on simulated servo buses: it follows trajectories, and nothing unsafe reaches a bus."""

import numpy as np
import pytest

from pa_bicoop_ros.cell import load_cell
from pa_bicoop_ros.control.safety import SafetyLayer, SafetyReason, VerdictKind
from pa_bicoop_ros.hardware import DofbotArm, SimulatedServoBus
from pa_bicoop_ros.hardware.bimanual_driver import BimanualDriver
from pa_bicoop_ros.kinematics.cell_model import CellKinematics

PERIOD = 0.02


class SteppedClock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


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


def test_followed_trajectory_is_tracked_by_the_servos(rig):
    cell, clock, buses, driver = rig
    run(driver, clock, 0.1)  # joint states flowing before any command
    start = driver.read(clock.now)
    goal = start[:6] + np.radians([20.0, 15.0, -10.0, 10.0, 30.0, 20.0])
    # Densely sampled minimum-jerk motion (as trajectory_node publishes): smooth within every limit.
    times = np.arange(1, 151) * PERIOD
    phase = times / times[-1]
    blend = 10 * phase**3 - 15 * phase**4 + 6 * phase**5
    positions = start[:6] + blend[:, None] * (goal - start[:6])
    driver.follow_trajectory("left", times, positions, clock.now)
    cycles = run(driver, clock, 3.5)
    assert all(cycle.verdict.accepted for cycle in cycles), next(c.verdict.message for c in cycles if not c.verdict.accepted)
    # Quantised servo read-back within half a degree of the goal; the right arm kept still.
    np.testing.assert_allclose(cycles[-1].measured[:6], goal, atol=np.radians(0.5))
    np.testing.assert_allclose(cycles[-1].measured[6:], start[6:], atol=np.radians(0.5))
    # Tracking during the motion: never far behind the interpolated reference.
    midway = cycles[len(cycles) // 2]
    assert np.max(np.abs(midway.measured[:6] - midway.verdict.target[:6])) < np.radians(3.0)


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
    assert cycles[-1].measured[0] == pytest.approx(cell.arms["left"].servo_calibration["arm_joint1"].servo_deg_to_joint(120.0), abs=np.radians(0.3))
    target = driver.toggle_gripper("left", 0.0, 1.35)
    assert target == pytest.approx(1.35)
