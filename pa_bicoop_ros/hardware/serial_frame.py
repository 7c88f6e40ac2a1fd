"""The frame the DoFbot serial board speaks (docs/dofbot-protocol.md, "Serial frames").

    byte 0, 1   header: 0xFF 0xFC from the host, 0xFF 0xFB from the board
    byte 2      LEN = the frame's length after the header: LEN itself, CMD, payload and SUM
    byte 3      CMD: a host frame's command (the protocol's register); a board answer's type
    byte 4..    payload
    last        SUM = (LEN + CMD + sum(payload)) & 0xFF   (the header is not summed)

Servo 1 to 90 degrees in 500 ms, as the vendor library frames it: `ff fc 07 11 07 d0 01 f4 e4`.
"""

from __future__ import annotations

HOST_HEADER = b"\xff\xfc"
BOARD_HEADER = b"\xff\xfb"
HEADER_LENGTH = len(HOST_HEADER)
# LEN counts itself, CMD and SUM besides the payload, and is one byte.
_FRAMING_BYTES = 3
MAX_PAYLOAD = 0xFF - _FRAMING_BYTES
MIN_FRAME = HEADER_LENGTH + _FRAMING_BYTES


class FrameError(ValueError):
    """Bytes that are not a valid frame: wrong header, length or checksum."""


def checksum(body: bytes) -> int:
    """sum(bytes) & 0xFF over LEN, CMD and the payload."""
    return sum(body) & 0xFF


def encode_frame(command: int, payload: bytes, header: bytes = HOST_HEADER) -> bytes:
    if not 0 <= command <= 0xFF:
        raise FrameError(f"command 0x{command:x} is not one byte")
    if len(payload) > MAX_PAYLOAD:
        raise FrameError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    body = bytes([len(payload) + _FRAMING_BYTES, command]) + payload
    return header + body + bytes([checksum(body)])


def frame_length(length_byte: int) -> int:
    """The whole frame's length in bytes, from its LEN byte."""
    return HEADER_LENGTH + length_byte


def decode_frame(frame: bytes, header: bytes = BOARD_HEADER) -> tuple[int, bytes]:
    """(command, payload) of one complete frame, after checking header, length and checksum."""
    if frame[:HEADER_LENGTH] != header:
        raise FrameError(f"frame starts with {frame[:HEADER_LENGTH].hex(' ')}, expected {header.hex(' ')}")
    if len(frame) < MIN_FRAME:
        raise FrameError(f"frame of {len(frame)} bytes is shorter than the {MIN_FRAME} of an empty one")
    length = frame[HEADER_LENGTH]
    if length < _FRAMING_BYTES or len(frame) != frame_length(length):
        raise FrameError(f"length byte says {length} bytes from LEN on, the frame has {len(frame) - HEADER_LENGTH}")
    body, received = frame[HEADER_LENGTH:-1], frame[-1]
    if checksum(body) != received:
        raise FrameError(f"checksum 0x{received:02x} does not match 0x{checksum(body):02x}")
    return frame[HEADER_LENGTH + 1], bytes(frame[HEADER_LENGTH + 2:-1])
