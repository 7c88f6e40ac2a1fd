"""The I2C servo backend: the DoFbot controller board at address 0x15 on a Linux I2C bus, through smbus2.

smbus2 is optional and imported only by `I2CBus.open`; everything else takes any object with the
two SMBus calls used here, so tests drive it with a fake that records every transaction. Every
write is an I2C block write (a one-byte block is the same bytes on the wire as SMBus "write byte
data"), byte for byte what the vendor's I2C library sends (docs/dofbot-protocol.md). The board
has one fixed address: two I2C arms need two buses (a Raspberry Pi's bus 1, a Jetson Orin's 7...).
"""

from __future__ import annotations

import time
from typing import Callable, Protocol, Sequence

from pa_bicoop_ros.hardware.dofbot_protocol import (
    I2C_ADDRESS,
    WRITE_ALL_POSITIONS_REGISTER,
    WRITE_ALL_TIME_REGISTER,
    read_request,
)
from pa_bicoop_ros.hardware.servo_bus import BusWrite, ServoBusError, import_backend_package

# The board needs this long between the read request and the answer (vendor library: 3 ms).
READ_DELAY_S = 0.003
DEFAULT_BUS_NUMBER = 1
# A read request carries one byte on I2C (the vendor library writes 0); the serial frame none.
_READ_REQUEST_DATA = b"\x00"


class SMBusDevice(Protocol):
    """The part of smbus2.SMBus this backend uses."""

    def write_i2c_block_data(self, i2c_addr: int, register: int, data: Sequence[int]) -> None: ...

    def read_word_data(self, i2c_addr: int, register: int) -> int: ...

    def close(self) -> None: ...


def swap_word_bytes(word: int) -> int:
    """SMBus words arrive low byte first; the board sends its count high byte first."""
    return ((word & 0xFF) << 8) | ((word >> 8) & 0xFF)


def i2c_block_writes(write: BusWrite) -> list[tuple[int, bytes]]:
    """The (register, data) block writes that carry one protocol write on I2C.

    Only the six-servo write differs from its serial frame: its move time goes first, on its own,
    to register 0x1E, then the six positions to 0x1D.
    """
    if write.register == WRITE_ALL_POSITIONS_REGISTER:
        return [(WRITE_ALL_TIME_REGISTER, write.data[-2:]), (WRITE_ALL_POSITIONS_REGISTER, write.data[:-2])]
    return [(write.register, write.data)]


class I2CBus:
    """A `ServoBus` on one I2C device; bus errors (OSError from the kernel) become ServoBusError."""

    def __init__(
        self,
        device: SMBusDevice,
        address: int = I2C_ADDRESS,
        read_delay_s: float = READ_DELAY_S,
        sleep: Callable[[float], None] = time.sleep,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._device = device
        self.address = address
        self._read_delay_s = read_delay_s
        self._sleep = sleep
        self._clock = clock
        self._requested: tuple[int, float] | None = None  # (servo id, when its request went out)

    @classmethod
    def open(cls, bus_number: int = DEFAULT_BUS_NUMBER, address: int = I2C_ADDRESS) -> "I2CBus":
        """Open /dev/i2c-<bus_number> with smbus2 (which must be installed: `pip install smbus2`)."""
        smbus2 = import_backend_package("smbus2", "smbus2", "I2C")
        try:
            device = smbus2.SMBus(bus_number)
        except OSError as error:
            raise ServoBusError(None, f"open I2C bus {bus_number}", str(error)) from error
        return cls(device, address)

    def write(self, transaction: BusWrite) -> None:
        for register, data in i2c_block_writes(transaction):
            self._write_block(transaction, register, data)

    def request_count(self, servo_id: int) -> None:
        request = read_request(servo_id)
        self._requested = None
        self._write_block(request, request.register, _READ_REQUEST_DATA)
        self._requested = (servo_id, self._clock())

    def fetch_count(self, servo_id: int) -> int:
        request = read_request(servo_id)
        if self._requested is None or self._requested[0] != servo_id:
            raise ServoBusError(servo_id, "read servo", "fetched without a request to this servo")
        wait = self._requested[1] + self._read_delay_s - self._clock()
        self._requested = None
        if wait > 0:
            self._sleep(wait)
        try:
            word = self._device.read_word_data(self.address, request.register)
        except OSError as error:
            raise ServoBusError(
                servo_id, "read servo", f"I2C read of register 0x{request.register:02x} failed: {error}"
            ) from error
        return swap_word_bytes(word)

    def close(self) -> None:
        self._device.close()

    def _write_block(self, transaction: BusWrite, register: int, data: bytes) -> None:
        try:
            self._device.write_i2c_block_data(self.address, register, list(data))
        except OSError as error:
            raise ServoBusError(
                transaction.servo_id,
                transaction.operation,
                f"I2C write to register 0x{register:02x} at 0x{self.address:02x} failed: {error}",
            ) from error
