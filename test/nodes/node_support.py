"""Helpers the node tests share (import them; conftest holds fixtures only)."""

import threading
import time


class Observed:
    """What a test's subscriptions collect, behind one lock, and waiting on it."""

    def __init__(self) -> None:
        self.lock = threading.Lock()

    def wait(self, condition, timeout_s: float, what: str) -> None:
        """Until condition(self) holds (checked under the lock), or AssertionError naming `what`."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self.lock:
                if condition(self):
                    return
            time.sleep(0.05)
        raise AssertionError(f"timed out waiting for {what}; {self.describe()}")

    def describe(self) -> str:
        return ""
