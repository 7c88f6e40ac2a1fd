"""Serial frames and the serial backend against the bytes the vendor's serial library sends and the board answers.

Vendor byte vectors (docs/dofbot-protocol.md, "Serial frames"): servo 1 to 90 deg in 500 ms
`ff fc 07 11 07 d0 01 f4 e4`; all six at home in 20 ms, one frame, positions then time
`ff fc 11 1d 07 d0 07 d0 07 d0 07 d0 05 ce 05 e7 00 14 5d`; torque off `ff fc 04 1a 00 1e`; read
servo 3 `ff fc 03 33 36`, answered `ff fb 06 0a posH posL 33 SUM`. The others here are built by
the same rule: LEN = payload + 3, SUM = (LEN + CMD + payload) & 0xff.
"""

import importlib.util

import numpy as np
import pytest

from pa_bicoop_ros.cell import load_cell
from pa_bicoop_ros.hardware import BackendPackageMissing, DofbotArm, SerialBus, ServoBusError, ServoCommandError
from pa_bicoop_ros.hardware import dofbot_protocol as protocol
from pa_bicoop_ros.hardware.dofbot_arm import ReadCounters
from pa_bicoop_ros.hardware.serial_frame import BOARD_HEADER, HOST_HEADER, FrameError, decode_frame, encode_frame
from pa_bicoop_ros.hardware.servo_bus import read_count


def board_answer(servo_id, count):
    """The board's position answer, built by the frame rule: ff fb LEN 0a posH posL (0x30 + id) SUM."""
    return encode_frame(0x0A, count.to_bytes(2, "big") + bytes([0x30 + servo_id]), header=BOARD_HEADER)


class FakeBoard:
    """A serial port with a board behind it: records every frame written and answers each read request.

    `counts` (servo id -> count) are the positions it answers; `replies` (a list of bytes, used up
    first) replace the answers of the next requests, to send something broken or nothing at all.
    """

    def __init__(self, counts=None, replies=(), fail_writes=False):
        self.written = []
        self.counts = counts or {}
        self.replies = list(replies)
        self.fail_writes = fail_writes
        self.pending = bytearray()
        self.flushes = 0

    def write(self, data):
        if self.fail_writes:
            raise OSError(5, "Input/output error")
        self.written.append(bytes(data))
        command, payload = decode_frame(bytes(data), header=HOST_HEADER)
        if 0x31 <= command <= 0x36:
            assert payload == b""
            servo_id = command - 0x30
            self.pending += self.replies.pop(0) if self.replies else board_answer(servo_id, self.counts[servo_id])
        return len(data)

    def read(self, size):
        data, self.pending = bytes(self.pending[:size]), self.pending[size:]
        return data

    def reset_input_buffer(self):
        self.flushes += 1
        self.pending.clear()

    def close(self):
        pass


def test_vendor_frames():
    assert encode_frame(0x11, bytes.fromhex("07d0 01f4")) == bytes.fromhex("fffc 07 11 07d0 01f4 e4")
    home = bytes.fromhex("07d0 07d0 07d0 07d0 05ce 05e7 0014")
    assert encode_frame(0x1D, home) == bytes.fromhex("fffc 11 1d 07d0 07d0 07d0 07d0 05ce 05e7 0014 5d")
    assert encode_frame(0x1A, b"\x00") == bytes.fromhex("fffc 04 1a 00 1e")
    assert encode_frame(0x33, b"") == bytes.fromhex("fffc 03 33 36")
    assert decode_frame(bytes.fromhex("fffc 07 11 07d0 01f4 e4"), header=HOST_HEADER) == (0x11,
                                                                                          bytes.fromhex("07d0 01f4"))
    # Servo 3 at 2000 answered: SUM = 06 + 0a + 07 + d0 + 33 = 0x11a -> 1a.
    assert board_answer(3, 2000) == bytes.fromhex("fffb 06 0a 07d0 33 1a")
    assert decode_frame(bytes.fromhex("fffb 06 0a 07d0 33 1a")) == (0x0A, bytes.fromhex("07d0 33"))


def test_protocol_commands_go_out_as_the_vendor_frames():
    board = FakeBoard()
    bus = SerialBus(board)
    bus.write(protocol.write_servo(1, 90.0, 500))
    bus.write(protocol.write_all([90, 90, 90, 90, 90, 50], 20))
    bus.write(protocol.set_torque(False))
    bus.write(protocol.set_torque(True))
    bus.write(protocol.write_servo(6, 170.0, 500))
    assert board.written == [
        bytes.fromhex("fffc 07 11 07d0 01f4 e4"),
        # One frame, positions then time. Servo 5 at 90 deg is 1486.67 counts: the vendor truncates
        # to 1486 (05ce, SUM 5d), we round to 1487 (05cf, SUM 5e).
        bytes.fromhex("fffc 11 1d 07d0 07d0 07d0 07d0 05cf 05e7 0014 5e"),
        bytes.fromhex("fffc 04 1a 00 1e"),
        bytes.fromhex("fffc 04 1a 01 1f"),
        bytes.fromhex("fffc 07 16 0ba2 01f4 bf"),  # 7 + 0x16 + 0x0b + 0xa2 + 1 + 0xf4 = 0x1bf
    ]


@pytest.mark.parametrize(
    "frame, message",
    [
        ("fffe 04 1a 00 1e", "frame starts with ff fe"),
        ("fffc 04 1a 00 1f", "checksum 0x1f does not match 0x1e"),
        ("fffc 05 1a 00 1f", "length byte says 5 bytes from LEN on, the frame has 4"),
        ("fffc 03", "shorter than the 5"),
    ],
)
def test_broken_frames_are_refused(frame, message):
    with pytest.raises(FrameError, match=message):
        decode_frame(bytes.fromhex(frame), header=HOST_HEADER)


def test_arm_command_is_one_frame_and_validated_before_any_byte():
    board = FakeBoard()
    arm = DofbotArm.from_arm_config(SerialBus(board), load_cell().arms["right"])
    arm.command(np.zeros(6), move_time_s=1.0)
    # Joint zeros through the cell calibration: counts 2000, 1976, 1976, 1976, 1462, 900; 1000 ms = 03e8.
    payload = bytes.fromhex("07d0 07b8 07b8 07b8 05b6 0384 03e8")
    assert board.written == [bytes.fromhex("fffc 11 1d") + payload + bytes([(0x11 + 0x1D + sum(payload)) & 0xFF])]
    with pytest.raises(ServoCommandError, match="right grip_joint = -0.5 rad"):
        arm.command([0, 0, 0, 0, 0, -0.5], 0.5)
    assert len(board.written) == 1


def test_read_sends_the_vendor_request_and_parses_the_board_answer():
    counts = {1: 2000, 2: 1976, 3: 1976, 4: 1976, 5: 1462, 6: 900}
    board = FakeBoard(counts)
    q = DofbotArm.from_arm_config(SerialBus(board), load_cell().arms["left"]).read_positions()
    np.testing.assert_allclose(q, np.zeros(6), atol=np.radians(0.12))
    assert board.written == [encode_frame(0x30 + servo, b"") for servo in range(1, 7)]
    assert board.written[2] == bytes.fromhex("fffc 03 33 36")
    assert board.flushes == 6  # a stale answer never passes for a new one


@pytest.mark.parametrize(
    "reply, message",
    [
        (b"", "timed out after 0 of 3 bytes"),
        (bytes.fromhex("fffb 06 0a 07"), "timed out after 2 of 5 bytes"),
        (bytes.fromhex("fffb 06 0a 07d0 31 00"), "bad answer .*checksum"),
        (board_answer(2, 2000), "expected a position answer .* for register 0x31, got ff fb 06 0a 07 d0 32"),
        (encode_frame(0x0B, bytes.fromhex("07d0 31"), header=BOARD_HEADER), "expected a position answer"),
        (encode_frame(0x31, bytes.fromhex("07d0")), "answer starts with ff fc"),
    ],
)
def test_bad_answers_are_bus_errors(reply, message):
    with pytest.raises(ServoBusError, match=r"read servo \(servo 1\): ttyUSB9: " + message) as error:
        read_count(SerialBus(FakeBoard(replies=[reply]), "ttyUSB9"), 1)
    assert error.value.servo_id == 1


def test_a_failed_read_is_retried_once_and_counted():
    counts = {servo: 2000 for servo in range(1, 7)}
    # Servo 2's first answer never comes; its retry is answered.
    board = FakeBoard(counts, replies=[board_answer(1, 2000), b""])
    arm = DofbotArm.from_arm_config(SerialBus(board), load_cell().arms["left"])
    counters = ReadCounters()
    arm.read_positions(counters)
    assert counters == ReadCounters(retried=1, failed=0)
    assert [frame[3] for frame in board.written] == [0x31, 0x32, 0x32, 0x33, 0x34, 0x35, 0x36]
    # Twice no answer: an error, counted.
    board.replies = [b"", b""]
    with pytest.raises(ServoBusError, match=r"servo 1\): serial port: timed out"):
        arm.read_positions(counters)
    assert counters == ReadCounters(retried=1, failed=1)


def test_fetch_without_request_is_refused():
    bus = SerialBus(FakeBoard({1: 2000}), "ttyUSB0")
    with pytest.raises(ServoBusError, match="fetched without a request to this servo"):
        bus.fetch_count(1)
    bus.request_count(1)
    with pytest.raises(ServoBusError, match="fetched without a request"):
        bus.fetch_count(2)


def test_port_errors_propagate():
    arm = DofbotArm.from_arm_config(SerialBus(FakeBoard(fail_writes=True), "ttyUSB0"), load_cell().arms["left"])
    with pytest.raises(ServoBusError, match=r"write servo \(servo 6\): ttyUSB0: write failed") as error:
        arm.command_joint("grip_joint", 0.5, 0.1)
    assert isinstance(error.value.__cause__, OSError)


@pytest.mark.skipif(importlib.util.find_spec("serial") is not None, reason="pyserial is installed here")
def test_choosing_serial_without_pyserial_names_the_package():
    with pytest.raises(BackendPackageMissing, match="the serial servo backend needs the Python package 'pyserial'"):
        SerialBus.open("/dev/ttyUSB0")
