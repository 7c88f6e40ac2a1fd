"""How often something really happens, from the intervals between its recent ticks."""

from __future__ import annotations

import math
from collections import deque

# About half a second of a 50 Hz cycle: long enough to ride out one late tick, short enough to
# follow a change of rate.
_WINDOW = 25


class RateMeter:
    """`tick(now_s)` at every event. `typical_interval_s`, the median of the recent intervals, is
    what the next interval will most likely be (one late tick does not move it); `rate_hz`, from
    their mean, is how many ticks there really were per second.

    Until an interval is measured, the nominal one stands in. `restart()` forgets the last tick
    (after a pause that is not part of the rate, e.g. teach mode, where nothing is written), not
    the intervals.
    """

    def __init__(self, nominal_interval_s: float) -> None:
        if not math.isfinite(nominal_interval_s) or nominal_interval_s <= 0:
            raise ValueError(f"nominal_interval_s must be a positive number of seconds, got {nominal_interval_s!r}")
        self.nominal_interval_s = float(nominal_interval_s)
        self._intervals: deque[float] = deque(maxlen=_WINDOW)
        self._last_s: float | None = None

    def tick(self, now_s: float) -> None:
        if self._last_s is not None and now_s > self._last_s:
            self._intervals.append(now_s - self._last_s)
        self._last_s = now_s

    def restart(self) -> None:
        self._last_s = None

    @property
    def typical_interval_s(self) -> float:
        if not self._intervals:
            return self.nominal_interval_s
        ordered = sorted(self._intervals)
        middle = len(ordered) // 2
        return ordered[middle] if len(ordered) % 2 else (ordered[middle - 1] + ordered[middle]) / 2

    @property
    def rate_hz(self) -> float:
        """Ticks per second over the recent intervals; 0 until one has been measured."""
        return len(self._intervals) / sum(self._intervals) if self._intervals else 0.0
