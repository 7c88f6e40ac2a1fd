"""How long each DoFbot bus transaction takes, for the simulated bus (docs/dofbot-protocol.md, "Timing").

I2C: a transaction is START, the address byte, its bytes, STOP, at 9 clock cycles a byte (8 bits
and the acknowledge). A block write carries the register and its data (the six-servo write is two
of them, `i2c_block_writes`); the read request is a block write of one byte; fetching the answer
is a word read: the register, a repeated START, the address again and two bytes. Each transaction
also costs the host a fixed overhead (the system call into the kernel's I2C driver), and the board
needs its settle time between a request and the answer.

Serial (8N1: 10 bit times a byte): a write is its frame; a read is the 5-byte request frame, the
board's turnaround while it asks the servo (the settle time), then the 8-byte answer frame. Each
transfer costs a fixed overhead (the USB serial adapter's latency).

The overheads and the serial turnaround are estimates (docs/dofbot-protocol.md says from what),
settable here; the I2C settle time is the vendor library's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pa_bicoop_ros.hardware.dofbot_protocol import read_request
from pa_bicoop_ros.hardware.i2c_bus import READ_DELAY_S, i2c_block_writes
from pa_bicoop_ros.hardware.serial_bus import BAUD_RATE
from pa_bicoop_ros.hardware.serial_frame import encode_frame
from pa_bicoop_ros.hardware.servo_bus import BusWrite

BACKENDS = ("i2c", "serial")
I2C_CLOCK_HZ = 100_000.0  # the Raspberry Pi's and the Jetson's default I2C clock
I2C_TRANSACTION_OVERHEAD_S = 0.0002
SERIAL_TRANSFER_OVERHEAD_S = 0.0005
SERIAL_TURNAROUND_S = 0.0015
_I2C_BITS_PER_BYTE = 9
_I2C_FRAMING_BITS = 2  # START and STOP
_SERIAL_BITS_PER_BYTE = 10
_SERIAL_ANSWER_BYTES = 8  # ff fb 06 0a posH posL register SUM
_I2C_WORD_READ_BYTES = 5  # address, register, address, two bytes
_I2C_REPEATED_START_BITS = 1


@dataclass(frozen=True)
class BusTiming:
    """The time cost of each transaction on one arm's bus: `backend` at `bit_rate_hz` (I2C clock or baud)."""

    backend: str
    bit_rate_hz: float
    transaction_overhead_s: float
    read_settle_s: float

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise ValueError(f"bus timing: backend must be one of {', '.join(BACKENDS)}, got {self.backend!r}")
        for name in ("bit_rate_hz", "transaction_overhead_s", "read_settle_s"):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0 or (name == "bit_rate_hz" and value == 0):
                kind = "positive" if name == "bit_rate_hz" else ">= 0"
                raise ValueError(f"bus timing: {name} must be finite and {kind}, got {value!r}")

    @classmethod
    def i2c(cls, clock_hz: float = I2C_CLOCK_HZ, transaction_overhead_s: float = I2C_TRANSACTION_OVERHEAD_S,
            read_settle_s: float = READ_DELAY_S) -> "BusTiming":
        return cls("i2c", float(clock_hz), transaction_overhead_s, read_settle_s)

    @classmethod
    def serial(cls, baud_rate: float = BAUD_RATE, transaction_overhead_s: float = SERIAL_TRANSFER_OVERHEAD_S,
               read_settle_s: float = SERIAL_TURNAROUND_S) -> "BusTiming":
        return cls("serial", float(baud_rate), transaction_overhead_s, read_settle_s)

    @classmethod
    def parse(cls, spec: str) -> "BusTiming | None":
        """"none", or a backend with an optional bit rate: "i2c", "i2c@400000", "serial@115200"."""
        if spec == "none":
            return None
        backend, _, rate = spec.partition("@")
        if backend not in BACKENDS:
            raise ValueError(f"bus timing {spec!r}: expected none, i2c[@clock_hz] or serial[@baud_rate]")
        try:
            rates = [float(rate)] if rate else []
        except ValueError:
            raise ValueError(f"bus timing {spec!r}: the bit rate {rate!r} is not a number") from None
        return getattr(cls, backend)(*rates)

    def write_s(self, write: BusWrite) -> float:
        if self.backend == "i2c":
            return sum(self._i2c_transaction_s(1 + len(data)) for _, data in i2c_block_writes(write))
        return self._serial_transfer_s(len(encode_frame(write.register, write.data)))

    def request_s(self, servo_id: int) -> float:
        if self.backend == "i2c":
            return self._i2c_transaction_s(2)  # the register and the request's 0 byte
        request = read_request(servo_id)
        return self._serial_transfer_s(len(encode_frame(request.register, request.data)))

    def fetch_s(self) -> float:
        if self.backend == "i2c":
            bits = _I2C_BITS_PER_BYTE * _I2C_WORD_READ_BYTES + _I2C_FRAMING_BITS + _I2C_REPEATED_START_BITS
            return self.transaction_overhead_s + bits / self.bit_rate_hz
        return self._serial_transfer_s(_SERIAL_ANSWER_BYTES)

    def _i2c_transaction_s(self, data_bytes: int) -> float:
        """A write of `data_bytes` after the address byte."""
        bits = _I2C_BITS_PER_BYTE * (1 + data_bytes) + _I2C_FRAMING_BITS
        return self.transaction_overhead_s + bits / self.bit_rate_hz

    def _serial_transfer_s(self, frame_bytes: int) -> float:
        return self.transaction_overhead_s + _SERIAL_BITS_PER_BYTE * frame_bytes / self.bit_rate_hz
