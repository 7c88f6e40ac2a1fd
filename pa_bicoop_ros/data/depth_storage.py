"""Depth stored as 16UC1 millimetres: a recorded 32FC1 (metres) depth image converted on its way to the bag.

A 1280x720 float depth stream at 30 Hz is 110 MB/s, more than a colour stream of the same size, and
float depth barely compresses; the same image in millimetres is half the bytes and is what a
RealSense driver publishes itself (its depth unit is 1 mm, its noise several mm at 1 m). Readers
need nothing new: the message says 16UC1 and `messages.image.image_to_depth_m` divides by 1000.

Rule: round to the nearest millimetre; NaN, +-inf, below 0.5 mm and above 65.535 m (what 16 bits
hold) become 0, the "no reading" value of 16UC1 depth. Other encodings pass unchanged.
"""

from __future__ import annotations

import numpy as np
from rosbags.typesys import Stores, get_typestore

IMAGE_TYPE = "sensor_msgs/msg/Image"
SOURCE_ENCODING = "32FC1"
STORED_ENCODING = "16UC1"
# What the episode metadata says about a converted topic (data/episodes.py: depth_conversions).
CONVERSION = "32FC1 metres -> 16UC1 millimetres, rounded; NaN, inf, < 0.5 mm and > 65.535 m stored as 0"
_MAX_MM = np.iinfo(np.uint16).max
_TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def metres_to_millimetres(depth_m: np.ndarray) -> np.ndarray:
    """uint16 millimetres of a float depth image in metres, invalid readings 0 (the module's rule)."""
    millimetres = np.multiply(depth_m, np.float32(1000.0), dtype=np.float32)
    millimetres += np.float32(0.5)  # then truncation rounds to nearest
    # Comparisons with NaN are False: NaN lands among the invalid with the out-of-range.
    invalid = ~((millimetres >= 1.0) & (millimetres < _MAX_MM + 1.0))
    millimetres[invalid] = 0
    return millimetres.astype(np.uint16)


def millimetre_depth_message(cdr: bytes | memoryview) -> memoryview | None:
    """The CDR bytes of `cdr` (a serialised sensor_msgs/Image) with 32FC1 depth as 16UC1; None when
    it is not 32FC1 (it is stored as it came)."""
    image = _TYPESTORE.deserialize_cdr(cdr, IMAGE_TYPE)
    if image.encoding != SOURCE_ENCODING:
        return None
    order = ">f4" if image.is_bigendian else "<f4"
    rows = np.frombuffer(image.data, dtype=np.uint8).reshape(image.height, image.step)[:, :image.width * 4]
    depth_m = np.ascontiguousarray(rows).view(order).reshape(image.height, image.width)
    millimetres = metres_to_millimetres(depth_m).astype("<u2", copy=False)
    stored = _TYPESTORE.types[IMAGE_TYPE](
        header=image.header, height=image.height, width=image.width, encoding=STORED_ENCODING, is_bigendian=0,
        step=image.width * 2, data=millimetres.reshape(-1).view(np.uint8))
    return _TYPESTORE.serialize_cdr(stored, IMAGE_TYPE)
