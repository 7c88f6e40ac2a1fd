"""The recording session's keys: single keystrokes in a terminal (also over ssh), lines on a pipe.

Terminal (stdin is a tty): cbreak mode, no Enter needed; Enter or right arrow = save, `f` = save as
a failure, left arrow = discard, `p` = pause, Esc = end (an Esc alone: arrow keys send Esc + "[C").
The terminal's settings come back on close, also after an error.

Pipe (CI, scripts): one command a line: "" / "enter" / "right" / "s" = save, "f" = failure,
"left" / "d" = discard, "p" = pause, "esc" / "q" = end. An unknown line is reported and ignored;
the end of input is "end" (nothing recorded is lost: the session asks what to do with an open
episode, and the end of input keeps it).
"""

from __future__ import annotations

import enum
import os
import select
import sys
import time
from typing import Callable, TextIO


class Key(enum.Enum):
    SAVE = "save"
    FAIL = "fail"
    DISCARD = "discard"
    PAUSE = "pause"
    END = "end"
    EOF = "end of input"


_LINES = {"": Key.SAVE, "enter": Key.SAVE, "right": Key.SAVE, "s": Key.SAVE, "save": Key.SAVE,
          "f": Key.FAIL, "fail": Key.FAIL, "failure": Key.FAIL,
          "left": Key.DISCARD, "d": Key.DISCARD, "discard": Key.DISCARD,
          "p": Key.PAUSE, "pause": Key.PAUSE,
          "esc": Key.END, "q": Key.END, "end": Key.END}
_KEYSTROKES = {b"\r": Key.SAVE, b"\n": Key.SAVE, b"\x1b[C": Key.SAVE, b"\x1bOC": Key.SAVE, b"f": Key.FAIL,
               b"\x1b[D": Key.DISCARD, b"\x1bOD": Key.DISCARD, b"p": Key.PAUSE, b"\x1b": Key.END, b"q": Key.END}
_ESCAPE_WAIT_S = 0.05  # the rest of an arrow key's sequence arrives within this


def parse_line(line: str) -> Key | None:
    return _LINES.get(line.strip().lower())


class SessionKeys:
    """`next(timeout_s)`: the next key, or None when none came in time."""

    def __init__(self, stream: TextIO = sys.stdin, warn: Callable[[str], None] = print) -> None:
        self.stream = stream  # kept: the file object owns the descriptor
        self.fd = stream.fileno()
        self.terminal = stream.isatty()
        self.warn = warn
        self._buffer = b""
        self._ended = False
        self._saved_mode = None
        if self.terminal:
            import termios
            import tty

            self._saved_mode = termios.tcgetattr(self.fd)
            tty.setcbreak(self.fd)

    def close(self) -> None:
        if self._saved_mode is not None:
            import termios

            termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved_mode)
            self._saved_mode = None

    def next(self, timeout_s: float) -> Key | None:
        deadline = time.monotonic() + timeout_s
        while True:
            key = self._take()
            if key is not None:
                return key
            if self._ended:
                return Key.EOF
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            if select.select([self.fd], [], [], remaining)[0]:
                data = os.read(self.fd, 1024)
                self._ended = not data
                self._buffer += data
                if self.terminal and self._buffer == b"\x1b":  # Esc alone, or the start of an arrow?
                    if select.select([self.fd], [], [], _ESCAPE_WAIT_S)[0]:
                        self._buffer += os.read(self.fd, 1024)

    def _take(self) -> Key | None:
        """One key from the buffer; what is not a key is skipped (a terminal) or reported (a pipe)."""
        while self._buffer:
            if not self.terminal:
                line, newline, rest = self._buffer.partition(b"\n")
                if not newline and not self._ended:
                    return None
                self._buffer = rest
                key = parse_line(line.decode(errors="replace"))
                if key is None:
                    self.warn(f"unknown input {line.decode(errors='replace')!r}: "
                              f"expected one of {', '.join(repr(name) for name in _LINES)}")
                    continue
                return key
            for sequence in sorted(_KEYSTROKES, key=len, reverse=True):
                if self._buffer.startswith(sequence):
                    self._buffer = self._buffer[len(sequence):]
                    return _KEYSTROKES[sequence]
            self._buffer = self._buffer[1:]
        return None
