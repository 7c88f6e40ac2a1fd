"""The I2C backend and a DofbotArm on it, against a fake SMBus that records every transaction."""

import importlib.util

import numpy as np
import pytest

from pa_bicoop_ros.cell import load_cell
from pa_bicoop_ros.hardware import BackendPackageMissing, DofbotArm, I2CBus, ServoBusError, ServoCommandError
from pa_bicoop_ros.hardware.dofbot_arm import ReadCounters
from pa_bicoop_ros.hardware.i2c_bus import swap_word_bytes


class FakeSMBus:
    """Records (call, address, register, data) and answers reads from `counts` (servo id -> count)."""

    def __init__(self, counts=None, fail_on=None):
        self.transactions = []
        self.counts = counts or {}
        self.fail_on = fail_on  # a register whose access raises OSError, as the kernel does on a NACK

    def write_i2c_block_data(self, i2c_addr, register, data):
        if register == self.fail_on:
            raise OSError(121, "Remote I/O error")
        self.transactions.append(("write", i2c_addr, register, list(data)))

    def read_word_data(self, i2c_addr, register):
        self.transactions.append(("read", i2c_addr, register, None))
        count = self.counts[register - 0x30]
        return swap_word_bytes(count)  # the board's high byte arrives first, i.e. as the word's low byte

    def close(self):
        self.transactions.append(("close",))


@pytest.fixture()
def cell():
    return load_cell()


def make_arm(cell, device):
    return DofbotArm.from_arm_config(I2CBus(device, sleep=lambda _: None), cell.arms["left"])


def test_home_command_goes_out_as_time_then_positions(cell):
    device = FakeSMBus()
    make_arm(cell, device).command(cell.home, move_time_s=1.0)
    # Joint zeros through the cell calibration: servo angles (90, 92, 92, 92, 88, 0). Counts: 90 -> 2000;
    # 92 mirrored -> wire 88 -> 900 + 2200 * 88 / 180 = 1975.6 -> 1976 = 0x07b8; servo 5: 88 ->
    # 380 + 3320 * 88 / 270 = 1462.1 -> 1462 = 0x05b6; gripper 0 -> 900 = 0x0384.
    assert device.transactions == [
        ("write", 0x15, 0x1E, [0x03, 0xE8]),
        ("write", 0x15, 0x1D, list(bytes.fromhex("07d0 07b8 07b8 07b8 05b6 0384"))),
    ]


def test_joint_limits_reach_the_servo_range_ends(cell):
    device = FakeSMBus()
    arm = make_arm(cell, device)
    # arm_joint2 at its lower limit -1.5358 rad: 92 + 87.995 = 179.995 servo deg -> mirrored wire 0.005 -> 900 = 0x0384.
    arm.command_joint("arm_joint2", -1.5358, move_time_s=0.25)
    # The gripper closed: 1.5707 rad * 1.8889 = 170 deg -> 2977.7 -> 2978 = 0x0ba2.
    arm.command_joint("grip_joint", 1.5707, move_time_s=0.02)
    assert device.transactions == [
        ("write", 0x15, 0x12, [0x03, 0x84, 0x00, 0xFA]),
        ("write", 0x15, 0x16, [0x0B, 0xA2, 0x00, 0x14]),
    ]


@pytest.mark.parametrize(
    "bad, message",
    [
        (np.nan, "left arm_joint3 = nan rad: the joint position must be finite"),
        (2.0, r"left arm_joint3 = 2.0 rad: servo 3 angle -22.592 deg is outside its range \[0, 180\]"),
    ],
)
def test_bad_commands_are_refused_before_any_byte(cell, bad, message):
    device = FakeSMBus()
    arm = make_arm(cell, device)
    q = np.zeros(6)
    q[2] = bad
    with pytest.raises(ServoCommandError, match=message):
        arm.command(q, 0.5)
    with pytest.raises(ServoCommandError, match=message):
        arm.command_joint("arm_joint3", bad, 0.5)
    with pytest.raises(ServoCommandError, match="expected 6 joint positions"):
        arm.command(np.zeros(5), 0.5)
    assert device.transactions == []


def test_read_positions_swaps_bytes_and_undoes_mirror_and_calibration(cell):
    # Servo angles (90, 92, 92, 92, 88, 0) read back are the home pose (joint zeros) within a count.
    counts = {1: 2000, 2: 1976, 3: 1976, 4: 1976, 5: 1462, 6: 900}
    device = FakeSMBus(counts)
    q = make_arm(cell, device).read_positions()
    np.testing.assert_allclose(q, np.zeros(6), atol=np.radians(0.12))
    assert device.transactions[:2] == [("write", 0x15, 0x31, [0]), ("read", 0x15, 0x31, None)]
    assert [t[2] for t in device.transactions] == [r for servo in range(0x31, 0x37) for r in (servo, servo)]


def test_swap_word_bytes():
    assert swap_word_bytes(0xD007) == 0x07D0


def test_bus_errors_propagate_with_servo_and_operation(cell):
    arm = make_arm(cell, FakeSMBus(fail_on=0x1E))
    with pytest.raises(ServoBusError, match=r"write all servos \(all servos\): I2C write to register 0x1e") as error:
        arm.command(cell.home, 0.5)
    assert error.value.servo_id is None
    assert isinstance(error.value.__cause__, OSError)

    arm = make_arm(cell, FakeSMBus(fail_on=0x14))
    with pytest.raises(ServoBusError, match=r"write servo \(servo 4\)") as error:
        arm.command_joint("arm_joint4", 0.0, 0.5)
    assert error.value.servo_id == 4

    arm = make_arm(cell, FakeSMBus(counts={1: 2000, 2: 0}))
    with pytest.raises(ServoBusError, match=r"read servo \(servo 2\): the servo answered 0"):
        arm.read_positions()


def test_failed_read_word_is_a_bus_error(cell):
    class NackOnRead(FakeSMBus):
        def read_word_data(self, i2c_addr, register):
            raise OSError(121, "Remote I/O error")

    with pytest.raises(ServoBusError, match=r"read servo \(servo 1\): I2C read of register 0x31 failed"):
        make_arm(cell, NackOnRead()).read_positions()


def test_torque_writes(cell):
    device = FakeSMBus()
    arm = make_arm(cell, device)
    arm.set_torque(False)
    arm.set_torque(True)
    assert device.transactions == [("write", 0x15, 0x1A, [0]), ("write", 0x15, 0x1A, [1])]


def test_leaving_teach_mode_holds_where_the_hand_left_the_arm(cell):
    # Servo 1 rests one count past its end stop (898 < 900): it is held at the end, 900.
    counts = {1: 898, 2: 2500, 3: 1976, 4: 1200, 5: 3000, 6: 2100}
    device = FakeSMBus(counts)
    arm = make_arm(cell, device)
    arm.set_teach_mode(True)
    assert arm.teaching and device.transactions == [("write", 0x15, 0x1A, [0])]
    device.transactions.clear()
    arm.set_teach_mode(False)
    writes = [t for t in device.transactions if t[0] == "write" and t[2] < 0x30]
    held = b"".join(c.to_bytes(2, "big") for c in [900, 2500, 1976, 1200, 3000, 2100])
    # Read every servo, then targets = where they are (over 200 ms = 0x00c8), then torque on.
    assert writes == [("write", 0x15, 0x1E, [0x00, 0xC8]), ("write", 0x15, 0x1D, list(held)),
                      ("write", 0x15, 0x1A, [1])]
    assert device.transactions.index(writes[0]) == 12  # after the six reads
    assert not arm.teaching


@pytest.mark.skipif(importlib.util.find_spec("smbus2") is not None, reason="smbus2 is installed here")
def test_choosing_i2c_without_smbus2_names_the_package():
    with pytest.raises(BackendPackageMissing,
                       match="the I2C servo backend needs the Python package 'smbus2'.*pip install smbus2"):
        I2CBus.open()


def test_an_empty_read_is_retried_once_and_counted(cell):
    class EmptyOnce(FakeSMBus):
        """Answers 0 (the board had nothing yet) the first time servo 2 is read."""

        def __init__(self, counts):
            super().__init__(counts)
            self.empty_left = 1

        def read_word_data(self, i2c_addr, register):
            if register == 0x32 and self.empty_left:
                self.empty_left -= 1
                self.transactions.append(("read", i2c_addr, register, None))
                return 0
            return super().read_word_data(i2c_addr, register)

    device = EmptyOnce({1: 2000, 2: 1976, 3: 1976, 4: 1976, 5: 1462, 6: 900})
    counters = ReadCounters()
    q = make_arm(cell, device).read_positions(counters)
    np.testing.assert_allclose(q, np.zeros(6), atol=np.radians(0.12))
    assert counters == ReadCounters(retried=1, failed=0)
    assert [t[2] for t in device.transactions][:6] == [0x31, 0x31, 0x32, 0x32, 0x32, 0x32]


def test_the_answer_is_fetched_after_the_boards_settle_time():
    now = [0.0]
    sleeps = []

    def sleep(seconds):
        sleeps.append(seconds)
        now[0] += seconds

    bus = I2CBus(FakeSMBus({1: 2000, 2: 2000}), sleep=sleep, clock=lambda: now[0])
    bus.request_count(1)
    now[0] += 0.001  # another arm's bus was asked meanwhile
    assert bus.fetch_count(1) == 2000
    assert sleeps == [pytest.approx(0.002)]
    bus.request_count(2)
    now[0] += 0.005
    bus.fetch_count(2)
    assert len(sleeps) == 1  # the settle time had passed
    with pytest.raises(ServoBusError, match=r"read servo \(servo 2\): fetched without a request"):
        bus.fetch_count(2)
