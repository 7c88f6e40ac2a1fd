"""A one-line progress bar with rate and ETA on stderr (redrawn at most a few times a second)."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class ProgressBar:
    def __init__(self, total: int, start: int = 0, stream: TextIO = sys.stderr, width: int = 30) -> None:
        self.total = total
        self.start = start
        self.stream = stream
        self.width = width
        self._started = time.perf_counter()
        self._last_draw = 0.0

    def update(self, done: int, note: str = "", force: bool = False) -> None:
        now = time.perf_counter()
        if not force and now - self._last_draw < 0.25 and done < self.total:
            return
        self._last_draw = now
        rate = (done - self.start) / max(now - self._started, 1e-9)
        remaining = (self.total - done) / rate if rate > 0 else float("inf")
        filled = round(self.width * done / self.total)
        bar = "#" * filled + "." * (self.width - filled)
        self.stream.write(
            f"\r[{bar}] {done}/{self.total} {rate:.2f} it/s ETA {format_duration(remaining)} {note}\033[K"
        )
        self.stream.flush()

    def close(self) -> None:
        self.stream.write("\n")
        self.stream.flush()


def format_duration(seconds: float) -> str:
    if seconds == float("inf"):
        return "--"
    seconds = round(seconds)
    hours, rest = divmod(seconds, 3600)
    minutes, seconds = divmod(rest, 60)
    return f"{hours}h{minutes:02d}m" if hours else f"{minutes}m{seconds:02d}s"
