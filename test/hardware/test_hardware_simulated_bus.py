"""The simulated servo bus: first-order response behind a ramped target, real ranges, integer counts."""

import numpy as np
import pytest

from pa_bicoop_ros.hardware import ServoBusError, SimulatedServoBus
from pa_bicoop_ros.hardware import dofbot_protocol as protocol
from pa_bicoop_ros.hardware.bus_timing import BusTiming
from pa_bicoop_ros.hardware.simulated_bus import SteppedClock
from pa_bicoop_ros.hardware.servo_bus import BusWrite, read_count


class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def make_bus(**kwargs):
    clock = Clock()
    return SimulatedServoBus(clock=clock, **kwargs), clock


def test_step_response_is_first_order():
    tau = 0.05
    bus, clock = make_bus(time_constant_s=tau)
    bus.write(protocol.write_servo(1, 150.0, 0))  # from 90, no ramp: a pure step
    target = protocol.count_to_angle(1, 2733)  # 900 + 2200 * 150 / 180 = 2733.3: the count the servo gets
    for t in (0.01, 0.05, 0.2):
        clock.now = 100.0 + t
        assert bus.angles_deg[0] == pytest.approx(target - (target - 90.0) * np.exp(-t / tau), abs=1e-9)
    assert bus.angles_deg[1:] == pytest.approx([90, 90, 90, 90, 50])


def test_ramped_target_matches_a_numerical_integration():
    tau, move_time = 0.04, 0.3
    bus, clock = make_bus(time_constant_s=tau)
    bus.write(protocol.write_servo(5, 240.0, protocol.move_time_ms(move_time)))
    # Integrate x' = (r(t) - x) / tau with r ramping 90 -> 240 (counts-quantised) over the move time.
    target = protocol.count_to_angle(5, protocol.angle_to_count(5, 240.0))
    dt, x, t = 1e-5, 90.0, 0.0
    samples = {}
    checkpoints = (0.1, 0.3, 0.45)
    while t < checkpoints[-1] - 1e-12:
        r = 90.0 + (target - 90.0) * min(t / move_time, 1.0)
        x += dt * (r - x) / tau
        t += dt
        for checkpoint in checkpoints:
            if abs(t - checkpoint) < dt / 2:
                samples[checkpoint] = x
    # Reading at intermediate times splits the exact solution into pieces: it must not change it.
    for checkpoint in checkpoints:
        clock.now = 100.0 + checkpoint
        assert bus.angles_deg[4] == pytest.approx(samples[checkpoint], abs=2e-3)


def test_a_settled_servo_rests_on_its_target_and_moves_again_when_sent():
    tau = 0.05
    bus, clock = make_bus(time_constant_s=tau)
    bus.write(protocol.write_servo(1, 150.0, 0))
    target = protocol.count_to_angle(1, 2733)
    clock.now = 100.0 + 0.2
    assert 0 < target - bus.angles_deg[0] < 2  # still lagging: not put on its target early
    clock.now = 100.0 + 28 * tau  # 60 deg e^-28 = 4e-11: below the settle tolerance, above a float step
    assert bus.angles_deg[0] == target
    bus.write(protocol.write_servo(1, 150.0, 0))  # a hold, as the driver sends every cycle
    clock.now = 100.0 + 29 * tau
    assert bus.angles_deg[0] == target
    bus.write(protocol.write_servo(1, 90.0, 0))  # a new target: the lag starts again from rest
    clock.now = 100.0 + 29 * tau + 0.05
    assert bus.angles_deg[0] == pytest.approx(90.0 + (target - 90.0) * np.exp(-1.0), abs=1e-9)


def test_read_back_is_quantised_to_counts():
    bus, clock = make_bus(time_constant_s=0.02)
    bus.write(protocol.write_servo(2, 45.04, 100))
    clock.now += 1.0  # 45 time constants: settled
    count = read_count(bus, 2)
    assert isinstance(count, int)
    assert count == protocol.angle_to_count(2, 45.04)  # wire 134.96 -> 2549.51 -> 2550
    assert protocol.count_to_angle(2, count) != pytest.approx(45.04, abs=1e-6)
    assert protocol.count_to_angle(2, count) == pytest.approx(45.04, abs=0.5 * 180 / 2200)


def test_write_all_moves_every_servo_over_its_move_time():
    bus, clock = make_bus(time_constant_s=0.01)
    bus.write(protocol.write_all([0, 180, 0, 180, 270, 170], 200))
    clock.now += 0.1  # halfway through the ramp, lagging it by slope * tau * (1 - e^(-t / tau))
    slope = (np.array([0, 180, 0, 180, 270, 170]) - np.array([90, 90, 90, 90, 90, 50])) / 0.2
    halfway = np.array([45, 135, 45, 135, 180, 110]) - slope * 0.01 * (1 - np.exp(-10.0))
    np.testing.assert_allclose(bus.angles_deg, halfway, atol=0.05)  # targets are count-quantised
    clock.now += 1.0
    expected = [protocol.count_to_angle(i, protocol.angle_to_count(i, a)) for i,
                a in zip(range(1, 7), [0, 180, 0, 180, 270, 170])]
    np.testing.assert_allclose(bus.angles_deg, expected, atol=1e-9)
    assert [read_count(bus, i) for i in range(1, 7)] == [900, 900, 3100, 900, 3700, 2978]


def test_seeded_read_noise():
    noisy = [make_bus(read_noise_counts=1.0, seed=7)[0] for _ in range(2)]
    reads = [np.array([read_count(bus, 1) for _ in range(2000)]) for bus in noisy]
    np.testing.assert_array_equal(reads[0], reads[1])
    assert reads[0].mean() == pytest.approx(2000, abs=0.1)
    assert reads[0].std() == pytest.approx(np.sqrt(1.0 + 1 / 12), abs=0.1)  # noise plus rounding
    quiet, _ = make_bus()
    assert {read_count(quiet, 1) for _ in range(10)} == {2000}


def test_torque_off_freezes_and_hands_move_the_servos():
    bus, clock = make_bus()
    bus.write(protocol.write_servo(3, 10.0, 0))
    clock.now += 0.01
    bus.write(protocol.set_torque(False))
    frozen = bus.angles_deg[2]
    clock.now += 1.0
    assert bus.angles_deg[2] == frozen
    bus.move_by_hand(3, 120.0)
    assert read_count(bus, 3) == protocol.angle_to_count(3, 120.0)
    bus.write(protocol.set_torque(True))
    clock.now += 1.0
    assert bus.angles_deg[2] == pytest.approx(120.0)  # holds where the hand left it
    with pytest.raises(ValueError, match="servo 3 has torque on"):
        bus.move_by_hand(3, 100.0)


def test_protocol_misuse_is_a_bus_error():
    bus, _ = make_bus()
    with pytest.raises(ServoBusError, match="register 0x1d takes 14 bytes, got 12"):
        bus.write(BusWrite(0x1D, protocol.write_all([90] * 6, 100).data[:12], "write all servos"))
    with pytest.raises(ServoBusError, match=r"read servo \(servo 2\): fetched without a request"):
        bus.fetch_count(2)
    bus.request_count(1)
    with pytest.raises(ServoBusError, match="fetched without a request"):
        bus.fetch_count(2)
    with pytest.raises(ServoBusError, match="register 0x18 is not simulated"):
        bus.write(BusWrite(0x18, b"\x01", "set id"))
    with pytest.raises(ServoBusError, match="register 0x11 takes 4 bytes, got 2"):
        bus.write(BusWrite(0x11, b"\x07\xd0", "write servo", 1))
    with pytest.raises(ServoBusError, match=r"count 3200 is outside the position encoding \[900, 3100\]"):
        bus.write(BusWrite(0x11, bytes.fromhex("0c80 0000"), "write servo", 1))
    bus.close()
    with pytest.raises(ServoBusError, match=r"read servo \(servo 1\): the simulated bus is closed"):
        read_count(bus, 1)


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="time_constant_s must be a positive"):
        SimulatedServoBus(time_constant_s=0.0)
    with pytest.raises(protocol.ServoCommandError, match="initial angle: servo 5 angle 300.000 deg"):
        SimulatedServoBus(initial_angles_deg=[90, 90, 90, 90, 300, 50])


def timed_bus(timing):
    clock = SteppedClock(100.0)
    return SimulatedServoBus(clock=clock, sleep=clock.sleep, timing=timing), clock


def test_timed_i2c_bus_costs_what_the_wire_takes():
    bus, clock = timed_bus(BusTiming.i2c(100_000))
    # Six-servo write on I2C, two block writes of 9 clocks a byte plus START and STOP, 0.2 ms each on top:
    # 0x1e [time]: 9 * 4 + 2 = 38 bits, 0x1d [12 bytes]: 9 * 14 + 2 = 128 bits -> 0.4 ms + 1.66 ms.
    bus.write(protocol.write_all([90] * 5 + [50], 20))
    assert clock.now == pytest.approx(100.0 + 0.00206)
    start = clock.now
    bus.request_count(1)  # register and a 0 byte: 29 bits + 0.2 ms
    assert clock.now - start == pytest.approx(0.00049)
    assert bus.fetch_count(1) == 2000  # waits out the 3 ms settle, then a word read: 48 bits + 0.2 ms
    assert clock.now - start == pytest.approx(0.00049 + 0.003 + 0.00068)
    # Time spent elsewhere (another arm's bus) counts towards the settle.
    bus.request_count(2)
    clock.now += 0.005
    before = clock.now
    bus.fetch_count(2)
    assert clock.now - before == pytest.approx(0.00068)


def test_timed_serial_bus_costs_what_the_frames_take():
    bus, clock = timed_bus(BusTiming.serial(115200))
    bus.write(protocol.write_all([90] * 5 + [50], 20))  # one 19-byte frame, 10 bits a byte, + 0.5 ms
    assert clock.now == pytest.approx(100.0 + 0.0005 + 190 / 115200)
    start = clock.now
    read_count(bus, 3)  # 5-byte request, the board's 1.5 ms turnaround, 8-byte answer
    assert clock.now - start == pytest.approx(0.0005 + 50 / 115200 + 0.0015 + 0.0005 + 80 / 115200)


def test_bus_timing_settings():
    assert BusTiming.parse("none") is None
    assert BusTiming.parse("i2c@400000") == BusTiming.i2c(400_000)
    assert BusTiming.parse("serial") == BusTiming.serial()
    with pytest.raises(ValueError, match="expected none, i2c"):
        BusTiming.parse("spi")
    with pytest.raises(ValueError, match="bit_rate_hz must be finite and positive"):
        BusTiming.parse("i2c@0")
    with pytest.raises(ValueError, match="a clock and a sleep that agree"):
        SimulatedServoBus(clock=SteppedClock(), timing=BusTiming.i2c())
