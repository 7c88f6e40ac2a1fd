"""Both DoFbots behind one safety layer: the dofbot_driver node's core, runnable without ROS.

Each control cycle reads both arms back, feeds the safety layer, forms the command of this
instant and sends the safety layer's verdict target (accepted, or the hold position) to the
servos. Commands come either streamed (the trajectory node's joint commands, all twelve joints)
or as a JointTrajectory per arm, followed from where the arm was commanded to be when it arrived
(after its last point the arm keeps that point). The newest of the two wins for each arm.

A JointTrajectoryController joins points that carry positions only by straight lines. Here they
are joined by a natural cubic spline, whose acceleration is continuous: the safety layer differences
the commands of the cycles at their own, uneven, instants, and a straight-line velocity that
jumps at every point reads as hundreds of rad/s^3 of jerk over the 5 ms between a late cycle and
the next (a loaded machine made the driver refuse a dense minimum-jerk trajectory that way). The
spline's divided differences never exceed its own velocity, acceleration and jerk. Send densely
sampled trajectories (trajectory_node samples at the control period), where the spline is the
motion sampled: between coarse points it bends (and may overshoot a point), and the safety layer
judges what it does.

Streamed commands are queued as they are received and judged in order at the next cycle (after
the node has drained its subscription), each against the one before over their own stamps, so a
driver cycle that comes late sees the same continuous stream trajectory_node sent; the newest
accepted one is written. Freshness is judged by when a command was received.

Writes: each written target is approached from the last one at no more than each joint's velocity
limit over the interval since the last write (one to two periods, or the typical measured write
interval when the bus is slower: docs/dofbot-protocol.md "Timing"), which is also its move time,
so each target is reached as the next one arrives. After a late cycle or a pause the servos follow
the stream at their speed instead of sprinting after it, and catch up as it slows: the bus
rate-limits itself. (The target written then lies on the joint-space segment towards the newest
accepted command, which the safety layer checked.)

Reads: servo buses are read together (dofbot_arm.read_arms_together); read retries and failures
are counted, and the achieved write and read rates measured (`bus_statistics`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pa_bicoop_ros.cell.config import ARM_JOINTS, ARM_SIDES, GRIPPER_INDEX
from pa_bicoop_ros.control.safety import JointCommand, SafetyLayer, SafetyVerdict, VerdictKind
from pa_bicoop_ros.hardware.dofbot_arm import DofbotArm, ReadCounters, read_arms_together
from pa_bicoop_ros.hardware.rate_meter import RateMeter

_JOINTS = len(ARM_JOINTS)
GRIPPER_TOGGLE_MOVE_TIME_S = 0.5


class FollowedTrajectory:
    """One arm's positions (k, 6) at knot times (k,) seconds after start_s, joined by a natural
    cubic spline (zero acceleration at the first and last knot); outside the knots, the nearest one."""

    def __init__(self, start_s: float, knot_times: np.ndarray, knot_positions: np.ndarray) -> None:
        self.start_s = start_s
        self.knot_times = np.asarray(knot_times, dtype=np.float64)
        self.knot_positions = np.asarray(knot_positions, dtype=np.float64)
        self._knot_accelerations = natural_spline_accelerations(self.knot_times, self.knot_positions)

    @classmethod
    def starting_from(cls, initial: np.ndarray, times: np.ndarray, positions: np.ndarray, start_s: float):
        """A trajectory whose first point lies in the future starts from `initial` at start_s."""
        if times[0] > 0:
            times, positions = np.concatenate([[0.0], times]), np.vstack([initial, positions])
        return cls(start_s, times, positions)

    def at(self, now_s: float) -> np.ndarray:
        times, positions, accelerations = self.knot_times, self.knot_positions, self._knot_accelerations
        t = min(max(now_s - self.start_s, times[0]), times[-1])
        if times.size == 1:
            return positions[0].copy()
        i = min(int(np.searchsorted(times, t, side="right")) - 1, times.size - 2)
        h = times[i + 1] - times[i]
        after = (t - times[i]) / h
        before = 1.0 - after
        return (before * positions[i] + after * positions[i + 1]
                + ((before**3 - before) * accelerations[i] + (after**3 - after) * accelerations[i + 1]) * h * h / 6.0)


def natural_spline_accelerations(times: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """The second derivatives (k, n) at the knots of the natural cubic spline through positions (k, n)
    at strictly increasing times (k,): the tridiagonal system solved by the Thomas algorithm."""
    accelerations = np.zeros_like(positions)
    if times.size < 3:
        return accelerations  # one point or a straight line
    h = np.diff(times)
    slopes = np.diff(positions, axis=0) / h[:, None]
    lower, diagonal, upper = h[:-1], 2.0 * (h[:-1] + h[1:]), h[1:]
    rhs = 6.0 * np.diff(slopes, axis=0)
    n = diagonal.size
    upper_prime, rhs_prime = np.empty(n), np.empty_like(rhs)
    upper_prime[0], rhs_prime[0] = upper[0] / diagonal[0], rhs[0] / diagonal[0]
    for i in range(1, n):
        pivot = diagonal[i] - lower[i] * upper_prime[i - 1]
        upper_prime[i] = upper[i] / pivot
        rhs_prime[i] = (rhs[i] - lower[i] * rhs_prime[i - 1]) / pivot
    inner = accelerations[1:-1]
    inner[-1] = rhs_prime[-1]
    for i in range(n - 2, -1, -1):
        inner[i] = rhs_prime[i] - upper_prime[i] * inner[i + 1]
    return accelerations


@dataclass(frozen=True)
class DriverCycle:
    measured: np.ndarray  # (12,) read back this cycle
    verdict: SafetyVerdict


class BimanualDriver:
    def __init__(self, arms: dict[str, DofbotArm], safety: SafetyLayer) -> None:
        if set(arms) != set(ARM_SIDES):
            raise ValueError(f"the driver needs both arms {ARM_SIDES}, got {sorted(arms)}")
        self.arms = arms
        self.safety = safety
        self.period_s = safety.parameters.control_period_s
        self.read_counters = ReadCounters()
        self.write_rate = RateMeter(self.period_s)
        self.read_rate = RateMeter(self.period_s)
        self._max_velocity = np.asarray(safety.limits.velocity, dtype=np.float64)
        self._last_write_s = 0.0
        self._last_target: np.ndarray | None = None  # the last positions written to the servos
        self._queued: list[JointCommand] = []  # streamed commands received since the last cycle
        self._received_s: float | None = None  # when the newest streamed command was received
        self._streamed: dict[str, tuple[np.ndarray, float]] = {}  # side -> (positions, stamp)
        self._trajectories: dict[str, FollowedTrajectory] = {}
        self._measured: np.ndarray | None = None
        self.teaching = False

    def set_joint_command(self, positions: np.ndarray, stamp_s: float, received_s: float | None = None) -> None:
        """A streamed command of all twelve joints (cell order), stamped by its producer and taken
        from the queue at `received_s`; it replaces any followed trajectory. Judged at the next cycle."""
        positions = np.asarray(positions, dtype=np.float64)
        self._queued.append(JointCommand(positions, stamp_s, received_s=received_s))
        self._received_s = received_s
        for index, side in enumerate(ARM_SIDES):
            self._streamed[side] = (positions[index * _JOINTS:(index + 1) * _JOINTS], stamp_s)
            self._trajectories.pop(side, None)

    def follow_trajectory(self, side: str, times: np.ndarray, positions: np.ndarray, start_s: float) -> None:
        """Follow one arm's JointTrajectory (times after start_s, positions (n, 6) in ARM_JOINTS order)."""
        times = np.asarray(times, dtype=np.float64)
        positions = np.asarray(positions, dtype=np.float64)
        if times.ndim != 1 or times.size == 0 or positions.shape != (times.size, _JOINTS):
            raise ValueError(f"{side} trajectory: expected n times and (n, {_JOINTS}) positions, "
                             f"got {times.shape} and {positions.shape}")
        if not (np.all(np.isfinite(times)) and np.all(np.isfinite(positions))):
            raise ValueError(f"{side} trajectory: times and positions must be finite")
        if times[0] < 0 or np.any(np.diff(times) <= 0):
            raise ValueError(f"{side} trajectory: times must start at or after 0 and strictly increase")
        initial = self._arm_command(side, start_s)
        if initial is None:
            initial = positions[0] if self._measured is None else self._measured_arm(side)
        self._trajectories[side] = FollowedTrajectory.starting_from(initial, times, positions, start_s)
        self._streamed.pop(side, None)
        for other in ARM_SIDES:
            if self._arm_command(other, start_s) is None and self._measured is not None:
                # An arm nobody has commanded yet keeps still where it is, so the other can move.
                here = self._measured_arm(other)
                self._trajectories[other] = FollowedTrajectory(start_s, np.zeros(1), here[None])

    def read(self, now_s: float) -> np.ndarray:
        """Both arms' twelve joint positions, read back from the servos (and given to the safety layer)."""
        arms = [self.arms[side] for side in ARM_SIDES]
        if all(isinstance(arm, DofbotArm) for arm in arms):
            measured = np.concatenate(read_arms_together(arms, self.read_counters))
        else:  # arms that are no servo buses (the simulator's) read one after the other
            measured = np.concatenate([arm.read_positions() for arm in arms])
        self.read_rate.tick(now_s)
        self.safety.observe_joint_state(measured, now_s)
        self._measured = measured
        return measured

    def _measured_arm(self, side: str) -> np.ndarray:
        index = ARM_SIDES.index(side)
        return self._measured[index * _JOINTS:(index + 1) * _JOINTS].copy()

    def cycle(self, now_s: float) -> DriverCycle:
        """Read both arms, judge what was commanded since the last cycle, write the verdict's target.

        The verdict returned is the first refusal among the queued commands, if any, else the
        verdict on the newest (so a refusal is reported even when later commands pass)."""
        measured = self.read(now_s)
        if self.teaching:
            # Hands move the arms: nothing is commanded; the watchdog state stays fresh from the reads.
            self._queued.clear()
            return DriverCycle(measured, self.safety.check(None, now_s))
        verdicts = [self.safety.check(command, now_s) for command in self._queued]
        self._queued.clear()
        if not verdicts or any(side in self._trajectories for side in ARM_SIDES):
            verdicts.append(self.safety.check(self._command(now_s), now_s))
        verdict = verdicts[-1]
        if verdict.target is not None:
            window = self._write_window(now_s)
            target = self._rate_limited(verdict, window)
            for index, side in enumerate(ARM_SIDES):
                self.arms[side].command(target[index * _JOINTS:(index + 1) * _JOINTS], window)
            self._last_write_s, self._last_target = now_s, target
            self.write_rate.tick(now_s)
        refused = next((v for v in verdicts if v.kind is VerdictKind.REFUSED), None)
        return DriverCycle(measured, refused or verdict)

    def _write_window(self, now_s: float) -> float:
        """The time the next write covers, and its move time: the interval since the last one,
        from one period (or the bus's typical write interval, if longer) up to two periods (after
        a longer pause the servos do not make up for it by going faster)."""
        shortest = max(self.period_s, self.write_rate.typical_interval_s)
        interval = shortest if self._last_target is None else now_s - self._last_write_s
        return min(max(interval, shortest), 2.0 * shortest)

    def _rate_limited(self, verdict: SafetyVerdict, window_s: float) -> np.ndarray:
        """The target to write now: the verdict's, approached from the last written target by at
        most each joint's velocity limit over the window; an e-stop stops at once."""
        target = verdict.target
        if self._last_target is None or verdict.kind is VerdictKind.STOPPED:
            return target.copy()
        reach = self._max_velocity * window_s
        return self._last_target + np.clip(target - self._last_target, -reach, reach)

    def bus_statistics(self) -> dict[str, float | int]:
        """The achieved rates (Hz) of writes and of joint-state reads, and the reads retried or failed."""
        return {
            "write_rate_hz": round(self.write_rate.rate_hz, 2),
            "read_rate_hz": round(self.read_rate.rate_hz, 2),
            "retried_reads": self.read_counters.retried,
            "failed_reads": self.read_counters.failed,
        }

    def set_teach_mode(self, enabled: bool) -> None:
        """Torque off on both arms so a person can move them; positions are still read back."""
        for arm in self.arms.values():
            arm.set_teach_mode(enabled)
        self.teaching = enabled
        self._last_target = None  # the hands moved the arms: steps count from where they are
        self.write_rate.restart()  # no writes while teaching: that pause is not the bus's rate
        self._streamed.clear()
        self._trajectories.clear()
        self._queued.clear()
        # Hands moved the arms: the next motion starts from rest where they are.
        self.safety.forget_commands()

    def toggle_gripper(self, side: str, open_rad: float, closed_rad: float) -> float:
        """Open a closed gripper or close an open one (also in teach mode); returns the new target."""
        current = self.arms[side].read_positions()[GRIPPER_INDEX]
        target = open_rad if abs(current - closed_rad) < abs(current - open_rad) else closed_rad
        self.arms[side].command_joint("grip_joint", target, GRIPPER_TOGGLE_MOVE_TIME_S)
        return target

    def _arm_command(self, side: str, now_s: float) -> np.ndarray | None:
        if side in self._trajectories:
            return self._trajectories[side].at(now_s)
        if side in self._streamed:
            return self._streamed[side][0]
        return None

    def _command(self, now_s: float) -> JointCommand | None:
        parts, stamps = [], []
        for side in ARM_SIDES:
            positions = self._arm_command(side, now_s)
            if positions is None:
                return None  # nothing commanded yet: the safety layer holds both arms where they are
            parts.append(positions)
            # A followed trajectory is a deliberate command for as long as it lasts and after it.
            stamps.append(self._streamed[side][1] if side in self._streamed else now_s)
        received = None if self._trajectories else self._received_s
        return JointCommand(np.concatenate(parts), min(stamps), received_s=received)
