"""What every DoFbot servo-bus backend (I2C, serial, simulated) offers, and how it fails.

A backend only moves bytes: it carries the register writes that `dofbot_protocol` builds and
reads one servo's raw position count. It knows nothing of joints or calibration. A read is two
calls, the request and the fetch of its answer, because the board needs a few milliseconds in
between (docs/dofbot-protocol.md, "Timing"): an arm on another bus is asked in that time. Every failure is
raised as a `ServoBusError` naming the servo and the operation; none is swallowed (the vendor
library catches bus errors and prints them, so a dead arm looks alive).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from types import ModuleType
from typing import Protocol


@dataclass(frozen=True)
class BusWrite:
    """One protocol command as the serial board takes it: its frame's command byte and payload
    (the I2C backend splits the one command that travels differently there, `i2c_block_writes`)."""

    register: int
    data: bytes
    operation: str  # what the write does, for error messages, e.g. "write servo"
    servo_id: int | None = None  # None: the write addresses all servos of the arm

    def __post_init__(self) -> None:
        if not 0 <= self.register <= 0xFF:
            raise ValueError(f"{self.operation}: register {self.register!r} is not one byte")
        if not isinstance(self.data, bytes):
            raise TypeError(f"{self.operation}: data must be bytes, got {type(self.data).__name__}")


class ServoBusError(RuntimeError):
    """A transaction on the servo bus failed: the servo (None: all of them), the operation, why."""

    def __init__(self, servo_id: int | None, operation: str, detail: str) -> None:
        self.servo_id = servo_id
        self.operation = operation
        target = "all servos" if servo_id is None else f"servo {servo_id}"
        super().__init__(f"{operation} ({target}): {detail}")


class ServoBus(Protocol):
    """The interface a `DofbotArm` drives; I2CBus, SerialBus and SimulatedServoBus implement it."""

    def write(self, transaction: BusWrite) -> None:
        """Carry one register write to the arm's controller board."""

    def request_count(self, servo_id: int) -> None:
        """Ask one servo for its position; `fetch_count` of the same servo is this bus's next call."""

    def fetch_count(self, servo_id: int) -> int:
        """The answer to the request: the raw 16-bit count (waiting until the board has it)."""

    def close(self) -> None:
        """Release the device; the bus cannot be used afterwards."""


def read_count(bus: ServoBus, servo_id: int) -> int:
    """One servo's position count, request and answer in a row."""
    bus.request_count(servo_id)
    return bus.fetch_count(servo_id)


class BackendPackageMissing(ImportError):
    """A hardware backend was chosen whose optional Python package is not installed."""


def import_backend_package(module: str, package: str, backend: str) -> ModuleType:
    """Import a backend's optional dependency at the moment that backend is chosen."""
    try:
        return importlib.import_module(module)
    except ImportError as error:
        raise BackendPackageMissing(
            f"the {backend} servo backend needs the Python package '{package}' "
            f"(import {module!r} failed: {error}); install it with: pip install {package}"
        ) from error
