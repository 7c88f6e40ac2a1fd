"""The frame the DoFbot serial board speaks: one protocol register write (or answer) per frame.

Layout implemented here (robot-facts.md gives the header and the checksum rule; the rest is this
project's definition, to be checked against a real board):

    byte 0, 1   0xFF 0xFC                  header
    byte 2      LEN                         number of bytes after LEN: 1 (CMD) + payload + 1 (SUM)
    byte 3      CMD                         the I2C register of the same command (dofbot_protocol)
    byte 4..    payload                     the bytes that register write carries
    last        SUM = (LEN + CMD + sum(payload)) & 0xFF   (the header is not summed)

A position answer is a frame with CMD = 0x30 + servo id and the count [posH, posL] as payload.
"""

from __future__ import annotations

HEADER = b"\xff\xfc"
MAX_PAYLOAD = 0xFF - 2  # LEN is one byte and also counts CMD and SUM


class FrameError(ValueError):
    """Bytes that are not a valid frame: wrong header, length or checksum."""


def checksum(body: bytes) -> int:
    """sum(bytes) & 0xFF over LEN, CMD and the payload."""
    return sum(body) & 0xFF


def encode_frame(command: int, payload: bytes) -> bytes:
    if not 0 <= command <= 0xFF:
        raise FrameError(f"command 0x{command:x} is not one byte")
    if len(payload) > MAX_PAYLOAD:
        raise FrameError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    body = bytes([len(payload) + 2, command]) + payload
    return HEADER + body + bytes([checksum(body)])


def decode_frame(frame: bytes) -> tuple[int, bytes]:
    """(command, payload) of one complete frame, after checking header, length and checksum."""
    if frame[:2] != HEADER:
        raise FrameError(f"frame starts with {frame[:2].hex(' ')}, expected {HEADER.hex(' ')}")
    if len(frame) < 5:
        raise FrameError(f"frame of {len(frame)} bytes is shorter than the 5 of an empty one")
    length = frame[2]
    if length < 2 or len(frame) != 3 + length:
        raise FrameError(f"length byte says {length} bytes follow, the frame has {len(frame) - 3}")
    body, received = frame[2:-1], frame[-1]
    if checksum(body) != received:
        raise FrameError(f"checksum 0x{received:02x} does not match 0x{checksum(body):02x}")
    return frame[3], bytes(frame[4:-1])
