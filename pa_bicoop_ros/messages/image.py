"""sensor_msgs/Image <-> numpy arrays, without cv_bridge.

Supported encodings: rgb8, bgr8, rgba8, bgra8, mono8, mono16, 16UC1 (depth in millimetres) and
32FC1 (depth in metres). Colour images are (H, W, C) arrays, single-channel ones (H, W).

Copies: ``image_to_numpy`` returns a read-only view of ``msg.data`` whenever the data is already
in native byte order (padded rows included: the padding is skipped by the view's strides); only a
big-endian multi-byte image is copied. The camera hot path (1280x720 rgb8 at 30 Hz) therefore
costs no copy until a caller asks for one.
"""

from __future__ import annotations

import array as pyarray
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Time
from sensor_msgs.msg import Image
from std_msgs.msg import Header


class ImageConversionError(ValueError):
    """An Image (or array) that cannot be converted: unsupported encoding, size or dtype."""


@dataclass(frozen=True)
class _PixelLayout:
    """How one encoding lays out a pixel: channel count and the native dtype of one channel."""

    channels: int
    dtype: np.dtype

    @property
    def bytes_per_pixel(self) -> int:
        return self.channels * self.dtype.itemsize

    def array_shape(self, height: int, width: int) -> tuple[int, ...]:
        return (height, width) if self.channels == 1 else (height, width, self.channels)

    def shape_description(self) -> str:
        return "(H, W)" if self.channels == 1 else f"(H, W, {self.channels})"


_UINT8 = np.dtype(np.uint8)
_UINT16 = np.dtype(np.uint16)
_FLOAT32 = np.dtype(np.float32)

_LAYOUTS: dict[str, _PixelLayout] = {
    "rgb8": _PixelLayout(3, _UINT8),
    "bgr8": _PixelLayout(3, _UINT8),
    "rgba8": _PixelLayout(4, _UINT8),
    "bgra8": _PixelLayout(4, _UINT8),
    "mono8": _PixelLayout(1, _UINT8),
    "mono16": _PixelLayout(1, _UINT16),
    "16UC1": _PixelLayout(1, _UINT16),
    "32FC1": _PixelLayout(1, _FLOAT32),
}

SUPPORTED_ENCODINGS: tuple[str, ...] = tuple(_LAYOUTS)

# The channels that hold R, G and B in each colour encoding (mono8: its only channel, thrice).
_RGB_CHANNELS: dict[str, tuple[int, int, int]] = {
    "rgb8": (0, 1, 2),
    "rgba8": (0, 1, 2),
    "bgr8": (2, 1, 0),
    "bgra8": (2, 1, 0),
    "mono8": (0, 0, 0),
}

MILLIMETRE_DEPTH_ENCODINGS: tuple[str, ...] = ("16UC1", "mono16")
METRE_DEPTH_ENCODING = "32FC1"


def _layout_for(encoding: str) -> _PixelLayout:
    try:
        return _LAYOUTS[encoding]
    except KeyError:
        raise ImageConversionError(
            f"unsupported image encoding '{encoding}'; supported: {', '.join(SUPPORTED_ENCODINGS)}"
        ) from None


def image_to_numpy(msg: Image) -> np.ndarray:
    """Pixels of ``msg`` as (H, W, C) for colour or (H, W) for mono/depth, in native byte order.

    Returns a read-only view of ``msg.data`` (row padding skipped through strides) unless the
    image is big-endian with multi-byte channels, in which case a new byte-swapped array is
    returned. Copy the result before writing to it.
    """
    encoding = msg.encoding
    layout = _layout_for(encoding)
    height, width, step = msg.height, msg.width, msg.step
    if height == 0 or width == 0:
        raise ImageConversionError(
            f"{encoding} image has zero size: width={width}, height={height}"
        )
    row_bytes = width * layout.bytes_per_pixel
    if step < row_bytes:
        raise ImageConversionError(
            f"{encoding} image step {step} is smaller than width * bytes per pixel"
            f" = {width} * {layout.bytes_per_pixel} = {row_bytes}"
        )
    # Rows must start on a channel boundary, or the view's row stride is not a whole number of
    # elements (which numpy tolerates but torch.from_numpy and OpenCV do not).
    if step % layout.dtype.itemsize != 0:
        raise ImageConversionError(
            f"{encoding} image step {step} is not a multiple of its"
            f" {layout.dtype.itemsize}-byte channel size"
        )
    expected_bytes = step * height
    if len(msg.data) != expected_bytes:
        raise ImageConversionError(
            f"{encoding} image data has {len(msg.data)} bytes, expected step * height"
            f" = {step} * {height} = {expected_bytes}"
        )

    message_dtype = layout.dtype.newbyteorder(">" if msg.is_bigendian else "<")
    rows = np.frombuffer(msg.data, dtype=np.uint8).reshape(height, step)[:, :row_bytes]
    pixels = rows.view(message_dtype).reshape(layout.array_shape(height, width))
    if not pixels.dtype.isnative:
        return pixels.astype(layout.dtype)
    pixels.flags.writeable = False  # the view aliases the message; writing would corrupt it
    return pixels


def numpy_to_image(
    array: np.ndarray,
    encoding: str,
    stamp: Time | None = None,
    frame_id: str = "",
) -> Image:
    """An Image with tight rows (step = width * bytes per pixel) and little-endian data.

    ``array`` must be (H, W) for mono/depth or (H, W, C) for colour, with the encoding's dtype
    (uint8, uint16 for mono16/16UC1, float32 for 32FC1) in either byte order; any memory layout
    is accepted. ``stamp`` defaults to zero time.
    """
    layout = _layout_for(encoding)
    pixels = np.asarray(array)
    if pixels.dtype.newbyteorder("=") != layout.dtype:
        raise ImageConversionError(
            f"{encoding} needs dtype {layout.dtype}, got {pixels.dtype}"
        )
    if pixels.ndim < 2 or pixels.shape != layout.array_shape(*pixels.shape[:2]):
        raise ImageConversionError(
            f"{encoding} needs an array of shape {layout.shape_description()}, got {pixels.shape}"
        )
    height, width = pixels.shape[:2]
    if height == 0 or width == 0:
        raise ImageConversionError(
            f"{encoding} array has zero size: width={width}, height={height}"
        )
    little_endian = np.ascontiguousarray(pixels, dtype=layout.dtype.newbyteorder("<"))
    return Image(
        header=Header(stamp=Time() if stamp is None else stamp, frame_id=frame_id),
        height=height,
        width=width,
        encoding=encoding,
        is_bigendian=0,
        step=width * layout.bytes_per_pixel,
        data=_message_bytes(little_endian),
    )


def _message_bytes(contiguous: np.ndarray) -> pyarray.array[int]:
    """The bytes of a C-contiguous array as the array('B') that Image.data stores.

    Handing the setter an array('B') rather than ``bytes`` costs one copy either way, but skips
    the per-byte Python check it runs under ROS_PYTHON_CHECK_FIELDS=1 (~200 ms for 1280x720 rgb8).
    """
    data = pyarray.array("B")
    data.frombytes(contiguous.reshape(-1).view(np.uint8).data)
    return data


def image_to_rgb(msg: Image) -> np.ndarray:
    """C-contiguous uint8 (H, W, 3) RGB from rgb8, bgr8, rgba8, bgra8 or mono8.

    BGR is swapped, alpha dropped and mono replicated into three channels. Tight rgb8 rows come
    back as the read-only zero-copy view of ``image_to_numpy``; every other case is a new array.
    """
    channels = _RGB_CHANNELS.get(msg.encoding)
    if channels is None:
        raise ImageConversionError(
            f"'{msg.encoding}' is not a colour encoding; expected one of {', '.join(_RGB_CHANNELS)}"
        )
    pixels = np.atleast_3d(image_to_numpy(msg))
    if msg.encoding == "rgb8" and pixels.flags.c_contiguous:
        return pixels
    # Stacking channel planes is ~6x faster than ascontiguousarray of a reordered channel view.
    return np.stack([pixels[:, :, channel] for channel in channels], axis=-1)


def image_to_depth_m(msg: Image) -> np.ndarray:
    """Depth in metres as float32 (H, W).

    16UC1/mono16 hold millimetres and are divided by 1000 (0, "no reading", stays 0) into a new
    array; 32FC1 already holds metres and is returned as is (the read-only view of
    ``image_to_numpy``, NaN/inf invalid readings untouched).
    """
    if msg.encoding in MILLIMETRE_DEPTH_ENCODINGS:
        return np.divide(image_to_numpy(msg), 1000.0, dtype=np.float32)
    if msg.encoding == METRE_DEPTH_ENCODING:
        return image_to_numpy(msg)
    raise ImageConversionError(
        f"'{msg.encoding}' is not a depth encoding; expected one of"
        f" {', '.join((*MILLIMETRE_DEPTH_ENCODINGS, METRE_DEPTH_ENCODING))}"
    )
