"""A DoFbot controller board and its six servos in software, behind the same `ServoBus` interface.

It decodes the very protocol writes the real backends send, so a driver runs on it unchanged in
tests and demos. Each servo, like the real ones, moves its target linearly from where it is to the
commanded position over the move time, and its position follows that moving target with a
first-order lag (time constant configurable), solved exactly between bus calls. Positions live in
wire angles within the real ranges; commands and read-backs are integer counts of the protocol's
position encoding, so the quantisation is the real one; read-back noise (in counts) is optional
and seeded.

Torque: off (register 0x1A) freezes every servo where it is, and `move_by_hand` then moves one as a
person would in teach mode; on again holds the current position. A position write drives its
servo again (assumed from the vendor's teach demos, which move the gripper with torque off).

Timing: with a `BusTiming` every transaction takes the time a real bus of that kind and speed
takes, spent in `sleep` (give a stepped clock a sleep that advances it), and a position request's
answer comes only after the board's settle time, so a driver's cycle on it lasts what it would on
the real bus. Without one (the default) the bus costs no time.
"""

from __future__ import annotations

import time
from typing import Callable, Sequence

import numpy as np

from pa_bicoop_ros.hardware.bus_timing import BusTiming
from pa_bicoop_ros.hardware.dofbot_protocol import (
    JOINT_OF_SERVO,
    TORQUE_REGISTER,
    WRITE_ALL_POSITIONS_REGISTER,
    WRITE_SERVO_REGISTER,
    check_servo_angle,
    check_servo_id,
    count_range,
    count_to_wire_angle,
    wire_angle,
    wire_angle_to_count,
)
from pa_bicoop_ros.hardware.servo_bus import BusWrite, ServoBusError

# The vendor home pose in servo angles: every arm servo at 90 degrees, gripper at 50.
VENDOR_HOME_DEG = (90.0, 90.0, 90.0, 90.0, 90.0, 50.0)
SERVO_COUNT = len(JOINT_OF_SERVO)
_SERVO_IDS = tuple(JOINT_OF_SERVO)
# How near its still target a held servo is put there (wire degrees; a position count is 0.08).
SETTLED_DEG = 1e-9


class SteppedClock:
    """A clock that stands still until `sleep` moves it: with it, a timed bus's transactions (and
    whatever else the caller sleeps) are all that pass time, exactly and reproducibly."""

    def __init__(self, start_s: float = 0.0) -> None:
        self.now = start_s

    def __call__(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        if seconds < 0:
            raise ValueError(f"cannot sleep {seconds:g} s")
        self.now += seconds


class SimulatedServoBus:
    """Six simulated bus servos; `clock` (seconds, monotonic) and `sleep` are injectable so tests step time exactly."""

    def __init__(
        self,
        time_constant_s: float = 0.05,
        initial_angles_deg: Sequence[float] = VENDOR_HOME_DEG,
        read_noise_counts: float = 0.0,
        seed: int | None = 0,
        clock: Callable[[], float] = time.monotonic,
        timing: BusTiming | None = None,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        if not np.isfinite(time_constant_s) or time_constant_s <= 0:
            raise ValueError(f"time_constant_s must be a positive number of seconds, got {time_constant_s!r}")
        if not np.isfinite(read_noise_counts) or read_noise_counts < 0:
            raise ValueError(f"read_noise_counts must be >= 0, got {read_noise_counts!r}")
        if len(initial_angles_deg) != SERVO_COUNT:
            raise ValueError(f"initial_angles_deg needs {SERVO_COUNT} angles, got {len(initial_angles_deg)}")
        if timing is not None and (clock is time.monotonic) != (sleep is time.sleep):
            raise ValueError("a timed simulated bus needs a clock and a sleep that agree: give both or neither")
        wire = [
            wire_angle(servo_id, check_servo_angle(servo_id, float(angle), "initial angle"))
            for servo_id, angle in zip(_SERVO_IDS, initial_angles_deg)
        ]
        self.time_constant_s = float(time_constant_s)
        self.read_noise_counts = float(read_noise_counts)
        self._rng = np.random.default_rng(seed)
        self._clock = clock
        self.timing = timing
        self._sleep = sleep
        self._time = clock()
        self._position = np.array(wire, dtype=np.float64)  # wire degrees
        # The moving target: from `_ramp_from` at `_ramp_start` to `_ramp_to` over `_ramp_duration`.
        self._ramp_from = self._position.copy()
        self._ramp_to = self._position.copy()
        self._ramp_start = np.full(SERVO_COUNT, self._time)
        self._ramp_duration = np.zeros(SERVO_COUNT)
        self._torque = np.ones(SERVO_COUNT, dtype=bool)
        self._resting = True  # every held servo exactly at a target that no longer moves (`_settle`)
        self._requested: tuple[int, float] | None = None  # (servo id, when its request arrived)
        self._closed = False

    # --- the ServoBus interface -------------------------------------------------------------

    def write(self, transaction: BusWrite) -> None:
        self._check_open(transaction.servo_id, transaction.operation)
        if self.timing is not None:
            self._sleep(self.timing.write_s(transaction))
        self._advance()
        register, data = transaction.register, transaction.data
        if WRITE_SERVO_REGISTER + 1 <= register <= WRITE_SERVO_REGISTER + SERVO_COUNT:
            self._require_length(transaction, 4)
            index = register - WRITE_SERVO_REGISTER - 1
            count, time_ms = int.from_bytes(data[:2], "big"), int.from_bytes(data[2:], "big")
            self._start_move(index, transaction, count, time_ms)
        elif register == WRITE_ALL_POSITIONS_REGISTER:
            self._require_length(transaction, 2 * SERVO_COUNT + 2)
            time_ms = int.from_bytes(data[-2:], "big")
            for index in range(SERVO_COUNT):
                count = int.from_bytes(data[2 * index : 2 * index + 2], "big")
                self._start_move(index, transaction, count, time_ms)
        elif register == TORQUE_REGISTER:
            self._require_length(transaction, 1)
            self._set_torque(bool(data[0]))
        else:
            detail = f"register 0x{register:02x} is not simulated"
            raise ServoBusError(transaction.servo_id, transaction.operation, detail)

    def request_count(self, servo_id: int) -> None:
        self._check_open(servo_id, "read servo")
        check_servo_id(servo_id)
        self._requested = None
        if self.timing is not None:
            self._sleep(self.timing.request_s(servo_id))
        self._requested = (servo_id, self._clock())

    def fetch_count(self, servo_id: int) -> int:
        self._check_open(servo_id, "read servo")
        if self._requested is None or self._requested[0] != servo_id:
            raise ServoBusError(servo_id, "read servo", "fetched without a request to this servo")
        requested_at, self._requested = self._requested[1], None
        if self.timing is not None:
            wait = requested_at + self.timing.read_settle_s - self._clock()
            self._sleep(max(wait, 0.0) + self.timing.fetch_s())
        self._advance()
        index = servo_id - 1
        wire_deg = self._position[index]
        if self.read_noise_counts > 0:
            degrees_per_count = count_to_wire_angle(servo_id, 1) - count_to_wire_angle(servo_id, 0)
            wire_deg += self._rng.normal(0.0, self.read_noise_counts) * degrees_per_count
        return wire_angle_to_count(servo_id, wire_deg)

    def close(self) -> None:
        self._closed = True

    # --- what a test or demo can see and do -------------------------------------------------

    @property
    def angles_deg(self) -> np.ndarray:
        """The servos' true (unquantised) positions now, as servo angles (degrees)."""
        self._advance()
        return np.array([wire_angle(servo_id, w) for servo_id, w in zip(_SERVO_IDS, self._position)])

    @property
    def torque_on(self) -> np.ndarray:
        return self._torque.copy()

    def move_by_hand(self, servo_id: int, angle_deg: float) -> None:
        """Put a servo whose torque is off at `angle_deg` (servo angle), as a hand would in teach mode."""
        check_servo_id(servo_id)
        self._advance()
        index = servo_id - 1
        if self._torque[index]:
            raise ValueError(f"servo {servo_id} has torque on and holds its position: switch torque off first")
        angle = check_servo_angle(servo_id, float(angle_deg), "move by hand")
        self._position[index] = wire_angle(servo_id, angle)

    # --- the servo model --------------------------------------------------------------------

    def _start_move(self, index: int, transaction: BusWrite, count: int, time_ms: int) -> None:
        servo_id = index + 1
        low, high = count_range(servo_id)
        if not low <= count <= high:
            detail = f"count {count} is outside the position encoding [{low}, {high}]"
            raise ServoBusError(servo_id, transaction.operation, detail)
        self._ramp_from[index] = self._position[index]
        self._ramp_to[index] = count_to_wire_angle(servo_id, count)
        self._ramp_start[index] = self._time
        self._ramp_duration[index] = time_ms / 1000.0
        self._torque[index] = True
        # A hold (the driver sends one every cycle) keeps the servos at rest.
        self._resting = self._resting and self._ramp_to[index] == self._position[index]

    def _set_torque(self, on: bool) -> None:
        if on:
            # Hold where the servos are now, not where they were last sent.
            self._ramp_from[:] = self._position
            self._ramp_to[:] = self._position
            self._ramp_duration[:] = 0.0
        self._torque[:] = on
        self._resting = True  # held where they are, or all free

    def _reference(self, at: float) -> np.ndarray:
        """The moving target of every servo at time `at`."""
        with np.errstate(invalid="ignore", divide="ignore"):
            fraction = np.where(self._ramp_duration > 0, (at - self._ramp_start) / self._ramp_duration, 1.0)
        return self._ramp_from + (self._ramp_to - self._ramp_from) * np.clip(fraction, 0.0, 1.0)

    def _advance(self) -> None:
        """Bring every servo from the last bus call to now: exact first-order lag behind the target."""
        now = self._clock()
        elapsed = now - self._time
        if elapsed < 0:
            raise ValueError(f"the clock went backwards by {-elapsed:g} s")
        if elapsed == 0 or self._resting:
            self._time = now
            return
        tau = self.time_constant_s
        reference = self._reference(self._time)
        with np.errstate(invalid="ignore", divide="ignore"):
            slope = (self._ramp_to - self._ramp_from) / self._ramp_duration
        # While the target still ramps, x' = (r - x) / tau with r = r0 + s t has the exact solution
        # x = r - s tau + (x0 - r0 + s tau) e^(-t / tau).
        ramping = np.clip(self._ramp_start + self._ramp_duration - self._time, 0.0, elapsed)
        slope = np.where(ramping > 0, slope, 0.0)
        decay = np.exp(-ramping / tau)
        position = reference + slope * (ramping - tau) + (self._position - reference + slope * tau) * decay
        # Then the target stands still: x = r + (x0 - r) e^(-t/tau).
        settled = self._reference(now)
        position = settled + (position - settled) * np.exp(-(elapsed - ramping) / tau)
        self._position = np.where(self._torque, position, self._position)
        self._time = now
        self._resting = self._settle()

    def _settle(self) -> bool:
        """Once every held servo is within SETTLED_DEG of a target that no longer moves, put it
        there: the lag's remainder would only shrink (e^(-t / tau)) far below a count, and a servo
        at rest costs nothing to advance (the driver reads and holds every servo 50 times a second)."""
        still = self._ramp_start + self._ramp_duration <= self._time
        near = np.abs(self._position - self._ramp_to) <= SETTLED_DEG
        if not np.all(~self._torque | (still & near)):
            return False
        self._position = np.where(self._torque, self._ramp_to, self._position)
        return True

    def _require_length(self, transaction: BusWrite, length: int) -> None:
        if len(transaction.data) != length:
            raise ServoBusError(
                transaction.servo_id,
                transaction.operation,
                f"register 0x{transaction.register:02x} takes {length} bytes, got {len(transaction.data)}",
            )

    def _check_open(self, servo_id: int | None, operation: str) -> None:
        if self._closed:
            raise ServoBusError(servo_id, operation, "the simulated bus is closed")

