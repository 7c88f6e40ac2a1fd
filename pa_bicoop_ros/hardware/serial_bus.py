"""The serial servo backend: a DoFbot controller board on /dev/ttyUSBn at 115200 baud, through pyserial.

Each protocol register write travels as one frame (serial_frame); a position read sends the read
request frame and waits for the answer frame. pyserial is optional and imported only by
`SerialBus.open`; everything else takes any object with pyserial's write/read/close, so tests drive
it with a fake port. A two-arm rig on one host uses one port per arm.
"""

from __future__ import annotations

from typing import Protocol

from pa_bicoop_ros.hardware.dofbot_protocol import read_request
from pa_bicoop_ros.hardware.serial_frame import HEADER, FrameError, decode_frame, encode_frame
from pa_bicoop_ros.hardware.servo_bus import BusWrite, ServoBusError, import_backend_package

BAUD_RATE = 115200
# Long enough for a six-byte answer at 115200 baud plus the board's turnaround.
READ_TIMEOUT_S = 0.05


class SerialPort(Protocol):
    """The part of serial.Serial this backend uses (read returns fewer bytes on timeout)."""

    def write(self, data: bytes) -> int | None: ...

    def read(self, size: int) -> bytes: ...

    def close(self) -> None: ...


class SerialBus:
    """A `ServoBus` on one serial port; port errors and bad answers become ServoBusError."""

    def __init__(self, port: SerialPort, name: str = "serial port") -> None:
        self._port = port
        self.name = name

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

    def read_count(self, servo_id: int) -> int:
        request = read_request(servo_id)
        self.write(request)
        frame = self._read_exactly(3, servo_id)
        if frame[:2] != HEADER:
            raise ServoBusError(servo_id, "read servo", f"{self.name}: answer starts with {frame[:2].hex(' ')}")
        frame += self._read_exactly(frame[2], servo_id)
        try:
            command, payload = decode_frame(frame)
        except FrameError as error:
            detail = f"{self.name}: bad answer {frame.hex(' ')}: {error}"
            raise ServoBusError(servo_id, "read servo", detail) from error
        if command != request.register or len(payload) != 2:
            raise ServoBusError(
                servo_id,
                "read servo",
                f"{self.name}: expected a 2-byte answer to command 0x{request.register:02x}, "
                f"got command 0x{command:02x} with {len(payload)} bytes",
            )
        return int.from_bytes(payload, "big")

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
