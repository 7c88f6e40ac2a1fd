"""How fast sim_node's simulated clock runs against the wall clock.

At rate_factor 1 the simulator is the hardware's stand-in and never waits for anyone: the world
does not. Above 1 the speed-up is a convenience (recording demonstrations faster), and the nodes
the simulator drives (trajectory_node streaming commands, the recorder) must keep up with it; on a
loaded machine they cannot, and an episode that would succeed in real time then fails on
commands that arrive too late (the driver holds the arms after command_timeout_s) or on a time
limit spent before the trajectory node has even started. So while the chain is behind
(`ChainLag.behind`), the simulator slows down to real time, never below, and speeds up again
once the chain has caught up: a slow machine makes a recording slower, not different.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

# trajectory_node states in which it streams a command every control cycle.
STREAMING_STATES = ("moving",)


@dataclass(frozen=True)
class ChainLag:
    """What the simulator knows of the chain it drives, at one control cycle."""

    waiting_for_report: bool  # a keyframe (or a fresh episode) the trajectory node has not reported on yet
    trajectory_state: str | None  # its latest status; None when none arrived since the reset
    command_age_s: float | None  # simulated seconds since the newest streamed command's stamp

    def behind(self, allowance_s: float) -> bool:
        if self.waiting_for_report:
            return True
        if self.trajectory_state not in STREAMING_STATES:
            return False  # nothing is streamed: nothing can be late
        return self.command_age_s is None or self.command_age_s > allowance_s


class CyclePacing:
    """Whether each firing of the simulator's timer (every period_s / rate_factor of wall time)
    runs a control cycle: always, except while the chain is behind, when cycles run at most once
    per period_s of wall time (real time)."""

    def __init__(self, rate_factor: float, period_s: float) -> None:
        if not rate_factor > 0.0 or not period_s > 0.0:
            raise ValueError(f"rate_factor and period_s must be positive, got {rate_factor}, {period_s}")
        self.rate_factor = rate_factor
        # Half a timer tick of slack, so timer jitter does not skip a real-time cycle.
        self._real_time_spacing_s = period_s - 0.5 * period_s / rate_factor
        self._last_cycle_s: float | None = None
        self.held_cycles = 0  # timer firings skipped while the chain was behind

    def cycle_due(self, wall_s: float, chain_behind: Callable[[], bool]) -> bool:
        """`chain_behind` is asked only when the answer matters: above real time, within a
        real-time period of the last cycle (so at rate_factor <= 1, never)."""
        early = self._last_cycle_s is not None and wall_s - self._last_cycle_s < self._real_time_spacing_s
        if self.rate_factor > 1.0 and early and chain_behind():
            self.held_cycles += 1
            return False
        self._last_cycle_s = wall_s
        return True
