"""Pairing of one camera's colour, depth and camera info as they arrive, by data.alignment's rule.

Colour and depth drivers publish separately; a frame is a colour image together with the depth
image and camera info nearest to it in stamp, within the alignment's camera tolerance (what the
dataset builder pairs). The engine asks for the first frame taken at or after a moment (the arms'
arrival), for the newest, or for the one nearest another camera's frame; using a frame discards
everything older, and every image that was never used is counted as dropped.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from sensor_msgs.msg import CameraInfo, Image

from pa_bicoop_ros.data.alignment import NS_PER_S, AlignmentSettings, nearest_index


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * NS_PER_S + msg.header.stamp.nanosec


@dataclass(frozen=True)
class SyncedFrame:
    color: Image
    depth: Image
    camera_info: CameraInfo
    stamp_ns: int  # the colour image's


class RGBDSynchroniser:
    def __init__(self, alignment: AlignmentSettings = AlignmentSettings(), queue_length: int = 8) -> None:
        self.tolerance_ns = alignment.camera_tolerance_ns
        self._colors: deque[Image] = deque(maxlen=queue_length)
        self._depths: deque[Image] = deque(maxlen=queue_length)
        self._infos: deque[CameraInfo] = deque(maxlen=queue_length)  # not dropped: they hold no pixels
        self.dropped = 0  # images superseded or unmatched, never used
        self.color_arrival_s: float | None = None  # when the newest colour image arrived (receiver's clock)

    def add_color(self, msg: Image, arrival_s: float | None = None) -> None:
        self._add(self._colors, msg)
        if arrival_s is not None:
            self.color_arrival_s = arrival_s

    def add_depth(self, msg: Image) -> None:
        self._add(self._depths, msg)

    def add_camera_info(self, msg: CameraInfo) -> None:
        self._infos.append(msg)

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
        for color in (self._colors if after_ns is not None else reversed(self._colors)):
            if after_ns is not None and stamp_ns(color) < after_ns:
                continue
            frame = self._paired(color)
            if frame is not None:
                return frame
        return None

    def frame_near(self, reference_ns: int) -> SyncedFrame | None:
        """The matched frame whose colour is nearest in stamp to `reference_ns` (another camera's
        frame), within the camera tolerance; None if there is none. Nothing is consumed."""
        index = nearest_index([stamp_ns(color) for color in self._colors], reference_ns, self.tolerance_ns)
        return None if index < 0 else self._paired(self._colors[index])

    def _paired(self, color: Image) -> SyncedFrame | None:
        color_stamp = stamp_ns(color)
        depth = nearest_index([stamp_ns(d) for d in self._depths], color_stamp, self.tolerance_ns)
        info = nearest_index([stamp_ns(i) for i in self._infos], color_stamp, self.tolerance_ns)
        if depth < 0 or info < 0:
            return None
        return SyncedFrame(color, self._depths[depth], self._infos[info], color_stamp)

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
