"""Approximate-time pairing of one camera's colour, depth and camera info.

Colour and depth drivers publish separately; a frame is a colour image together with the depth
image nearest to it in stamp (within a tolerance) and the newest camera info. The engine asks for
the first frame taken at or after a moment (the arms' arrival), or for the newest; using a frame
discards everything older, and every image that was never used is counted as dropped.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from sensor_msgs.msg import CameraInfo, Image

_NS = 1_000_000_000


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * _NS + msg.header.stamp.nanosec


@dataclass(frozen=True)
class SyncedFrame:
    color: Image
    depth: Image
    camera_info: CameraInfo
    stamp_ns: int  # the colour image's


class RGBDSynchroniser:
    def __init__(self, tolerance_ns: int = 30_000_000, queue_length: int = 8) -> None:
        self.tolerance_ns = tolerance_ns
        self._colors: deque[Image] = deque(maxlen=queue_length)
        self._depths: deque[Image] = deque(maxlen=queue_length)
        self._info: CameraInfo | None = None
        self.dropped = 0  # images superseded or unmatched, never used
        self.color_arrival_s: float | None = None  # when the newest colour image arrived (receiver's clock)

    def add_color(self, msg: Image, arrival_s: float | None = None) -> None:
        self._add(self._colors, msg)
        if arrival_s is not None:
            self.color_arrival_s = arrival_s

    def add_depth(self, msg: Image) -> None:
        self._add(self._depths, msg)

    def add_camera_info(self, msg: CameraInfo) -> None:
        self._info = msg

    def _add(self, queue: deque, msg: Image) -> None:
        if len(queue) == queue.maxlen:
            self.dropped += 1  # the oldest falls out unused
        queue.append(msg)

    def discard_all(self) -> None:
        """Drop every queued image (counted): they show the scene before something changed."""
        self.dropped += len(self._colors) + len(self._depths)
        self._colors.clear()
        self._depths.clear()

    def frame(self, after_ns: int | None) -> SyncedFrame | None:
        """The earliest matched frame whose colour is stamped at or after `after_ns`, or with None
        the newest matched frame; None if there is none yet. Nothing is consumed. Choosing by stamp,
        not by arrival, makes a replayed bag give the same frames every time."""
        if self._info is None:
            return None
        for color in (self._colors if after_ns is not None else reversed(self._colors)):
            color_stamp = stamp_ns(color)
            if after_ns is not None and color_stamp < after_ns:
                continue
            depth = min(self._depths, key=lambda d: abs(stamp_ns(d) - color_stamp), default=None)
            if depth is not None and abs(stamp_ns(depth) - color_stamp) <= self.tolerance_ns:
                return SyncedFrame(color, depth, self._info, color_stamp)
        return None

    def newest_stamp_ns(self) -> int | None:
        return stamp_ns(self._colors[-1]) if self._colors else None

    def consume(self, frame: SyncedFrame) -> None:
        """Use `frame`: it and everything older leave the queues (the older ones count as dropped)."""
        self._discard_through(self._colors, frame.color)
        self._discard_through(self._depths, frame.depth)

    def _discard_through(self, queue: deque, used: Image) -> None:
        """Remove `used` and everything before it; all but `used` count as dropped."""
        while queue:
            msg = queue.popleft()
            if msg is used:
                return
            self.dropped += 1
