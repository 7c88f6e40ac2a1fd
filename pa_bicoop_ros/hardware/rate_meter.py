"""How often something really happens: an exponential average of the intervals between its ticks."""

from __future__ import annotations

import math

# Weight of the newest interval: the average follows a change of rate within about ten ticks.
_WEIGHT = 0.2


class RateMeter:
    """`tick(now_s)` at every event; `interval_s` / `rate_hz` are the averaged measurement.

    The first interval replaces the nominal one outright, so a rate far from the nominal is
    measured from the second tick on. `restart()` forgets the last tick (after a pause that is
    not part of the rate, e.g. teach mode, where nothing is written), not the average.
    """

    def __init__(self, nominal_interval_s: float) -> None:
        if not math.isfinite(nominal_interval_s) or nominal_interval_s <= 0:
            raise ValueError(f"nominal_interval_s must be a positive number of seconds, got {nominal_interval_s!r}")
        self.interval_s = float(nominal_interval_s)
        self.measured = False
        self._last_s: float | None = None

    def tick(self, now_s: float) -> None:
        if self._last_s is not None and now_s > self._last_s:
            interval = now_s - self._last_s
            self.interval_s = interval if not self.measured else self.interval_s + _WEIGHT * (interval - self.interval_s)
            self.measured = True
        self._last_s = now_s

    def restart(self) -> None:
        self._last_s = None

    @property
    def rate_hz(self) -> float:
        """Ticks per second; 0 until an interval has been measured."""
        return 1.0 / self.interval_s if self.measured else 0.0
