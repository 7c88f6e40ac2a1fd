"""The DoFbot servo protocol: exact register writes for known commands, read decoding, validation.

Expected counts are worked out by hand from docs/dofbot-protocol.md: servos 1-4 and 6
count = 900 + 2200 * wire / 180, servo 5 count = 380 + 3320 * wire / 270, wire = 180 - angle for
servos 2-4, rounded to the nearest count.
"""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from pa_bicoop_ros.hardware import dofbot_protocol as protocol
from pa_bicoop_ros.hardware.servo_bus import BusWrite, ServoBusError


def test_six_servo_write_at_the_vendor_home_pose():
    write = protocol.write_all([90, 90, 90, 90, 90, 50], 1000)
    # 90 deg -> 2000 = 0x07d0 (mirrored 2-4: 180 - 90 is 90 again); servo 5: 380 + 3320 / 3 = 1486.67 -> 1487 = 0x05cf;
    # gripper 50 deg: 900 + 2200 * 50 / 180 = 1511.1 -> 1511 = 0x05e7; then the move time 1000 ms = 0x03e8.
    assert write == BusWrite(0x1D, bytes.fromhex("07d0 07d0 07d0 07d0 05cf 05e7 03e8"), "write all servos")


def test_range_ends_of_a_plain_servo():
    assert protocol.write_servo(1, 0.0, 0).data == bytes.fromhex("0384 0000")  # 900
    assert protocol.write_servo(1, 180.0, 0).data == bytes.fromhex("0c1c 0000")  # 3100
    assert protocol.write_servo(6, 180.0, 0).data == bytes.fromhex("0c1c 0000")


@pytest.mark.parametrize("servo_id", [2, 3, 4])
def test_servos_2_to_4_are_mirrored_on_the_wire(servo_id):
    # Servo angle 0 goes out as wire 180 (count 3100) and 180 as wire 0 (count 900).
    assert protocol.write_servo(servo_id, 0.0, 0).data[:2] == bytes.fromhex("0c1c")
    assert protocol.write_servo(servo_id, 180.0, 0).data[:2] == bytes.fromhex("0384")
    # 30 deg -> wire 150 -> 900 + 2200 * 150 / 180 = 2733.3 -> 2733 = 0x0aad.
    assert protocol.write_servo(servo_id, 30.0, 0).data[:2] == bytes.fromhex("0aad")


def test_servo_5_has_a_270_degree_range():
    assert protocol.write_servo(5, 0.0, 0).data[:2] == bytes.fromhex("017c")  # 380
    assert protocol.write_servo(5, 135.0, 0).data[:2] == bytes.fromhex("07f8")  # 2040
    assert protocol.write_servo(5, 270.0, 0).data[:2] == bytes.fromhex("0e74")  # 3700
    with pytest.raises(protocol.ServoCommandError, match=r"servo 5 angle 270.500 deg is outside its range \[0, 270\]"):
        protocol.write_servo(5, 270.5, 0)
    # Every other servo stops at 180.
    with pytest.raises(protocol.ServoCommandError, match=r"servo 4 angle 181.000 deg is outside its range \[0, 180\]"):
        protocol.write_servo(4, 181.0, 0)


def test_single_servo_write_with_move_time():
    write = protocol.write_servo(6, 170.0, protocol.move_time_ms(0.5))
    # Register 0x10 + 6; 900 + 2200 * 170 / 180 = 2977.8 -> 2978 = 0x0ba2; 500 ms = 0x01f4.
    assert write == BusWrite(0x16, bytes.fromhex("0ba2 01f4"), "write servo", 6)


def test_torque_and_read_request():
    assert protocol.set_torque(True) == BusWrite(0x1A, b"\x01", "torque on")
    assert protocol.set_torque(False) == BusWrite(0x1A, b"\x00", "torque off")
    assert protocol.read_request(3) == BusWrite(0x33, b"", "read servo", 3)


def test_read_decoding_undoes_the_encoding():
    assert protocol.count_to_angle(1, 2000) == pytest.approx(90.0)
    assert protocol.count_to_angle(2, 900) == pytest.approx(180.0)  # mirrored back
    assert protocol.count_to_angle(2, 3100) == pytest.approx(0.0)
    assert protocol.count_to_angle(5, 3700) == pytest.approx(270.0)
    assert protocol.count_to_angle(6, 1511) == pytest.approx((1511 - 900) * 180 / 2200)
    # Noise at an end stop is a position, not a fault.
    assert protocol.count_to_angle(1, 898) == pytest.approx(-2 * 180 / 2200)


def test_unanswered_and_impossible_reads_are_bus_errors():
    with pytest.raises(ServoBusError, match=r"read servo \(servo 3\): the servo answered 0") as error:
        protocol.count_to_angle(3, 0)
    assert error.value.servo_id == 3 and error.value.operation == "read servo"
    with pytest.raises(ServoBusError, match=r"count 4000 is outside the position encoding \[900, 3100\]"):
        protocol.count_to_angle(1, 4000)
    with pytest.raises(ServoBusError, match=r"count 370 is outside the position encoding \[380, 3700\]"):
        protocol.count_to_angle(5, 370)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -0.5, "90"])
def test_bad_angles_are_refused(bad):
    with pytest.raises(protocol.ServoCommandError, match="servo 1 angle"):
        protocol.write_servo(1, bad, 100)
    with pytest.raises(protocol.ServoCommandError, match="servo 6 angle"):
        protocol.write_all([90, 90, 90, 90, 90, bad], 100)


def test_bad_ids_and_move_times_are_refused():
    with pytest.raises(protocol.ServoCommandError, match="servo id 7 does not exist"):
        protocol.write_servo(7, 90.0, 0)
    with pytest.raises(protocol.ServoCommandError, match="servo id 0 does not exist"):
        protocol.read_request(0)
    with pytest.raises(protocol.ServoCommandError, match="outside 0 .. 65.535 s"):
        protocol.move_time_ms(66.0)
    with pytest.raises(protocol.ServoCommandError, match="finite number of seconds"):
        protocol.move_time_ms(math.nan)
    with pytest.raises(protocol.ServoCommandError, match="whole ms"):
        protocol.write_servo(1, 90.0, 70000)
    with pytest.raises(protocol.ServoCommandError, match="expected 6 servo angles, got 5"):
        protocol.write_all([90.0] * 5, 100)


@given(st.integers(1, 6), st.floats(0.0, 1.0))
def test_angle_count_round_trip_within_half_a_count(servo_id, fraction):
    low, high = protocol.servo_range_deg(servo_id)
    angle = low + fraction * (high - low)
    count_low, count_high = protocol.count_range(servo_id)
    degrees_per_count = (high - low) / (count_high - count_low)
    decoded = protocol.count_to_angle(servo_id, protocol.angle_to_count(servo_id, angle))
    assert abs(decoded - angle) <= 0.5 * degrees_per_count + 1e-9
