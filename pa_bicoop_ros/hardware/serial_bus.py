"""The serial servo backend: a DoFbot controller board on /dev/ttyUSBn at 115200 baud, through pyserial.

Each protocol write travels as one frame (serial_frame); a position read sends the request frame
and reads the board's answer frame `ff fb 06 0a posH posL (0x30 + id) SUM` (docs/dofbot-protocol.md).
pyserial is optional and imported only by `SerialBus.open`; everything else takes any object with
pyserial's write/read/reset_input_buffer/close, so tests drive it with a fake board. A two-arm rig
on one host uses one port per arm.
"""

from __future__ import annotations

from typing import Protocol

from pa_bicoop_ros.hardware.dofbot_protocol import read_request
from pa_bicoop_ros.hardware.serial_frame import (
    BOARD_HEADER,
    HEADER_LENGTH,
    FrameError,
    decode_frame,
    encode_frame,
    frame_length,
)
from pa_bicoop_ros.hardware.servo_bus import BusWrite, ServoBusError, import_backend_package

BAUD_RATE = 115200
# Long enough for the eight-byte answer at 115200 baud plus the board's turnaround.
READ_TIMEOUT_S = 0.05
# The type byte of a board answer that carries a servo position.
POSITION_ANSWER_TYPE = 0x0A
# A position answer's payload: posH, posL, the request's register.
_POSITION_ANSWER_PAYLOAD = 3


class SerialPort(Protocol):
    """The part of serial.Serial this backend uses (read returns fewer bytes on timeout)."""

    def write(self, data: bytes) -> int | None: ...

    def read(self, size: int) -> bytes: ...

    def reset_input_buffer(self) -> None: ...

    def close(self) -> None: ...


class SerialBus:
    """A `ServoBus` on one serial port; port errors and bad answers become ServoBusError."""

    def __init__(self, port: SerialPort, name: str = "serial port") -> None:
        self._port = port
        self.name = name
        self._requested: int | None = None  # the servo whose answer is due

    @classmethod
    def open(
        cls, device: str = "/dev/ttyUSB0", baud_rate: int = BAUD_RATE, timeout_s: float = READ_TIMEOUT_S
    ) -> "SerialBus":
        """Open a serial device with pyserial (which must be installed: `pip install pyserial`)."""
        serial = import_backend_package("serial", "pyserial", "serial")
        try:
            port = serial.Serial(device, baudrate=baud_rate, timeout=timeout_s)
        except OSError as error:  # pyserial's SerialException is an OSError
            raise ServoBusError(None, f"open {device}", str(error)) from error
        return cls(port, device)

    def write(self, transaction: BusWrite) -> None:
        frame = encode_frame(transaction.register, transaction.data)
        servo_id, operation = transaction.servo_id, transaction.operation
        try:
            written = self._port.write(frame)
        except OSError as error:
            raise ServoBusError(servo_id, operation, f"{self.name}: write failed: {error}") from error
        if written is not None and written != len(frame):
            raise ServoBusError(servo_id, operation, f"{self.name}: wrote {written} of {len(frame)} bytes")

    def request_count(self, servo_id: int) -> None:
        request = read_request(servo_id)
        self._requested = None
        try:
            # A late answer to an earlier request must not pass for this one's.
            self._port.reset_input_buffer()
        except OSError as error:
            raise ServoBusError(servo_id, "read servo", f"{self.name}: flushing the input failed: {error}") from error
        self.write(request)
        self._requested = servo_id

    def fetch_count(self, servo_id: int) -> int:
        register = read_request(servo_id).register
        if self._requested != servo_id:
            raise ServoBusError(servo_id, "read servo", f"{self.name}: fetched without a request to this servo")
        self._requested = None
        frame = self._read_exactly(HEADER_LENGTH + 1, servo_id)
        if frame[:HEADER_LENGTH] != BOARD_HEADER:
            raise ServoBusError(servo_id, "read servo", f"{self.name}: answer starts with {frame[:2].hex(' ')}")
        frame += self._read_exactly(frame_length(frame[HEADER_LENGTH]) - len(frame), servo_id)
        try:
            kind, payload = decode_frame(frame)
        except FrameError as error:
            detail = f"{self.name}: bad answer {frame.hex(' ')}: {error}"
            raise ServoBusError(servo_id, "read servo", detail) from error
        if kind != POSITION_ANSWER_TYPE or len(payload) != _POSITION_ANSWER_PAYLOAD or payload[2] != register:
            raise ServoBusError(
                servo_id,
                "read servo",
                f"{self.name}: expected a position answer (type 0x{POSITION_ANSWER_TYPE:02x}) for register "
                f"0x{register:02x}, got {frame.hex(' ')}",
            )
        return int.from_bytes(payload[:2], "big")

    def _read_exactly(self, size: int, servo_id: int) -> bytes:
        try:
            data = self._port.read(size)
        except OSError as error:
            raise ServoBusError(servo_id, "read servo", f"{self.name}: read failed: {error}") from error
        if len(data) != size:
            raise ServoBusError(
                servo_id, "read servo", f"{self.name}: timed out after {len(data)} of {size} bytes"
            )
        return bytes(data)

    def close(self) -> None:
        self._port.close()
