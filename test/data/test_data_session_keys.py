"""The session's keys: stdin lines on a pipe, keystrokes on a real (pseudo) terminal, its mode restored."""

import os
import pty
import termios

from pa_bicoop_ros.data.session_keys import Key, SessionKeys


def test_lines_on_a_pipe_are_commands_an_unknown_one_is_reported():
    read_end, write_end = os.pipe()
    warnings = []
    keys = SessionKeys(os.fdopen(read_end), warn=warnings.append)
    assert not keys.terminal
    assert keys.next(0.05) is None  # nothing yet
    os.write(write_end, b"\nf\nLeft\nbogus\np\nesc\nright\nsav")  # the last line is not complete yet
    assert [keys.next(1.0) for _ in range(6)] == [Key.SAVE, Key.FAIL, Key.DISCARD, Key.PAUSE, Key.END, Key.SAVE]
    assert keys.next(0.05) is None
    assert len(warnings) == 1 and "'bogus'" in warnings[0]
    os.write(write_end, b"e\n")
    assert keys.next(1.0) is Key.SAVE
    os.close(write_end)
    assert keys.next(1.0) is Key.EOF


def test_keystrokes_in_a_terminal_need_no_enter_and_the_mode_comes_back():
    master, slave = pty.openpty()
    before = termios.tcgetattr(slave)
    stream = os.fdopen(slave)
    keys = SessionKeys(stream)
    assert keys.terminal
    assert not termios.tcgetattr(slave)[3] & termios.ICANON  # cbreak: a key is read as it is pressed
    for keystroke in (b"\x1b[C", b"f", b"\x1b[D", b"p", b"\x1b", b"\r", b"x", b"q"):
        os.write(master, keystroke)
    assert [keys.next(1.0) for _ in range(7)] == [Key.SAVE, Key.FAIL, Key.DISCARD, Key.PAUSE, Key.END, Key.SAVE,
                                                  Key.END]  # "x" is no key: skipped
    keys.close()
    assert termios.tcgetattr(slave) == before
    stream.close()
    os.close(master)
