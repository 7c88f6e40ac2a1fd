"""Serial frames (header, length, command, payload, checksum) and the serial backend on a fake port."""

import importlib.util

import numpy as np
import pytest

from pa_bicoop_ros.cell import load_cell
from pa_bicoop_ros.hardware import BackendPackageMissing, DofbotArm, SerialBus, ServoBusError, ServoCommandError
from pa_bicoop_ros.hardware.serial_frame import FrameError, decode_frame, encode_frame


class FakePort:
    """Records every write; `read` serves the bytes queued in `answers`, fewer when they run out (a timeout)."""

    def __init__(self, answers=b"", fail_writes=False):
        self.written = []
        self.answers = bytearray(answers)
        self.fail_writes = fail_writes

    def write(self, data):
        if self.fail_writes:
            raise OSError(5, "Input/output error")
        self.written.append(bytes(data))
        return len(data)

    def read(self, size):
        data, self.answers = bytes(self.answers[:size]), self.answers[size:]
        return data

    def close(self):
        pass


def answer(servo_id, count):
    return encode_frame(0x30 + servo_id, count.to_bytes(2, "big"))


def test_frame_layout_and_checksum():
    # Move time 1000 ms: LEN = 1 + 2 + 1 = 4, CMD 0x1e, payload 03 e8, SUM = (4 + 0x1e + 3 + 0xe8) & 0xff = 0x0d.
    assert encode_frame(0x1E, bytes([0x03, 0xE8])) == bytes.fromhex("fffc 04 1e 03e8 0d")
    # Servo 1 to 90 deg in 500 ms: SUM = (6 + 17 + 7 + 208 + 1 + 244) & 0xff = 483 & 0xff = 0xe3.
    assert encode_frame(0x11, bytes.fromhex("07d0 01f4")) == bytes.fromhex("fffc 06 11 07d0 01f4 e3")
    assert decode_frame(bytes.fromhex("fffc 06 11 07d0 01f4 e3")) == (0x11, bytes.fromhex("07d0 01f4"))


@pytest.mark.parametrize(
    "frame, message",
    [
        ("fffe 04 1e 03e8 0d", "frame starts with ff fe"),
        ("fffc 04 1e 03e8 0e", "checksum 0x0e does not match 0x0d"),
        ("fffc 05 1e 03e8 0d", "length byte says 5 bytes follow, the frame has 4"),
        ("fffc 01", "shorter than the 5"),
    ],
)
def test_broken_frames_are_refused(frame, message):
    with pytest.raises(FrameError, match=message):
        decode_frame(bytes.fromhex(frame))


def test_arm_commands_go_out_as_one_frame_per_register_write():
    port = FakePort()
    arm = DofbotArm.from_arm_config(SerialBus(port), load_cell().arms["right"])
    arm.command(np.zeros(6), move_time_s=1.0)
    arm.set_torque(False)
    positions = bytes.fromhex("07d0 07b8 07b8 07b8 05b6 0384")
    body = bytes([len(positions) + 2, 0x1D]) + positions
    assert port.written == [
        bytes.fromhex("fffc 04 1e 03e8 0d"),
        bytes.fromhex("fffc") + body + bytes([sum(body) & 0xFF]),
        bytes.fromhex("fffc 03 1a 00 1d"),
    ]


def test_read_sends_a_request_frame_and_decodes_the_answer():
    counts = [2000, 1976, 1976, 1976, 1462, 900]
    port = FakePort(b"".join(answer(servo_id, c) for servo_id, c in enumerate(counts, start=1)))
    q = DofbotArm.from_arm_config(SerialBus(port), load_cell().arms["left"]).read_positions()
    np.testing.assert_allclose(q, np.zeros(6), atol=np.radians(0.12))
    assert port.written[0] == bytes.fromhex("fffc 03 31 00 34")
    assert len(port.written) == 6


def test_bad_commands_write_nothing():
    port = FakePort()
    arm = DofbotArm.from_arm_config(SerialBus(port), load_cell().arms["left"])
    with pytest.raises(ServoCommandError, match="left grip_joint = -0.5 rad"):
        arm.command([0, 0, 0, 0, 0, -0.5], 0.5)
    assert port.written == []


@pytest.mark.parametrize(
    "answers, message",
    [
        (b"", "timed out after 0 of 3 bytes"),
        (bytes.fromhex("fffc 04 31 07"), "timed out after 2 of 4 bytes"),
        (bytes.fromhex("fffc 04 31 07d0 00"), "bad answer .*checksum"),
        (encode_frame(0x32, bytes.fromhex("07d0")), "expected a 2-byte answer to command 0x31, got command 0x32"),
        (bytes.fromhex("aabb 04 31 07d0 0c"), "answer starts with aa bb"),
    ],
)
def test_bad_answers_are_bus_errors(answers, message):
    with pytest.raises(ServoBusError, match=r"read servo \(servo 1\): ttyUSB9: " + message) as error:
        SerialBus(FakePort(answers), "ttyUSB9").read_count(1)
    assert error.value.servo_id == 1


def test_port_errors_propagate():
    arm = DofbotArm.from_arm_config(SerialBus(FakePort(fail_writes=True), "ttyUSB0"), load_cell().arms["left"])
    with pytest.raises(ServoBusError, match=r"write servo \(servo 6\): ttyUSB0: write failed") as error:
        arm.command_joint("grip_joint", 0.5, 0.1)
    assert isinstance(error.value.__cause__, OSError)


@pytest.mark.skipif(importlib.util.find_spec("serial") is not None, reason="pyserial is installed here")
def test_choosing_serial_without_pyserial_names_the_package():
    with pytest.raises(BackendPackageMissing, match="the serial servo backend needs the Python package 'pyserial'"):
        SerialBus.open("/dev/ttyUSB0")
