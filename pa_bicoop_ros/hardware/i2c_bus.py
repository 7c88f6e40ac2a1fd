"""The I2C servo backend: the DoFbot controller board at address 0x15 on a Linux I2C bus, through smbus2.

smbus2 is optional and imported only by `I2CBus.open`; everything else takes any object with the
two SMBus calls used here, so tests drive it with a fake that records every transaction. Every
write is an I2C block write (a one-byte block is the same bytes on the wire as SMBus "write byte
data"). The vendor board and library use one fixed bus and address: two I2C arms need two buses.
"""

from __future__ import annotations

import time
from typing import Callable, Protocol, Sequence

from pa_bicoop_ros.hardware.dofbot_protocol import I2C_ADDRESS, read_request
from pa_bicoop_ros.hardware.servo_bus import BusWrite, ServoBusError, import_backend_package

# The board needs this long between the read request and the answer (vendor library: 3 ms).
READ_DELAY_S = 0.003
DEFAULT_BUS_NUMBER = 1


class SMBusDevice(Protocol):
    """The part of smbus2.SMBus this backend uses."""

    def write_i2c_block_data(self, i2c_addr: int, register: int, data: Sequence[int]) -> None: ...

    def read_word_data(self, i2c_addr: int, register: int) -> int: ...

    def close(self) -> None: ...


def swap_word_bytes(word: int) -> int:
    """SMBus words arrive low byte first; the board sends its count high byte first."""
    return ((word & 0xFF) << 8) | ((word >> 8) & 0xFF)


class I2CBus:
    """A `ServoBus` on one I2C device; bus errors (OSError from the kernel) become ServoBusError."""

    def __init__(
        self,
        device: SMBusDevice,
        address: int = I2C_ADDRESS,
        read_delay_s: float = READ_DELAY_S,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self._device = device
        self.address = address
        self._read_delay_s = read_delay_s
        self._sleep = sleep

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
        try:
            self._device.write_i2c_block_data(self.address, transaction.register, list(transaction.data))
        except OSError as error:
            raise ServoBusError(
                transaction.servo_id,
                transaction.operation,
                f"I2C write to register 0x{transaction.register:02x} at 0x{self.address:02x} failed: {error}",
            ) from error

    def read_count(self, servo_id: int) -> int:
        request = read_request(servo_id)
        self.write(request)
        self._sleep(self._read_delay_s)
        try:
            word = self._device.read_word_data(self.address, request.register)
        except OSError as error:
            raise ServoBusError(
                servo_id, "read servo", f"I2C read of register 0x{request.register:02x} failed: {error}"
            ) from error
        return swap_word_bytes(word)

    def close(self) -> None:
        self._device.close()
