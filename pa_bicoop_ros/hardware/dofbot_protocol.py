"""The DoFbot servo protocol (docs/dofbot-protocol.md), pure: servo angles -> bus writes, counts -> angles.

Servo angles. Throughout the project a "servo angle" is the angle in the vendor library's terms:
the number its servo-write call takes and its servo-read call returns, the terms in which the
vendor home pose (90, 90, 90, 90, 90, 50) is given, and what `ServoCalibration` in the cell file
maps a joint angle to. The controller board itself is driven in "wire angles": the vendor library
sends `180 - angle` for servos 2, 3 and 4 (mounted mirrored) and so do we, here and only here
(`wire_angle`), on every write and, undone, on every read.

How the two combine: with the cell's calibration `servo = zero_deg + sign * degrees(q)`, servos
2-4 receive `wire = 180 - zero_deg - sign * degrees(q)`. The calibration must therefore be measured
in servo-angle (vendor library) terms and must NOT also contain the mirror: a calibration measured
against the wire (for example with a driver that does not mirror) converts as
`sign -> -sign, zero_deg -> 180 - zero_deg`.

Position encoding (wire angle -> 16-bit count): servos 1-4 and 6 `count = 900 + 2200 * wire / 180`,
servo 5 `count = 380 + 3320 * wire / 270`. Counts are rounded to the nearest integer (the vendor
library truncates; the difference is at most one count, 0.08 or 0.12 degrees).

Commands. A `BusWrite` is one command as the serial board takes it: its register is the frame's
command byte, its data the frame's payload. Write one servo 0x10 + id [posH, posL, timeH, timeL];
write all six 0x1D [6 big-endian counts, timeH, timeL]; torque on/off 0x1A [1 | 0]; ask one servo
for its position 0x30 + id with no data. Move times are milliseconds, big-endian u16. The I2C
board (device 0x15) takes the same registers with two differences, which only the I2C backend
knows (`i2c_bus.i2c_block_writes`): the six-servo move time goes first, on its own, to 0x1E, and
a position request carries one 0 byte.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from pa_bicoop_ros.cell.config import ARM_JOINTS
from pa_bicoop_ros.cell.servo_calibration import SERVO_RANGE_DEG
from pa_bicoop_ros.hardware.servo_bus import BusWrite, ServoBusError

I2C_ADDRESS = 0x15
WRITE_SERVO_REGISTER = 0x10  # + servo id
WRITE_ALL_POSITIONS_REGISTER = 0x1D
WRITE_ALL_TIME_REGISTER = 0x1E  # I2C only: the move time of the next 0x1D write
TORQUE_REGISTER = 0x1A
READ_SERVO_REGISTER = 0x30  # + servo id

# Servo ids 1..5 drive arm_joint1..5, id 6 the gripper.
SERVO_IDS: dict[str, int] = {joint: index + 1 for index, joint in enumerate(ARM_JOINTS)}
JOINT_OF_SERVO: dict[int, str] = {servo_id: joint for joint, servo_id in SERVO_IDS.items()}

# The servos the vendor library mirrors with 180 - angle.
MIRRORED_SERVOS = frozenset({2, 3, 4})

MAX_MOVE_TIME_MS = 0xFFFF

# A read this many counts beyond the encoding's range is still a position (the measured noise floor
# is one count), not an error: a servo resting at an end stop must not read as a fault.
READ_TOLERANCE_COUNTS = 2


@dataclass(frozen=True)
class _CountScale:
    """Wire angle 0 .. max_deg maps linearly onto counts low .. high."""

    max_deg: float
    low: int
    high: int


_SCALE_180 = _CountScale(SERVO_RANGE_DEG["arm_joint1"][1], 900, 3100)
_SCALES: dict[int, _CountScale] = {
    servo_id: (_CountScale(SERVO_RANGE_DEG["arm_joint5"][1], 380, 3700) if servo_id == 5 else _SCALE_180)
    for servo_id in JOINT_OF_SERVO
}


class ServoCommandError(ValueError):
    """A servo command that must not be sent: not finite, outside the servo's range, bad move time."""


def check_servo_id(servo_id: int) -> None:
    if servo_id not in JOINT_OF_SERVO:
        raise ServoCommandError(f"servo id {servo_id!r} does not exist: a DoFbot has servos 1..6")


def servo_range_deg(servo_id: int) -> tuple[float, float]:
    check_servo_id(servo_id)
    return SERVO_RANGE_DEG[JOINT_OF_SERVO[servo_id]]


def check_servo_angle(servo_id: int, angle_deg: float, context: str = "") -> float:
    """The angle as a float if it is finite and within the servo's range, else ServoCommandError."""
    low, high = servo_range_deg(servo_id)
    prefix = f"{context}: " if context else ""
    if not isinstance(angle_deg, (int, float)) or isinstance(angle_deg, bool) or not math.isfinite(angle_deg):
        raise ServoCommandError(f"{prefix}servo {servo_id} angle must be a finite number, got {angle_deg!r}")
    if not low <= angle_deg <= high:
        raise ServoCommandError(
            f"{prefix}servo {servo_id} angle {angle_deg:.3f} deg is outside its range [{low:g}, {high:g}] deg"
        )
    return float(angle_deg)


def count_range(servo_id: int) -> tuple[int, int]:
    """The counts of a servo's wire angles 0 and its maximum (180 or 270 degrees)."""
    check_servo_id(servo_id)
    return _SCALES[servo_id].low, _SCALES[servo_id].high


def wire_angle(servo_id: int, angle_deg: float) -> float:
    """Servo angle -> wire angle (and back: the mirror is its own inverse). The one place it happens."""
    return 180.0 - angle_deg if servo_id in MIRRORED_SERVOS else angle_deg


def wire_angle_to_count(servo_id: int, wire_deg: float) -> int:
    scale = _SCALES[servo_id]
    return round(scale.low + (scale.high - scale.low) * wire_deg / scale.max_deg)


def count_to_wire_angle(servo_id: int, count: float) -> float:
    scale = _SCALES[servo_id]
    return (count - scale.low) * scale.max_deg / (scale.high - scale.low)


def angle_to_count(servo_id: int, angle_deg: float, context: str = "") -> int:
    """The 16-bit count that puts a servo at `angle_deg` (servo angle), after validating it."""
    angle = check_servo_angle(servo_id, angle_deg, context)
    return wire_angle_to_count(servo_id, wire_angle(servo_id, angle))


def count_to_angle(servo_id: int, count: int) -> float:
    """Servo angle (degrees) of a count read back; 0 or a count outside the encoding is a bus error."""
    low, high = count_range(servo_id)
    if count == 0:
        raise ServoBusError(servo_id, "read servo", "the servo answered 0: not connected or not responding")
    if not low - READ_TOLERANCE_COUNTS <= count <= high + READ_TOLERANCE_COUNTS:
        detail = f"count {count} is outside the position encoding [{low}, {high}]"
        raise ServoBusError(servo_id, "read servo", detail)
    return wire_angle(servo_id, count_to_wire_angle(servo_id, count))


def move_time_ms(seconds: float) -> int:
    """A move time in seconds as the protocol's whole milliseconds (0 .. 65535)."""
    if not isinstance(seconds, (int, float)) or isinstance(seconds, bool) or not math.isfinite(seconds):
        raise ServoCommandError(f"move time must be a finite number of seconds, got {seconds!r}")
    milliseconds = round(seconds * 1000.0)
    if not 0 <= milliseconds <= MAX_MOVE_TIME_MS:
        raise ServoCommandError(f"move time {seconds:g} s is outside 0 .. {MAX_MOVE_TIME_MS / 1000:g} s")
    return milliseconds


def _u16(value: int) -> bytes:
    return value.to_bytes(2, "big")


def _check_time_ms(time_ms: int) -> None:
    if isinstance(time_ms, bool) or not isinstance(time_ms, int) or not 0 <= time_ms <= MAX_MOVE_TIME_MS:
        raise ServoCommandError(f"move time must be whole ms 0 .. {MAX_MOVE_TIME_MS}, got {time_ms!r}")


def write_servo(servo_id: int, angle_deg: float, time_ms: int, context: str = "") -> BusWrite:
    """Move one servo to `angle_deg` (servo angle) in `time_ms`."""
    _check_time_ms(time_ms)
    count = angle_to_count(servo_id, angle_deg, context)
    return BusWrite(WRITE_SERVO_REGISTER + servo_id, _u16(count) + _u16(time_ms), "write servo", servo_id)


def write_all(angles_deg: Sequence[float], time_ms: int, context: str = "") -> BusWrite:
    """Move all six servos at once, arriving together after `time_ms`: one write."""
    _check_time_ms(time_ms)
    if len(angles_deg) != len(SERVO_IDS):
        prefix = f"{context}: " if context else ""
        raise ServoCommandError(f"{prefix}expected {len(SERVO_IDS)} servo angles, got {len(angles_deg)}")
    counts = [angle_to_count(servo_id, angle, context) for servo_id, angle in zip(JOINT_OF_SERVO, angles_deg)]
    positions = b"".join(_u16(count) for count in counts)
    return BusWrite(WRITE_ALL_POSITIONS_REGISTER, positions + _u16(time_ms), "write all servos")


def set_torque(on: bool) -> BusWrite:
    """Torque on (servos hold their targets) or off (the arm can be moved by hand) for all servos."""
    return BusWrite(TORQUE_REGISTER, bytes([1 if on else 0]), "torque on" if on else "torque off")


def read_request(servo_id: int) -> BusWrite:
    """The command that asks one servo for its position; the answer names the same register."""
    check_servo_id(servo_id)
    return BusWrite(READ_SERVO_REGISTER + servo_id, b"", "read servo", servo_id)
